"""PDDL problems: the `Problem` struct and the parser that reads a problem file against a domain.

A problem names its objects, the atoms true initially and the goal; this module checks each of
them against the `Domain` it is read with (the domain name, declared types, predicate arities and
argument types, the domain's constants) and returns a `Problem`, whose `task` is what the planner
and the environments consume. Goals are conjunctions of atoms and, where the domain declares
`:negative-preconditions`, of negated atoms.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from league_ms.symbolic.pddl.domain import Domain
from league_ms.symbolic.pddl.requirements import (
    ROOT_TYPE,
    check_requirement,
    literal,
    reject_connective,
)
from league_ms.symbolic.pddl.sexpr import Node, Reader, SList, Token, is_word, keyword_sections
from league_ms.symbolic.structs import GroundAtom, Object, Task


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


def parse_problem(text: str, domain: Domain, file: str = "<string>") -> Problem:
    """Parse a PDDL problem text against `domain`; `file` names it in error messages."""
    return _ProblemParser(Reader(text, file), domain).parse()


def read_problem(path: str | Path, domain: Domain) -> Problem:
    return parse_problem(Path(path).read_text(), domain, file=str(path))


class _ProblemParser:
    def __init__(self, reader: Reader, domain: Domain) -> None:
        self.r = reader
        self.domain = domain
        self.visible: dict[str, Object] = {}  # lower-case name -> object or domain constant
        self.predicates = {k.lower(): p for k, p in domain.predicates.items()}
        self.goal: set[GroundAtom] = set()
        self.negative_goal: set[GroundAtom] = set()

    def parse(self) -> Problem:
        r = self.r
        _, name_tok, sections = r.define("problem")
        by_key = keyword_sections(
            r, sections, (":domain", ":requirements", ":objects", ":init", ":goal"), ()
        )
        for sec in by_key.get(":requirements", []):  # allowed in problems too; checked, not needed
            for node in sec.items[1:]:
                check_requirement(r, node)
        if ":domain" not in by_key:
            raise r.error(name_tok, f"problem {name_tok.text}: missing (:domain NAME)")
        self.domain_section(by_key[":domain"][0])
        objects = self.objects(by_key.get(":objects", []))
        self.visible = {**{k.lower(): o for k, o in self.domain.constants.items()}, **objects}
        init = frozenset(
            self.ground_atom(n, "init") for sec in by_key.get(":init", []) for n in sec.items[1:]
        )
        if ":goal" not in by_key:
            raise r.error(name_tok, f"problem {name_tok.text}: missing (:goal ...)")
        gsec = by_key[":goal"][0]
        if len(gsec.items) != 2:
            raise r.error(gsec, "expected (:goal ATOM) or (:goal (and ATOM ...))")
        gnode = gsec.items[1]
        if not isinstance(gnode, SList):
            raise r.error(gnode, "expected (:goal ATOM) or (:goal (and ATOM ...))")
        self.goal_literals(gnode)
        return Problem(
            name=name_tok.text,
            domain_name=self.domain.name,
            objects={o.name: o for o in objects.values()},
            init=init,
            goal=frozenset(self.goal),
            constants=dict(self.domain.constants),
            negative_goal=frozenset(self.negative_goal),
        )

    def domain_section(self, dsec: SList) -> None:
        if len(dsec.items) != 2:
            raise self.r.error(dsec, "expected (:domain NAME)")
        dtok = self.r.name(dsec.items[1], "domain")
        if dtok.lower != self.domain.name.lower():
            raise self.r.error(
                dtok,
                f"domain name mismatch: problem is for {dtok.text!r}, "
                f"got domain {self.domain.name!r}",
            )

    def objects(self, sections: list[SList]) -> dict[str, Object]:
        """The declared objects by lower-case name; none may repeat a domain constant."""
        r = self.r
        types = {k.lower(): t for k, t in self.domain.types.items()}
        constants = {k.lower() for k in self.domain.constants}
        objects: dict[str, Object] = {}
        for sec in sections:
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
        return objects

    def ground_atom(self, node: Node, where: str) -> GroundAtom:
        r = self.r
        if not isinstance(node, SList) or not node.items:
            raise r.error(node, f"{where}: expected a ground atom such as (HandEmpty)")
        head = node.items[0]
        if isinstance(head, Token) and head.lower == "not":
            raise r.error(head, f"{where}: negative literals (not ...) are not supported here")
        if is_word(head, "="):
            raise r.error(head, f"{where}: equality (= ...) is not supported here")
        reject_connective(r, node, where)
        if not isinstance(head, Token):
            raise r.error(head, f"{where}: expected a predicate name, got a list")
        pred = self.predicates.get(head.lower)
        if pred is None:
            raise r.error(head, f"unknown predicate {head.text!r}")
        n = len(node.items) - 1
        if n != pred.arity:
            raise r.error(
                head, f"wrong arity: predicate {pred.name} takes {pred.arity} argument(s), got {n}"
            )
        objs: list[Object] = []
        for arg, want in zip(node.items[1:], pred.types, strict=True):
            if not isinstance(arg, Token):
                raise r.error(arg, f"{where}: expected an object name, got a list")
            if arg.text.startswith("?"):
                raise r.error(arg, f"{where}: variable {arg.text} in a ground atom")
            obj = self.visible.get(arg.lower)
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

    def goal_literals(self, node: SList) -> None:
        if not node.items:
            return
        if is_word(node.items[0], "and"):
            for lit in node.items[1:]:
                if isinstance(lit, SList) and lit.items and is_word(lit.items[0], "and"):
                    self.goal_literals(lit)
                elif isinstance(lit, SList) and lit.items and is_word(lit.items[0], "not"):
                    self.negative_literal(lit)
                else:
                    self.goal.add(self.ground_atom(lit, "goal"))
        elif is_word(node.items[0], "not"):
            self.negative_literal(node)
        else:
            self.goal.add(self.ground_atom(node, "goal"))

    def negative_literal(self, node: SList) -> None:
        inner, not_tok = literal(self.r, node, "goal")
        if ":negative-preconditions" not in self.domain.requirements:
            raise self.r.error(
                not_tok,  # type: ignore[arg-type]
                "goal: negative literals (not ...) need the :negative-preconditions requirement "
                "in the domain",
            )
        self.negative_goal.add(self.ground_atom(inner, "goal"))
