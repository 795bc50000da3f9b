"""Task planning: ground a `Task` with lifted operators and search for a plan (paper Sec. III-A).

Pipeline: `SearchTask.from_task` grounds the operators by delete-relaxed reachability
(`league_ms.symbolic.grounding.ground_reachable`: only bindings whose preconditions can become
true are instantiated), drops those that never matter (backward relevance from the goal), and
compiles what is left into integer bitmasks: one bit per relevant atom, and per operator a
precondition, negative-precondition, add and keep (= not delete) mask. A state is then one Python
int, an operator applies when `s & pre == pre and not s & neg`, a successor is
`(s & keep) | add`, and states hash and compare in constant time. Both prunings keep every
optimal plan, so A* stays optimal.

The searches are plain functions in the style `*_search(task, heuristic)`; `SEARCHES` and
`HEURISTICS` name them for the CLI, and `plan_task` is the one-call convenience used by the CLI
and the environments: it returns the empty plan at once when the goal holds initially, and its
time and memory limits cover grounding and search together. Ties are broken deterministically
(f, then h, then insertion order), so the same task always yields the same plan.
"""

from __future__ import annotations

import heapq
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from league_ms.symbolic.grounding import Fact, Grounding, ground, ground_reachable
from league_ms.symbolic.heuristics import (
    HEURISTICS,
    INF,
    HeuristicFactory,
    StateHeuristic,
    h_add,
    h_ff,
    h_max,
)
from league_ms.symbolic.limits import Limits, PlanningFailure, PlanningTimeout
from league_ms.symbolic.structs import GroundAtom, GroundOperator, LiftedOperator, Task

__all__ = [
    "HEURISTICS",
    "SEARCHES",
    "PlanningFailure",
    "PlanningTimeout",
    "SearchResult",
    "SearchTask",
    "astar_search",
    "breadth_first_search",
    "gbfs_search",
    "h_add",
    "h_ff",
    "h_max",
    "plan_task",
]


@dataclass(frozen=True)
class SearchResult:
    """A plan and what it cost to find it."""

    plan: list[GroundOperator]
    expanded: int
    """States whose successors were generated."""
    generated: int
    """Successor states produced (duplicates included)."""
    search_time_s: float
    """Heuristic set-up plus search."""
    grounding_time_s: float
    """Grounding, pruning and bitmask compilation (`SearchTask.from_task`)."""
    num_ground_operators: int
    """Ground operators the search used (after pruning)."""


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
        if prune:
            g = ground_reachable(task, operators, limits)
            _check_goal(g)
            kept = _relevant(g)
            facts_set: set[Fact] = set(g.goal) | set(g.negative_goal)
            for i in kept:
                facts_set.update(g.pre[i])
                facts_set.update(g.neg[i])
            facts_keys = sorted(facts_set, key=g.sort_key())
            facts = tuple(g.atom(f) for f in facts_keys)
            ops = tuple(g.ground_operator(i) for i in kept)
            pres = [g.pre[i] for i in kept]
            negs = [g.neg[i] for i in kept]
            adds = [g.add[i] for i in kept]
            dels = [g.dele[i] for i in kept]
            init, goal, neg_goal = g.init, g.goal, g.negative_goal
            num_grounded = len(g.instances)
        else:
            grounded = [  # an operator requiring an atom both true and false never applies
                op
                for op in ground(task.objects, operators)
                if not op.preconditions & op.negative_preconditions
            ]
            ops = tuple(grounded)
            pres = [op.preconditions for op in grounded]
            negs = [op.negative_preconditions for op in grounded]
            adds = [op.add_effects for op in grounded]
            dels = [op.delete_effects for op in grounded]
            init, goal, neg_goal = task.init, task.goal, task.negative_goal
            _, reached = _relaxed_reachable(task.init, pres, adds)
            missing = sorted(task.goal - reached)
            if missing:
                achieved = set().union(*adds) if adds else set()
                raise PlanningFailure(
                    "; ".join(_unreachable_reason(a, a in achieved) for a in missing)
                )
            facts = tuple(sorted(set(init).union(goal, neg_goal, *pres, *negs, *adds, *dels)))
            facts_keys = list(facts)
            num_grounded = len(grounded)
        bit = {a: 1 << i for i, a in enumerate(facts_keys)}
        index = {a: i for i, a in enumerate(facts_keys)}

        def mask(atoms) -> int:
            m = 0
            for a in atoms:
                m |= bit.get(a, 0)
            return m

        return cls(
            facts=facts,
            init=mask(init),
            goal=mask(goal),
            operators=ops,
            pre=tuple(mask(p) for p in pres),
            add=tuple(mask(a) for a in adds),
            keep=tuple(~mask(d) for d in dels),
            pre_facts=tuple(tuple(sorted(index[a] for a in p)) for p in pres),
            add_facts=tuple(tuple(sorted(index[a] for a in ad if a in index)) for ad in adds),
            num_grounded=num_grounded,
            grounding_time_s=time.perf_counter() - t0,
            neg=tuple(mask(n) for n in negs),
            negative_goal=mask(neg_goal),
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


def _extract_plan(
    task: SearchTask, parent: dict[int, tuple[int, int]], state: int
) -> list[GroundOperator]:
    steps: list[GroundOperator] = []
    while state != task.init:
        state, op = parent[state]
        steps.append(task.operators[op])
    steps.reverse()
    return steps


def _result(
    task: SearchTask, plan: list[GroundOperator], expanded: int, generated: int, start: float
) -> SearchResult:
    return SearchResult(
        plan=plan,
        expanded=expanded,
        generated=generated,
        search_time_s=time.perf_counter() - start,
        grounding_time_s=task.grounding_time_s,
        num_ground_operators=len(task.operators),
    )


def _exhausted(expanded: int, generated: int) -> PlanningFailure:
    return PlanningFailure(
        f"search space exhausted after {expanded} expansions ({generated} generated states): "
        "the goal is unreachable from the initial state"
    )


def _initial_h(h: StateHeuristic, task: SearchTask) -> float:
    h0 = h(task.init)
    if h0 == INF:
        raise PlanningFailure(
            "the initial state is a dead end: the goal is unreachable even ignoring delete effects"
        )
    return h0


Priority = Callable[[int, float], tuple[float, ...]]
"""(g, h) -> the heap key of a node (before its tie-breaking counter): what a search orders by."""


def best_first_search(
    task: SearchTask,
    priority: Priority,
    heuristic: HeuristicFactory | None = None,
    *,
    goal_at_generation: bool = False,
    reopen: bool = False,
    node_limit: int | None = None,
    time_limit: float | None = None,
    memory_limit: float | None = None,
) -> SearchResult:
    """The one search loop: pop the node of least `priority(g, h)` (ties: first pushed), expand
    it, push its successors; the searches below differ only in their arguments.

    `goal_at_generation` tests the goal when a state is generated (greedy and blind search gain
    nothing from waiting) instead of when it is expanded (what A*'s optimality needs). With
    `reopen` a state reached again with a smaller g is pushed again (so an inconsistent
    heuristic still gives valid plans); without, each state is generated once. A state whose
    heuristic is infinite (a relaxed dead end) is never pushed.
    """
    start = time.perf_counter()
    limits = Limits(node_limit, time_limit, memory_limit, start)
    init, goal, ngoal = task.init, task.goal, task.negative_goal
    ops = _successor_table(task)
    if goal_at_generation and init & goal == goal and not init & ngoal:
        return _result(task, [], 0, 0, start)
    h = heuristic(task) if heuristic is not None else None
    h0 = _initial_h(h, task) if h is not None else 0.0
    best_g: dict[int, int] = {init: 0}
    h_cache: dict[int, float] = {init: h0}
    parent: dict[int, tuple[int, int]] = {}
    heap: list[tuple] = [(*priority(0, h0), 0, 0, init)]
    counter = 1
    expanded = generated = 0
    while heap:
        node = heapq.heappop(heap)
        g, s = node[-2], node[-1]
        if reopen and g > best_g[s]:
            continue
        if not goal_at_generation and s & goal == goal and not s & ngoal:
            return _result(task, _extract_plan(task, parent, s), expanded, generated, start)
        limits.check(expanded, generated)
        expanded += 1
        ng = g + 1
        for i, p, m, k, a in ops:
            if s & m != p:  # all of PRE and none of the negative preconditions
                continue
            t = (s & k) | a
            generated += 1
            if reopen:
                if ng >= best_g.get(t, INF):
                    continue
            elif t in best_g:
                continue
            else:
                best_g[t] = ng
                parent[t] = (s, i)
                if goal_at_generation and t & goal == goal and not t & ngoal:
                    return _result(task, _extract_plan(task, parent, t), expanded, generated, start)
            ht = 0.0
            if h is not None:
                ht = h_cache.get(t) if reopen else None
                if ht is None:
                    ht = h(t)
                    if reopen:
                        h_cache[t] = ht
                if ht == INF:
                    continue
            if reopen:
                best_g[t] = ng
                parent[t] = (s, i)
            heapq.heappush(heap, (*priority(ng, ht), counter, ng, t))
            counter += 1
    raise _exhausted(expanded, generated)


def astar_search(
    task: SearchTask,
    heuristic: HeuristicFactory = h_max,
    *,
    node_limit: int | None = None,
    time_limit: float | None = None,
    memory_limit: float | None = None,
) -> SearchResult:
    """A* with unit costs, by f = g + h then h; optimal with an admissible heuristic (h_max).
    The goal test happens at expansion; states reached with a smaller g are re-opened."""
    return best_first_search(
        task,
        lambda g, h: (g + h, h),
        heuristic,
        reopen=True,
        node_limit=node_limit,
        time_limit=time_limit,
        memory_limit=memory_limit,
    )


def gbfs_search(
    task: SearchTask,
    heuristic: HeuristicFactory = h_ff,
    *,
    node_limit: int | None = None,
    time_limit: float | None = None,
    memory_limit: float | None = None,
) -> SearchResult:
    """Greedy best-first search on h alone: fast, plans not necessarily shortest."""
    return best_first_search(
        task,
        lambda g, h: (h,),
        heuristic,
        goal_at_generation=True,
        node_limit=node_limit,
        time_limit=time_limit,
        memory_limit=memory_limit,
    )


def breadth_first_search(
    task: SearchTask,
    *,
    node_limit: int | None = None,
    time_limit: float | None = None,
    memory_limit: float | None = None,
) -> SearchResult:
    """Blind breadth-first search (by g, first in first out): shortest plans, the reference for
    A*'s optimality tests."""
    return best_first_search(
        task,
        lambda g, h: (g,),
        goal_at_generation=True,
        node_limit=node_limit,
        time_limit=time_limit,
        memory_limit=memory_limit,
    )


def _successor_table(task: SearchTask) -> tuple[tuple[int, int, int, int, int], ...]:
    """Per operator (index, pre, pre | neg, keep, add): it applies in s iff s & (pre | neg) ==
    pre, one test whatever the negative preconditions (pre and neg never overlap: such operators
    are left out when the task is built)."""
    neg = task.neg or (0,) * len(task.pre)
    return tuple(
        (i, p, p | n, k, a)
        for i, (p, n, k, a) in enumerate(zip(task.pre, neg, task.keep, task.add, strict=True))
    )


SearchFunction = Callable[..., SearchResult]

SEARCHES: dict[str, SearchFunction] = {
    "astar": astar_search,
    "gbfs": gbfs_search,
    "bfs": breadth_first_search,
}
"""Searches by their CLI name; 'bfs' takes no heuristic."""

_INFORMED = frozenset({"astar", "gbfs"})


def plan_task(
    task: Task,
    operators: Sequence[LiftedOperator],
    search: str = "astar",
    heuristic: str = "hmax",
    node_limit: int | None = None,
    time_limit: float | None = None,
    memory_limit: float | None = None,
) -> SearchResult:
    """Ground `operators` on `task` and search; the one call the CLI and the envs make.

    A goal that holds in the initial state gives the empty plan at once, without grounding.
    `time_limit` (seconds) covers grounding and search together; `memory_limit` (MB) bounds the
    process's resident memory during both. Raises ValueError for an unknown search or heuristic
    name, PlanningFailure when the task has no plan and PlanningTimeout when a limit is hit.
    `heuristic` is ignored by 'bfs'.
    """
    start = time.perf_counter()
    if search not in SEARCHES:
        raise ValueError(f"unknown search {search!r}; valid: {', '.join(SEARCHES)}")
    if heuristic not in HEURISTICS:
        raise ValueError(f"unknown heuristic {heuristic!r}; valid: {', '.join(HEURISTICS)}")
    limits = Limits(node_limit, time_limit, memory_limit, start)
    if task.goal_reached(task.init):
        return SearchResult([], 0, 0, 0.0, time.perf_counter() - start, 0)
    search_task = SearchTask.from_task(task, operators, limits=limits)
    remaining = None if time_limit is None else max(0.0, time_limit - limits.elapsed())
    kwargs = dict(node_limit=node_limit, time_limit=remaining, memory_limit=memory_limit)
    if search in _INFORMED:
        return SEARCHES[search](search_task, HEURISTICS[heuristic], **kwargs)
    return SEARCHES[search](search_task, **kwargs)
