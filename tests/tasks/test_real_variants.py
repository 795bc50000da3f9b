"""The real-robot variants: StackThreeAtTarget and StowObject reuse their sim tasks' operators."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import pytest
import torch

import tasks  # noqa: F401  (registers the envs)
from league_ms.envs.base import load_task_symbols
from league_ms.envs.primitives import make_primitive
from tasks.stack_at_target import PDDL_DIR as STACK_DIR
from tasks.stack_three_at_target import PDDL_DIR as STACK_THREE_DIR
from tasks.stow_hammer import PDDL_DIR as STOW_HAMMER_DIR
from tasks.stow_object import PDDL_DIR as STOW_OBJECT_DIR
from tests.tasks.helpers import run_oracle_plan

HOLD = torch.tensor([[0.0, 0.0, 0.0, 0.0, 1.0]])

AFTER_ROBOT_PUSH = Path(__file__).parent / "data" / "stow_object_after_push.pt"
"""The synced simulator at the start of Pull(cabinet1) in the StowObject dry run (simulator as
the robot, seed 0), after the robot's Push(cabinet0): the drawer 7.8 mm out (Closed below 10
mm), the gripper closed on its bar as the robot's binary gripper leaves it."""


def make(env_id: str, goal: str = "train") -> gym.Env:
    return gym.make(env_id, obs_mode="state", render_backend="none", goal=goal)


@pytest.mark.parametrize(
    ("variant", "original"), [(STACK_THREE_DIR, STACK_DIR), (STOW_OBJECT_DIR, STOW_HAMMER_DIR)]
)
def test_operators_are_the_original_tasks_operators_unchanged(variant, original) -> None:
    mine, theirs = load_task_symbols(variant).domain, load_task_symbols(original).domain
    assert mine.operators == theirs.operators
    assert mine.predicates == theirs.predicates


# --------------------------------------------------------------------------------------------
# StackThreeAtTarget


@pytest.fixture(scope="module")
def stack3():
    e = make("StackThreeAtTarget-v0")
    yield e
    e.close()


def test_stack_three_resets_over_20_seeds(stack3) -> None:
    u = stack3.unwrapped
    cfg = u.config
    lengths: dict[int, int] = {}
    cubes = ("cube1", "cube2", "cube3")
    for seed in range(20):
        stack3.reset(seed=seed)
        atoms = {str(a) for a in u.symbolic_state(0)}
        on_target = [c for c in cubes if f"On({c}, target)" in atoms]
        assert on_target in ([], ["cube2"], ["cube3"]), f"seed {seed}: {sorted(atoms)}"
        expected = {"HandEmpty()", *(f"Clear({c})" for c in cubes)}
        expected |= {f"On({c}, table)" for c in cubes if c not in on_target}
        expected |= {f"On({c}, target)" for c in on_target}
        expected.add("Clear(table)" if on_target else "Clear(target)")
        assert atoms == expected, f"seed {seed}: {sorted(atoms ^ expected)}"
        xy = torch.stack([c.pose.p[0, :2] for c in u.cubes])
        d = torch.cdist(xy, xy) + torch.eye(3)
        assert d.min() >= cfg.min_separation - 1e-4
        poses = torch.stack([c.pose.raw_pose[0] for c in u.cubes])
        for _ in range(3):
            stack3.step(HOLD)
        assert (torch.stack([c.pose.raw_pose[0] for c in u.cubes]) - poses).abs().max() < 1e-3
        plan = [str(op) for op in u.oracle_plan(0)]
        assert len(plan) == (8 if on_target else 6), plan
        if on_target:
            assert plan[:2] == [f"Pick({on_target[0]}, target)", f"Place({on_target[0]}, table)"]
        assert plan[-1] == "Place(cube3, cube2)"
        lengths[len(plan)] = lengths.get(len(plan), 0) + 1
    assert set(lengths) == {6, 8}, lengths


@pytest.mark.parametrize("blocker", ["cube2", "cube3"])
def test_stack_three_scripted_plan_with_a_blocking_cube(stack3, blocker: str) -> None:
    u = stack3.unwrapped
    stack3.reset(seed=0, options={"blocking": True, "blocker": blocker})
    assert f"On({blocker}, target)" in {str(a) for a in u.symbolic_state(0)}
    result = run_oracle_plan(stack3, horizon=200)
    assert len(result.outcomes) == 8
    assert bool(result.success.all()) and result.task_progress.item() == 1.0


def test_stack_three_reversed_goal() -> None:
    e = make("StackThreeAtTarget-v0", goal="test_reversed")
    try:
        e.reset(seed=1, options={"blocking": False})
        result = run_oracle_plan(e, horizon=200)
        assert bool(result.success.all()) and result.task_progress.item() == 1.0
        atoms = {str(a) for a in e.unwrapped.symbolic_state(0)}
        assert {"On(cube3, target)", "On(cube2, cube3)", "On(cube1, cube2)"} <= atoms
    finally:
        e.close()


def test_stack_three_save_restore_carries_the_target(stack3) -> None:
    u = stack3.unwrapped
    stack3.reset(seed=3)
    state = u.get_state_dict()
    target, feats = u.target_pos.clone(), torch.cat(list(u.object_features().values()), -1)
    stack3.reset(seed=4)
    assert not torch.allclose(u.target_pos, target)
    u.set_state_dict(state)
    assert torch.equal(u.target_pos, target)
    torch.testing.assert_close(
        torch.cat(list(u.object_features().values()), -1), feats, atol=1e-5, rtol=0
    )


# --------------------------------------------------------------------------------------------
# StowObject


def test_stow_object_resets_and_scripted_training_goal() -> None:
    e = make("StowObject-v0")
    try:
        u = e.unwrapped
        initial = {
            "HandEmpty()",
            "AllClosed()",
            "Closed(cabinet0)",
            "Closed(cabinet1)",
            "Resting(item0)",
            "Resting(item1)",
        }
        for seed in range(20):
            e.reset(seed=seed)
            assert {str(a) for a in u.symbolic_state(0)} == initial, f"seed {seed}"
        x = u.object_features()
        torch.testing.assert_close(
            x["item0"][0, 7:], torch.tensor(u.config.item_half_sizes["item0"])
        )
        e.reset(seed=0)
        result = run_oracle_plan(e, horizon=250)
        assert [str(o.operator) for o in result.outcomes][:4] == [
            "Pull(cabinet0)",
            "Pick(item0)",
            "Place(item0, cabinet0)",
            "Push(cabinet0)",
        ]
        assert bool(result.success.all()) and result.task_progress.item() == 1.0
    finally:
        e.close()


@pytest.mark.parametrize("mode", ["scripted", "motion"])
def test_stow_object_primitive_off_a_pushed_drawer_leaves_it_closed(mode: str) -> None:
    """Opening the closed gripper while rising dragged the bar up and the drawer out to 13 mm
    (Pull(cabinet1) then failed on side effects); the primitive now opens it in place, half
    open, before it rises."""
    env = make("StowObject-v0")
    u = env.unwrapped
    env.reset(seed=0)
    u.set_state_dict(torch.load(AFTER_ROBOT_PUSH, weights_only=False)[0])
    assert "Closed(cabinet0)" in {str(a) for a in u.symbolic_state(0)}
    op = next(o for o in u.ground_operators if str(o) == "Pull(cabinet1)")
    reached = make_primitive(u, "Pull", mode)(
        u, u.ground_operator_ids(op), torch.ones(1, dtype=torch.bool)
    )
    assert bool(reached.all())
    atoms = {str(a) for a in u.symbolic_state(0)}
    env.close()
    assert "Closed(cabinet0)" in atoms, (float(u.extensions()[0, 0]), sorted(atoms))


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(1, 6))
def test_stow_object_swapped_goal(seed: int) -> None:
    e = make("StowObject-v0", goal="test_swapped")
    try:
        e.reset(seed=seed)
        result = run_oracle_plan(e, horizon=250)
        assert bool(result.success.all()) and result.task_progress.item() == 1.0
    finally:
        e.close()


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(20))
def test_stack_three_every_seed(stack3, seed: int) -> None:
    stack3.reset(seed=seed)
    result = run_oracle_plan(stack3, horizon=200)
    assert bool(result.success.all()) and result.task_progress.item() == 1.0


@pytest.mark.gpu
@pytest.mark.parametrize("env_id", ["StackThreeAtTarget-v0", "StowObject-v0"])
def test_batched_gpu_variants_step_and_parse(env_id: str) -> None:
    e = gym.make(
        env_id, num_envs=4, sim_backend="physx_cuda", render_backend="none", obs_mode="state"
    )
    try:
        u = e.unwrapped
        _, info = e.reset(seed=[0, 1, 2, 3])
        assert info["atoms"].shape == (4, len(u.atom_index))
        for _ in range(10):
            _, reward, _, _, info = e.step(e.action_space.sample())
        assert reward.shape == (4,) and torch.all((reward >= 0) & (reward <= 1))
        e.reset(seed=[10, 11, 12, 13])
        poses = u.step_state().pose.clone()
        e.reset(seed=[12, 13, 10, 11])
        torch.testing.assert_close(u.step_state().pose[[2, 3, 0, 1]], poses, atol=1e-5, rtol=0)
    finally:
        e.close()
