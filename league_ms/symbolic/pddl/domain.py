"""PDDL domains: the `Domain` struct and the parser that builds it from a domain file.

A task's predicates and operators are defined once, in a PDDL domain file (DESIGN rule 3); this
module resolves the s-expressions of such a file into `Type`, `Predicate`, `Object` (constants)
and `LiftedOperator` values, checking names, arities, types and requirements as it goes. Action
semantics map to the paper's operator tuple: PAR = `:parameters`, PRE = positive precondition
atoms, EFF+ = positive effects, EFF- = negated effects; negated precondition atoms and
(in)equalities are the operator's `negative_preconditions`, `equalities` and `inequalities`. Two
parameters may be bound to one object unless the action says `(not (= ?a ?b))`. Keywords and
names are case-insensitive; names keep the spelling of their declaration.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from league_ms.symbolic.pddl.requirements import ROOT_TYPE, check_requirement, literal
from league_ms.symbolic.pddl.sexpr import Node, Reader, SList, Token, is_word, keyword_sections
from league_ms.symbolic.structs import (
    ArgType,
    EitherType,
    LiftedAtom,
    LiftedOperator,
    Object,
    Predicate,
    Term,
    Type,
    Variable,
)


@dataclass(frozen=True)
class Domain:
    """A PDDL domain: types (declaration order, `object` first), predicates and operators."""

    name: str
    types: dict[str, Type]
    predicates: dict[str, Predicate]
    operators: dict[str, LiftedOperator]
    constants: dict[str, Object] = field(default_factory=dict)
    """Domain-level objects, visible in every problem of the domain."""
    requirements: tuple[str, ...] = field(default=(), compare=False)
    """The declared requirements, lower case, in declaration order (`()`: plain `:strips`).
    Not part of equality: the operators say what a domain means."""


def parse_domain(text: str, file: str = "<string>") -> Domain:
    """Parse a PDDL domain text; `file` names it in error messages."""
    return _DomainParser(Reader(text, file)).parse()


def read_domain(path: str | Path) -> Domain:
    return parse_domain(Path(path).read_text(), file=str(path))


class _DomainParser:
    def __init__(self, reader: Reader) -> None:
        self.r = reader
        self.types: dict[str, Type] = {}  # lower-case name -> Type
        self.predicates: dict[str, Predicate] = {}  # lower-case name -> Predicate
        self.constants: dict[str, Object] = {}  # lower-case name -> Object
        self.declared: list[str] = []  # requirements, lower case

    def parse(self) -> Domain:
        _, name_tok, sections = self.r.define("domain")
        by_key = keyword_sections(
            self.r,
            sections,
            (":requirements", ":types", ":constants", ":predicates", ":action"),
            (":action",),
        )
        for sec in by_key.get(":requirements", []):
            self.requirements(sec)
        self.types = {ROOT_TYPE: Type(ROOT_TYPE)}
        for sec in by_key.get(":types", []):
            self.type_section(sec)
        for sec in by_key.get(":constants", []):
            for tok, type_tok in self.r.typed_list(sec.items[1:], "constant", variables=False):
                if tok.lower in self.constants:
                    raise self.r.error(tok, f"constant {tok.text!r} is declared twice")
                self.constants[tok.lower] = Object(tok.text, self.plain_type(type_tok))  # type: ignore[arg-type]
        for sec in by_key.get(":predicates", []):
            self.predicate_section(sec)
        operators: dict[str, LiftedOperator] = {}
        for sec in by_key.get(":action", []):
            op, tok = self.action(sec)
            if op.name.lower() in {k.lower() for k in operators}:
                raise self.r.error(tok, f"action {tok.text!r} is defined twice")
            operators[op.name] = op
        return Domain(
            name=name_tok.text,
            types={t.name: t for t in self.types.values()},
            predicates={p.name: p for p in self.predicates.values()},
            operators=operators,
            constants={o.name: o for o in self.constants.values()},
            requirements=tuple(self.declared),
        )

    def requirements(self, sec: SList) -> None:
        for node in sec.items[1:]:
            if not isinstance(node, Token):
                raise self.r.error(node, "expected a requirement such as :strips")
            name = check_requirement(self.r, node)
            if name not in self.declared:
                self.declared.append(name)

    def require(self, node: Node, requirement: str, what: str) -> None:
        if requirement not in self.declared:
            raise self.r.error(
                node, f"{what} need the {requirement} requirement (add it to :requirements)"
            )

    def type_section(self, sec: SList) -> None:
        """Types may name a parent declared later in the list; resolve after reading it all."""
        entries = self.r.typed_list(sec.items[1:], "type", variables=False)
        parent_of: dict[str, Token | None] = {}
        spelling: dict[str, Token] = {}
        for tok, parent in entries:
            key = tok.lower
            if key == ROOT_TYPE:
                if parent is not None:
                    raise self.r.error(parent, f"the root type {ROOT_TYPE!r} cannot have a parent")
                continue
            if key in parent_of or key in self.types:
                raise self.r.error(tok, f"type {tok.text!r} is declared twice")
            parent_of[key] = parent
            spelling[key] = tok

        def build(key: str, chain: tuple[str, ...]) -> Type:
            if key in self.types:
                return self.types[key]
            parent_tok = parent_of[key]
            parent: Type | None = None
            if parent_tok is not None and parent_tok.lower != ROOT_TYPE:
                pkey = parent_tok.lower
                if pkey in chain or pkey == key:
                    cycle = [spelling[k].text for k in (*chain, key)] + [spelling[pkey].text]
                    raise self.r.error(parent_tok, f"cyclic type hierarchy: {' - '.join(cycle)}")
                if pkey not in parent_of and pkey not in self.types:
                    raise self.r.error(parent_tok, f"unknown type {parent_tok.text!r}")
                parent = build(pkey, (*chain, key))
            t = Type(spelling[key].text, parent)
            self.types[key] = t
            return t

        for key in parent_of:
            build(key, ())
        # Declaration order, even where a parent is declared after its subtype.
        root = self.types[ROOT_TYPE]
        self.types = {ROOT_TYPE: root, **{key: self.types[key] for key in parent_of}}

    def type_of(self, tok: Node | None) -> ArgType:
        if isinstance(tok, SList):
            members = []
            for m in tok.items[1:]:
                t = self.plain_type(m)  # type: ignore[arg-type]
                if t in members:
                    raise self.r.error(m, f"(either ...) names type {t.name!r} twice")
                members.append(t)
            return EitherType(tuple(members))
        return self.plain_type(tok)

    def plain_type(self, tok: Token | None) -> Type:
        if tok is None:
            return self.types[ROOT_TYPE]
        t = self.types.get(tok.lower)
        if t is None:
            raise self.r.error(tok, f"unknown type {tok.text!r}")
        return t

    def predicate_section(self, sec: SList) -> None:
        for node in sec.items[1:]:
            if not isinstance(node, SList) or not node.items:
                raise self.r.error(node, "expected a predicate declaration such as (On ?a ?b)")
            name = self.r.name(node.items[0], "predicate")
            if name.lower in self.predicates:
                raise self.r.error(name, f"predicate {name.text!r} is declared twice")
            args = self.r.typed_list(
                node.items[1:], "predicate argument", variables=True, either=True
            )
            types = tuple(self.type_of(t) for _, t in args)
            self.predicates[name.lower] = Predicate(name.text, types)

    def action(self, sec: SList) -> tuple[LiftedOperator, Token]:
        items = sec.items
        if len(items) < 2:
            raise self.r.error(sec, "(:action ...) lacks a name")
        name = self.r.name(items[1], "action")
        parts = self.action_fields(name, items[2:])
        params = self.parameters(name, parts.get(":parameters"))
        where = f"action {name.text}"
        pre: list[LiftedAtom] = []
        neg: list[LiftedAtom] = []
        equal: list[tuple[Term, Term]] = []
        differ: list[tuple[Term, Term]] = []
        if ":precondition" in parts:
            for lit, negated in self.conjunction(parts[":precondition"], f"{where} precondition"):
                if is_word(lit.items[0], "="):
                    self.require(lit.items[0], ":equality", "equality (= ...) preconditions")
                    pair = self.equation(lit, params, name.text)
                    (equal if negated is None else differ).append(pair)
                    continue
                if negated is not None:
                    self.require(
                        negated, ":negative-preconditions", "negative preconditions (not ...)"
                    )
                atom = self.lifted_atom(lit, params, name.text)
                (pre if negated is None else neg).append(atom)
        add: list[LiftedAtom] = []
        delete: list[LiftedAtom] = []
        if ":effect" in parts:
            for lit, negated in self.conjunction(parts[":effect"], f"{where} effect"):
                if is_word(lit.items[0], "="):
                    raise self.r.error(lit.items[0], f"{where} effect: (= ...) is no effect")
                target = add if negated is None else delete
                target.append(self.lifted_atom(lit, params, name.text))
        op = LiftedOperator(
            name.text,
            tuple(params.values()),
            frozenset(pre),
            frozenset(add),
            frozenset(delete),
            negative_preconditions=frozenset(neg),
            equalities=frozenset(equal),
            inequalities=frozenset(differ),
        )
        return op, name

    def action_fields(self, name: Token, items: Sequence[Node]) -> dict[str, Node]:
        """`:parameters (...) :precondition (...) :effect (...)`, each at most once, by key."""
        parts: dict[str, Node] = {}
        i = 0
        while i < len(items):
            key = items[i]
            if not isinstance(key, Token) or not key.text.startswith(":"):
                raise self.r.error(
                    key, f"action {name.text}: expected :parameters, :precondition or :effect"
                )
            if key.lower not in (":parameters", ":precondition", ":effect"):
                raise self.r.error(key, f"action {name.text}: unsupported field {key.text!r}")
            if key.lower in parts:
                raise self.r.error(key, f"action {name.text}: duplicate field {key.text!r}")
            if i + 1 >= len(items):
                raise self.r.error(key, f"action {name.text}: {key.text} has no value")
            parts[key.lower] = items[i + 1]
            i += 2
        return parts

    def parameters(self, name: Token, plist: Node | None) -> dict[str, Variable]:
        """The action's parameters by lower-case name (`{}` when it has no :parameters)."""
        params: dict[str, Variable] = {}
        if plist is None:
            return params
        if not isinstance(plist, SList):
            raise self.r.error(plist, f"action {name.text}: :parameters must be a list")
        for tok, type_tok in self.r.typed_list(
            plist.items, "parameter", variables=True, either=True
        ):
            if tok.lower in params:
                raise self.r.error(
                    tok, f"action {name.text}: parameter {tok.text} is declared twice"
                )
            params[tok.lower] = Variable(tok.text, self.type_of(type_tok))
        return params

    def conjunction(self, node: Node, where: str) -> list[tuple[SList, Token | None]]:
        """`()`, `(and l1 l2 ...)` (nested ands flattened) or one literal -> [(atom, its `not`
        token or None)]."""
        if not isinstance(node, SList):
            raise self.r.error(node, f"{where}: expected an atom or (and ...), got {node.text!r}")
        if not node.items:
            return []
        if is_word(node.items[0], "and"):
            out: list[tuple[SList, Token | None]] = []
            for lit in node.items[1:]:
                if isinstance(lit, SList) and lit.items and is_word(lit.items[0], "and"):
                    out += self.conjunction(lit, where)
                else:
                    out.append(literal(self.r, lit, where))
            return out
        return [literal(self.r, node, where)]

    def term(self, arg: Node, params: dict[str, Variable], action: str) -> Term:
        """`?x` (a parameter) or a constant of the domain."""
        if not isinstance(arg, Token):
            raise self.r.error(arg, f"action {action}: expected a variable or constant, got a list")
        if arg.text.startswith("?"):
            var = params.get(arg.lower)
            if var is None:
                known = ", ".join(v.name for v in params.values()) or "none"
                raise self.r.error(
                    arg, f"undefined variable {arg.text} in action {action} (parameters: {known})"
                )
            return var
        const = self.constants.get(arg.lower)
        if const is None:
            known = ", ".join(o.name for o in self.constants.values()) or "none"
            raise self.r.error(
                arg,
                f"action {action}: {arg.text!r} is neither a variable nor a constant of the "
                f"domain (constants: {known})",
            )
        return const

    def equation(self, node: SList, params: dict[str, Variable], action: str) -> tuple[Term, Term]:
        if len(node.items) != 3:
            raise self.r.error(node, f"action {action}: expected (= t1 t2), two terms")
        return self.term(node.items[1], params, action), self.term(node.items[2], params, action)

    def lifted_atom(self, node: SList, params: dict[str, Variable], action: str) -> LiftedAtom:
        pred = self.predicate(node)
        terms = [self.term(arg, params, action) for arg in node.items[1:]]
        self.check_args(
            pred,
            [(a, t.type, t.name) for a, t in zip(node.items[1:], terms, strict=True)],
        )
        return LiftedAtom(pred, tuple(terms))

    def predicate(self, node: SList) -> Predicate:
        head = node.items[0]
        if not isinstance(head, Token):
            raise self.r.error(head, "expected a predicate name, got a list")
        pred = self.predicates.get(head.lower)
        if pred is None:
            raise self.r.error(head, f"unknown predicate {head.text!r}")
        n = len(node.items) - 1
        if n != pred.arity:
            raise self.r.error(
                head, f"wrong arity: predicate {pred.name} takes {pred.arity} argument(s), got {n}"
            )
        return pred

    def check_args(self, pred: Predicate, args: Sequence[tuple[Node, ArgType, str]]) -> None:
        for (tok, t, label), want in zip(args, pred.types, strict=True):
            if not t.is_subtype_of(want):
                raise self.r.error(
                    tok, f"wrong type: {label} has type {t}, predicate {pred.name} expects {want}"
                )
