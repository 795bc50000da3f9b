"""Compile a `Task` with lifted operators into the bitmask `SearchTask` every search runs on.

`SearchTask.from_task` grounds the operators by delete-relaxed reachability
(`league_ms.symbolic.grounding.ground_reachable`: only bindings whose preconditions can become
true are instantiated), refuses a goal that cannot hold even without deletes, drops the operators
that never matter (backward relevance from the goal), and compiles what is left into integer
bitmasks: one bit per relevant atom, and per operator a precondition, negative-precondition, add
and keep (= not delete) mask. A state is then one Python int, an operator applies when
`s & pre == pre and not s & neg`, a successor is `(s & keep) | add`, and states hash and compare
in constant time. Both prunings keep every optimal plan, so A* stays optimal.
"""

from __future__ import annotations

import time
from collections.abc import Hashable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

from league_ms.symbolic.grounding import Grounding, ground, ground_reachable
from league_ms.symbolic.join import Fact
from league_ms.symbolic.limits import Limits, PlanningFailure
from league_ms.symbolic.structs import GroundAtom, GroundOperator, LiftedOperator, Task


@dataclass(frozen=True, eq=False)
class SearchTask:
    """A grounded STRIPS task compiled to bitmasks; build it with `SearchTask.from_task`.

    Bit i of a state stands for `facts[i]`. Atoms that no kept operator needs (positively or
    negatively) and the goal does not mention are not tracked: they can never change which
    operators apply.
    """

    facts: tuple[GroundAtom, ...]
    init: int
    goal: int
    operators: tuple[GroundOperator, ...]
    pre: tuple[int, ...]
    add: tuple[int, ...]
    keep: tuple[int, ...]
    """Per operator: all bits except its delete effects (so a successor is (s & keep) | add)."""
    pre_facts: tuple[tuple[int, ...], ...]
    add_facts: tuple[tuple[int, ...], ...]
    num_grounded: int
    """Ground operators before relevance pruning (the reachable ones, or all with prune=False)."""
    grounding_time_s: float
    neg: tuple[int, ...] = ()
    """Per operator: the bits that must be false for it to apply (negative preconditions)."""
    negative_goal: int = 0
    """Bits that must be false in a goal state."""

    @classmethod
    def from_task(
        cls,
        task: Task,
        operators: Sequence[LiftedOperator],
        *,
        prune: bool = True,
        limits: Limits | None = None,
    ) -> SearchTask:
        """Ground, prune and compile; raises PlanningFailure when a goal atom is unreachable
        and PlanningTimeout when `limits` (time, memory) are hit while grounding.

        `prune=False` grounds the full cross product (`ground`) and keeps every ground operator
        and atom (used by tests to check the pruning).
        """
        t0 = time.perf_counter()
        p = _pruned(task, operators, limits) if prune else _unpruned(task, operators)
        bit = {a: 1 << i for i, a in enumerate(p.keys)}
        index = {a: i for i, a in enumerate(p.keys)}

        def mask(atoms) -> int:
            m = 0
            for a in atoms:
                m |= bit.get(a, 0)
            return m

        return cls(
            facts=p.facts,
            init=mask(p.init),
            goal=mask(p.goal),
            operators=p.operators,
            pre=tuple(mask(a) for a in p.pres),
            add=tuple(mask(a) for a in p.adds),
            keep=tuple(~mask(d) for d in p.dels),
            pre_facts=tuple(tuple(sorted(index[a] for a in pre)) for pre in p.pres),
            add_facts=tuple(tuple(sorted(index[a] for a in ad if a in index)) for ad in p.adds),
            num_grounded=p.num_grounded,
            grounding_time_s=time.perf_counter() - t0,
            neg=tuple(mask(n) for n in p.negs),
            negative_goal=mask(p.negative_goal),
        )


class _Ground(NamedTuple):
    """The ground task before compilation: atoms as `keys` (encoded facts or GroundAtoms)."""

    facts: tuple[GroundAtom, ...]
    keys: Sequence[Hashable]
    """The tracked atoms in bit order, as the other fields spell them."""
    operators: tuple[GroundOperator, ...]
    pres: Sequence[Sequence[Hashable]]
    negs: Sequence[Sequence[Hashable]]
    adds: Sequence[Sequence[Hashable]]
    dels: Sequence[Sequence[Hashable]]
    init: frozenset
    goal: frozenset
    negative_goal: frozenset
    num_grounded: int


def _pruned(task: Task, operators: Sequence[LiftedOperator], limits: Limits | None) -> _Ground:
    """Reachable operators that are relevant to the goal, and the atoms they read."""
    g = ground_reachable(task, operators, limits)
    _check_goal(g)
    kept = _relevant(g)
    facts_set: set[Fact] = set(g.goal) | set(g.negative_goal)
    for i in kept:
        facts_set.update(g.pre[i])
        facts_set.update(g.neg[i])
    keys = sorted(facts_set, key=g.sort_key())
    return _Ground(
        facts=tuple(g.atom(f) for f in keys),
        keys=keys,
        operators=tuple(g.ground_operator(i) for i in kept),
        pres=[g.pre[i] for i in kept],
        negs=[g.neg[i] for i in kept],
        adds=[g.add[i] for i in kept],
        dels=[g.dele[i] for i in kept],
        init=g.init,
        goal=g.goal,
        negative_goal=g.negative_goal,
        num_grounded=len(g.instances),
    )


def _unpruned(task: Task, operators: Sequence[LiftedOperator]) -> _Ground:
    """Every type-consistent ground operator and every atom any of them mentions."""
    grounded = [  # an operator requiring an atom both true and false never applies
        op
        for op in ground(task.objects, operators)
        if not op.preconditions & op.negative_preconditions
    ]
    pres = [op.preconditions for op in grounded]
    negs = [op.negative_preconditions for op in grounded]
    adds = [op.add_effects for op in grounded]
    dels = [op.delete_effects for op in grounded]
    init, goal, neg_goal = task.init, task.goal, task.negative_goal
    _, reached = _relaxed_reachable(task.init, pres, adds)
    missing = sorted(task.goal - reached)
    if missing:
        achieved = set().union(*adds) if adds else set()
        raise PlanningFailure("; ".join(_unreachable_reason(a, a in achieved) for a in missing))
    facts = tuple(sorted(set(init).union(goal, neg_goal, *pres, *negs, *adds, *dels)))
    return _Ground(
        facts=facts,
        keys=list(facts),
        operators=tuple(grounded),
        pres=pres,
        negs=negs,
        adds=adds,
        dels=dels,
        init=init,
        goal=goal,
        negative_goal=neg_goal,
        num_grounded=len(grounded),
    )


def _unreachable_reason(atom: GroundAtom, achievable: bool) -> str:
    if achievable:
        return (
            f"goal atom {atom} is unreachable from the initial state even ignoring delete effects"
        )
    return f"no operator achieves goal atom {atom}"


def _check_goal(g: Grounding) -> None:
    """PlanningFailure naming every goal condition that cannot hold even without deletes."""
    reasons = []
    key = g.sort_key()
    for f in sorted(g.goal - g.reached, key=key):
        reasons.append(_unreachable_reason(g.atom(f), g.achievable(f)))
    for f in sorted(g.goal & g.negative_goal, key=key):
        reasons.append(f"goal atom {g.atom(f)} is required both true and false")
    deleted = {d for ds in g.dele for d in ds}
    for f in sorted((g.negative_goal & g.init) - deleted, key=key):
        reasons.append(
            f"goal atom {g.atom(f)} must be false, but it holds initially and no reachable "
            "operator deletes it"
        )
    if reasons:
        raise PlanningFailure("; ".join(reasons))


def _relaxed_reachable(
    init: frozenset[GroundAtom],
    pres: Sequence[frozenset[GroundAtom]],
    adds: Sequence[frozenset[GroundAtom]],
) -> tuple[list[int], set[GroundAtom]]:
    """Operators that can fire and atoms that can hold when delete effects are ignored."""
    by_pre: dict[GroundAtom, list[int]] = {}
    unsat = [len(p) for p in pres]
    for i, p in enumerate(pres):
        for a in p:
            by_pre.setdefault(a, []).append(i)
    reached = set(init)
    queue = list(init)
    fired = [False] * len(pres)

    def fire(i: int) -> None:
        fired[i] = True
        for a in adds[i]:
            if a not in reached:
                reached.add(a)
                queue.append(a)

    for i, n in enumerate(unsat):
        if n == 0:
            fire(i)
    while queue:
        a = queue.pop()
        for i in by_pre.get(a, ()):
            unsat[i] -= 1
            if unsat[i] == 0:
                fire(i)
    return [i for i, f in enumerate(fired) if f], reached


def _no_op(pre: tuple[Fact, ...], add: tuple[Fact, ...], dele: tuple[Fact, ...]) -> bool:
    """The operator never changes a state it applies in: it adds only what it requires and
    deletes only what it adds (delete-first semantics), e.g. turn_to(s, d, d)."""
    return set(add) <= set(pre) and set(dele) <= set(add)


def _relevant(g: Grounding) -> list[int]:
    """Backward relevance: operators adding an atom the goal or a relevant precondition needs,
    or deleting an atom that must be false (negative goal or precondition), transitively.

    Dropping the others from any plan leaves a valid, no longer plan: they add no atom anyone
    reads positively, and delete no atom anyone needs false. Operators that change nothing
    (`_no_op`) or can never apply (an atom both required and forbidden) are dropped as well.
    """
    achievers: dict[Fact, list[int]] = {}
    deleters: dict[Fact, list[int]] = {}
    for i in range(len(g.instances)):
        if _no_op(g.pre[i], g.add[i], g.dele[i]) or set(g.pre[i]) & set(g.neg[i]):
            continue
        for a in g.add[i]:
            achievers.setdefault(a, []).append(i)
        if g.dele[i]:
            for a in g.dele[i]:
                deleters.setdefault(a, []).append(i)
    pos, neg = set(g.goal), set(g.negative_goal)
    queue = [(a, True) for a in g.goal] + [(a, False) for a in g.negative_goal]
    chosen: set[int] = set()
    while queue:
        a, positive = queue.pop()
        for i in (achievers if positive else deleters).get(a, ()):
            if i in chosen:
                continue
            chosen.add(i)
            for p in g.pre[i]:
                if p not in pos:
                    pos.add(p)
                    queue.append((p, True))
            for p in g.neg[i]:
                if p not in neg:
                    neg.add(p)
                    queue.append((p, False))
    return sorted(chosen)
