"""The planner as a standard PDDL planner, on small IPC-style tasks (tests/symbolic/ipc/).

Every task has its optimal length stated here; A* + h_max must find a plan of that length, the
reference (blind BFS over the full, unpruned grounding) must agree, and every plan any planner
returns is replayed by the independent validator.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from league_ms.symbolic.grounding import ground
from league_ms.symbolic.limits import PlanningFailure, PlanningTimeout
from league_ms.symbolic.pddl import read_domain, read_problem
from league_ms.symbolic.search import (
    SearchTask,
    astar_search,
    breadth_first_search,
    plan_task,
)
from league_ms.symbolic.structs import GroundAtom, LiftedAtom, LiftedOperator, Task
from league_ms.symbolic.validate import steps_of, validate_plan

SUITE = Path(__file__).resolve().parent / "ipc"

OPTIMAL: dict[tuple[str, str], int | None] = {
    ("links", "task01"): 1,  # link(t1, t1): one object twice
    ("links", "task02"): 5,
    ("pairs", "task01"): 2,  # pair(i1, i2), mirror(spare, spare)
    ("pairs", "task02"): None,  # i1's only partner is i2
    ("pairs", "task03"): None,  # (= i1 i2) never holds
    ("switches", "task01"): 5,
    ("switches", "task02"): 1,
    ("workshop", "task01"): 5,
    ("zeno", "task01"): 4,
    ("zeno", "task02"): 4,
    ("roads", "task01"): 5,
}
PLANNERS = [("astar", "hmax"), ("astar", "hadd"), ("gbfs", "hff"), ("bfs", "hmax")]


def load(domain: str, task: str):
    d = read_domain(SUITE / domain / "domain.pddl")
    return d, read_problem(SUITE / domain / f"{task}.pddl", d)


def reference_length(problem, operators) -> int | None:
    """Shortest plan by blind BFS over every ground operator (no reachability, no relevance)."""
    try:
        full = SearchTask.from_task(problem.task, operators, prune=False)
        return len(breadth_first_search(full).plan)
    except PlanningFailure:
        return None


@pytest.mark.parametrize(("domain", "task"), list(OPTIMAL))
def test_astar_hmax_is_optimal_and_every_plan_replays(domain: str, task: str) -> None:
    d, p = load(domain, task)
    ops = list(d.operators.values())
    optimum = OPTIMAL[domain, task]
    assert reference_length(p, ops) == optimum
    for search, heuristic in PLANNERS:
        if optimum is None:
            with pytest.raises(PlanningFailure):
                plan_task(p.task, ops, search, heuristic)
            continue
        plan = plan_task(p.task, ops, search, heuristic).plan
        check = validate_plan(d, p, steps_of(plan))
        assert check.valid, (search, heuristic, check.error)
        if (search, heuristic) in (("astar", "hmax"), ("bfs", "hmax")):
            assert len(plan) == optimum


def test_bindings_repeat_objects() -> None:
    d, p = load("links", "task01")
    plan = plan_task(p.task, list(d.operators.values())).plan
    assert [str(op) for op in plan] == ["link(t1, t1)"]
    # ground() binds one object to both parameters as well
    names = {str(op) for op in ground(p.task.objects, [d.operators["link"]])}
    assert {"link(t1, t1)", "link(t1, t2)", "link(t2, t1)", "link(t2, t2)"} == names


def test_inequality_and_equality_constrain_bindings() -> None:
    d, p = load("pairs", "task01")
    names = {str(op) for op in ground(p.task.objects, list(d.operators.values()))}
    assert {"pair(i1, i2)", "pair(i2, i1)"} == {n for n in names if n.startswith("pair")}
    assert {"mirror(i1, i1)", "mirror(i2, i2)", "mirror(spare, spare)"} == {
        n for n in names if n.startswith("mirror")
    }
    plan = plan_task(p.task, list(d.operators.values())).plan
    assert sorted(map(str, plan)) == ["mirror(spare, spare)", "pair(i1, i2)"]
    d3, p3 = load("pairs", "task03")
    with pytest.raises(PlanningFailure, match=r"mirrored\(i1, i2\) is unreachable"):
        plan_task(p3.task, list(d3.operators.values()))


def test_negative_preconditions_and_goals() -> None:
    d, p = load("switches", "task01")
    assert {str(a) for a in p.negative_goal} == {"on(s2)"}
    lock = d.operators["lock"]
    assert {str(a) for a in lock.negative_preconditions} == {"on(?s)"}
    plan = plan_task(p.task, list(d.operators.values())).plan
    names = [str(op) for op in plan]
    # s3 must be off before it can be locked
    assert names.index("turn-off(s3)") < names.index("lock(s3)")
    d2, p2 = load("switches", "task02")
    assert [str(op) for op in plan_task(p2.task, list(d2.operators.values())).plan] == [
        "turn-off(s1)"
    ]


def test_a_negative_goal_that_nothing_can_make_false_fails_before_search() -> None:
    d, p = load("switches", "task02")
    no_off = [op for name, op in d.operators.items() if name != "turn-off"]
    with pytest.raises(PlanningFailure, match=r"on\(s1\) must be false, but it holds initially"):
        SearchTask.from_task(p.task, no_off)


def test_constants_in_action_bodies_and_goals() -> None:
    d, p = load("workshop", "task01")
    hammer = d.constants["hammer"]
    take = d.operators["take-hammer"]
    assert take.parameters == () and {a.terms for a in take.add_effects} == {(hammer,)}
    assert GroundAtom(d.predicates["on-bench"], (hammer,)) in p.goal
    plan = plan_task(p.task, list(d.operators.values())).plan
    assert [str(op) for op in plan][:2] == ["take-hammer()", "fix-bench()"]


def test_either_types() -> None:
    d, p = load("zeno", "task01")
    at = d.predicates["at"]
    assert at.types[0].name == "(either person plane)"
    objs = p.objects
    assert GroundAtom(at, (objs["p1"], objs["c1"])) in p.init  # a person is at a city
    assert GroundAtom(at, (objs["a"], objs["c2"])) in p.init  # and so is a plane
    with pytest.raises(ValueError, match="expected"):
        GroundAtom(at, (objs["c1"], objs["c2"]))  # a city is neither


def test_grounding_instantiates_only_reachable_bindings_and_prunes_irrelevant_ones() -> None:
    d, p = load("roads", "task01")
    ops = list(d.operators.values())
    full = SearchTask.from_task(p.task, ops, prune=False)
    pruned = SearchTask.from_task(p.task, ops)
    # 2 trucks x 6 x 6 type-consistent bindings; only the 2 x 10 along roads are reachable,
    # and of those only t1's matter for (at t1 c6).
    assert full.num_grounded == 72
    assert pruned.num_grounded == 20
    assert len(pruned.operators) == 10
    assert {op.objects[0].name for op in pruned.operators} == {"t1"}
    assert not any(a.predicate.name == "visited" for a in pruned.facts)
    assert len(astar_search(pruned).plan) == len(breadth_first_search(full).plan) == 5


def test_goal_true_initially_returns_the_empty_plan_without_grounding() -> None:
    d, p = load("blowup", "task01")
    done = GroundAtom(d.predicates["done"], ())
    task = Task(p.task.objects, frozenset({done}), frozenset({done}))
    result = plan_task(task, list(d.operators.values()), time_limit=0.0)
    assert result.plan == [] and result.num_ground_operators == 0 and result.expanded == 0


def test_time_and_memory_limits_stop_grounding() -> None:
    d, p = load("blowup", "task01")
    ops = list(d.operators.values())
    with pytest.raises(PlanningTimeout) as err:
        plan_task(p.task, ops, time_limit=0.0)
    assert err.value.limit == "time limit" and err.value.stage == "grounding"
    assert "while grounding" in str(err.value)
    with pytest.raises(PlanningTimeout) as err:
        plan_task(p.task, ops, memory_limit=1.0)
    assert err.value.limit == "memory limit" and err.value.stage == "grounding"
    assert "memory limit of 1 MB" in str(err.value)


def test_memory_limit_stops_search() -> None:
    d, p = load("switches", "task01")
    st = SearchTask.from_task(p.task, list(d.operators.values()))
    with pytest.raises(PlanningTimeout) as err:
        astar_search(st, memory_limit=1.0)
    assert err.value.limit == "memory limit" and err.value.stage == "search"


def test_constant_missing_from_a_hand_built_task_is_named() -> None:
    d, p = load("workshop", "task01")
    objects = frozenset(o for o in p.task.objects if o.name not in ("hammer", "bench"))
    p1 = p.objects["p1"]
    task = Task(objects, frozenset(), frozenset({GroundAtom(d.predicates["fixed"], (p1,))}))
    with pytest.raises(ValueError, match="uses the constant"):
        plan_task(task, list(d.operators.values()))


def test_hand_built_operator_with_constants_and_constraints() -> None:
    d, p = load("pairs", "task01")
    i1, spare = p.objects["i1"], d.constants["spare"]
    single, paired = d.predicates["single"], d.predicates["paired"]
    pair = d.operators["pair"]
    a, b = pair.parameters
    assert pair.inequalities == {(a, b), (a, spare), (b, spare)}
    adopt = LiftedOperator(
        "adopt", (a,), {LiftedAtom(single, (a,)), LiftedAtom(single, (spare,))}, {paired(a)}, set()
    )
    task = Task(p.task.objects, p.init, frozenset({GroundAtom(paired, (i1,))}))
    assert [str(op) for op in plan_task(task, [adopt]).plan] == ["adopt(i1)"]
