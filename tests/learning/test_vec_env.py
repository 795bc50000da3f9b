from __future__ import annotations

import functools

import gymnasium as gym
import numpy as np
import pytest
import torch

from league_ms.learning.sac import SAC, SACConfig, train_sac
from league_ms.learning.toy_envs import PointReachConfig, PointReachGym
from league_ms.learning.vec_env import (
    BatchedEnv,
    GymVectorAdapter,
    ManiSkillVectorAdapter,
    VecEnvError,
    make_gym_vector_env,
)

CFG = PointReachConfig(horizon=3)


def _thunks(n: int, cfg: PointReachConfig = CFG):
    return [functools.partial(PointReachGym, cfg) for _ in range(n)]


@pytest.mark.parametrize("asynchronous", [False, True])
def test_gym_vector_adapter_gives_torch_batches_with_final_obs(asynchronous: bool) -> None:
    env = make_gym_vector_env(_thunks(2), asynchronous=asynchronous)
    try:
        assert isinstance(env, BatchedEnv)
        assert (env.num_envs, env.obs_dim, env.act_dim) == (2, 4, 2)
        obs = env.reset(seed=5)
        assert obs.dtype == torch.float32 and obs.shape == (2, 4)
        goal = obs[:, 2:].clone()
        for _ in range(3):
            obs, rew, term, trunc, info = env.step(torch.ones(2, 2))
            assert rew.shape == (2,) and info["success"].dtype == torch.bool
            assert info["final_obs"].shape == (2, 4)
        assert trunc.all() and not term.any()
        # final_obs is the last state of the finished episode: same goal, moved position
        assert torch.equal(info["final_obs"][:, 2:], goal)
        assert not torch.equal(obs[:, 2:], goal)  # obs already belongs to the next episode
    finally:
        env.close()


def test_gym_adapter_reports_success_of_the_finished_episode() -> None:
    env = make_gym_vector_env(_thunks(2), asynchronous=False)
    env.reset(seed=1)
    first = env.env.envs[0].unwrapped.inner
    first.pos = first.goal.clone()  # env 0 sits on its goal; zero actions keep it there
    for _ in range(3):
        _, _, _, trunc, info = env.step(torch.zeros(2, 2))
    assert trunc.all()
    assert info["success"].tolist() == [True, False]


def test_gym_adapter_refuses_next_step_autoreset() -> None:
    vec = gym.vector.SyncVectorEnv(_thunks(1))
    with pytest.raises(VecEnvError, match=r"autoreset_mode=.*SAME_STEP"):
        GymVectorAdapter(vec)
    vec.close()


def test_sac_trains_through_async_cpu_workers() -> None:
    env = make_gym_vector_env(_thunks(2, PointReachConfig(horizon=20)))
    try:
        cfg = SACConfig(hidden=(32,), learning_starts=40, buffer_size=1_000)
        agent = SAC(env.obs_dim, env.act_dim, cfg)
        result = train_sac(env, cfg, 120, agent=agent, progress=False, log_every=40)
        assert agent.env_steps == 120 and agent.num_updates == 82
        assert result.final.episodes == 6 and 0.0 <= result.final.return_mean <= 20.0
    finally:
        env.close()


def test_maniskill_adapter_on_a_cpu_env() -> None:
    mani_skill = pytest.importorskip("mani_skill.envs")
    from mani_skill.vector.wrappers.gymnasium import ManiSkillVectorEnv

    assert mani_skill is not None
    raw = gym.make(
        "PickCube-v1",
        num_envs=1,
        obs_mode="state",
        render_backend="none",
        max_episode_steps=3,
        control_mode="pd_ee_delta_pos",
    )
    env = ManiSkillVectorAdapter(ManiSkillVectorEnv(raw, auto_reset=True))
    try:
        assert isinstance(env, BatchedEnv) and (env.obs_dim, env.act_dim) == (42, 4)
        obs = env.reset(seed=0)
        assert obs.shape == (1, 42) and obs.device == env.device
        for _ in range(3):
            before = obs
            obs, rew, term, trunc, info = env.step(torch.full((1, 4), 0.5))
            assert rew.shape == (1,) and term.dtype == torch.bool and info["success"].shape == (1,)
        assert trunc.tolist() == [True]
        assert not torch.equal(info["final_obs"], obs)  # the reset observation differs
        assert not torch.equal(info["final_obs"], before)  # ... and the robot moved
        assert np.isfinite(info["final_obs"].numpy()).all()
    finally:
        env.close()
