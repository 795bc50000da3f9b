from __future__ import annotations

from pathlib import Path

import pytest
import torch

from league_ms.learning.checkpoint import load_checkpoint, save_checkpoint
from league_ms.learning.evaluate import evaluate_policy
from league_ms.learning.replay_buffer import ReplayBuffer
from league_ms.learning.sac import SAC, SACConfig, train_sac
from league_ms.learning.toy_envs import PointReach, PointReachConfig
from league_ms.learning.training import TrainingError

# Small, fast setting: solves PointReach-2D in ~3k updates (a few seconds on one core).
FAST = SACConfig(
    hidden=(64, 64),
    gamma=0.8,
    actor_lr=1e-3,
    critic_lr=1e-3,
    alpha_lr=1e-3,
    init_alpha=0.05,
    learning_starts=1_000,
    updates_per_step=0.25,
    buffer_size=50_000,
)


def _env(num_envs: int = 16, seed: int = 0) -> PointReach:
    return PointReach(PointReachConfig(num_envs=num_envs, horizon=30), seed=seed)


def _fill(buf: ReplayBuffer, n: int = 512, seed: int = 0) -> None:
    g = torch.Generator().manual_seed(seed)
    buf.add(
        torch.randn(n, buf.obs_dim, generator=g),
        torch.rand(n, buf.act_dim, generator=g) * 2 - 1,
        torch.rand(n, generator=g),
        torch.randn(n, buf.obs_dim, generator=g),
        (torch.rand(n, generator=g) < 0.1).float(),
    )


def test_sac_solves_point_reach_within_budget() -> None:
    """Fixed budget: 16k env steps, 3752 gradient updates; judged by deterministic rollouts."""
    env = _env()
    agent = SAC(env.obs_dim, env.act_dim, FAST)
    result = train_sac(env, FAST, total_steps=16_000, agent=agent, progress=False, log_every=4_000)
    # updates begin with the vector step that reaches learning_starts (63 * 16 = 1008 steps)
    assert result.final.updates == agent.num_updates == 0.25 * (16_000 - 1_008 + 16)
    assert [p.env_steps for p in result.curve] == [4_000, 8_000, 12_000, 16_000]
    evaluation = evaluate_policy(
        _env(num_envs=50, seed=123), lambda o: agent.act(o, deterministic=True), 100, seed=7
    )
    assert evaluation.episodes == 100
    assert evaluation.success_rate >= 0.85, (evaluation, result.curve)  # seeds 0-4: 0.93-0.98
    assert result.final.success_rate >= 0.6  # stochastic training episodes, last interval


def test_warm_started_learner_waits_for_learning_starts_transitions() -> None:
    """A loaded learner (env_steps past learning_starts) with a fresh buffer acts by its policy
    but makes no update until the buffer holds learning_starts transitions."""
    env = _env(num_envs=16)
    agent = SAC(env.obs_dim, env.act_dim, FAST)
    train_sac(env, FAST, total_steps=1_600, agent=agent, progress=False)
    updates = agent.num_updates
    assert updates > 0
    calls: list[str] = []
    agent.random_action = lambda n: calls.append("random") or torch.zeros(n, env.act_dim)
    buf = ReplayBuffer(50_000, env.obs_dim, env.act_dim)
    train_sac(env, FAST, total_steps=992, agent=agent, buffer=buf, progress=False)
    assert len(buf) == 992 and agent.num_updates == updates  # 992 < 1000: no update yet
    assert calls == []  # warm start: the policy acts, not uniform noise
    train_sac(env, FAST, total_steps=16, agent=agent, buffer=buf, progress=False)
    assert agent.num_updates == updates + 0.25 * 16  # the step reaching 1008 rows updates


def test_update_moves_targets_by_polyak_and_learns_temperature() -> None:
    agent = SAC(4, 2, SACConfig(hidden=(32, 32), tau=0.1))
    buf = ReplayBuffer(1000, 4, 2)
    _fill(buf)
    online_before = [p.detach().clone() for p in agent.critic.parameters()]
    target_before = [p.detach().clone() for p in agent.critic_target.parameters()]
    alpha_before = float(agent.alpha)
    metrics = agent.update(buf.sample(64))
    assert set(metrics) >= {"critic_loss", "actor_loss", "alpha_loss", "alpha", "entropy"}
    for t0, o1, t1 in zip(
        target_before, agent.critic.parameters(), agent.critic_target.parameters(), strict=True
    ):
        torch.testing.assert_close(t1, 0.9 * t0 + 0.1 * o1.detach())
    assert any(
        not torch.equal(a, b) for a, b in zip(online_before, agent.critic.parameters(), strict=True)
    )
    assert float(agent.alpha) != alpha_before
    assert agent.num_updates == 1


def test_actor_loss_does_not_write_critic_gradients() -> None:
    """The fused update must give the critic exactly the gradient of its own TD loss."""
    cfg = SACConfig(hidden=(32,), autotune=False)
    agent = SAC(4, 2, cfg)
    buf = ReplayBuffer(1000, 4, 2)
    _fill(buf)
    batch = buf.sample(64)
    gen_state = agent.generator.get_state()
    with torch.no_grad():
        na, nlogp, _ = agent.actor.sample(batch.next_obs, agent.generator)
        nq = agent.critic_target(batch.next_obs, na).min(0).values - agent.alpha * nlogp
        target = batch.reward + cfg.gamma * (1 - batch.terminated) * nq
    q = agent.critic(batch.obs, batch.action)
    expected = torch.autograd.grad(
        0.5 * (q - target).square().mean(1).sum(), list(agent.critic.parameters())
    )
    agent.generator.set_state(gen_state)
    grads: list[torch.Tensor] = []
    original_step = agent.optimizer.step

    def capture_step(*args, **kwargs):
        grads.extend(p.grad.clone() for p in agent.critic.parameters())
        return original_step(*args, **kwargs)

    agent.optimizer.step = capture_step  # type: ignore[method-assign]
    agent.update(batch)
    for g, e in zip(grads, expected, strict=True):
        torch.testing.assert_close(g, e)


def test_checkpoint_round_trip_restores_actions_and_updates(tmp_path: Path) -> None:
    env = _env(num_envs=4)
    agent = SAC(env.obs_dim, env.act_dim, FAST)
    buf = ReplayBuffer(5_000, env.obs_dim, env.act_dim)
    cfg = SACConfig(**{**FAST.__dict__, "learning_starts": 200})
    train_sac(env, cfg, total_steps=600, agent=agent, buffer=buf, progress=False)
    save_checkpoint(
        tmp_path / "sac.ckpt", {"agent": agent.state_dict(), "buffer": buf.state_dict()}, "sac"
    )

    state = load_checkpoint(tmp_path / "sac.ckpt", kind="sac")
    clone = SAC(env.obs_dim, env.act_dim, SACConfig(**{**cfg.__dict__, "seed": 99}))
    clone.load_state_dict(state["agent"])
    buf2 = ReplayBuffer(5_000, env.obs_dim, env.act_dim)
    buf2.load_state_dict(state["buffer"])
    obs = torch.rand(8, env.obs_dim) * 2 - 1
    assert torch.equal(agent.act(obs, deterministic=True), clone.act(obs, deterministic=True))
    assert torch.equal(agent.act(obs), clone.act(obs))  # same generator state -> same noise
    assert torch.equal(agent.act(obs), clone.act(obs))
    m1, m2 = agent.update(buf.sample(64)), clone.update(buf2.sample(64))
    assert all(torch.equal(m1[k], m2[k]) for k in m1)
    for p, q in zip(agent.actor.parameters(), clone.actor.parameters(), strict=True):
        assert torch.equal(p, q)
    assert (clone.env_steps, clone.num_updates) == (agent.env_steps, agent.num_updates)


def test_a_round_resumed_from_its_checkpoint_matches_an_uninterrupted_run(tmp_path: Path) -> None:
    """The curriculum resumes between rounds: learner + buffer saved, loaded, trained on."""
    cfg = SACConfig(**{**FAST.__dict__, "learning_starts": 100, "hidden": (16,)})
    whole, whole_buf = SAC(4, 2, cfg), ReplayBuffer(cfg.buffer_size, 4, 2)
    for _ in range(2):
        train_sac(_env(4), cfg, 600, agent=whole, buffer=whole_buf, progress=False)

    first, first_buf = SAC(4, 2, cfg), ReplayBuffer(cfg.buffer_size, 4, 2)
    train_sac(_env(4), cfg, 600, agent=first, buffer=first_buf, progress=False)
    payload = {"agent": first.state_dict(), "buffer": first_buf.state_dict()}
    save_checkpoint(tmp_path / "round.ckpt", payload, "round")
    state = load_checkpoint(tmp_path / "round.ckpt", kind="round")
    resumed, resumed_buf = SAC(4, 2, cfg), ReplayBuffer(cfg.buffer_size, 4, 2)
    resumed.load_state_dict(state["agent"])
    resumed_buf.load_state_dict(state["buffer"])
    train_sac(_env(4), cfg, 600, agent=resumed, buffer=resumed_buf, progress=False)

    assert (resumed.env_steps, resumed.num_updates) == (whole.env_steps, whole.num_updates)
    for a, b in zip(whole.actor.parameters(), resumed.actor.parameters(), strict=True):
        assert torch.equal(a, b)
    assert torch.equal(whole_buf.obs, resumed_buf.obs)


def test_env_and_learner_sizes_must_agree() -> None:
    with pytest.raises(
        TrainingError, match="env has obs_dim=4, act_dim=2; learner expects obs_dim=5"
    ):
        train_sac(_env(2), FAST, 10, agent=SAC(5, 2, FAST), progress=False)


def _drift(agent: SAC, before: torch.Tensor, obs: torch.Tensor) -> float:
    return float((agent.policy_action(obs, deterministic=True) - before).norm(dim=-1).mean())


def test_an_anchored_policy_stays_near_its_anchor_where_a_free_one_drifts() -> None:
    """A loaded skill trained on new data: the critic pulls the policy to other actions (here
    every reward favours a = (0.8, -0.8)); the anchor holds it near the policy it started as."""
    import copy

    free = SAC(4, 2, SACConfig(hidden=(32, 32), actor_lr=1e-3, critic_lr=1e-3, gamma=0.5))
    anchored = copy.deepcopy(free)
    anchored.anchor_to_current(10.0)
    g = torch.Generator().manual_seed(0)
    buf = ReplayBuffer(2000, 4, 2)
    act = torch.rand(2000, 2, generator=g) * 2 - 1
    reward = 1.0 - (act - torch.tensor([0.8, -0.8])).norm(dim=-1)
    obs = torch.randn(2000, 4, generator=g)
    buf.add(obs, act, reward, torch.randn(2000, 4, generator=g), torch.ones(2000))
    probe = torch.randn(64, 4, generator=g)
    start = free.policy_action(probe, deterministic=True)
    for _ in range(400):
        batch = buf.sample(128)
        free.update(batch)
        losses = anchored.update(batch)
    assert float(losses["anchor_loss"]) > 0.0
    assert _drift(free, start, probe) > 0.3  # the critic moved the free policy
    assert _drift(anchored, start, probe) < 0.5 * _drift(free, start, probe)


def test_the_anchor_survives_a_checkpoint_and_can_be_removed(tmp_path: Path) -> None:
    agent = SAC(4, 2, SACConfig(hidden=(16,)))
    agent.anchor_to_current(2.0)
    buf = ReplayBuffer(1000, 4, 2)
    _fill(buf)
    for _ in range(20):
        agent.update(buf.sample(64))  # the actor moves away from its anchor
    save_checkpoint(tmp_path / "a.ckpt", {"agent": agent.state_dict()}, "sac")
    clone = SAC(4, 2, SACConfig(hidden=(16,), seed=7))
    clone.load_state_dict(load_checkpoint(tmp_path / "a.ckpt", kind="sac")["agent"])
    obs = torch.randn(8, 4)
    assert clone.anchor is not None and clone.anchor_weight == 2.0
    assert agent.anchor is not None
    torch.testing.assert_close(clone.anchor(obs)[0], agent.anchor(obs)[0])
    assert not torch.allclose(clone.anchor(obs)[0], clone.actor(obs)[0])  # not re-taken
    clone.anchor_to_current(0.0)
    assert clone.anchor is None and "anchor_loss" in clone.update(buf.sample(8))
    with pytest.raises(ValueError, match="anchor weight"):
        clone.anchor_to_current(-1.0)
