"""Read and write PDDL domains and problems as league_ms symbolic structs.

A task's predicates and operators are defined once, in a PDDL file (DESIGN rule 3); this module
turns that file into `Predicate` / `LiftedOperator` / `GroundAtom` values and back. Every syntax
or semantic error raises `PDDLError` naming the file, line and column of the offending token, so a
typo in a domain file is found at load time and not as a puzzling planner failure.

Supported requirements: `:strips`, `:typing`, `:equality` and `:negative-preconditions`; any
other requirement, section or connective is refused in one line that names it. That covers
`:types` with `- parent` (the root `object` is implicit) and `(either t1 t2)` for parameters and
predicate arguments, `:constants` (also inside action bodies and goals), `:predicates`,
`:action` with `:parameters`, `:precondition` (an `and` of literals, one literal, or `()`; a
literal is an atom, `(not atom)`, `(= t1 t2)` or `(not (= t1 t2))`) and `:effect` (atoms and
`(not atom)`); problems with `:objects`, `:init` and `:goal` (an `and` of atoms, and of negated
atoms with `:negative-preconditions`). Negative literals need `:negative-preconditions` and `=`
needs `:equality` declared. Keywords and names are case-insensitive (names keep the spelling of
their declaration). Action semantics map to the paper's operator tuple: PAR = `:parameters`,
PRE = positive precondition atoms, EFF+ = positive effects, EFF- = negated effects; negated
precondition atoms and (in)equalities are the operator's `negative_preconditions`,
`equalities` and `inequalities`. Two parameters may be bound to one object unless the action
says `(not (= ?a ?b))`.
"""

from __future__ import annotations

import bisect
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from league_ms.symbolic.structs import (
    ROOT_TYPE_NAME,
    ArgType,
    EitherType,
    GroundAtom,
    LiftedAtom,
    LiftedOperator,
    Object,
    Predicate,
    Task,
    Term,
    Type,
    Variable,
)

ROOT_TYPE = ROOT_TYPE_NAME
"""The implicit root of every PDDL type hierarchy. Types declared without a parent (or with
`- object`) get no parent at all, so they equal hand-built top-level types such as `Type("peg")`;
`Type.is_subtype_of` treats the parentless `object` as everyone's supertype."""

SUPPORTED_REQUIREMENTS = (":strips", ":typing", ":equality", ":negative-preconditions")

_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_\-]*$")
_TOKEN = re.compile(r";[^\n]*|[()]|[^\s();]+")
_NEWLINE = re.compile(r"\n")


class PDDLError(ValueError):
    """A PDDL text is malformed or inconsistent; says where (file:line:column) and what."""

    def __init__(self, file: str, line: int, column: int, message: str) -> None:
        self.file = file
        self.line = line
        self.column = column
        self.message = message
        super().__init__(f"{file}:{line}:{column}: {message}")


# --------------------------------------------------------------------------------------------
# Public structs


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


@dataclass(frozen=True)
class Problem:
    """A PDDL problem over a domain: objects, initial atoms and (positive, conjunctive) goal."""

    name: str
    domain_name: str
    objects: dict[str, Object]
    init: frozenset[GroundAtom]
    goal: frozenset[GroundAtom]
    constants: dict[str, Object] = field(default_factory=dict)
    """The domain's constants (not written back by `write_problem`; they live in the domain)."""
    negative_goal: frozenset[GroundAtom] = frozenset()
    """Goal atoms that must be false (`(not ...)` in the goal)."""

    @property
    def task(self) -> Task:
        """The planning task: problem objects plus domain constants, init and goal."""
        objects = frozenset(self.objects.values()) | frozenset(self.constants.values())
        return Task(objects, self.init, self.goal, self.negative_goal)


# --------------------------------------------------------------------------------------------
# Tokenizer and s-expressions


class _Token:
    """A word or parenthesis with its position (plain slots: a file has thousands of them)."""

    __slots__ = ("column", "line", "lower", "text")

    def __init__(self, text: str, line: int, column: int) -> None:
        self.text = text
        self.line = line
        self.column = column
        self.lower = text.lower()

    def __repr__(self) -> str:
        return f"_Token({self.text!r}, {self.line}, {self.column})"


class _List:
    """A parenthesised s-expression; `open` is the '(' token (its position names the list)."""

    __slots__ = ("items", "open")

    def __init__(self, open: _Token, items: tuple[_Node, ...]) -> None:
        self.open = open
        self.items = items

    @property
    def line(self) -> int:
        return self.open.line

    @property
    def column(self) -> int:
        return self.open.column


_Node = _Token | _List


class _Reader:
    """Tokenizes and parses one PDDL text into s-expressions; raises PDDLError with positions."""

    def __init__(self, text: str, file: str) -> None:
        self.text = text
        self.file = file

    def error(self, where: _Token | _List | tuple[int, int], message: str) -> PDDLError:
        if isinstance(where, tuple):
            return PDDLError(self.file, where[0], where[1], message)
        return PDDLError(self.file, where.line, where.column, message)

    def tokens(self) -> list[_Token]:
        text = self.text
        starts = [0]
        starts += [m.end() for m in _NEWLINE.finditer(text)]
        out: list[_Token] = []
        line, next_start = 1, starts[1] if len(starts) > 1 else len(text) + 1
        for m in _TOKEN.finditer(text):
            word = m.group()
            if word[0] == ";":
                continue
            pos = m.start()
            if pos >= next_start:
                line = bisect.bisect_right(starts, pos)
                next_start = starts[line] if line < len(starts) else len(text) + 1
            out.append(_Token(word, line, pos - starts[line - 1] + 1))
        return out

    def forms(self) -> list[_Node]:
        """Top-level s-expressions; unbalanced parentheses are reported at the culprit token."""
        stack: list[tuple[_Token, list[_Node]]] = []
        top: list[_Node] = []
        for tok in self.tokens():
            if tok.text == "(":
                stack.append((tok, []))
            elif tok.text == ")":
                if not stack:
                    raise self.error(tok, "unbalanced ')': no matching '('")
                open_tok, items = stack.pop()
                node = _List(open_tok, tuple(items))
                (stack[-1][1] if stack else top).append(node)
            else:
                (stack[-1][1] if stack else top).append(tok)
        if stack:
            raise self.error(stack[-1][0], "unbalanced '(': missing ')' before end of file")
        return top

    def define(self, kind: str) -> tuple[_List, _Token, list[_List]]:
        """The single `(define (KIND name) sections...)` form: (form, name token, sections)."""
        forms = self.forms()
        if not forms:
            raise self.error((1, 1), f"empty input: expected (define ({kind} NAME) ...)")
        if len(forms) > 1:
            raise self.error(forms[1], "unexpected text after the (define ...) form")
        form = forms[0]
        if not isinstance(form, _List):
            raise self.error(form, f"expected (define ({kind} NAME) ...), got {form.text!r}")
        if not form.items or not _is_word(form.items[0], "define"):
            raise self.error(form, f"expected (define ({kind} NAME) ...)")
        if len(form.items) < 2:
            raise self.error(form, f"(define ...) lacks its ({kind} NAME) header")
        header = form.items[1]
        if (
            not isinstance(header, _List)
            or len(header.items) != 2
            or not _is_word(header.items[0], kind)
            or not isinstance(header.items[1], _Token)
        ):
            raise self.error(header, f"expected ({kind} NAME) after define")
        name = self.name(header.items[1], kind)
        sections: list[_List] = []
        for node in form.items[2:]:
            if (
                not isinstance(node, _List)
                or not node.items
                or not isinstance(node.items[0], _Token)
            ):
                raise self.error(node, "expected a section such as (:predicates ...)")
            sections.append(node)
        return form, name, sections

    def name(self, node: _Node, what: str) -> _Token:
        """A plain identifier token (not a list, not a variable, not a keyword)."""
        if not isinstance(node, _Token):
            raise self.error(node, f"expected a {what} name, got a list")
        if not _NAME.match(node.text):
            raise self.error(node, f"invalid {what} name {node.text!r}")
        return node

    def variable(self, node: _Node, what: str) -> _Token:
        if not isinstance(node, _Token):
            raise self.error(node, f"expected a {what} variable, got a list")
        if not node.text.startswith("?") or not _NAME.match(node.text[1:]):
            raise self.error(node, f"invalid {what} variable {node.text!r} (expected ?name)")
        return node

    def typed_list(
        self, items: Sequence[_Node], what: str, *, variables: bool, either: bool = False
    ) -> list[tuple[_Token, _Node | None]]:
        """`a b - t c` -> [(a, t), (b, t), (c, None)]; None means the root type.

        With `either`, a type may be `(either t1 t2 ...)` (returned as its list node).
        """
        out: list[tuple[_Token, _Node | None]] = []
        pending: list[_Token] = []
        i = 0
        while i < len(items):
            node = items[i]
            if isinstance(node, _Token) and node.text == "-":
                if not pending:
                    raise self.error(node, f"'-' without a {what} before it")
                if i + 1 >= len(items):
                    raise self.error(node, f"'-' without a type after it in the {what} list")
                type_node = items[i + 1]
                type_tok: _Node
                if isinstance(type_node, _List):
                    head = type_node.items[0] if type_node.items else None
                    if not (isinstance(head, _Token) and head.lower == "either"):
                        raise self.error(type_node, "expected a type name after '-'")
                    if not either:
                        raise self.error(
                            type_node,
                            f"(either ...) is not supported in a {what} list (only for "
                            "parameters and predicate arguments)",
                        )
                    if len(type_node.items) < 2:
                        raise self.error(type_node, "(either ...) needs at least one type")
                    for member in type_node.items[1:]:
                        self.name(member, "type")
                    type_tok = type_node
                else:
                    type_tok = self.name(type_node, "type")
                out.extend((p, type_tok) for p in pending)
                pending = []
                i += 2
                continue
            tok = self.variable(node, what) if variables else self.name(node, what)
            pending.append(tok)
            i += 1
        out.extend((p, None) for p in pending)
        return out


def _is_word(node: _Node, word: str) -> bool:
    return isinstance(node, _Token) and node.lower == word


def _keyword_sections(
    reader: _Reader, sections: Iterable[_List], allowed: Sequence[str], repeatable: Sequence[str]
) -> dict[str, list[_List]]:
    by_key: dict[str, list[_List]] = {}
    for sec in sections:
        head = sec.items[0]
        assert isinstance(head, _Token)
        key = head.lower
        if key not in allowed:
            raise reader.error(
                head, f"unsupported section {head.text!r} (supported: {', '.join(allowed)})"
            )
        if key in by_key and key not in repeatable:
            raise reader.error(head, f"duplicate section {head.text!r}")
        by_key.setdefault(key, []).append(sec)
    return by_key


# --------------------------------------------------------------------------------------------
# Domains


class _DomainParser:
    def __init__(self, reader: _Reader) -> None:
        self.r = reader
        self.types: dict[str, Type] = {}  # lower-case name -> Type
        self.predicates: dict[str, Predicate] = {}  # lower-case name -> Predicate
        self.constants: dict[str, Object] = {}  # lower-case name -> Object
        self.declared: list[str] = []  # requirements, lower case

    def parse(self) -> Domain:
        _, name_tok, sections = self.r.define("domain")
        by_key = _keyword_sections(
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

    def requirements(self, sec: _List) -> None:
        for node in sec.items[1:]:
            if not isinstance(node, _Token):
                raise self.r.error(node, "expected a requirement such as :strips")
            if node.lower not in SUPPORTED_REQUIREMENTS:
                raise self.r.error(
                    node,
                    f"unsupported requirement {node.text!r} "
                    f"(supported: {', '.join(SUPPORTED_REQUIREMENTS)})",
                )
            if node.lower not in self.declared:
                self.declared.append(node.lower)

    def require(self, node: _Node, requirement: str, what: str) -> None:
        if requirement not in self.declared:
            raise self.r.error(
                node, f"{what} need the {requirement} requirement (add it to :requirements)"
            )

    def type_section(self, sec: _List) -> None:
        """Types may name a parent declared later in the list; resolve after reading it all."""
        entries = self.r.typed_list(sec.items[1:], "type", variables=False)
        parent_of: dict[str, _Token | None] = {}
        spelling: dict[str, _Token] = {}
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

    def type_of(self, tok: _Node | None) -> ArgType:
        if isinstance(tok, _List):
            members = []
            for m in tok.items[1:]:
                t = self.plain_type(m)  # type: ignore[arg-type]
                if t in members:
                    raise self.r.error(m, f"(either ...) names type {t.name!r} twice")
                members.append(t)
            return EitherType(tuple(members))
        return self.plain_type(tok)

    def plain_type(self, tok: _Token | None) -> Type:
        if tok is None:
            return self.types[ROOT_TYPE]
        t = self.types.get(tok.lower)
        if t is None:
            raise self.r.error(tok, f"unknown type {tok.text!r}")
        return t

    def predicate_section(self, sec: _List) -> None:
        for node in sec.items[1:]:
            if not isinstance(node, _List) or not node.items:
                raise self.r.error(node, "expected a predicate declaration such as (On ?a ?b)")
            name = self.r.name(node.items[0], "predicate")
            if name.lower in self.predicates:
                raise self.r.error(name, f"predicate {name.text!r} is declared twice")
            args = self.r.typed_list(
                node.items[1:], "predicate argument", variables=True, either=True
            )
            types = tuple(self.type_of(t) for _, t in args)
            self.predicates[name.lower] = Predicate(name.text, types)

    def action(self, sec: _List) -> tuple[LiftedOperator, _Token]:
        items = sec.items
        if len(items) < 2:
            raise self.r.error(sec, "(:action ...) lacks a name")
        name = self.r.name(items[1], "action")
        parts: dict[str, _Node] = {}
        i = 2
        while i < len(items):
            key = items[i]
            if not isinstance(key, _Token) or not key.text.startswith(":"):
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

        params: dict[str, Variable] = {}
        if ":parameters" in parts:
            plist = parts[":parameters"]
            if not isinstance(plist, _List):
                raise self.r.error(plist, f"action {name.text}: :parameters must be a list")
            for tok, type_tok in self.r.typed_list(
                plist.items, "parameter", variables=True, either=True
            ):
                if tok.lower in params:
                    raise self.r.error(
                        tok, f"action {name.text}: parameter {tok.text} is declared twice"
                    )
                params[tok.lower] = Variable(tok.text, self.type_of(type_tok))

        where = f"action {name.text}"
        pre: list[LiftedAtom] = []
        neg: list[LiftedAtom] = []
        equal: list[tuple[Term, Term]] = []
        differ: list[tuple[Term, Term]] = []
        if ":precondition" in parts:
            for literal, negated in self.conjunction(
                parts[":precondition"], f"{where} precondition"
            ):
                if _is_word(literal.items[0], "="):
                    self.require(literal.items[0], ":equality", "equality (= ...) preconditions")
                    pair = self.equation(literal, params, name.text)
                    (equal if negated is None else differ).append(pair)
                    continue
                if negated is not None:
                    self.require(
                        negated, ":negative-preconditions", "negative preconditions (not ...)"
                    )
                atom = self.lifted_atom(literal, params, name.text)
                (pre if negated is None else neg).append(atom)
        add: list[LiftedAtom] = []
        delete: list[LiftedAtom] = []
        if ":effect" in parts:
            for literal, negated in self.conjunction(parts[":effect"], f"{where} effect"):
                if _is_word(literal.items[0], "="):
                    raise self.r.error(literal.items[0], f"{where} effect: (= ...) is no effect")
                target = add if negated is None else delete
                target.append(self.lifted_atom(literal, params, name.text))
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

    def conjunction(self, node: _Node, where: str) -> list[tuple[_List, _Token | None]]:
        """`()`, `(and l1 l2 ...)` (nested ands flattened) or one literal -> [(atom, its `not`
        token or None)]."""
        if not isinstance(node, _List):
            raise self.r.error(node, f"{where}: expected an atom or (and ...), got {node.text!r}")
        if not node.items:
            return []
        if _is_word(node.items[0], "and"):
            out: list[tuple[_List, _Token | None]] = []
            for lit in node.items[1:]:
                if isinstance(lit, _List) and lit.items and _is_word(lit.items[0], "and"):
                    out += self.conjunction(lit, where)
                else:
                    out.append(self.literal(lit, where))
            return out
        return [self.literal(node, where)]

    def literal(self, node: _Node, where: str) -> tuple[_List, _Token | None]:
        return _literal(self.r, node, where)

    def term(self, arg: _Node, params: dict[str, Variable], action: str) -> Term:
        """`?x` (a parameter) or a constant of the domain."""
        if not isinstance(arg, _Token):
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

    def equation(self, node: _List, params: dict[str, Variable], action: str) -> tuple[Term, Term]:
        if len(node.items) != 3:
            raise self.r.error(node, f"action {action}: expected (= t1 t2), two terms")
        return self.term(node.items[1], params, action), self.term(node.items[2], params, action)

    def lifted_atom(self, node: _List, params: dict[str, Variable], action: str) -> LiftedAtom:
        pred = self.predicate(node)
        terms = [self.term(arg, params, action) for arg in node.items[1:]]
        self.check_args(
            pred,
            [(a, t.type, t.name) for a, t in zip(node.items[1:], terms, strict=True)],
        )
        return LiftedAtom(pred, tuple(terms))

    def predicate(self, node: _List) -> Predicate:
        head = node.items[0]
        if not isinstance(head, _Token):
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

    def check_args(self, pred: Predicate, args: Sequence[tuple[_Node, ArgType, str]]) -> None:
        for (tok, t, label), want in zip(args, pred.types, strict=True):
            if not t.is_subtype_of(want):
                raise self.r.error(
                    tok, f"wrong type: {label} has type {t}, predicate {pred.name} expects {want}"
                )


def _literal(reader: _Reader, node: _Node, where: str) -> tuple[_List, _Token | None]:
    """An atom, `(= t1 t2)` or its negation -> (the inner list, the `not` token or None)."""
    if not isinstance(node, _List) or not node.items:
        raise reader.error(node, f"{where}: expected an atom such as (HandEmpty)")
    head = node.items[0]
    if isinstance(head, _Token) and head.lower == "not":
        if len(node.items) != 2 or not isinstance(node.items[1], _List):
            raise reader.error(node, f"{where}: expected (not (ATOM ...))")
        inner = node.items[1]
        if not inner.items or _is_word(inner.items[0], "not"):
            raise reader.error(inner, f"{where}: expected an atom inside (not ...)")
        _reject_connective(reader, inner, where)
        return inner, head
    _reject_connective(reader, node, where)
    return node, None


def _reject_connective(reader: _Reader, node: _List, where: str) -> None:
    head = node.items[0]
    if isinstance(head, _Token):
        word = head.lower
        if word in ("or", "imply", "forall", "exists", "when", "and"):
            raise reader.error(
                head,
                f"{where}: '{head.text}' is not supported here (STRIPS with negative literals "
                "and equality only)",
            )
        if word in ("increase", "decrease", "assign", "scale-up", "scale-down"):
            raise reader.error(head, f"{where}: numeric effect '{head.text}' is not supported")
        if word in ("<", ">", "<=", ">="):
            raise reader.error(head, f"{where}: numeric comparison '{head.text}' is not supported")


def parse_domain(text: str, file: str = "<string>") -> Domain:
    """Parse a PDDL domain text; `file` names it in error messages."""
    return _DomainParser(_Reader(text, file)).parse()


def read_domain(path: str | Path) -> Domain:
    return parse_domain(Path(path).read_text(), file=str(path))


# --------------------------------------------------------------------------------------------
# Problems


def parse_problem(text: str, domain: Domain, file: str = "<string>") -> Problem:
    """Parse a PDDL problem text against `domain`; `file` names it in error messages."""
    r = _Reader(text, file)
    _, name_tok, sections = r.define("problem")
    by_key = _keyword_sections(
        r, sections, (":domain", ":requirements", ":objects", ":init", ":goal"), ()
    )
    for sec in by_key.get(":requirements", []):  # allowed in problems too; checked, not needed
        for node in sec.items[1:]:
            if not isinstance(node, _Token) or node.lower not in SUPPORTED_REQUIREMENTS:
                raise r.error(
                    node,
                    f"unsupported requirement {getattr(node, 'text', '(...)')!r} "
                    f"(supported: {', '.join(SUPPORTED_REQUIREMENTS)})",
                )
    if ":domain" not in by_key:
        raise r.error(name_tok, f"problem {name_tok.text}: missing (:domain NAME)")
    dsec = by_key[":domain"][0]
    if len(dsec.items) != 2:
        raise r.error(dsec, "expected (:domain NAME)")
    dtok = r.name(dsec.items[1], "domain")
    if dtok.lower != domain.name.lower():
        raise r.error(
            dtok, f"domain name mismatch: problem is for {dtok.text!r}, got domain {domain.name!r}"
        )

    types = {k.lower(): t for k, t in domain.types.items()}
    constants = {k.lower(): o for k, o in domain.constants.items()}
    objects: dict[str, Object] = {}  # lower-case name -> Object
    for sec in by_key.get(":objects", []):
        for tok, type_tok in r.typed_list(sec.items[1:], "object", variables=False):
            if tok.lower in objects or tok.lower in constants:
                raise r.error(tok, f"object {tok.text!r} is declared twice")
            if type_tok is None:
                t = types[ROOT_TYPE]
            else:
                t = types.get(type_tok.lower)  # type: ignore[assignment]
                if t is None:
                    raise r.error(type_tok, f"unknown type {type_tok.text!r}")
            objects[tok.lower] = Object(tok.text, t)
    visible = {**constants, **objects}
    predicates = {k.lower(): p for k, p in domain.predicates.items()}

    def ground_atom(node: _Node, where: str) -> GroundAtom:
        if not isinstance(node, _List) or not node.items:
            raise r.error(node, f"{where}: expected a ground atom such as (HandEmpty)")
        head = node.items[0]
        if isinstance(head, _Token) and head.lower == "not":
            raise r.error(head, f"{where}: negative literals (not ...) are not supported here")
        if _is_word(head, "="):
            raise r.error(head, f"{where}: equality (= ...) is not supported here")
        _reject_connective(r, node, where)
        if not isinstance(head, _Token):
            raise r.error(head, f"{where}: expected a predicate name, got a list")
        pred = predicates.get(head.lower)
        if pred is None:
            raise r.error(head, f"unknown predicate {head.text!r}")
        n = len(node.items) - 1
        if n != pred.arity:
            raise r.error(
                head, f"wrong arity: predicate {pred.name} takes {pred.arity} argument(s), got {n}"
            )
        objs: list[Object] = []
        for arg, want in zip(node.items[1:], pred.types, strict=True):
            if not isinstance(arg, _Token):
                raise r.error(arg, f"{where}: expected an object name, got a list")
            if arg.text.startswith("?"):
                raise r.error(arg, f"{where}: variable {arg.text} in a ground atom")
            obj = visible.get(arg.lower)
            if obj is None:
                raise r.error(arg, f"unknown object {arg.text!r}")
            if not obj.is_instance(want):
                raise r.error(
                    arg,
                    f"wrong type: object {obj.name} has type {obj.type}, "
                    f"predicate {pred.name} expects {want}",
                )
            objs.append(obj)
        return GroundAtom(pred, tuple(objs))

    init = frozenset(
        ground_atom(n, "init") for sec in by_key.get(":init", []) for n in sec.items[1:]
    )
    if ":goal" not in by_key:
        raise r.error(name_tok, f"problem {name_tok.text}: missing (:goal ...)")
    gsec = by_key[":goal"][0]
    if len(gsec.items) != 2:
        raise r.error(gsec, "expected (:goal ATOM) or (:goal (and ATOM ...))")
    gnode = gsec.items[1]
    if not isinstance(gnode, _List):
        raise r.error(gnode, "expected (:goal ATOM) or (:goal (and ATOM ...))")
    goal: set[GroundAtom] = set()
    negative_goal: set[GroundAtom] = set()

    def goal_literals(node: _List) -> None:
        if not node.items:
            return
        if _is_word(node.items[0], "and"):
            for lit in node.items[1:]:
                if isinstance(lit, _List) and lit.items and _is_word(lit.items[0], "and"):
                    goal_literals(lit)
                elif isinstance(lit, _List) and lit.items and _is_word(lit.items[0], "not"):
                    negative_literal(lit)
                else:
                    goal.add(ground_atom(lit, "goal"))
        elif _is_word(node.items[0], "not"):
            negative_literal(node)
        else:
            goal.add(ground_atom(node, "goal"))

    def negative_literal(node: _List) -> None:
        inner, not_tok = _literal(r, node, "goal")
        if ":negative-preconditions" not in domain.requirements:
            raise r.error(
                not_tok,  # type: ignore[arg-type]
                "goal: negative literals (not ...) need the :negative-preconditions requirement "
                "in the domain",
            )
        negative_goal.add(ground_atom(inner, "goal"))

    goal_literals(gnode)
    return Problem(
        name=name_tok.text,
        domain_name=domain.name,
        objects={o.name: o for o in objects.values()},
        init=init,
        goal=frozenset(goal),
        constants=dict(domain.constants),
        negative_goal=frozenset(negative_goal),
    )


def read_problem(path: str | Path, domain: Domain) -> Problem:
    return parse_problem(Path(path).read_text(), domain, file=str(path))


# --------------------------------------------------------------------------------------------
# Writers (deterministic: atoms sorted, declarations in dict order)


def _lifted_key(atom: LiftedAtom) -> tuple[str, tuple[str, ...]]:
    return atom.predicate.name, tuple(t.name for t in atom.terms)


def _lifted_str(atom: LiftedAtom) -> str:
    return "(" + " ".join([atom.predicate.name, *(t.name for t in atom.terms)]) + ")"


def _equation_strs(op: LiftedOperator) -> list[str]:
    eqs = sorted(f"(= {x.name} {y.name})" for x, y in op.equalities)
    return eqs + sorted(f"(not (= {x.name} {y.name}))" for x, y in op.inequalities)


def _requirements(domain: Domain) -> list[str]:
    """`:strips :typing` plus what the operators use or the domain declared, in a fixed order."""
    used = {":strips", ":typing", *domain.requirements}
    ops = domain.operators.values()
    if any(op.equalities or op.inequalities for op in ops):
        used.add(":equality")
    if any(op.negative_preconditions for op in ops):
        used.add(":negative-preconditions")
    return [r for r in SUPPORTED_REQUIREMENTS if r in used]


def _ground_str(atom: GroundAtom) -> str:
    return "(" + " ".join([atom.predicate.name, *(o.name for o in atom.objects)]) + ")"


def _typed_runs(pairs: Sequence[tuple[str, str]]) -> list[str]:
    """Group consecutive (name, type) pairs of one type: ['a b - t', 'c - u']."""
    lines: list[str] = []
    i = 0
    while i < len(pairs):
        j = i
        while j < len(pairs) and pairs[j][1] == pairs[i][1]:
            j += 1
        lines.append(" ".join(n for n, _ in pairs[i:j]) + f" - {pairs[i][1]}")
        i = j
    return lines


def _predicate_args(pred: Predicate) -> str:
    """Predicates keep only argument types, so variable names are derived from the type names."""
    counts = {t.name: sum(u.name == t.name for u in pred.types) for t in pred.types}
    seen: dict[str, int] = {}
    parts = []
    for t in pred.types:
        base = (
            "_".join(m.name for m in t.members).lower()
            if isinstance(t, EitherType)
            else t.name.lower()
        )
        if counts[t.name] > 1:
            seen[t.name] = seen.get(t.name, 0) + 1
            base = f"{base}{seen[t.name]}"
        parts.append(f"?{base} - {t.name}")
    return " ".join(parts)


def write_domain(domain: Domain) -> str:
    """Domain as PDDL text; `parse_domain(write_domain(d)) == d`."""
    out = [
        f"(define (domain {domain.name})",
        f"  (:requirements {' '.join(_requirements(domain))})",
    ]
    types = [
        (t.name, t.parent.name if t.parent is not None else ROOT_TYPE)
        for t in domain.types.values()
        if t.name != ROOT_TYPE
    ]
    if types:
        out.append("  (:types")
        out += [f"    {line}" for line in _typed_runs(types)]
        out.append("  )")
    if domain.constants:
        out.append("  (:constants")
        consts = [(o.name, o.type.name) for o in domain.constants.values()]
        out += [f"    {line}" for line in _typed_runs(consts)]
        out.append("  )")
    out.append("  (:predicates")
    for p in domain.predicates.values():
        args = _predicate_args(p)
        out.append(f"    ({p.name}{' ' + args if args else ''})")
    out.append("  )")
    for op in domain.operators.values():
        params = " ".join(f"{v.name} - {v.type.name}" for v in op.parameters)
        pre_parts = [_lifted_str(a) for a in sorted(op.preconditions, key=_lifted_key)]
        pre_parts += [
            f"(not {_lifted_str(a)})" for a in sorted(op.negative_preconditions, key=_lifted_key)
        ]
        pre = " ".join(pre_parts + _equation_strs(op))
        eff = [_lifted_str(a) for a in sorted(op.add_effects, key=_lifted_key)]
        eff += [f"(not {_lifted_str(a)})" for a in sorted(op.delete_effects, key=_lifted_key)]
        out += [
            f"  (:action {op.name}",
            f"    :parameters ({params})",
            f"    :precondition (and{' ' + pre if pre else ''})",
            f"    :effect (and{' ' + ' '.join(eff) if eff else ''})",
            "  )",
        ]
    out.append(")")
    return "\n".join(out) + "\n"


def write_problem(problem: Problem) -> str:
    """Problem as PDDL text; `parse_problem(write_problem(p), domain) == p`."""
    out = [f"(define (problem {problem.name})", f"  (:domain {problem.domain_name})"]
    if problem.objects:
        out.append("  (:objects")
        objs = [(o.name, o.type.name) for o in problem.objects.values()]
        out += [f"    {line}" for line in _typed_runs(objs)]
        out.append("  )")
    out.append("  (:init")
    out += [f"    {_ground_str(a)}" for a in sorted(problem.init)]
    out.append("  )")
    out.append("  (:goal (and")
    out += [f"    {_ground_str(a)}" for a in sorted(problem.goal)]
    out += [f"    (not {_ground_str(a)})" for a in sorted(problem.negative_goal)]
    out.append("  ))")
    out.append(")")
    return "\n".join(out) + "\n"
