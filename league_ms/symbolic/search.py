"""Task planning: ground a `Task` with lifted operators and search for a plan (paper Sec. III-A).

Pipeline: `SearchTask.from_task` grounds the operators (`league_ms.symbolic.grounding.ground`),
drops those that can never fire (delete-relaxed reachability from the initial state) or never
matter (backward relevance from the goal), and compiles what is left into integer bitmasks: one
bit per relevant atom, and per operator a precondition, add and keep (= not delete) mask. A state
is then one Python int, a successor is `(s & keep) | add`, and states hash and compare in
constant time. Both prunings keep every optimal plan, so A* stays optimal.

The searches are plain functions in the style `*_search(task, heuristic)`; `SEARCHES` and
`HEURISTICS` name them for the CLI, and `plan_task` is the one-call convenience used by the CLI
and the environments. Ties are broken deterministically (f, then h, then insertion order), so
the same task always yields the same plan.
"""

from __future__ import annotations

import heapq
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from league_ms.symbolic.grounding import ground
from league_ms.symbolic.heuristics import (
    HEURISTICS,
    INF,
    HeuristicFactory,
    StateHeuristic,
    h_add,
    h_ff,
    h_max,
)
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


class PlanningFailure(Exception):
    """The task has no plan; `reason` says why (unreachable goal atom, exhausted search, ...)."""

    def __init__(self, reason: str) -> None:
        self.reason = reason
        super().__init__(reason)


class PlanningTimeout(Exception):
    """The search hit its node or time limit before finding a plan or proving there is none."""

    def __init__(
        self, limit: str, value: float, expanded: int, generated: int, elapsed_s: float
    ) -> None:
        self.limit = limit
        """'node limit' or 'time limit'."""
        self.value = value
        self.expanded = expanded
        self.generated = generated
        self.elapsed_s = elapsed_s
        unit = " expansions" if limit == "node limit" else " s"
        super().__init__(
            f"{limit} of {value:g}{unit} reached after {expanded} expansions, {generated} "
            f"generated states, {elapsed_s:.3f} s"
        )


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

    Bit i of a state stands for `facts[i]`. Atoms that no kept operator needs and the goal does
    not mention are not tracked: they can never change which operators apply.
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
    """Ground operators before pruning."""
    grounding_time_s: float

    @classmethod
    def from_task(
        cls, task: Task, operators: Sequence[LiftedOperator], *, prune: bool = True
    ) -> SearchTask:
        """Ground, prune and compile; raises PlanningFailure when a goal atom is unreachable.

        `prune=False` keeps every ground operator and atom (used by tests to check the pruning).
        """
        t0 = time.perf_counter()
        grounded = ground(task.objects, operators)
        pres = [op.preconditions for op in grounded]
        adds = [op.add_effects for op in grounded]
        dels = [op.delete_effects for op in grounded]

        reachable_ops, reached = _relaxed_reachable(task.init, pres, adds)
        missing = sorted(task.goal - reached)
        if missing:
            achieved = set().union(*adds) if adds else set()
            reasons = []
            for atom in missing:
                if atom in achieved:
                    reasons.append(
                        f"goal atom {atom} is unreachable from the initial state even "
                        "ignoring delete effects"
                    )
                else:
                    reasons.append(f"no operator achieves goal atom {atom}")
            raise PlanningFailure("; ".join(reasons))

        if prune:
            kept = _relevant(task.goal, reachable_ops, pres, adds)
            facts_set = set(task.goal).union(*(pres[i] for i in kept))
        else:
            kept = list(range(len(grounded)))
            facts_set = set(task.init) | set(task.goal)
            facts_set = facts_set.union(*pres, *adds, *dels)
        facts = tuple(sorted(facts_set))
        bit = {a: 1 << i for i, a in enumerate(facts)}
        index = {a: i for i, a in enumerate(facts)}

        def mask(atoms: frozenset[GroundAtom]) -> int:
            m = 0
            for a in atoms:
                m |= bit.get(a, 0)
            return m

        pre = tuple(mask(pres[i]) for i in kept)
        add = tuple(mask(adds[i]) for i in kept)
        keep = tuple(~mask(dels[i]) for i in kept)
        pre_facts = tuple(tuple(sorted(index[a] for a in pres[i])) for i in kept)
        add_facts = tuple(tuple(sorted(index[a] for a in adds[i] if a in index)) for i in kept)
        return cls(
            facts=facts,
            init=mask(task.init),
            goal=mask(task.goal),
            operators=tuple(grounded[i] for i in kept),
            pre=pre,
            add=add,
            keep=keep,
            pre_facts=pre_facts,
            add_facts=add_facts,
            num_grounded=len(grounded),
            grounding_time_s=time.perf_counter() - t0,
        )

    def atoms(self, state: int) -> frozenset[GroundAtom]:
        """The tracked atoms that hold in a state bitmask."""
        return frozenset(a for i, a in enumerate(self.facts) if state >> i & 1)

    def is_goal(self, state: int) -> bool:
        return state & self.goal == self.goal

    def successors(self, state: int) -> list[tuple[int, int]]:
        """(operator index, next state) for every applicable operator, in operator order."""
        out = []
        for i, p in enumerate(self.pre):
            if state & p == p:
                out.append((i, (state & self.keep[i]) | self.add[i]))
        return out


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


def _relevant(
    goal: frozenset[GroundAtom],
    candidates: Sequence[int],
    pres: Sequence[frozenset[GroundAtom]],
    adds: Sequence[frozenset[GroundAtom]],
) -> list[int]:
    """Backward relevance: operators adding an atom the goal needs, transitively via PRE.

    Dropping the others from any plan leaves a valid, no longer plan: they add nothing any
    remaining operator or the goal reads.
    """
    achievers: dict[GroundAtom, list[int]] = {}
    for i in candidates:
        for a in adds[i]:
            achievers.setdefault(a, []).append(i)
    relevant_atoms = set(goal)
    queue = list(goal)
    chosen: set[int] = set()
    while queue:
        a = queue.pop()
        for i in achievers.get(a, ()):
            if i not in chosen:
                chosen.add(i)
                for p in pres[i]:
                    if p not in relevant_atoms:
                        relevant_atoms.add(p)
                        queue.append(p)
    return sorted(chosen)


class _Limits:
    """Node and time limits, checked once per expansion."""

    def __init__(self, node_limit: int | None, time_limit: float | None, start: float) -> None:
        if node_limit is not None and node_limit < 0:
            raise ValueError(f"node_limit must be >= 0, got {node_limit}")
        if time_limit is not None and time_limit < 0:
            raise ValueError(f"time_limit must be >= 0, got {time_limit}")
        self.node_limit = node_limit
        self.time_limit = time_limit
        self.start = start

    def check(self, expanded: int, generated: int) -> None:
        if self.node_limit is not None and expanded >= self.node_limit:
            raise PlanningTimeout(
                "node limit",
                self.node_limit,
                expanded,
                generated,
                time.perf_counter() - self.start,
            )
        if self.time_limit is not None:
            elapsed = time.perf_counter() - self.start
            if elapsed > self.time_limit:
                raise PlanningTimeout("time limit", self.time_limit, expanded, generated, elapsed)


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


def astar_search(
    task: SearchTask,
    heuristic: HeuristicFactory = h_max,
    *,
    node_limit: int | None = None,
    time_limit: float | None = None,
) -> SearchResult:
    """A* with unit costs; optimal with an admissible heuristic (h_max).

    The goal test happens at expansion (required for optimality); a state reached again with a
    smaller g is re-opened, so inconsistent heuristics such as h_add still give valid plans.
    """
    start = time.perf_counter()
    limits = _Limits(node_limit, time_limit, start)
    h = heuristic(task)
    init, goal = task.init, task.goal
    pre, add, keep = task.pre, task.add, task.keep
    num_ops = range(len(pre))
    h0 = _initial_h(h, task)
    best_g: dict[int, int] = {init: 0}
    h_cache: dict[int, float] = {init: h0}
    parent: dict[int, tuple[int, int]] = {}
    heap: list[tuple[float, float, int, int, int]] = [(h0, h0, 0, 0, init)]
    counter = 1
    expanded = generated = 0
    while heap:
        _, _, _, g, s = heapq.heappop(heap)
        if g > best_g[s]:
            continue
        if s & goal == goal:
            return _result(task, _extract_plan(task, parent, s), expanded, generated, start)
        limits.check(expanded, generated)
        expanded += 1
        ng = g + 1
        for i in num_ops:
            p = pre[i]
            if s & p != p:
                continue
            t = (s & keep[i]) | add[i]
            generated += 1
            if ng >= best_g.get(t, INF):
                continue
            ht = h_cache.get(t)
            if ht is None:
                ht = h(t)
                h_cache[t] = ht
            if ht == INF:
                continue
            best_g[t] = ng
            parent[t] = (s, i)
            heapq.heappush(heap, (ng + ht, ht, counter, ng, t))
            counter += 1
    raise _exhausted(expanded, generated)


def gbfs_search(
    task: SearchTask,
    heuristic: HeuristicFactory = h_ff,
    *,
    node_limit: int | None = None,
    time_limit: float | None = None,
) -> SearchResult:
    """Greedy best-first search on h alone: fast, plans not necessarily shortest.

    Goal test at generation (a greedy search gains nothing from waiting); each state is
    evaluated once.
    """
    start = time.perf_counter()
    limits = _Limits(node_limit, time_limit, start)
    h = heuristic(task)
    init, goal = task.init, task.goal
    pre, add, keep = task.pre, task.add, task.keep
    num_ops = range(len(pre))
    if init & goal == goal:
        return _result(task, [], 0, 0, start)
    h0 = _initial_h(h, task)
    parent: dict[int, tuple[int, int]] = {}
    seen = {init}
    heap: list[tuple[float, int, int]] = [(h0, 0, init)]
    counter = 1
    expanded = generated = 0
    while heap:
        _, _, s = heapq.heappop(heap)
        limits.check(expanded, generated)
        expanded += 1
        for i in num_ops:
            p = pre[i]
            if s & p != p:
                continue
            t = (s & keep[i]) | add[i]
            generated += 1
            if t in seen:
                continue
            seen.add(t)
            parent[t] = (s, i)
            if t & goal == goal:
                return _result(task, _extract_plan(task, parent, t), expanded, generated, start)
            ht = h(t)
            if ht == INF:
                continue
            heapq.heappush(heap, (ht, counter, t))
            counter += 1
    raise _exhausted(expanded, generated)


def breadth_first_search(
    task: SearchTask, *, node_limit: int | None = None, time_limit: float | None = None
) -> SearchResult:
    """Blind breadth-first search: shortest plans, the reference for A*'s optimality tests."""
    start = time.perf_counter()
    limits = _Limits(node_limit, time_limit, start)
    init, goal = task.init, task.goal
    pre, add, keep = task.pre, task.add, task.keep
    num_ops = range(len(pre))
    if init & goal == goal:
        return _result(task, [], 0, 0, start)
    parent: dict[int, tuple[int, int]] = {}
    seen = {init}
    queue = deque([init])
    expanded = generated = 0
    while queue:
        s = queue.popleft()
        limits.check(expanded, generated)
        expanded += 1
        for i in num_ops:
            p = pre[i]
            if s & p != p:
                continue
            t = (s & keep[i]) | add[i]
            generated += 1
            if t in seen:
                continue
            seen.add(t)
            parent[t] = (s, i)
            if t & goal == goal:
                return _result(task, _extract_plan(task, parent, t), expanded, generated, start)
            queue.append(t)
    raise _exhausted(expanded, generated)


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
) -> SearchResult:
    """Ground `operators` on `task` and search; the one call the CLI and the envs make.

    Raises ValueError for an unknown search or heuristic name, PlanningFailure when the task has
    no plan and PlanningTimeout when a limit is hit. `heuristic` is ignored by 'bfs'.
    """
    if search not in SEARCHES:
        raise ValueError(f"unknown search {search!r}; valid: {', '.join(SEARCHES)}")
    if heuristic not in HEURISTICS:
        raise ValueError(f"unknown heuristic {heuristic!r}; valid: {', '.join(HEURISTICS)}")
    search_task = SearchTask.from_task(task, operators)
    if search in _INFORMED:
        return SEARCHES[search](
            search_task, HEURISTICS[heuristic], node_limit=node_limit, time_limit=time_limit
        )
    return SEARCHES[search](search_task, node_limit=node_limit, time_limit=time_limit)
