"""GPU (physx_cuda) checks: batched envs build, step, reset partially, save/restore and solve.

Skipped without CUDA (tests/conftest.py); run with `pytest -m gpu`.
"""

from __future__ import annotations

import gymnasium as gym
import pytest
import torch

import tasks  # noqa: F401  (registers the envs)
from league_ms.envs.scripted import execute_plan
from league_ms.symbolic.parse import parse_per_atom

pytestmark = pytest.mark.gpu
NUM_ENVS = 4


def _make(env_id: str, **kwargs) -> gym.Env:
    return gym.make(
        env_id,
        num_envs=NUM_ENVS,
        sim_backend="physx_cuda",
        render_backend="none",
        obs_mode="state",
        **kwargs,
    )


@pytest.mark.parametrize("env_id", ["StackAtTarget-v0", "PegInHole-v0"])
def test_batched_envs_step_and_parse(env_id: str) -> None:
    env = _make(env_id)
    try:
        u = env.unwrapped
        obs, info = env.reset(seed=0)
        assert u.device.type == "cuda" and obs.shape[0] == NUM_ENVS
        assert info["atoms"].shape == (NUM_ENVS, len(u.atom_index))
        assert env.action_space.shape == (NUM_ENVS, 5)
        for _ in range(10):
            obs, reward, _, _, info = env.step(env.action_space.sample())
        assert reward.shape == (NUM_ENVS,) and torch.all((reward >= 0) & (reward <= 1))
        atoms, _ = parse_per_atom(u, u.objects, u.predicates, u.atom_index)
        assert torch.equal(info["atoms"], atoms)
        # per-env determinism: env i's layout depends only on its seed, not on its batch
        env.reset(seed=[10, 11, 12, 13])
        poses = u.step_state().pose.clone()
        env.reset(seed=[12, 13, 10, 11])
        torch.testing.assert_close(u.step_state().pose[[2, 3, 0, 1]], poses, atol=1e-5, rtol=0)
        # partial reset leaves the other envs alone
        for _ in range(3):
            env.step(env.action_space.sample())
        keep = u.step_state().pose[[0, 2]].clone()
        env.reset(options={"env_idx": torch.tensor([1, 3], device=u.device)})
        torch.testing.assert_close(u.step_state().pose[[0, 2]], keep)
        # save/restore a subset of envs
        state = u.get_state_dict(env_idx=torch.tensor([1, 3], device=u.device))
        before = u.get_obs()[[1, 3]].clone()
        for _ in range(3):
            env.step(env.action_space.sample())
        u.set_state_dict(state, env_idx=torch.tensor([1, 3], device=u.device))
        torch.testing.assert_close(u.get_obs()[[1, 3]], before, atol=1e-4, rtol=0)
    finally:
        env.close()


def test_batched_scripted_plan_peg_in_hole() -> None:
    env = _make("PegInHole-v0")
    try:
        env.reset(seed=0)
        u = env.unwrapped
        plan = u.oracle_plan(0)
        assert all(u.oracle_plan(i) == plan for i in range(NUM_ENVS))
        result = execute_plan(env, plan, horizon=150)
        assert result.all_effects_held, [
            (str(o.operator), o.effects_held.tolist()) for o in result.outcomes
        ]
        assert bool(result.success.all())
        assert torch.all(result.task_progress == 1.0)
    finally:
        env.close()


def test_batched_scripted_plan_stack_at_target() -> None:
    env = _make("StackAtTarget-v0")
    try:
        env.reset(seed=0, options={"blocking": True})
        u = env.unwrapped
        plan = u.oracle_plan(0)
        assert len(plan) == 6
        result = execute_plan(env, plan, horizon=150)
        assert result.all_effects_held, [
            (str(o.operator), o.effects_held.tolist()) for o in result.outcomes
        ]
        assert bool(result.success.all())
    finally:
        env.close()
