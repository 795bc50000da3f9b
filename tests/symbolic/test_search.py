"""Search: optimality against BFS, plan validity, typed failures and the StowHammer plan."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from league_ms.symbolic import (
    GroundAtom,
    LiftedAtom,
    LiftedOperator,
    Object,
    Predicate,
    Task,
    Type,
    Variable,
    ground,
)
from league_ms.symbolic.heuristics import INF
from league_ms.symbolic.pddl import read_domain, read_problem
from league_ms.symbolic.search import (
    HEURISTICS,
    SEARCHES,
    PlanningFailure,
    PlanningTimeout,
    SearchTask,
    astar_search,
    breadth_first_search,
    gbfs_search,
    h_add,
    h_ff,
    h_max,
    plan_task,
)

EXAMPLE = Path(__file__).resolve().parents[2] / "examples/pddl/stow_hammer"
FAST = settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@pytest.fixture(scope="module")
def stow():
    domain = read_domain(EXAMPLE / "domain.pddl")
    return domain, read_problem(EXAMPLE / "problem.pddl", domain)


def simulate(task: Task, plan) -> list[frozenset[GroundAtom]]:
    """Apply a plan from init step by step (each step must be applicable); all visited states."""
    states = [task.init]
    for step in plan:
        assert step.applicable(states[-1]), f"{step} is not applicable in {sorted(states[-1])}"
        states.append(step.apply(states[-1]))
    return states


# ------------------------------------------------------------------------------------------
# Random STRIPS problems

OBJ = Type("obj")


@st.composite
def strips_problems(draw: st.DrawFn) -> tuple[Task, list[LiftedOperator]]:
    """Small random STRIPS tasks: nullary and unary predicates, 0- and 1-parameter operators.

    Most goals are a subset of the state reached by a random walk from init (solvable, with
    plans of several steps); the rest are arbitrary atoms (often unsolvable).
    """
    objects = [Object(f"o{i}", OBJ) for i in range(draw(st.integers(1, 2)))]
    nullary = [Predicate(f"N{i}", ()) for i in range(draw(st.integers(1, 6)))]
    unary = [Predicate(f"U{i}", (OBJ,)) for i in range(draw(st.integers(0, 2)))]
    x = Variable("?x", OBJ)
    operators = []
    for i in range(draw(st.integers(1, 8))):
        params = (x,) if unary and draw(st.booleans()) else ()
        lifted = [LiftedAtom(p, ()) for p in nullary]
        lifted += [LiftedAtom(p, (x,)) for p in unary] if params else []
        pre = draw(st.sets(st.sampled_from(lifted), max_size=3))
        add = draw(st.sets(st.sampled_from(lifted), min_size=1, max_size=2))
        dele = draw(st.sets(st.sampled_from(lifted), max_size=3))
        operators.append(LiftedOperator(f"op{i}", params, pre, add, dele))
    atoms = [GroundAtom(p, ()) for p in nullary]
    atoms += [GroundAtom(p, (o,)) for p in unary for o in objects]
    init = draw(st.frozensets(st.sampled_from(atoms)))
    if draw(st.integers(0, 3)) > 0:
        state = init
        ground_ops = ground(objects, operators)
        for _ in range(draw(st.integers(1, 12))):
            applicable = [op for op in ground_ops if op.applicable(state)]
            if not applicable:
                break
            state = draw(st.sampled_from(applicable)).apply(state)
        reached = sorted(state - init) or sorted(state) or atoms
        goal = draw(st.frozensets(st.sampled_from(reached), min_size=1, max_size=3))
    else:
        goal = draw(st.frozensets(st.sampled_from(atoms), min_size=1, max_size=3))
    return Task(frozenset(objects), init, goal), operators


@st.composite
def chain_problems(draw: st.DrawFn) -> tuple[Task, list[LiftedOperator]]:
    """A chain a0 -> a1 -> ... -> ak of operators plus random extra operators (shortcuts,
    detours, deletes), so that optimal plans are several steps long and not always the chain.
    """
    k = draw(st.integers(2, 6))
    preds = [Predicate(f"A{i}", ()) for i in range(k + 1)] + [
        Predicate("B0", ()),
        Predicate("B1", ()),
    ]
    lifted = [LiftedAtom(p, ()) for p in preds]
    operators = []
    for i in range(k):
        extra = draw(st.sets(st.sampled_from(lifted), max_size=1))
        dele = draw(st.sets(st.sampled_from(lifted), max_size=2))
        operators.append(LiftedOperator(f"step{i}", (), {lifted[i], *extra}, {lifted[i + 1]}, dele))
    for j in range(draw(st.integers(0, 4))):
        pre = draw(st.sets(st.sampled_from(lifted), max_size=2))
        add = draw(st.sets(st.sampled_from(lifted), min_size=1, max_size=2))
        dele = draw(st.sets(st.sampled_from(lifted), max_size=2))
        operators.append(LiftedOperator(f"extra{j}", (), pre, add, dele))
    order = draw(st.permutations(operators))
    init = frozenset({GroundAtom(preds[0], ())}) | draw(
        st.frozensets(st.sampled_from([GroundAtom(p, ()) for p in preds[k + 1 :]]))
    )
    goal = frozenset({GroundAtom(preds[k], ())})
    return Task(frozenset(), init, goal), list(order)


PROBLEMS = st.one_of(strips_problems(), chain_problems())


def _optimal_length(task: Task, operators) -> int | None:
    """Shortest plan length by blind BFS on the unpruned task, None if there is no plan."""
    try:
        st_full = SearchTask.from_task(task, operators, prune=False)
        return len(breadth_first_search(st_full).plan)
    except PlanningFailure:
        return None


@FAST
@given(PROBLEMS)
def test_astar_with_hmax_is_optimal_and_every_planner_returns_valid_plans(problem):
    task, operators = problem
    optimum = _optimal_length(task, operators)
    for search, heuristic in [("astar", "hmax"), ("astar", "hadd"), ("gbfs", "hff"), ("bfs", "")]:
        if optimum is None:
            with pytest.raises(PlanningFailure):
                plan_task(task, operators, search, heuristic or "hmax")
            continue
        result = plan_task(task, operators, search, heuristic or "hmax")
        states = simulate(task, result.plan)
        assert task.goal_reached(states[-1])
        if (search, heuristic) in (("astar", "hmax"), ("bfs", "")):
            assert len(result.plan) == optimum


def test_astar_finds_the_shortest_plan_where_greedy_search_is_lured():
    """Label, Paint, Label (4 steps; painting erases the label) vs Prime, Paint, Label (3).

    Greedy search on h_ff sees two successors with h = 2 and takes the first (Label); A* with
    h_max pays for the detour and keeps the 3-step plan.
    """
    primed, painted, labelled = (Predicate(n, ()) for n in ("Primed", "Painted", "Labelled"))
    P, D, L = (LiftedAtom(p, ()) for p in (primed, painted, labelled))
    operators = [
        LiftedOperator("Paint", (), {P}, {D}, {L}),
        LiftedOperator("Label", (), set(), {L}, set()),
        LiftedOperator("Prime", (), set(), {P}, set()),
    ]
    task = Task(frozenset(), frozenset(), frozenset({painted(), labelled()}))
    plans = {
        (s, h): [op.name for op in plan_task(task, operators, s, h).plan]
        for s, h in [("astar", "hmax"), ("bfs", "hmax"), ("gbfs", "hff")]
    }
    assert plans["astar", "hmax"] == plans["bfs", "hmax"] == ["Prime", "Paint", "Label"]
    assert plans["gbfs", "hff"] == ["Label", "Prime", "Paint", "Label"]
    assert task.goal_reached(simulate(task, plan_task(task, operators, "gbfs", "hff").plan)[-1])


@FAST
@given(PROBLEMS)
def test_hmax_is_admissible_and_all_heuristics_agree_on_dead_ends(problem):
    task, operators = problem
    optimum = _optimal_length(task, operators)
    try:
        st_task = SearchTask.from_task(task, operators)
    except PlanningFailure:
        assert optimum is None
        return
    values = {name: factory(st_task)(st_task.init) for name, factory in HEURISTICS.items()}
    if optimum is not None:
        assert values["hmax"] <= optimum
        assert values["hmax"] <= values["hadd"] and values["hmax"] <= values["hff"]
        assert values["hff"] <= values["hadd"]
    assert len({v == INF for v in values.values()}) == 1
    goal_values = {f(st_task)(st_task.init | st_task.goal) for f in (h_max, h_add, h_ff)}
    assert goal_values == {0}


def test_heuristic_values_on_the_bundled_problem(stow):
    domain, problem = stow
    st_task = SearchTask.from_task(problem.task, list(domain.operators.values()))
    # Without deletes, layer 1 pulls both cabinets and picks both hammers (AllClosed and
    # HandEmpty stay true), layer 2 places both: h_max = 2. Each InCabinet atom costs
    # 1 + cost(Holding) + cost(Open) = 3 and the Closed goals hold already: h_add = 6. The relaxed
    # plan is Pull x2, Pick x2, Place x2: h_ff = 6.
    assert h_max(st_task)(st_task.init) == 2
    assert h_add(st_task)(st_task.init) == 6
    assert h_ff(st_task)(st_task.init) == 6
    hammer = next(a for a in st_task.facts if str(a) == "OnTable(hammer0)")
    dead = st_task.init & ~(1 << st_task.facts.index(hammer))  # hammer0 gone: a dead end
    assert h_max(st_task)(dead) == h_add(st_task)(dead) == h_ff(st_task)(dead) == INF


# ------------------------------------------------------------------------------------------
# The bundled StowHammer problem


@pytest.mark.parametrize(
    "search,heuristic", [("astar", "hmax"), ("astar", "hadd"), ("gbfs", "hff"), ("bfs", "hmax")]
)
def test_stow_hammer_plan_has_8_steps_and_closes_one_drawer_before_opening_the_other(
    stow, search, heuristic
):
    domain, problem = stow
    task = problem.task
    result = plan_task(task, list(domain.operators.values()), search, heuristic)
    names = [op.name for op in result.plan]
    assert len(result.plan) == 8
    assert names == ["Pull", "Pick", "Place", "Push"] * 2
    states = simulate(task, result.plan)
    assert task.goal_reached(states[-1])
    for state in states:
        assert sum(a.predicate.name == "Open" for a in state) <= 1
    first_push = names.index("Push")
    second_pull = names.index("Pull", 1)
    assert first_push < second_pull
    assert result.plan[first_push].objects == result.plan[0].objects  # closes what it opened
    assert result.num_ground_operators == 10 and result.expanded >= 8
    assert result.grounding_time_s > 0 and result.search_time_s > 0


def test_deterministic_plans(stow):
    domain, problem = stow
    plans = {
        tuple(map(str, plan_task(problem.task, list(domain.operators.values()), s, h).plan))
        for s, h in [("astar", "hmax")] * 3
    }
    assert len(plans) == 1


def test_pruning_drops_operators_that_can_never_fire(stow):
    domain, problem = stow
    # hammer1 already stowed and not needed on the table: Pick(hammer1) can never fire.
    p = domain.predicates
    h1, c1 = problem.objects["hammer1"], problem.objects["cabinet1"]
    init = (problem.init - {GroundAtom(p["OnTable"], (h1,))}) | {
        GroundAtom(p["InCabinet"], (h1, c1))
    }
    task = Task(problem.task.objects, init, problem.goal)
    full = SearchTask.from_task(task, list(domain.operators.values()), prune=False)
    pruned = SearchTask.from_task(task, list(domain.operators.values()))
    # The reachability grounder never instantiates the three operators that can never fire.
    assert full.num_grounded == len(full.operators) == 10
    assert pruned.num_grounded == 7
    assert {str(o) for o in full.operators} - {str(o) for o in pruned.operators} == {
        "Pick(hammer1)",
        "Place(hammer1, cabinet0)",
        "Place(hammer1, cabinet1)",
    }
    assert len(astar_search(pruned).plan) == len(breadth_first_search(full).plan) == 4


# ------------------------------------------------------------------------------------------
# Typed failures and limits


def test_unsolvable_problem_gives_planning_failure_with_a_reason(stow):
    domain, problem = stow
    p = domain.predicates
    h0 = problem.objects["hammer0"]
    c0, c1 = problem.objects["cabinet0"], problem.objects["cabinet1"]
    # hammer0 in both cabinets: fine without deletes, impossible with them.
    goal = {GroundAtom(p["InCabinet"], (h0, c0)), GroundAtom(p["InCabinet"], (h0, c1))}
    task = Task(problem.task.objects, problem.init, frozenset(goal))
    for search in SEARCHES:
        with pytest.raises(PlanningFailure, match=r"search space exhausted after \d+ expansions"):
            plan_task(task, list(domain.operators.values()), search, "hff")


def test_goal_unreachable_even_without_deletes_is_reported_before_search(stow):
    domain, problem = stow
    p = domain.predicates
    h0 = problem.objects["hammer0"]
    init = problem.init - {GroundAtom(p["OnTable"], (h0,))}
    task = Task(problem.task.objects, init, problem.goal)
    with pytest.raises(PlanningFailure) as err:
        SearchTask.from_task(task, list(domain.operators.values()))
    assert err.value.reason == (
        "goal atom InCabinet(hammer0, cabinet0) is unreachable from the initial state even "
        "ignoring delete effects"
    )


def test_too_small_node_limit_gives_planning_timeout(stow):
    domain, problem = stow
    st_task = SearchTask.from_task(problem.task, list(domain.operators.values()))
    for search in (astar_search, gbfs_search, breadth_first_search):
        with pytest.raises(PlanningTimeout) as err:
            search(st_task, node_limit=3)
        assert err.value.limit == "node limit" and err.value.expanded == 3
        assert "node limit of 3 expansions reached after 3 expansions" in str(err.value)
    with pytest.raises(PlanningTimeout) as err:
        plan_task(problem.task, list(domain.operators.values()), time_limit=0.0)
    assert err.value.limit == "time limit"
    # A node limit just large enough still finds the plan.
    assert len(gbfs_search(st_task, node_limit=8).plan) == 8


def test_unknown_names_list_the_valid_ones(stow):
    domain, problem = stow
    ops = list(domain.operators.values())
    with pytest.raises(ValueError, match="unknown search 'dfs'; valid: astar, gbfs, bfs"):
        plan_task(problem.task, ops, search="dfs")
    with pytest.raises(ValueError, match="unknown heuristic 'hlm'; valid: hmax, hadd, hff"):
        plan_task(problem.task, ops, heuristic="hlm")


def test_goal_true_in_init_gives_the_empty_plan(stow):
    domain, problem = stow
    task = Task(problem.task.objects, problem.init, frozenset(list(problem.init)[:2]))
    for search in SEARCHES:
        assert plan_task(task, list(domain.operators.values()), search, "hadd").plan == []
