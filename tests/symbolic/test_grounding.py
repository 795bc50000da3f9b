"""The reachability grounder against the reference: the full cross product (`ground`) followed
by delete-relaxed reachability must give exactly the operators it instantiates, and plans over
its pruned task must be as short as blind BFS over everything, on random typed tasks with
constants, static predicates, negative preconditions and (in)equalities."""

from __future__ import annotations

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from league_ms.symbolic.grounding import ground, ground_reachable
from league_ms.symbolic.limits import PlanningFailure
from league_ms.symbolic.pddl import Domain, Problem
from league_ms.symbolic.search import SearchTask, breadth_first_search, plan_task
from league_ms.symbolic.structs import (
    GroundAtom,
    LiftedAtom,
    LiftedOperator,
    Object,
    Predicate,
    Type,
    Variable,
)
from league_ms.symbolic.validate import steps_of, validate_plan

ROOT = Type("thing")
SUB = Type("part", ROOT)
CONST = Object("k", SUB)


@st.composite
def tasks(draw: st.DrawFn) -> tuple[Domain, Problem]:
    objects = [
        Object(f"o{i}", draw(st.sampled_from([ROOT, SUB]))) for i in range(draw(st.integers(1, 3)))
    ]
    preds = [Predicate("N", ()), Predicate("P", (ROOT,)), Predicate("Q", (SUB,))]
    preds += [Predicate("R", (ROOT, ROOT)), Predicate("S", (ROOT,))]  # S: never changed (static)
    operators = {}
    for i in range(draw(st.integers(1, 4))):
        params = tuple(
            Variable(f"?v{j}", draw(st.sampled_from([ROOT, SUB])))
            for j in range(draw(st.integers(0, 2)))
        )
        terms = [*params, CONST]

        def atoms(dynamic: bool, _terms=terms) -> list[LiftedAtom]:
            out = []
            for p in preds:
                if dynamic and p.name == "S":
                    continue
                choices = [[t for t in _terms if t.type.is_subtype_of(ty)] for ty in p.types]
                if all(choices):
                    out.append(LiftedAtom(p, tuple(draw(st.sampled_from(c)) for c in choices)))
            return out

        pre = draw(st.sets(st.sampled_from(atoms(False)), max_size=3))
        neg = draw(st.sets(st.sampled_from(atoms(False)), max_size=1))
        add = draw(st.sets(st.sampled_from(atoms(True)), min_size=1, max_size=2))
        dele = draw(st.sets(st.sampled_from(atoms(True)), max_size=2))
        pairs = [(a, b) for a in terms for b in terms if a != b and isinstance(a, Variable)]
        neq = draw(st.sets(st.sampled_from(pairs), max_size=1)) if pairs else set()
        eq = draw(st.sets(st.sampled_from(pairs), max_size=1)) if pairs and not neq else set()
        operators[f"op{i}"] = LiftedOperator(f"op{i}", params, pre, add, dele, neg, eq, neq)
    everything = [*objects, CONST]
    ground_atoms = []
    for p in preds:
        for a in everything:
            for b in everything:
                args = (a, b)[: p.arity]
                if all(o.is_instance(t) for o, t in zip(args, p.types, strict=True)):
                    ground_atoms.append(GroundAtom(p, args))
    ground_atoms = sorted(set(ground_atoms))
    init = draw(st.frozensets(st.sampled_from(ground_atoms), max_size=6))
    goal = draw(st.frozensets(st.sampled_from(ground_atoms), min_size=1, max_size=2))
    negative_goal = draw(st.frozensets(st.sampled_from(ground_atoms), max_size=1)) - goal
    types = {"thing": ROOT, "part": SUB}
    domain = Domain("gen", types, {p.name: p for p in preds}, operators, {"k": CONST})
    problem = Problem(
        "g", "gen", {o.name: o for o in objects}, init, goal, {"k": CONST}, negative_goal
    )
    return domain, problem


SETTINGS = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@SETTINGS
@given(tasks())
def test_reachable_grounding_equals_cross_product_then_relaxed_reachability(pair) -> None:
    domain, problem = pair
    task, ops = problem.task, list(domain.operators.values())
    full = ground(task.objects, ops)
    changing = {a.predicate for op in ops for a in (*op.add_effects, *op.delete_effects)}
    reached = set(task.init)
    fired: set = set()
    changed = True
    while changed:  # naive relaxed fixpoint over the full grounding
        changed = False
        for op in full:
            if op not in fired and op.preconditions <= reached:
                static_neg = {a for a in op.negative_preconditions if a.predicate not in changing}
                if static_neg & task.init:
                    continue
                fired.add(op)
                reached |= op.add_effects
                changed = True
    g = ground_reachable(task, ops)
    mine = [g.ground_operator(i) for i in range(len(g.instances))]
    assert mine == [op for op in full if op in fired]  # same operators, same order
    assert {g.atom(f) for f in g.reached} == reached


@SETTINGS
@given(tasks())
def test_astar_hmax_is_as_short_as_bfs_over_everything_and_plans_replay(pair) -> None:
    domain, problem = pair
    task, ops = problem.task, list(domain.operators.values())
    try:
        optimum = len(breadth_first_search(SearchTask.from_task(task, ops, prune=False)).plan)
    except PlanningFailure:
        optimum = None
    for search, heuristic in [("astar", "hmax"), ("gbfs", "hff"), ("bfs", "hmax")]:
        try:
            plan = plan_task(task, ops, search, heuristic).plan
        except PlanningFailure:
            assert optimum is None
            continue
        assert optimum is not None
        check = validate_plan(domain, problem, steps_of(plan))
        assert check.valid, check.error
        if search != "gbfs":
            assert len(plan) == optimum
