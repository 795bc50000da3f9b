from __future__ import annotations

from pathlib import Path

import pytest
import torch

from league_ms.learning.checkpoint import load_checkpoint, save_checkpoint
from league_ms.learning.evaluate import evaluate_policy
from league_ms.learning.ppo import PPO, PPOConfig, compute_gae, train_ppo
from league_ms.learning.toy_envs import PointReach, PointReachConfig

# Small, fast setting: 64 toy envs x 30-step rollouts; solves PointReach-2D in ~200k steps.
FAST = PPOConfig(
    hidden=(64, 64), num_steps=30, num_minibatches=4, update_epochs=4, gamma=0.9, lr=1e-3
)


def _env(num_envs: int = 64, seed: int = 0) -> PointReach:
    return PointReach(PointReachConfig(num_envs=num_envs, horizon=30), seed=seed)


def _gae_reference(rew, val, next_val, term, done, gamma, lam):
    """Textbook per-env, per-step GAE in plain Python."""
    T, N = rew.shape
    adv = torch.zeros(T, N)
    for n in range(N):
        running = 0.0
        for t in reversed(range(T)):
            delta = rew[t, n] + gamma * (0.0 if term[t, n] else next_val[t, n]) - val[t, n]
            running = delta + (0.0 if done[t, n] else gamma * lam * running)
            adv[t, n] = running
    return adv


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gae_matches_a_textbook_loop_with_terminations_and_truncations(seed: int) -> None:
    g = torch.Generator().manual_seed(seed)
    T, N = 12, 5
    rew, val, nv = (torch.rand(T, N, generator=g) for _ in range(3))
    term = torch.rand(T, N, generator=g) < 0.15
    trunc = (torch.rand(T, N, generator=g) < 0.15) & ~term
    done = term | trunc
    adv, ret = compute_gae(rew, val, nv, term, done, 0.9, 0.8)
    ref = _gae_reference(rew, val, nv, term, done, 0.9, 0.8)
    torch.testing.assert_close(adv, ref)
    torch.testing.assert_close(ret, ref + val)


def test_truncation_bootstraps_and_termination_does_not() -> None:
    rew = torch.tensor([[1.0, 1.0]])
    val = torch.zeros(1, 2)
    nv = torch.tensor([[10.0, 10.0]])
    term = torch.tensor([[True, False]])
    done = torch.tensor([[True, True]])  # env 0 terminated, env 1 truncated
    adv, _ = compute_gae(rew, val, nv, term, done, 0.5, 0.9)
    assert adv.tolist() == [[1.0, 6.0]]


def test_ppo_solves_point_reach_within_budget() -> None:
    env = _env()
    agent = PPO(env.obs_dim, env.act_dim, FAST)
    result = train_ppo(env, FAST, total_steps=64 * 30 * 120, agent=agent, progress=False)
    assert len(result.curve) == 120 and result.final.env_steps == 230_400
    evaluation = evaluate_policy(
        _env(num_envs=50, seed=321), lambda o: agent.act(o, deterministic=True), 100, seed=3
    )
    assert evaluation.success_rate >= 0.9, (evaluation, result.curve[-5:])
    assert result.final.return_mean > result.curve[0].return_mean + 5


def test_normalised_obs_and_clipped_values_train_and_persist(tmp_path: Path) -> None:
    cfg = PPOConfig(**{**FAST.__dict__, "normalize_obs": True, "clip_vloss": True})
    agent = PPO(4, 2, cfg)
    train_ppo(_env(16), cfg, 16 * 30 * 3, agent=agent, progress=False)
    assert agent.obs_rms.count > 16 * 30 * 3 - 1
    assert not torch.allclose(agent.obs_rms.var, torch.ones(4))
    save_checkpoint(tmp_path / "ppo.ckpt", {"agent": agent.state_dict()}, "ppo")
    clone = PPO(4, 2, cfg)
    clone.load_state_dict(load_checkpoint(tmp_path / "ppo.ckpt", kind="ppo")["agent"])
    torch.testing.assert_close(clone.obs_rms.mean, agent.obs_rms.mean)
    obs = torch.rand(5, 4)
    assert torch.equal(clone.act(obs, deterministic=True), agent.act(obs, deterministic=True))


def test_checkpoint_round_trip_restores_actions(tmp_path: Path) -> None:
    agent = PPO(4, 2, FAST)
    train_ppo(_env(8), FAST, 8 * 30 * 2, agent=agent, progress=False)
    save_checkpoint(tmp_path / "ppo.ckpt", {"agent": agent.state_dict()}, "ppo")
    clone = PPO(4, 2, PPOConfig(**{**FAST.__dict__, "seed": 7}))
    clone.load_state_dict(load_checkpoint(tmp_path / "ppo.ckpt", kind="ppo")["agent"])
    obs = torch.rand(6, 4) * 2 - 1
    assert torch.equal(agent.act(obs, deterministic=True), clone.act(obs, deterministic=True))
    assert torch.equal(agent.act(obs), clone.act(obs))
    assert agent.num_updates == clone.num_updates > 0


def test_training_resumed_from_a_saved_agent_matches_an_uninterrupted_run(tmp_path: Path) -> None:
    steps = 8 * 30 * 2
    whole = PPO(4, 2, FAST)
    for _ in range(2):
        train_ppo(_env(8), FAST, steps, agent=whole, progress=False)
    first = PPO(4, 2, FAST)
    train_ppo(_env(8), FAST, steps, agent=first, progress=False)
    save_checkpoint(tmp_path / "ppo.ckpt", {"agent": first.state_dict()}, "round")
    resumed = PPO(4, 2, FAST)
    resumed.load_state_dict(load_checkpoint(tmp_path / "ppo.ckpt", kind="round")["agent"])
    train_ppo(_env(8), FAST, steps, agent=resumed, progress=False)
    assert (resumed.env_steps, resumed.num_updates) == (whole.env_steps, whole.num_updates)
    for a, b in zip(whole.nets.parameters(), resumed.nets.parameters(), strict=True):
        assert torch.equal(a, b)
    obs = torch.rand(3, 4)
    assert torch.equal(whole.act(obs), resumed.act(obs))
