"""The same learners on CUDA: toy envs on the GPU and a ManiSkill GPU vector env."""

from __future__ import annotations

import pytest
import torch

from league_ms.learning.evaluate import evaluate_policy
from league_ms.learning.ppo import PPO, train_ppo
from league_ms.learning.replay_buffer import ReplayBuffer
from league_ms.learning.sac import SAC, SACConfig, train_sac
from league_ms.learning.toy_envs import PointReach, PointReachConfig
from tests.learning.test_ppo import FAST as PPO_FAST
from tests.learning.test_sac import FAST as SAC_FAST

pytestmark = pytest.mark.gpu


def _env(num_envs: int, seed: int = 0) -> PointReach:
    return PointReach(PointReachConfig(num_envs=num_envs, horizon=30, device="cuda"), seed=seed)


def test_sac_solves_point_reach_on_cuda() -> None:
    env = _env(16)
    agent = SAC(env.obs_dim, env.act_dim, SAC_FAST, device="cuda")
    train_sac(env, SAC_FAST, 16_000, agent=agent, progress=False)
    assert agent.actor.trunk[0].weight.is_cuda
    result = evaluate_policy(_env(50, 123), lambda o: agent.act(o, deterministic=True), 100, 7)
    assert result.success_rate >= 0.85, result


def test_ppo_solves_point_reach_on_cuda() -> None:
    env = _env(64)
    agent = PPO(env.obs_dim, env.act_dim, PPO_FAST, device="cuda")
    train_ppo(env, PPO_FAST, 64 * 30 * 120, agent=agent, progress=False)
    result = evaluate_policy(_env(50, 321), lambda o: agent.act(o, deterministic=True), 100, 3)
    assert result.success_rate >= 0.9, result


def test_cpu_buffer_feeds_a_cuda_learner() -> None:
    env = _env(8)
    cfg = SACConfig(**{**SAC_FAST.__dict__, "learning_starts": 200})
    buf = ReplayBuffer(10_000, env.obs_dim, env.act_dim, device="cpu")
    agent = SAC(env.obs_dim, env.act_dim, cfg, device="cuda")
    train_sac(env, cfg, 400, agent=agent, buffer=buf, progress=False)
    assert len(buf) == 400 and not buf.obs.is_cuda and agent.num_updates > 0


def test_sac_on_a_maniskill_gpu_vector_env() -> None:
    pytest.importorskip("mani_skill.envs")
    from league_ms.learning.vec_env import make_maniskill_vector_env

    env = make_maniskill_vector_env(
        "PickCube-v1",
        16,
        sim_backend="physx_cuda",
        render_backend="none",
        control_mode="pd_ee_delta_pos",
        max_episode_steps=20,
    )
    try:
        assert env.device.type == "cuda" and env.obs_dim == 42
        cfg = SACConfig(hidden=(64, 64), learning_starts=160, buffer_size=10_000)
        agent = SAC(env.obs_dim, env.act_dim, cfg, device=env.device)
        result = train_sac(env, cfg, 640, agent=agent, progress=False, log_every=320)
        assert agent.env_steps == 640 and result.final.episodes >= 16
        assert torch.isfinite(agent.act(torch.zeros(2, 42, device="cuda"))).all()
    finally:
        env.close()
