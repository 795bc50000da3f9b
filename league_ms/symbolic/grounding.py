"""Grounding: lifted operators bound to objects.

Two grounders, both deterministic (objects in sorted-name order, operators in the order given):

- `ground(objects, operators)`: every type-consistent binding that satisfies each operator's
  (in)equality constraints. Objects may repeat within a binding (PDDL semantics); a domain that
  means two different objects says `(not (= ?a ?b))`. The environments use it to index every
  ground operator of a task, and the tests as the reference for the planner's grounder.
- `ground_reachable(task, operators)`: what a planner needs, as mature grounders do it: a
  delete-relaxed reachability analysis over the lifted operators. Starting from the initial
  facts, an operator is instantiated only for bindings whose positive preconditions are all
  reachable facts (static facts, which no operator changes, included), found by joining the
  preconditions against indexed facts; its add effects become reachable in turn, until nothing
  new appears. Static negative preconditions and (in)equalities are checked on the binding. The
  result keeps the operators in `ground`'s order, so both give the same plans. Facts are
  encoded as tuples `(predicate index, object index, ...)` until the planner turns the few it
  keeps into `GroundAtom`s. This module encodes the task and collects the result; the operator
  encoding and join orders are in `league_ms.symbolic.join`, the fixpoint in
  `league_ms.symbolic.reachability`.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Collection, Iterable, Iterator, Sequence
from dataclasses import dataclass

from league_ms.symbolic.join import Fact, Schema
from league_ms.symbolic.limits import Limits
from league_ms.symbolic.reachability import Reachability
from league_ms.symbolic.structs import (
    ArgType,
    GroundAtom,
    GroundOperator,
    LiftedAtom,
    LiftedOperator,
    Object,
    Predicate,
    Task,
    Variable,
)


def bindings(types: Sequence[ArgType], objects: Collection[Object]) -> Iterator[tuple[Object, ...]]:
    """Every tuple of objects whose i-th object is an instance of types[i] (subtypes respected).

    Objects may repeat within a tuple (PDDL semantics).
    """
    ordered = sorted(objects)
    candidates = [[o for o in ordered if o.is_instance(t)] for t in types]
    return itertools.product(*candidates)


def ground(
    objects: Collection[Object], operators: Iterable[LiftedOperator]
) -> list[GroundOperator]:
    """All ground operators <op, delta> with type-consistent bindings that satisfy the
    operator's (in)equality constraints (objects may repeat unless an inequality forbids it)."""
    out: list[GroundOperator] = []
    for op in operators:
        for objs in bindings(op.types, objects):
            if op.admits(objs):
                out.append(GroundOperator(op, objs))
    return out


# --------------------------------------------------------------------------------------------
# Relaxed-reachability grounding


@dataclass(frozen=True, eq=False)
class Grounding:
    """The reachable part of a task: encoded facts and ground operators (see the module doc).

    `instances[i] = (operator index, object indices)`; `pre[i]`, `neg[i]`, `add[i]`, `dele[i]`
    are its encoded positive and negative preconditions, add and delete effects.
    """

    objects: tuple[Object, ...]
    predicates: tuple[Predicate, ...]
    operators: tuple[LiftedOperator, ...]
    init: frozenset[Fact]
    goal: frozenset[Fact]
    negative_goal: frozenset[Fact]
    reached: frozenset[Fact]
    """Every fact that holds in some state when delete effects are ignored."""
    instances: tuple[tuple[int, tuple[int, ...]], ...]
    pre: tuple[tuple[Fact, ...], ...]
    neg: tuple[tuple[Fact, ...], ...]
    add: tuple[tuple[Fact, ...], ...]
    dele: tuple[tuple[Fact, ...], ...]

    def atom(self, fact: Fact) -> GroundAtom:
        return GroundAtom(self.predicates[fact[0]], tuple(self.objects[i] for i in fact[1:]))

    def ground_operator(self, i: int) -> GroundOperator:
        op, args = self.instances[i]
        objects = self.objects
        return GroundOperator.trusted(self.operators[op], tuple([objects[j] for j in args]))

    def sort_key(self) -> Callable[[Fact], tuple]:
        """Orders facts as their GroundAtoms sort: predicate name, then objects."""
        rank = {
            pid: r
            for r, pid in enumerate(
                sorted(range(len(self.predicates)), key=lambda p: self.predicates[p].name)
            )
        }
        return lambda f: (rank[f[0]], f[1:])

    def achievable(self, fact: Fact) -> bool:
        """Some operator has an add effect that can be bound to `fact` (reachable or not)."""
        pred = self.predicates[fact[0]]
        for op in self.operators:
            for atom in op.add_effects:
                if atom.predicate == pred and _unifies(atom, fact, self.objects):
                    return True
        return False


def _unifies(atom: LiftedAtom, fact: Fact, objects: Sequence[Object]) -> bool:
    bound: dict[Variable, Object] = {}
    for term, i in zip(atom.terms, fact[1:], strict=True):
        obj = objects[i]
        if isinstance(term, Object):
            if term != obj:
                return False
        elif bound.setdefault(term, obj) != obj or not obj.is_instance(term.type):
            return False
    return True


def ground_reachable(
    task: Task, operators: Sequence[LiftedOperator], limits: Limits | None = None
) -> Grounding:
    """Relaxed-reachability grounding of `operators` on `task` (see the module docstring).

    `limits` (time and memory) are checked while grounding; PlanningTimeout when one is hit.
    """
    objects = tuple(sorted(task.objects))
    obj_id = {o: i for i, o in enumerate(objects)}
    predicates = _predicate_ids(task, operators)

    def encode(atoms: Iterable[GroundAtom]) -> frozenset[Fact]:
        return frozenset((predicates[a.predicate], *[obj_id[o] for o in a.objects]) for a in atoms)

    init = encode(task.init)
    domains = _domains(objects, operators)
    schemas = [Schema(op, obj_id, predicates, domains) for op in operators]
    changed = {pid for s in schemas for pid, _ in (*s.add, *s.dele)}
    static = set(predicates.values()) - changed
    for s in schemas:
        s.static_neg = [s.make_neg[i] for i, (pid, _) in enumerate(s.neg) if pid in static]
    static_init = {f for f in init if f[0] in static}

    reach = Reachability(schemas, static, static_init, limits)
    for f in sorted(init):
        reach.push(f)
    for si, s in enumerate(schemas):
        if not s.pre:
            reach.start(s, si)
    reach.run()

    instances = sorted((si, b) for si, found in enumerate(reach.found) for b in found)
    pre, neg, add, dele = [], [], [], []
    for si, b in instances:
        s = schemas[si]
        pre.append(tuple(m(b) for m in s.make_pre))
        neg.append(tuple(m(b) for m in s.make_neg))
        add.append(tuple(m(b) for m in s.make_add))
        dele.append(tuple(m(b) for m in s.make_del))
    if limits is not None:
        limits.check(0, len(instances), "grounding")
    return Grounding(
        objects=objects,
        predicates=tuple(sorted(predicates, key=predicates.__getitem__)),
        operators=tuple(operators),
        init=init,
        goal=encode(task.goal),
        negative_goal=encode(task.negative_goal),
        reached=frozenset(reach.reached),
        instances=tuple(instances),
        pre=tuple(pre),
        neg=tuple(neg),
        add=tuple(add),
        dele=tuple(dele),
    )


def _predicate_ids(task: Task, operators: Sequence[LiftedOperator]) -> dict[Predicate, int]:
    """Predicate indices in order of first mention: operators first, then init and goal."""
    predicates: dict[Predicate, int] = {}
    for op in operators:
        for group in (
            op.preconditions,
            op.negative_preconditions,
            op.add_effects,
            op.delete_effects,
        ):
            for a in group:
                predicates.setdefault(a.predicate, len(predicates))
    for a in itertools.chain(task.init, task.goal, task.negative_goal):
        predicates.setdefault(a.predicate, len(predicates))
    return predicates


def _domains(
    objects: Sequence[Object], operators: Sequence[LiftedOperator]
) -> dict[ArgType, frozenset[int]]:
    """Per parameter type, the indices of the objects that are its instances."""
    domains: dict[ArgType, frozenset[int]] = {}
    for op in operators:
        for v in op.parameters:
            if v.type not in domains:
                domains[v.type] = frozenset(
                    i for i, o in enumerate(objects) if o.is_instance(v.type)
                )
    return domains
