"""Soft Actor-Critic (Haarnoja et al. 2018), the skill learner of LEAGUE (paper Sec. III-B).

Twin critics with clipped double-Q targets, a tanh-squashed Gaussian actor, a learned entropy
temperature and Polyak-averaged target critics. Built for a 2-core CPU as much as for a GPU:

* the critics are one `QEnsemble` (stacked weights, one batched matmul per layer);
* critic, actor and temperature losses are summed and back-propagated once; the actor's
  Q-values come from the critic run on *detached* weights, so the actor's gradient does not
  leak into the critic, and the critic's targets use detached actions;
* one fused Adam steps all parameters (three param groups for the three learning rates);
* the target update is one `torch._foreach_lerp_` over the critic's tensors.

This is the "simultaneous" SAC update (the actor is improved against the critic of the same
step, before the critic's update is applied), as in several reference implementations.

`train_sac` is the training loop, read top to bottom: act -> step -> store -> update -> report.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass
from typing import Any

import torch

from league_ms.config import check_fields
from league_ms.learning.networks import QEnsemble, TanhGaussianActor
from league_ms.learning.replay_buffer import ReplayBatch, ReplayBuffer
from league_ms.learning.training import (
    EpisodeTracker,
    ProgressCallback,
    TrainingError,
    TrainProgress,
    TrainResult,
    check_env,
    progress_bar,
    progress_report,
)
from league_ms.learning.vec_env import BatchedEnv, scale_action


@dataclass
class SACConfig:
    """SAC hyper-parameters; defaults follow the robosuite/LEAGUE setting (3x256 MLPs)."""

    hidden: tuple[int, ...] = (256, 256, 256)
    """Hidden layer sizes of the actor and of each critic."""
    num_critics: int = 2
    """Size of the critic ensemble; the target is the minimum over members (clipped double Q)."""
    gamma: float = 0.99
    """Discount factor."""
    tau: float = 0.005
    """Polyak factor of the target critics: target <- target + tau * (online - target)."""
    batch_size: int = 256
    """Minibatch size of one gradient update."""
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    alpha_lr: float = 3e-4
    init_alpha: float = 1.0
    """Initial entropy temperature."""
    autotune: bool = True
    """Learn the temperature towards `target_entropy`; off keeps `init_alpha` fixed."""
    target_entropy: float | None = None
    """Entropy target; None means -act_dim (Haarnoja et al.)."""
    log_std_min: float = -5.0
    log_std_max: float = 2.0
    buffer_size: int = 1_000_000
    """Capacity of the replay buffer `train_sac` creates when none is given."""
    learning_starts: int = 5_000
    """Env steps of uniform random actions before the policy acts and updates begin; updates also
    wait until the replay buffer holds this many transitions (a warm-started learner)."""
    train_freq: int = 1
    """Vector-env steps between bursts of gradient updates."""
    updates_per_step: float = 1.0
    """Gradient updates per collected transition (update-to-data ratio), counted over all envs."""
    max_updates_per_step: int = 0
    """Cap on the gradient updates after one vector-env step (0: no cap). With many envs the
    ratio owes updates_per_step x N updates per step (512 at N = 1024), which would serialise
    the GPU; above the cap the owed updates are done as `max_updates_per_step` updates on
    proportionally larger minibatches (same samples per transition, fewer, larger steps).
    `TrainResult.utd` reports the ratio achieved, in minibatch-of-`batch_size` units."""
    seed: int = 0
    """Seeds network init, the action noise and the env reset."""

    def __post_init__(self) -> None:
        # checked where the config is built (a YAML file, --set, a manifest), before any work
        check_fields(
            self,
            positive=("num_critics", "batch_size", "actor_lr", "critic_lr", "alpha_lr"),
            non_negative=("learning_starts", "updates_per_step", "max_updates_per_step", "seed"),
            unit=("gamma",),
            open_unit=("tau",),
            finite=("target_entropy", "log_std_min", "log_std_max"),
            sizes=("hidden",),
        )
        check_fields(self, positive=("init_alpha", "buffer_size", "train_freq"))
        if not self.log_std_min < self.log_std_max:
            raise ValueError(
                f"log_std_min ({self.log_std_min}) must be below log_std_max ({self.log_std_max})"
            )
        for name in ("num_critics", "batch_size", "buffer_size", "train_freq", "learning_starts"):
            if not isinstance(getattr(self, name), int):
                raise ValueError(f"{name} must be an integer, got {getattr(self, name)!r}")


class SAC:
    """The SAC learner: networks, optimiser, temperature and its own RNG on `device`."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        cfg: SACConfig | None = None,
        device: str | torch.device = "cpu",
        action_low: torch.Tensor | None = None,
        action_high: torch.Tensor | None = None,
    ) -> None:
        self.cfg = cfg = cfg or SACConfig()
        self.obs_dim, self.act_dim = obs_dim, act_dim
        self.device = torch.device(device)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(cfg.seed)
            self.actor = TanhGaussianActor(
                obs_dim, act_dim, cfg.hidden, cfg.log_std_min, cfg.log_std_max
            ).to(self.device)
            self.critic = QEnsemble(obs_dim, act_dim, cfg.hidden, cfg.num_critics).to(self.device)
        self.critic_target = QEnsemble(obs_dim, act_dim, cfg.hidden, cfg.num_critics).to(
            self.device
        )
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.requires_grad_(False)
        self.log_alpha = torch.tensor(
            [math.log(cfg.init_alpha)], device=self.device, requires_grad=cfg.autotune
        )
        self.target_entropy = (
            float(-act_dim) if cfg.target_entropy is None else float(cfg.target_entropy)
        )
        groups: list[dict[str, Any]] = [
            {"params": list(self.critic.parameters()), "lr": cfg.critic_lr},
            {"params": list(self.actor.parameters()), "lr": cfg.actor_lr},
        ]
        if cfg.autotune:
            groups.append({"params": [self.log_alpha], "lr": cfg.alpha_lr})
        fused = self.device.type in ("cpu", "cuda")
        self.optimizer = torch.optim.Adam(groups, fused=fused)
        self._online = list(self.critic.parameters())
        self._target = list(self.critic_target.parameters())
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(cfg.seed)
        self.action_low = (
            torch.as_tensor(action_low, dtype=torch.float32, device=self.device)
            if action_low is not None
            else -torch.ones(act_dim, device=self.device)
        )
        self.action_high = (
            torch.as_tensor(action_high, dtype=torch.float32, device=self.device)
            if action_high is not None
            else torch.ones(act_dim, device=self.device)
        )
        self.env_steps = 0
        """Transitions collected for this learner, over all training calls."""
        self.num_updates = 0
        """Gradient updates done, over all training calls."""
        self.anchor: TanhGaussianActor | None = None
        """A frozen copy of the actor that the policy is held near (`anchor_to_current`)."""
        self.anchor_weight = 0.0

    def anchor_to_current(self, weight: float) -> None:
        """Hold the policy near what it does now while it keeps training (a loaded skill).

        Each update adds `weight * E_s ||tanh mu(s) - tanh mu_0(s)||^2` to the actor loss, mu_0
        the actor as it is now, s the minibatch's states. Why: a converged skill acts almost
        deterministically (temperature ~0.005), so the transitions it collects in a new setting
        cover almost no other actions, and the critic's action gradient there is extrapolation.
        Followed freely it destroys the skill within a round or two (docs/benchmarks.md,
        "Transfer without collapse"); anchored, the critic still moves the policy where it can
        show a better action. `weight` 0 removes the anchor.
        """
        if not math.isfinite(weight) or weight < 0:
            raise ValueError(f"anchor weight must be finite and >= 0, got {weight}")
        if weight == 0:
            self.anchor, self.anchor_weight = None, 0.0
            return
        self.anchor = copy.deepcopy(self.actor).requires_grad_(False)
        self.anchor_weight = float(weight)

    @property
    def alpha(self) -> torch.Tensor:
        return self.log_alpha.detach().exp()

    @torch.no_grad()
    def policy_action(self, obs: torch.Tensor, deterministic: bool = False) -> torch.Tensor:
        """Action in the policy's [-1, 1] space (what the replay buffer stores)."""
        obs = obs.to(self.device)
        if deterministic:
            mean, _ = self.actor(obs)
            return torch.tanh(mean)
        return self.actor.sample(obs, self.generator)[0]

    def random_action(self, num_envs: int) -> torch.Tensor:
        """Uniform exploration in [-1, 1], drawn from the learner's generator (reproducible)."""
        u = torch.rand(num_envs, self.act_dim, generator=self.generator, device=self.device)
        return 2.0 * u - 1.0

    def to_env(self, action: torch.Tensor) -> torch.Tensor:
        return scale_action(action, self.action_low, self.action_high)

    def act(self, obs: torch.Tensor, deterministic: bool = False) -> torch.Tensor:
        """Env-scale action [N, act_dim] for observations [N, obs_dim]."""
        return self.to_env(self.policy_action(obs, deterministic))

    def update(self, batch: ReplayBatch) -> dict[str, torch.Tensor]:
        """One gradient step of critics, actor and temperature; returns detached loss tensors."""
        cfg = self.cfg
        obs, act, rew, next_obs, term = (
            t.to(self.device)
            for t in (batch.obs, batch.action, batch.reward, batch.next_obs, batch.terminated)
        )
        alpha = self.alpha
        with torch.no_grad():
            next_act, next_logp, _ = self.actor.sample(next_obs, self.generator)
            next_q = self.critic_target(next_obs, next_act).min(0).values - alpha * next_logp
            target = rew + cfg.gamma * (1.0 - term) * next_q
        q = self.critic(obs, act)  # [E, B]
        critic_loss = 0.5 * (q - target).square().mean(1).sum()

        pi_act, logp, pi_mean = self.actor.sample(obs, self.generator)
        q_pi = self.critic(obs, pi_act, detach_params=True).min(0).values
        actor_loss = (alpha * logp - q_pi).mean()
        anchor_loss = torch.zeros((), device=self.device)
        if self.anchor is not None:
            with torch.no_grad():
                held = torch.tanh(self.anchor(obs)[0])
            drift = pi_mean - held  # tanh of the mean, from the same forward as the sample
            anchor_loss = self.anchor_weight * drift.square().sum(-1).mean()
            actor_loss = actor_loss + anchor_loss
        loss = critic_loss + actor_loss
        alpha_loss = torch.zeros((), device=self.device)
        if cfg.autotune:
            alpha_loss = -(self.log_alpha * (logp.detach() + self.target_entropy)).mean()
            loss = loss + alpha_loss

        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        torch._foreach_lerp_(self._target, self._online, cfg.tau)
        self.num_updates += 1
        return {
            "critic_loss": critic_loss.detach(),
            "actor_loss": actor_loss.detach(),
            "alpha_loss": alpha_loss.detach(),
            "anchor_loss": anchor_loss.detach(),
            "alpha": alpha,
            "entropy": -logp.detach().mean(),
            "q": q.detach().mean(),
        }

    def state_dict(self) -> dict[str, Any]:
        return {
            "obs_dim": self.obs_dim,
            "act_dim": self.act_dim,
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "log_alpha": self.log_alpha.detach().clone(),
            "optimizer": self.optimizer.state_dict(),
            "generator": self.generator.get_state(),
            "action_low": self.action_low.clone(),
            "action_high": self.action_high.clone(),
            "env_steps": self.env_steps,
            "num_updates": self.num_updates,
            # a resumed fine-tuning run holds the policy near the same anchor, not the resumed one
            "anchor": None
            if self.anchor is None
            else {"actor": self.anchor.state_dict(), "weight": self.anchor_weight},
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if (int(state["obs_dim"]), int(state["act_dim"])) != (self.obs_dim, self.act_dim):
            raise TrainingError(
                f"SAC state is for obs_dim={state['obs_dim']}, act_dim={state['act_dim']}; this "
                f"learner has obs_dim={self.obs_dim}, act_dim={self.act_dim}"
            )
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.critic_target.load_state_dict(state["critic_target"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.generator.set_state(state["generator"].cpu())
        self.action_low.copy_(state["action_low"])
        self.action_high.copy_(state["action_high"])
        self.env_steps = int(state["env_steps"])
        self.num_updates = int(state["num_updates"])
        anchor = state.get("anchor")  # absent in checkpoints written before anchors existed
        self.anchor_to_current(0.0 if anchor is None else float(anchor["weight"]))
        if self.anchor is not None:  # the saved anchor, not the actor just loaded
            self.anchor.load_state_dict(anchor["actor"])


def train_sac(
    env: BatchedEnv,
    cfg: SACConfig | None = None,
    total_steps: int = 100_000,
    buffer: ReplayBuffer | None = None,
    callback: ProgressCallback | None = None,
    progress: bool = True,
    agent: SAC | None = None,
    instance: int | torch.Tensor = 0,
    log_every: int = 1_000,
) -> TrainResult:
    """Collect `total_steps` transitions (over all envs) from `env` and train SAC on them.

    `agent` and `buffer` carry over between calls (curriculum rounds); new ones are made when
    absent. `instance` tags the transitions with their ground instance (an int, or [N] per env;
    `info["instance"]` from the env overrides it). A run resumes from the caller's checkpoint
    of `agent` and `buffer` (the curriculum's per-round one), not from inside this loop.
    """
    cfg = cfg or SACConfig()
    if agent is None:
        agent = SAC(env.obs_dim, env.act_dim, cfg, env.device, env.action_low, env.action_high)
    check_env(env, agent.obs_dim, agent.act_dim, "train_sac")
    if buffer is None:
        buffer = ReplayBuffer(cfg.buffer_size, env.obs_dim, env.act_dim, env.device, seed=cfg.seed)
    n = env.num_envs
    episodes = EpisodeTracker(n, env.device)
    owed = 0.0
    obs = env.reset(seed=cfg.seed + agent.env_steps)
    target_steps = agent.env_steps + total_steps

    t0, steps0, updates0 = time.perf_counter(), agent.env_steps, agent.num_updates
    sample_updates = 0.0
    curve: list[TrainProgress] = []
    losses: dict[str, torch.Tensor] = {}
    next_log = agent.env_steps + log_every
    stopped = False
    bar = progress_bar(total_steps, progress, "SAC")
    while agent.env_steps < target_steps:
        # ALGO LOGIC: act (uniform random until learning_starts)
        if agent.env_steps < cfg.learning_starts:
            action = agent.random_action(n)
        else:
            action = agent.policy_action(obs)
        next_obs, reward, terminated, truncated, info = env.step(agent.to_env(action))
        taken, active = _store(buffer, obs, action, reward, terminated, info, instance)
        done = terminated | truncated
        episodes.step(reward, done if active is None else done & active, info["success"])
        obs = next_obs
        agent.env_steps += taken
        bar.update(taken)

        # ALGO LOGIC: gradient updates at the configured update-to-data ratio
        if _learning(agent, buffer, cfg, n):
            owed += cfg.updates_per_step * taken * cfg.train_freq
            owed, losses, done_updates = _update(agent, buffer, cfg, owed, losses)
            sample_updates += done_updates

        if agent.env_steps >= next_log or agent.env_steps >= target_steps:
            next_log = agent.env_steps + log_every
            report = progress_report("sac", agent, episodes, t0, steps0, updates0, losses)
            curve.append(report)
            bar.set_postfix(ret=f"{report.return_mean:.2f}", succ=f"{report.success_rate:.2f}")
            if callback is not None and callback(report):
                stopped = True
                break
    bar.close()
    if not curve:
        curve.append(progress_report("sac", agent, episodes, t0, steps0, updates0, losses))
    final = curve[-1]
    utd = sample_updates / max(agent.env_steps - steps0, 1)
    return TrainResult(final, curve, stopped, learner=agent, buffer=buffer, utd=utd)


def _store(
    buffer: ReplayBuffer,
    obs: torch.Tensor,
    action: torch.Tensor,
    reward: torch.Tensor,
    terminated: torch.Tensor,
    info: dict,
    instance: int | torch.Tensor,
) -> tuple[int, torch.Tensor | None]:
    """Add the step's transitions; (policy steps taken, the envs that took one or None: all).

    The true s_{t+1} is `final_obs` (it differs from next_obs where the env auto-reset); envs
    inside a transition primitive (info["active"] False) took no policy step."""
    n = obs.shape[0]
    tag = torch.as_tensor(info.get("instance", instance), device=buffer.device).expand(n)
    active = info.get("active")
    if active is None:
        buffer.add(obs, action, reward, info["final_obs"], terminated.float(), tag)
        return n, None
    m = active.to(buffer.device)
    buffer.add(obs[m], action[m], reward[m], info["final_obs"][m], terminated[m].float(), tag[m])
    return int(m.sum()), active


def _learning(agent: SAC, buffer: ReplayBuffer, cfg: SACConfig, n: int) -> bool:
    """Updates start at `learning_starts` on the learner's global step (a resumed run keeps its
    schedule) and once the buffer holds that many rows: a warm-started learner (loaded skill,
    fresh buffer) acts by its policy at once, and updates on a few rows would overfit the
    critic and undo the loaded policy."""
    return (
        agent.env_steps >= cfg.learning_starts
        and len(buffer) >= min(cfg.learning_starts, buffer.capacity)
        and (agent.env_steps // n) % cfg.train_freq == 0
    )


def _update(
    agent: SAC, buffer: ReplayBuffer, cfg: SACConfig, owed: float, losses: dict
) -> tuple[float, dict, float]:
    """The whole updates `owed`; past `max_updates_per_step`, that many on larger minibatches.
    Returns what stays owed, the last losses and the updates done in `batch_size` units."""
    whole = int(owed)
    bursts, size = whole, cfg.batch_size
    if cfg.max_updates_per_step and whole > cfg.max_updates_per_step:
        bursts = cfg.max_updates_per_step
        size = cfg.batch_size * whole // bursts
    for _ in range(bursts):
        losses = agent.update(buffer.sample(size, agent.device))
    return owed - whole, losses, bursts * size / cfg.batch_size
