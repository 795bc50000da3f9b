"""StackAtTarget: resets over 20 seeds, initial atoms, plan lengths, scripted execution."""

from __future__ import annotations

import itertools

import gymnasium as gym
import pytest
import torch

import tasks  # noqa: F401  (registers the envs)
from tests.tasks.helpers import run_oracle_plan

NON_BLOCKING = {
    "HandEmpty()",
    "On(cube1, table)",
    "On(cube2, table)",
    "Clear(cube1)",
    "Clear(cube2)",
    "Clear(target)",
}
BLOCKING = {
    "HandEmpty()",
    "On(cube1, table)",
    "On(cube2, target)",
    "Clear(cube1)",
    "Clear(cube2)",
    "Clear(table)",
}
HOLD = torch.tensor([[0.0, 0.0, 0.0, 0.0, 1.0]])


@pytest.fixture(scope="module")
def env():
    e = gym.make("StackAtTarget-v0", obs_mode="state", render_backend="none")
    yield e
    e.close()


def test_resets_over_20_seeds(env) -> None:
    u = env.unwrapped
    cfg = u.config
    h = cfg.cube_half_size
    lo = torch.tensor(cfg.workspace_low) - 0.005
    hi = torch.tensor(cfg.workspace_high) + 0.005
    lengths = {}
    for seed in range(20):
        env.reset(seed=seed)
        cubes = torch.stack([c.pose.p[0] for c in u.cubes])
        target, spot = u.target_pos[0], u.spot_pos[0]
        for name, xy in (("cube1", cubes[0, :2]), ("cube2", cubes[1, :2]), ("target", target[:2])):
            assert torch.all(xy >= lo) and torch.all(xy <= hi), f"seed {seed}: {name} at {xy}"
        assert torch.all(spot[:2] >= lo) and torch.all(spot[:2] <= hi)
        torch.testing.assert_close(cubes[:, 2], torch.full((2,), h), atol=1e-4, rtol=0)
        # no interpenetration: footprints apart, and nothing moves when the robot holds still
        assert torch.linalg.norm(cubes[0, :2] - cubes[1, :2]) >= cfg.min_separation
        for _ in range(5):
            env.step(HOLD)
        moved = torch.stack([c.pose.p[0] for c in u.cubes]) - cubes
        assert moved.abs().max() < 1e-3, f"seed {seed}: cubes pushed apart by {moved}"
        state = {str(a) for a in u.symbolic_state(0)}
        blocking = "On(cube2, target)" in state
        assert state == (BLOCKING if blocking else NON_BLOCKING), f"seed {seed}: {sorted(state)}"
        plan = [str(op) for op in u.oracle_plan(0)]
        if blocking:
            assert plan[:2] == ["Pick(cube2, target)", "Place(cube2, table)"]
            assert len(plan) == 6
        else:
            assert len(plan) == 4
        assert plan[-1] == "Place(cube2, cube1)"
        lengths[len(plan)] = lengths.get(len(plan), 0) + 1
    assert set(lengths) == {4, 6}, f"both cases must occur in 20 seeds, got {lengths}"


def test_blocking_fraction_is_at_least_a_quarter(env) -> None:
    u = env.unwrapped
    n, blocked = 150, 0
    for seed in range(100, 100 + n):
        env.reset(seed=seed)
        t = u.target_pos[0, :2]
        blocked += int(torch.linalg.norm(u.cubes[1].pose.p[0, :2] - t) < u.config.target_tolerance)
    assert u.config.blocking_fraction >= 0.25
    assert 0.2 <= blocked / n <= 0.4, f"{blocked}/{n} resets blocked"


def test_forced_cases_plan_as_expected(env) -> None:
    u = env.unwrapped
    env.reset(seed=5, options={"blocking": True})
    assert len(u.oracle_plan(0)) == 6
    env.reset(seed=5, options={"blocking": False})
    assert len(u.oracle_plan(0)) == 4


@pytest.mark.parametrize("blocking", [False, True])
def test_scripted_plan_reaches_training_goal(env, blocking: bool) -> None:
    u = env.unwrapped
    env.reset(seed=0, options={"blocking": blocking})
    result = run_oracle_plan(env)
    assert len(result.outcomes) == (6 if blocking else 4)
    assert bool(result.success.all())
    assert result.task_progress.item() == 1.0
    progress = torch.cat([o.progress[:, 0] for o in result.outcomes])
    assert torch.all(progress[1:] >= progress[:-1] - 0.34 / len(result.outcomes))
    assert {"On(cube1, target)", "On(cube2, cube1)"} <= {str(a) for a in u.symbolic_state(0)}


def test_swapped_goal_is_solvable() -> None:
    e = gym.make("StackAtTarget-v0", obs_mode="state", render_backend="none", goal="test_swapped")
    try:
        e.reset(seed=1, options={"blocking": False})
        result = run_oracle_plan(e)
        assert bool(result.success.all()) and result.task_progress.item() == 1.0
    finally:
        e.close()


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(20))
def test_scripted_plan_every_seed(env, seed: int) -> None:
    env.reset(seed=seed)
    result = run_oracle_plan(env)
    assert bool(result.success.all()) and result.task_progress.item() == 1.0


def test_place_release_term_follows_the_gripper_command(env) -> None:
    """Fingers squeezing a cube stall on it, so the measured opening is the same for every
    command from closed to just short of letting go; Place's release term reads the command,
    so it rises along that whole range (an exploring policy learns that opening pays)."""
    from league_ms.league.skills import ScriptedSkill

    u = env.unwrapped
    env.reset(seed=0, options={"blocking": False})
    pick = next(op for op in u.ground_operators if str(op) == "Pick(cube1, table)")
    place = next(op for op in u.ground_operators if str(op) == "Place(cube1, table)")
    ids = torch.tensor([u.ground_operator_index[pick]])
    mask = torch.ones(1, dtype=torch.bool)
    skill = ScriptedSkill("Pick")
    skill.reset(u, mask)
    for _ in range(120):  # until the fingers close on the cube, before it is lifted
        env.step(skill.act(u, ids, mask))
        if "Holding(cube1)" in {str(a) for a in u.symbolic_state(0)}:
            break
    for _ in range(5):  # settle the grasp with the fingers squeezing
        env.step(torch.tensor([[0.0, 0.0, 0.0, 0.0, -1.0]]))
    place_id = torch.tensor([u.ground_operator_index[place]])
    rewards, openings, commands = [], [], []
    for grip in (-1.0, -0.6, -0.2, 0.1):
        env.step(torch.tensor([[0.0, 0.0, 0.0, 0.0, grip]]))
        s = u.step_state()
        assert "On(cube1, table)" in {str(a) for a in u.symbolic_state(0)}
        assert bool(s.grasped[0].any()), f"grip {grip} already let go"
        rewards.append(float(u.operator_reward(place_id)[0]))
        openings.append(float(s.gripper_opening[0]))
        commands.append(float(s.gripper_command[0]))
    assert max(openings) - min(openings) < 0.05, f"fingers moved: {openings}"
    assert commands == pytest.approx([0.0, 0.2, 0.4, 0.55], abs=1e-4)
    assert all(b > a + 0.04 for a, b in itertools.pairwise(rewards)), rewards
