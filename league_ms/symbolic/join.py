"""Lifted operators encoded for the relaxed-reachability join, and the join orders they follow.

`Schema` turns one `LiftedOperator` into integers: each atom becomes (predicate index, terms),
a term being a parameter index (>= 0) or an encoded constant (~object index < 0), with fast
`binding -> fact` instantiators for its preconditions and effects. `Schema.plan` picks, once per
triggering precondition, the order in which the remaining preconditions are joined (`JoinStep`s:
which fact positions are looked up, which parameters each step binds, which (in)equalities it
decides). `league_ms.symbolic.reachability` runs these plans against the reached facts.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from operator import itemgetter

from league_ms.symbolic.structs import (
    ArgType,
    LiftedAtom,
    LiftedOperator,
    Object,
    Predicate,
    SymbolicError,
    Variable,
)

Fact = tuple[int, ...]
"""An encoded ground atom: (predicate index, object index, ...)."""


def _instantiator(pid: int, terms: tuple[int, ...]) -> Callable[[Sequence[int]], Fact]:
    """A fast `binding -> fact` for an atom whose terms are parameter indices (>= 0) or
    encoded constants (~object index < 0)."""
    if any(t < 0 for t in terms):
        return lambda b: (pid, *[b[t] if t >= 0 else ~t for t in terms])
    if not terms:
        const = (pid,)
        return lambda b: const
    if len(terms) == 1:
        (i,) = terms
        return lambda b: (pid, b[i])
    if len(terms) == 2:
        i, j = terms
        return lambda b: (pid, b[i], b[j])
    get = itemgetter(*terms)
    return lambda b: (pid, *get(b))


class JoinStep:
    """Join one precondition atom: look up matching facts by the positions already bound."""

    __slots__ = ("binds", "checks", "constraints", "full", "key", "pid", "positions")

    def __init__(
        self,
        pid: int,
        terms: tuple[int, ...],
        bound: set[int],
        constraints: list[tuple[int, int, bool]],
    ) -> None:
        self.pid = pid
        positions: list[int] = []
        key_terms: list[int] = []
        self.binds: list[tuple[int, int]] = []  # (fact position, parameter) first bound here
        self.checks: list[tuple[int, int]] = []  # (fact position, parameter) repeated in the atom
        new: dict[int, int] = {}
        for pos, t in enumerate(terms, start=1):
            if t < 0 or t in bound:
                positions.append(pos)
                key_terms.append(t)
            elif t in new:
                self.checks.append((pos, t))
            else:
                new[t] = pos
                self.binds.append((pos, t))
        self.positions = tuple(positions)
        self.full = not self.binds
        if self.full:
            self.key = _instantiator(pid, terms)
        elif len(key_terms) == 1:
            k = key_terms[0]
            self.key = (lambda b, c=~k: c) if k < 0 else itemgetter(k)
        else:
            self.key = _instantiator(-1, tuple(key_terms))
        bound.update(new)
        # of the (in)equalities still open before this step, those it decides
        self.constraints = [c for c in constraints if _both_bound(c, bound)]


class Schema:
    """One lifted operator, encoded for the join."""

    def __init__(
        self,
        op: LiftedOperator,
        obj_id: dict[Object, int],
        pred_id: dict[Predicate, int],
        domains: dict[ArgType, frozenset[int]],
    ) -> None:
        self.op = op
        params = op.parameters
        self.n = len(params)
        var = {v: i for i, v in enumerate(params)}

        def enc(t: Variable | Object) -> int:
            if isinstance(t, Variable):
                return var[t]
            if t not in obj_id:
                raise SymbolicError(
                    f"operator {op.name} uses the constant {t.name}, which is not an object of "
                    "the task (Problem.task includes the domain's constants)"
                )
            return ~obj_id[t]

        def atoms(group: Iterable[LiftedAtom]) -> list[tuple[int, tuple[int, ...]]]:
            return sorted((pred_id[a.predicate], tuple(enc(t) for t in a.terms)) for a in group)

        self.domains = [domains[v.type] for v in params]
        self.pre = atoms(op.preconditions)
        self.neg = atoms(op.negative_preconditions)
        self.add = atoms(op.add_effects)
        self.dele = atoms(op.delete_effects)
        self.constraints = sorted(
            [(enc(x), enc(y), True) for x, y in op.equalities]
            + [(enc(x), enc(y), False) for x, y in op.inequalities]
        )
        self.make_pre = [_instantiator(p, t) for p, t in self.pre]
        self.make_neg = [_instantiator(p, t) for p, t in self.neg]
        self.make_add = [_instantiator(p, t) for p, t in self.add]
        self.make_del = [_instantiator(p, t) for p, t in self.dele]
        covered = {t for _, terms in self.pre for t in terms if t >= 0}
        self.free = [i for i in range(self.n) if i not in covered]
        self.static_neg: list[Callable[[Sequence[int]], Fact]] = []
        self.plans: dict[int | None, list[JoinStep]] = {}
        self.decided: dict[int, list[tuple[int, int, bool]]] = {}

    def plan(self, trigger: int | None, static: set[int]) -> list[JoinStep]:
        """Join order after binding precondition `trigger` (None: no trigger): greedily the
        atom with most bound terms next, static atoms first among equals."""
        if trigger in self.plans:
            return self.plans[trigger]
        bound: set[int] = set()
        if trigger is not None:
            bound |= {t for t in self.pre[trigger][1] if t >= 0}
        todo = [i for i in range(len(self.pre)) if i != trigger]
        steps: list[JoinStep] = []
        pending = [c for c in self.constraints if not _both_bound(c, bound)]
        while todo:

            def score(i: int) -> tuple[int, int, int]:
                pid, terms = self.pre[i]
                known = sum(1 for t in terms if t < 0 or t in bound)
                return (known == len(terms), known, pid in static)

            best = max(todo, key=score)
            todo.remove(best)
            pid, terms = self.pre[best]
            step = JoinStep(pid, terms, bound, pending)
            pending = [c for c in pending if not _both_bound(c, bound)]
            steps.append(step)
        self.plans[trigger] = steps
        return steps

    def trigger_constraints(self, trigger: int) -> list[tuple[int, int, bool]]:
        """The (in)equalities decided by binding precondition `trigger` alone."""
        cached = self.decided.get(trigger)
        if cached is None:
            bound = {t for t in self.pre[trigger][1] if t >= 0}
            cached = [c for c in self.constraints if _both_bound(c, bound)]
            self.decided[trigger] = cached
        return cached


def _both_bound(c: tuple[int, int, bool], bound: set[int]) -> bool:
    x, y, _ = c
    return (x < 0 or x in bound) and (y < 0 or y in bound)


def holds(constraints: Sequence[tuple[int, int, bool]], b: Sequence[int | None]) -> bool:
    for x, y, eq in constraints:
        vx = b[x] if x >= 0 else ~x
        vy = b[y] if y >= 0 else ~y
        if (vx == vy) != eq:
            return False
    return True
