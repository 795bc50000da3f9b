from __future__ import annotations

import torch

from league_ms.learning.evaluate import evaluate_policy
from league_ms.learning.toy_envs import PointReach, PointReachConfig
from league_ms.learning.vec_env import BatchedEnv, StatefulEnv


def test_point_reach_follows_the_batched_env_contract() -> None:
    env = PointReach(PointReachConfig(num_envs=6, horizon=4), seed=1)
    assert isinstance(env, BatchedEnv) and isinstance(env, StatefulEnv)
    obs = env.reset(seed=1)
    assert obs.shape == (6, 4) and env.action_low.tolist() == [-1.0, -1.0]
    g = torch.Generator().manual_seed(0)
    for t in range(1, 5):
        action = torch.rand(6, 2, generator=g) * 4 - 2  # out-of-range actions are clipped
        pos_before = env.pos.clone()
        obs, reward, term, trunc, info = env.step(action)
        assert reward.shape == (6,) and ((reward >= 0) & (reward <= 1)).all()
        moved = info["final_obs"][:, :2] - pos_before
        assert moved.abs().max() <= 0.1 + 1e-6
        if t < 4:
            assert not (term | trunc).any() and torch.equal(obs, info["final_obs"])
    assert trunc.all() and not term.any()
    assert not torch.equal(obs, info["final_obs"])  # auto-reset: obs is the new episode's
    assert (env.t == 0).all()


def test_success_terminates_when_asked_and_reward_peaks_at_the_goal() -> None:
    env = PointReach(PointReachConfig(num_envs=3, terminate_on_success=True), seed=2)
    env.reset(seed=2)
    env.pos = env.goal.clone()
    env.pos[0] += 0.5
    _, reward, term, _, info = env.step(torch.zeros(3, 2))
    assert term.tolist() == [False, True, True] and info["success"].tolist() == [False, True, True]
    assert reward[1] == 1.0 and reward[0] < 0.1


def test_greedy_controller_solves_it_and_random_does_not() -> None:
    env = PointReach(PointReachConfig(num_envs=20, horizon=30), seed=3)
    greedy = evaluate_policy(env, lambda o: env.greedy_action(), 40, seed=3)
    assert greedy.success_rate == 1.0
    g = torch.Generator().manual_seed(0)
    rand = evaluate_policy(env, lambda o: torch.rand(20, 2, generator=g) * 2 - 1, 40, seed=3)
    assert rand.success_rate < 0.2 and rand.return_mean < greedy.return_mean


def test_state_dict_restores_the_exact_future() -> None:
    env = PointReach(PointReachConfig(num_envs=4, horizon=5, inertia=True), seed=4)
    assert env.obs_dim == 6
    env.reset(seed=4)
    env.step(torch.ones(4, 2))
    state = env.state_dict()
    a = [env.step(torch.full((4, 2), 0.3)).obs for _ in range(8)]
    env.load_state_dict(state)
    b = [env.step(torch.full((4, 2), 0.3)).obs for _ in range(8)]
    assert all(torch.equal(x, y) for x, y in zip(a, b, strict=True))
