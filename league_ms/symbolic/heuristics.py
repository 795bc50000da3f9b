"""Delete-relaxation heuristics for the bitset search states of `league_ms.symbolic.search`.

A heuristic here is a factory: `h_max(task)` precomputes whatever it needs from the `SearchTask`
once and returns a function `state -> estimate` (an int bitmask in, a number or `INF` out), so the
per-state cost is only the relaxed exploration itself. All three ignore delete effects and count
unit operator costs:

- `h_max`: cost of the most expensive goal atom (planning-graph level). Admissible and
  consistent, the default for optimal A*.
- `h_add`: sum of the goal atoms' costs. Not admissible, but much better informed.
- `h_ff`: number of distinct operators in a relaxed plan extracted from h_add's best supporters
  (as Fast Downward's FF). Not admissible; the default for greedy best-first search.

`INF` marks a state from which the goal is unreachable even without deletes: a dead end that
every search prunes. Negative preconditions and negative goals are relaxed away as well (the
masks `SearchTask.pre` and `.goal` hold the positive conditions only), which keeps h_max
admissible.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from league_ms.symbolic.search_task import SearchTask

INF = math.inf

StateHeuristic = Callable[[int], float]
"""state bitmask -> estimated number of steps to the goal (INF for a relaxed dead end)."""

HeuristicFactory = Callable[["SearchTask"], StateHeuristic]
"""Binds a heuristic to one search task."""


def h_max(task: SearchTask) -> StateHeuristic:
    """h_max with unit costs = the first relaxed planning-graph layer that contains the goal.

    Layers are computed with whole-state bitmask tests rather than a per-atom Dijkstra, so a
    layer costs one Python-level `&` per operator.
    """
    pre, add, goal = task.pre, task.add, task.goal
    all_ops = tuple(range(len(pre)))

    def h(state: int) -> float:
        reached = state
        if reached & goal == goal:
            return 0
        remaining = all_ops
        level = 0
        while True:
            new = reached
            rest = []
            for i in remaining:
                p = pre[i]
                if reached & p == p:
                    new |= add[i]
                else:
                    rest.append(i)
            if new == reached:
                return INF
            level += 1
            if new & goal == goal:
                return level
            reached = new
            remaining = rest

    return h


class _RelaxedExploration:
    """Generalised Dijkstra over atoms with additive costs, remembering each atom's best supporter.

    Shared by h_add (the costs) and h_ff (the supporters). Stops once every goal atom is settled.
    """

    def __init__(self, task: SearchTask) -> None:
        self.num_facts = len(task.facts)
        self.pre_facts = task.pre_facts
        self.add_facts = task.add_facts
        self.num_pre = tuple(len(p) for p in task.pre_facts)
        by_pre: list[list[int]] = [[] for _ in range(self.num_facts)]
        for i, facts in enumerate(task.pre_facts):
            for f in facts:
                by_pre[f].append(i)
        self.by_pre = tuple(tuple(ops) for ops in by_pre)
        self.no_pre = tuple(i for i, n in enumerate(self.num_pre) if n == 0)
        self.goal_facts = _bit_indices(task.goal)
        self.goal = task.goal

    def explore(self, state: int) -> tuple[list[float], list[int]] | None:
        """(cost per atom, supporter per atom) or None when some goal atom is unreachable."""
        cost: list[float] = [INF] * self.num_facts
        supporter = [-1] * self.num_facts
        heap: list[tuple[float, int]] = []
        for f in _bit_indices(state):
            cost[f] = 0
            heap.append((0, f))
        add_facts, by_pre = self.add_facts, self.by_pre
        for i in self.no_pre:
            for a in add_facts[i]:
                if cost[a] > 1:
                    cost[a] = 1
                    supporter[a] = i
                    heapq.heappush(heap, (1, a))
        unsat = list(self.num_pre)
        op_cost = [0.0] * len(unsat)
        is_goal = [False] * self.num_facts
        for g in self.goal_facts:
            is_goal[g] = True
        goals_left = len(self.goal_facts)
        heapq.heapify(heap)
        while heap:
            c, f = heapq.heappop(heap)
            if c > cost[f]:
                continue
            if is_goal[f]:
                is_goal[f] = False
                goals_left -= 1
                if goals_left == 0:
                    return cost, supporter
            for i in by_pre[f]:
                op_cost[i] += c
                unsat[i] -= 1
                if unsat[i] == 0:
                    oc = op_cost[i] + 1
                    for a in add_facts[i]:
                        if oc < cost[a]:
                            cost[a] = oc
                            supporter[a] = i
                            heapq.heappush(heap, (oc, a))
        return None if goals_left else (cost, supporter)


def h_add(task: SearchTask) -> StateHeuristic:
    """Sum over goal atoms of their additive relaxed cost."""
    explorer = _RelaxedExploration(task)
    goal, goal_facts = task.goal, explorer.goal_facts

    def h(state: int) -> float:
        if state & goal == goal:
            return 0
        result = explorer.explore(state)
        if result is None:
            return INF
        cost = result[0]
        return sum(cost[g] for g in goal_facts)

    return h


def h_ff(task: SearchTask) -> StateHeuristic:
    """Length of a relaxed plan: walk back from the goal through h_add best supporters."""
    explorer = _RelaxedExploration(task)
    goal, goal_facts, pre_facts = task.goal, explorer.goal_facts, task.pre_facts

    def h(state: int) -> float:
        if state & goal == goal:
            return 0
        result = explorer.explore(state)
        if result is None:
            return INF
        supporter = result[1]
        used: set[int] = set()
        done = state
        stack = list(goal_facts)
        while stack:
            f = stack.pop()
            bit = 1 << f
            if done & bit:
                continue
            done |= bit
            op = supporter[f]
            if op not in used:
                used.add(op)
                stack.extend(pre_facts[op])
        return len(used)

    return h


def _bit_indices(mask: int) -> list[int]:
    out = []
    while mask:
        low = mask & -mask
        out.append(low.bit_length() - 1)
        mask ^= low
    return out


HEURISTICS: dict[str, HeuristicFactory] = {"hmax": h_max, "hadd": h_add, "hff": h_ff}
"""Heuristics by their CLI name."""
