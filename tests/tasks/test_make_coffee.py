"""MakeCoffee: resets over 20 seeds, the plan, the scripted goal, joints and save/restore."""

from __future__ import annotations

import gymnasium as gym
import pytest
import torch

import tasks  # noqa: F401  (registers the envs)
from league_ms.envs.scripted import execute_plan
from league_ms.symbolic.structs import GroundOperator
from tests.tasks.helpers import assert_rises_to_one

INITIAL = {"HandEmpty()", "AllClosed()", "Closed(cabinet)", "Resting(pod)", "LidOpen(machine)"}
HOLD = torch.tensor([[0.0, 0.0, 0.0, 0.0, 1.0]])


@pytest.fixture(scope="module")
def env():
    e = gym.make("MakeCoffee-v0", obs_mode="state", render_backend="none")
    yield e
    e.close()


def ground(u, text: str) -> GroundOperator:
    return next(op for op in u.ground_operators if str(op) == text)


def test_resets_over_20_seeds(env) -> None:
    u = env.unwrapped
    cfg = u.config
    for seed in range(20):
        env.reset(seed=seed)
        assert {str(a) for a in u.symbolic_state(0)} == INITIAL, f"seed {seed}"
        s = u.step_state()
        # the pod lies in the closed tray, inside the carcass, upright on the tray floor
        local = s.extra["in_cab"][0, 0, 0]
        assert bool(local), f"seed {seed}: pod not inside the drawer"
        assert s.extra["clearance"][0, 0].abs().item() < 1e-3
        assert u.machine.lid_angle[0].item() == pytest.approx(cfg.machine.lid_max_angle, abs=1e-3)
        pod = u.graspables[0].pose.raw_pose.clone()
        for _ in range(5):
            env.step(HOLD)
        assert (u.graspables[0].pose.raw_pose - pod).abs().max() < 2e-3, f"seed {seed}"
        # the open lid rests against its stop: gravity holds it past vertical
        assert u.machine.lid_angle[0].item() > cfg.lid_open_angle


def test_plan_opens_the_drawer_first_and_inserts_before_closing_the_lid(env) -> None:
    u = env.unwrapped
    for seed in range(3):
        env.reset(seed=seed)
        plan = [str(op) for op in u.oracle_plan(0)]
        assert len(plan) == 5, plan
        assert plan[:3] == ["Pull(cabinet)", "Pick(pod)", "InsertHolder(pod, machine)"], plan
        assert set(plan[3:]) == {"Push(cabinet)", "CloseLid(machine)"}, plan


def test_pick_needs_the_drawer_open_and_insert_needs_the_lid_open(env) -> None:
    u = env.unwrapped
    env.reset(seed=0)
    state = u.symbolic_state(0)
    assert not ground(u, "Pick(pod)").applicable(state)
    opened = ground(u, "Pull(cabinet)").apply(state)
    held = ground(u, "Pick(pod)").apply(opened)
    assert ground(u, "InsertHolder(pod, machine)").applicable(held)
    lid_closed = ground(u, "CloseLid(machine)").apply(opened)
    assert not ground(u, "InsertHolder(pod, machine)").applicable(
        ground(u, "Pick(pod)").apply(lid_closed)
    )


def test_scripted_plan_reaches_the_goal_and_each_step_matches_the_model(env) -> None:
    u = env.unwrapped
    env.reset(seed=0)
    outcomes = []
    for op in u.oracle_plan(0):
        before = u.symbolic_state(0)
        assert op.applicable(before)
        outcome = execute_plan(env, [op], horizon=250).outcomes[0]
        assert bool(outcome.effects_held.all()), f"{op}: effects not reached"
        assert_rises_to_one(outcome.rewards[:, 0], str(op))
        after = u.symbolic_state(0)
        assert after == op.apply(before), f"{op}: {sorted(map(str, after ^ op.apply(before)))}"
        outcomes.append(outcome)
    info = u.evaluate()
    assert bool(info["success"].all()) and info["task_progress"].item() == 1.0
    progress = torch.cat([o.progress[:, 0] for o in outcomes])
    assert torch.all(progress[1:] >= progress[:-1] - 0.34 / 5), "task progress fell back"
    assert u.machine.lid_angle[0].item() < u.config.lid_closed_angle
    assert u.extensions()[0, 0].item() < u.config.closed_extension


def test_rewards_stay_in_unit_interval_and_are_one_exactly_at_the_effects(env) -> None:
    u = env.unwrapped
    env.reset(seed=2)
    gen = torch.Generator().manual_seed(1)
    for _ in range(25):
        env.step(torch.rand((1, 5), generator=gen) * 2 - 1)
        atoms = u.current_atoms()
        for i in range(len(u.ground_operators)):
            r = u.operator_reward(torch.tensor([i]), atoms=atoms)
            assert 0.0 <= r.item() <= 1.0
            assert (r.item() == 1.0) == bool(u.effects_hold(torch.tensor([i]), atoms))


def test_save_restore_carries_the_lid_and_drawer_joints(env) -> None:
    u = env.unwrapped
    env.reset(seed=5)
    state = u.get_state_dict()
    feats = {k: v.clone() for k, v in u.object_features().items()}
    # change both joints: the drawer part way out, the lid at 1.2 rad (neither open nor closed)
    moved = u.get_state_dict()
    moved["articulations"]["cabinet"][0, -2] = 0.07  # [root pose 7, root vel 6, qpos, qvel]
    moved["articulations"]["machine"][0, -2] = 1.2
    u.set_state_dict(moved)
    for _ in range(5):
        env.step(HOLD)
    assert u.extensions()[0, 0].item() == pytest.approx(0.07, abs=5e-3)
    x = u.object_features()["machine"]
    assert x[0, 9].item() == pytest.approx(1.2, abs=0.05)  # lid angle after the holder block
    atoms = {str(a) for a in u.symbolic_state(0)}
    assert not {"LidOpen(machine)", "LidClosed(machine)", "Closed(cabinet)"} & atoms, atoms
    u.set_state_dict(state)
    for name, x in u.object_features().items():
        torch.testing.assert_close(x, feats[name], atol=1e-4, rtol=0)
    assert {str(a) for a in u.symbolic_state(0)} == INITIAL


def test_same_seed_same_episode(env) -> None:
    u = env.unwrapped
    runs = []
    for _ in range(2):
        env.reset(seed=8)
        pull = u.waypoint_controllers()["Pull"]
        args = u.op_tables.args[u.ground_operator_ids(ground(u, "Pull(cabinet)"))]
        for _ in range(30):
            env.step(pull.act(args))
        runs.append(torch.cat(list(u.object_features().values()), -1))
    torch.testing.assert_close(runs[0], runs[1], atol=0, rtol=0)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(1, 20))
def test_scripted_plan_every_seed(env, seed: int) -> None:
    env.reset(seed=seed)
    result = execute_plan(env, env.unwrapped.oracle_plan(0), horizon=250)
    assert result.all_effects_held, [(str(o.operator), o.steps) for o in result.outcomes]
    assert bool(result.success.all()) and result.task_progress.item() == 1.0


@pytest.mark.gpu
def test_batched_gpu_envs_make_coffee() -> None:
    e = gym.make(
        "MakeCoffee-v0",
        num_envs=4,
        sim_backend="physx_cuda",
        render_backend="none",
        obs_mode="state",
    )
    try:
        u = e.unwrapped
        _, info = e.reset(seed=[0, 1, 2, 3])
        assert info["atoms"].shape == (4, len(u.atom_index))
        for i in range(4):
            assert {str(a) for a in u.symbolic_state(i)} == INITIAL
        plan = u.oracle_plan(0)
        result = execute_plan(e, plan, horizon=250)
        assert result.all_effects_held, [
            (str(o.operator), o.effects_held.tolist()) for o in result.outcomes
        ]
        assert bool(result.success.all()) and torch.all(result.task_progress == 1.0)
        assert torch.all(u.machine.lid_angle < u.config.lid_closed_angle)
    finally:
        e.close()
