"""Task planning: search the bitmask states of a `SearchTask` for a plan (paper Sec. III-A).

`league_ms.symbolic.search_task` grounds a `Task` and compiles it to bitmasks; this module owns
the one best-first loop over those int states and the searches that are its settings, plain
functions in the style `*_search(task, heuristic)`. `SEARCHES` and `HEURISTICS` name them for the
CLI, and `plan_task` is the one-call convenience used by the CLI and the environments: it returns
the empty plan at once when the goal holds initially, and its time and memory limits cover
grounding and search together. Ties are broken deterministically (f, then h, then insertion
order), so the same task always yields the same plan.
"""

from __future__ import annotations

import heapq
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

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
from league_ms.symbolic.search_task import SearchTask
from league_ms.symbolic.structs import GroundOperator, LiftedOperator, Task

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
