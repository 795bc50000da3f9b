"""The paper's running example (Sec. III-A): Pick/Insert with peg1 and hole1, end to end.

Predicates get batched classifiers over a fake state (a dict of tensors with a leading num_envs
dimension), PARSE turns it into ground atoms, and the planner finds [Pick(peg1), Insert(peg1,
hole1)]. The same operators written as PDDL must equal the hand-built ones.
"""

from __future__ import annotations

import pytest
import torch

from league_ms.symbolic import (
    GroundAtom,
    LiftedAtom,
    LiftedOperator,
    Object,
    Predicate,
    SymbolicError,
    Task,
    Type,
    Variable,
    ground,
    parse_per_atom,
)
from league_ms.symbolic.pddl import parse_domain
from league_ms.symbolic.search import PlanningFailure, plan_task

PEG, HOLE = Type("peg"), Type("hole")
peg1, hole1 = Object("peg1", PEG), Object("hole1", HOLE)
OBJECTS = (peg1, hole1)
HOLE_XY = {"hole1": torch.tensor([0.3, 0.0])}


def _peg_pos(state: dict, peg: Object) -> torch.Tensor:
    return state["pos"][peg.name]  # [num_envs, 3]


def hand_empty(state: dict, objs) -> torch.Tensor:
    return ~state["grasped"]


def holding(state: dict, objs) -> torch.Tensor:
    return state["grasped"] & (state["grasped_id"] == int(objs[0].name[-1]))


def on_table(state: dict, objs) -> torch.Tensor:
    return (
        (_peg_pos(state, objs[0])[:, 2] < 0.03)
        & ~holding(state, objs)
        & ~inside(state, (objs[0], hole1))
    )


def inside(state: dict, objs) -> torch.Tensor:
    peg, hole = objs
    xy = _peg_pos(state, peg)[:, :2]
    return torch.linalg.norm(xy - HOLE_XY[hole.name], dim=1) < 0.01


def is_clear(state: dict, objs) -> torch.Tensor:
    return ~inside(state, (peg1, objs[0]))


HandEmpty = Predicate("HandEmpty", (), hand_empty)
Holding = Predicate("Holding", (PEG,), holding)
OnTable = Predicate("OnTable", (PEG,), on_table)
IsClear = Predicate("IsClear", (HOLE,), is_clear)
In = Predicate("In", (PEG, HOLE), inside)
PREDICATES = (HandEmpty, Holding, OnTable, IsClear, In)

obj, hole = Variable("?object", PEG), Variable("?hole", HOLE)
# `HandEmpty()` with no arguments is the ground atom; the nullary lifted atom is explicit.
HAND_EMPTY = LiftedAtom(HandEmpty, ())
PICK = LiftedOperator(
    "Pick",
    (obj,),
    preconditions={HAND_EMPTY, OnTable(obj)},
    add_effects={Holding(obj)},
    delete_effects={HAND_EMPTY, OnTable(obj)},
)
INSERT = LiftedOperator(
    "Insert",
    (obj, hole),
    preconditions={Holding(obj), IsClear(hole)},
    add_effects={HAND_EMPTY, In(obj, hole)},
    delete_effects={Holding(obj), IsClear(hole)},
)

PAPER_PDDL = """
(define (domain peg_in_hole)
  (:requirements :strips :typing)
  (:types peg hole)
  (:predicates (HandEmpty) (Holding ?o - peg) (OnTable ?o - peg) (IsClear ?h - hole)
               (In ?o - peg ?h - hole))
  (:action Pick
    :parameters (?object - peg)
    :precondition (and (HandEmpty) (OnTable ?object))
    :effect (and (Holding ?object) (not (HandEmpty)) (not (OnTable ?object))))
  (:action Insert
    :parameters (?object - peg ?hole - hole)
    :precondition (and (Holding ?object) (IsClear ?hole))
    :effect (and (HandEmpty) (In ?object ?hole) (not (Holding ?object)) (not (IsClear ?hole)))))
"""


def fake_state(pos: list[list[float]], grasped: list[bool]) -> dict:
    """A batched state: peg1 position [num_envs, 3] and the gripper's grasp flag [num_envs]."""
    return {
        "pos": {"peg1": torch.tensor(pos)},
        "grasped": torch.tensor(grasped),
        "grasped_id": torch.ones(len(grasped), dtype=torch.long),
    }


def test_parse_gives_the_papers_initial_state_and_the_plan_is_pick_insert():
    state = fake_state([[0.0, 0.1, 0.02]], [False])
    atoms, index = parse_per_atom(state, OBJECTS, PREDICATES)
    assert atoms.shape == (1, len(index)) and atoms.dtype == torch.bool
    init = index.row_to_atoms(atoms[0])
    assert init == {HandEmpty(), IsClear(hole1), OnTable(peg1)}

    task = Task(frozenset(OBJECTS), init, frozenset({HandEmpty(), In(peg1, hole1)}))
    result = plan_task(task, [PICK, INSERT])
    assert [str(op) for op in result.plan] == ["Pick(peg1)", "Insert(peg1, hole1)"]
    # The intermediate subgoal of the paper: {Holding(peg1), IsClear(hole1)}.
    assert result.plan[0].apply(init) == {Holding(peg1), IsClear(hole1)}
    final = result.plan[1].apply(result.plan[0].apply(init))
    assert task.goal_reached(final)


def test_batched_parse_returns_one_correct_row_per_env():
    # env 0: peg on the table; env 1: peg in the gripper; env 2: peg in the hole;
    # env 3: peg lifted (not on the table) but not held either.
    state = fake_state(
        [[0.0, 0.1, 0.02], [0.0, 0.1, 0.2], [0.3, 0.0, 0.02], [0.0, 0.1, 0.2]],
        [False, True, False, False],
    )
    atoms, index = parse_per_atom(state, OBJECTS, PREDICATES)
    assert atoms.shape == (4, 5)
    rows = [index.row_to_atoms(atoms[i]) for i in range(4)]
    assert rows[0] == {HandEmpty(), IsClear(hole1), OnTable(peg1)}
    assert rows[1] == {Holding(peg1), IsClear(hole1)}
    assert rows[2] == {HandEmpty(), In(peg1, hole1)}
    assert rows[3] == {HandEmpty(), IsClear(hole1)}
    # Columns follow the index: the In(peg1, hole1) column is true only in env 2.
    assert atoms[:, index.column(In(peg1, hole1))].tolist() == [False, False, True, False]
    # A goal mask selects the envs that satisfy the goal in one batched test.
    goal = index.mask({HandEmpty(), In(peg1, hole1)})
    assert (atoms[:, goal].all(dim=1)).tolist() == [False, False, True, False]


def test_pddl_text_of_the_running_example_equals_the_hand_built_operators():
    domain = parse_domain(PAPER_PDDL)
    assert domain.operators == {"Pick": PICK, "Insert": INSERT}
    assert domain.predicates == {p.name: p for p in PREDICATES}


def test_without_insert_the_planner_names_the_goal_atom_no_operator_achieves():
    task = Task(
        frozenset(OBJECTS),
        frozenset({HandEmpty(), IsClear(hole1), OnTable(peg1)}),
        frozenset({In(peg1, hole1)}),
    )
    with pytest.raises(PlanningFailure) as err:
        plan_task(task, [PICK])
    assert err.value.reason == "no operator achieves goal atom In(peg1, hole1)"


def test_operator_with_a_variable_outside_par_names_it():
    stray = Variable("?other", PEG)
    with pytest.raises(SymbolicError, match=r"variable \?other in PRE atom OnTable\(\?other\)"):
        LiftedOperator("Pick", (obj,), {OnTable(stray)}, {Holding(obj)}, set())
    with pytest.raises(SymbolicError, match=r"\?other in EFF- atom"):
        LiftedOperator("Pick", (obj,), set(), set(), {OnTable(stray)})


def test_atom_with_an_argument_of_the_wrong_type_is_rejected():
    with pytest.raises(SymbolicError, match="hole1 has type hole, expected peg"):
        GroundAtom(Holding, (hole1,))


def test_grounding_respects_subtypes_repeats_objects_and_honours_inequalities():
    tool = Type("tool")
    hammer_t = Type("hammer", tool)
    box_t = Type("box")
    hammer, wrench, box = Object("hammer1", hammer_t), Object("wrench", tool), Object("box", box_t)
    t1, t2 = Variable("?t", tool), Variable("?u", tool)
    Held = Predicate("Held", (tool,))
    grab = LiftedOperator("Grab", (t1,), set(), {Held(t1)}, set())
    swap = LiftedOperator("Swap", (t1, t2), {Held(t1)}, {Held(t2)}, {Held(t1)})
    ops = ground({box, wrench, hammer}, [grab, swap])
    names = [str(op) for op in ops]
    # A hammer is a tool, a box is not; PDDL lets Swap bind one object twice.
    assert names == [
        "Grab(hammer1)",
        "Grab(wrench)",
        "Swap(hammer1, hammer1)",
        "Swap(hammer1, wrench)",
        "Swap(wrench, hammer1)",
        "Swap(wrench, wrench)",
    ]
    assert Held(hammer) in ops[0].add_effects
    # (not (= ?t ?u)) leaves out exactly the repeated bindings.
    distinct = LiftedOperator(
        "Swap", (t1, t2), {Held(t1)}, {Held(t2)}, {Held(t1)}, inequalities={(t1, t2)}
    )
    assert [str(op) for op in ground({box, wrench, hammer}, [distinct])] == [
        "Swap(hammer1, wrench)",
        "Swap(wrench, hammer1)",
    ]
    with pytest.raises(SymbolicError, match="violates its"):
        distinct.ground([wrench, wrench])


def test_nullary_atoms_are_lifted_and_ground_atoms_are_refused() -> None:
    from league_ms.symbolic import (
        GroundAtom,
        LiftedAtom,
        LiftedOperator,
        Object,
        Predicate,
        SymbolicError,
        Type,
        Variable,
    )

    peg = Type("peg")
    hand_empty = Predicate("HandEmpty", ())
    holding = Predicate("Holding", (peg,))
    x = Variable("?x", peg)
    op = LiftedOperator("Pick", (x,), {hand_empty()}, {holding(x)}, {hand_empty()})
    assert op.preconditions == frozenset({LiftedAtom(hand_empty, ())})
    with pytest.raises(SymbolicError, match="must be lifted"):
        LiftedOperator("Bad", (x,), {GroundAtom(holding, (Object("p1", peg),))}, set(), set())
