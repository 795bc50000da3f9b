"""Proximal Policy Optimisation (Schulman et al. 2017) for massively parallel GPU skill training.

On-policy and rollout-based, so it profits from thousands of ManiSkill GPU envs where SAC's
replay and update rate become the bottleneck. GAE advantages, clipped surrogate objective,
optional value clipping, minibatch epochs with an optional KL early stop, optional observation
normalisation; defaults follow ManiSkill's PPO baseline (3x256 tanh MLPs, gamma 0.8, lambda 0.9).

Time-limit truncation bootstraps from V(final_obs): all values of a rollout, including those of
the true next observations, are computed in two batched forward passes after the rollout.

`train_ppo` is the training loop: collect a rollout -> `PPO.learn` -> report, top to bottom.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, NamedTuple

import torch
from torch import nn

from league_ms.config import check_fields
from league_ms.learning.networks import DiagGaussianActor, RunningMeanStd, ValueNet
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
class PPOConfig:
    """PPO hyper-parameters; defaults follow ManiSkill's state-based PPO baseline."""

    hidden: tuple[int, ...] = (256, 256, 256)
    """Hidden layer sizes of the actor mean and the value network (tanh)."""
    num_steps: int = 50
    """Rollout length per env between updates."""
    gamma: float = 0.8
    gae_lambda: float = 0.9
    lr: float = 3e-4
    anneal_lr: bool = False
    """Decay the learning rate linearly to 0 over the call's `total_steps`."""
    update_epochs: int = 4
    num_minibatches: int = 32
    """The rollout (num_envs * num_steps rows) is split into this many minibatches."""
    clip_coef: float = 0.2
    clip_vloss: bool = False
    """Clip the value update to +-clip_coef around the rollout's values."""
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    target_kl: float | None = 0.1
    """Stop the epochs of one update early when the approximate KL exceeds this."""
    norm_adv: bool = True
    """Normalise advantages per minibatch."""
    normalize_obs: bool = False
    """Running mean/std observation normalisation (its statistics are part of the state)."""
    init_log_std: float = -0.5
    reward_scale: float = 1.0
    seed: int = 0

    def __post_init__(self) -> None:
        # checked where the config is built (a YAML file, a manifest), before any work
        check_fields(
            self,
            positive=("num_steps", "lr", "update_epochs", "num_minibatches", "clip_coef"),
            non_negative=("ent_coef", "vf_coef", "seed"),
            unit=("gamma", "gae_lambda"),
            finite=("init_log_std",),
            sizes=("hidden",),
        )
        check_fields(self, positive=("max_grad_norm", "target_kl", "reward_scale"))
        for name in ("num_steps", "update_epochs", "num_minibatches"):
            if not isinstance(getattr(self, name), int):
                raise ValueError(f"{name} must be an integer, got {getattr(self, name)!r}")


class Rollout(NamedTuple):
    """[T, N, ...] tensors of one rollout; `next_obs` is the true s_{t+1} (final_obs)."""

    obs: torch.Tensor
    action: torch.Tensor
    logprob: torch.Tensor
    reward: torch.Tensor
    next_obs: torch.Tensor
    terminated: torch.Tensor
    done: torch.Tensor


class PPOBatch(NamedTuple):
    """One minibatch of flattened rollout rows with their advantage targets."""

    obs: torch.Tensor
    action: torch.Tensor
    logprob: torch.Tensor
    advantage: torch.Tensor
    returns: torch.Tensor
    value: torch.Tensor


def compute_gae(
    reward: torch.Tensor,
    value: torch.Tensor,
    next_value: torch.Tensor,
    terminated: torch.Tensor,
    done: torch.Tensor,
    gamma: float,
    lam: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Generalised advantage estimation over [T, N] tensors -> (advantages, returns).

    delta_t = r_t + gamma (1 - terminated_t) V(s_{t+1}) - V(s_t), where s_{t+1} is the true
    next state (so a truncated episode still bootstraps); the recursion
    A_t = delta_t + gamma lam (1 - done_t) A_{t+1} stops at every episode end.
    """
    not_term = 1.0 - terminated.float()
    not_done = 1.0 - done.float()
    delta = reward + gamma * not_term * next_value - value
    adv = torch.zeros_like(reward)
    last = torch.zeros_like(reward[0])
    for t in range(reward.shape[0] - 1, -1, -1):
        last = delta[t] + gamma * lam * not_done[t] * last
        adv[t] = last
    return adv, adv + value


class PPO:
    """The PPO learner: actor, critic, one Adam, optional obs normaliser and its own RNG."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        cfg: PPOConfig | None = None,
        device: str | torch.device = "cpu",
        action_low: torch.Tensor | None = None,
        action_high: torch.Tensor | None = None,
    ) -> None:
        self.cfg = cfg = cfg or PPOConfig()
        self.obs_dim, self.act_dim = obs_dim, act_dim
        self.device = torch.device(device)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(cfg.seed)
            self.actor = DiagGaussianActor(obs_dim, act_dim, cfg.hidden, cfg.init_log_std)
            self.critic = ValueNet(obs_dim, cfg.hidden)
        self.obs_rms = RunningMeanStd(obs_dim)
        self.nets = nn.ModuleDict(
            {"actor": self.actor, "critic": self.critic, "obs_rms": self.obs_rms}
        ).to(self.device)
        self.optimizer = torch.optim.Adam(
            self.nets.parameters(), lr=cfg.lr, eps=1e-5, fused=self.device.type in ("cpu", "cuda")
        )
        self._params = list(self.nets.parameters())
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
        self.num_updates = 0

    def normalize(self, obs: torch.Tensor) -> torch.Tensor:
        return self.obs_rms(obs) if self.cfg.normalize_obs else obs

    @torch.no_grad()
    def sample(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(unclipped Gaussian action, its log-prob) for a rollout step."""
        mean, log_std = self.actor(self.normalize(obs.to(self.device)))
        eps = torch.randn(mean.shape, generator=self.generator, device=self.device)
        action = mean + log_std.exp() * eps
        return action, DiagGaussianActor.log_prob(mean, log_std, action)

    @torch.no_grad()
    def value(self, obs: torch.Tensor) -> torch.Tensor:
        return self.critic(self.normalize(obs.to(self.device)))

    def to_env(self, action: torch.Tensor) -> torch.Tensor:
        return scale_action(action.clamp(-1.0, 1.0), self.action_low, self.action_high)

    @torch.no_grad()
    def act(self, obs: torch.Tensor, deterministic: bool = False) -> torch.Tensor:
        """Env-scale action [N, act_dim]; deterministic uses the Gaussian's mean."""
        if deterministic:
            mean, _ = self.actor(self.normalize(obs.to(self.device)))
            return self.to_env(mean)
        return self.to_env(self.sample(obs)[0])

    def update(self, mb: PPOBatch) -> dict[str, torch.Tensor]:
        """One clipped-objective gradient step on a minibatch; returns detached metrics."""
        cfg = self.cfg
        obs = self.normalize(mb.obs)
        mean, log_std = self.actor(obs)
        logp = DiagGaussianActor.log_prob(mean, log_std, mb.action)
        log_ratio = logp - mb.logprob
        ratio = log_ratio.exp()
        adv = mb.advantage
        if cfg.norm_adv:
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        pg_loss = torch.maximum(
            -adv * ratio, -adv * ratio.clamp(1.0 - cfg.clip_coef, 1.0 + cfg.clip_coef)
        ).mean()
        v = self.critic(obs)
        if cfg.clip_vloss:
            v_clip = mb.value + (v - mb.value).clamp(-cfg.clip_coef, cfg.clip_coef)
            v_loss = 0.5 * torch.maximum((v - mb.returns).square(), (v_clip - mb.returns).square())
            v_loss = v_loss.mean()
        else:
            v_loss = 0.5 * (v - mb.returns).square().mean()
        entropy = DiagGaussianActor.entropy(log_std).mean()
        loss = pg_loss + cfg.vf_coef * v_loss - cfg.ent_coef * entropy
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        nn.utils.clip_grad_norm_(self._params, cfg.max_grad_norm, foreach=True)
        self.optimizer.step()
        self.num_updates += 1
        with torch.no_grad():
            approx_kl = ((ratio - 1.0) - log_ratio).mean()
            clipfrac = ((ratio - 1.0).abs() > cfg.clip_coef).float().mean()
        return {
            "policy_loss": pg_loss.detach(),
            "value_loss": v_loss.detach(),
            "entropy": entropy.detach(),
            "approx_kl": approx_kl,
            "clipfrac": clipfrac,
        }

    def learn(self, rollout: Rollout) -> dict[str, torch.Tensor]:
        """GAE over the rollout, then `update_epochs` passes of shuffled minibatch updates."""
        cfg = self.cfg
        T, N = rollout.reward.shape
        flat_obs = rollout.obs.reshape(T * N, -1)
        value = self.value(flat_obs).reshape(T, N)
        next_value = self.value(rollout.next_obs.reshape(T * N, -1)).reshape(T, N)
        adv, ret = compute_gae(
            rollout.reward * cfg.reward_scale,
            value,
            next_value,
            rollout.terminated,
            rollout.done,
            cfg.gamma,
            cfg.gae_lambda,
        )
        rows = PPOBatch(
            flat_obs,
            rollout.action.reshape(T * N, -1),
            rollout.logprob.reshape(-1),
            adv.reshape(-1),
            ret.reshape(-1),
            value.reshape(-1),
        )
        mb_size = max(1, (T * N) // cfg.num_minibatches)
        metrics: dict[str, torch.Tensor] = {}
        for _ in range(cfg.update_epochs):
            perm = torch.randperm(T * N, generator=self.generator, device=self.device)
            for start in range(0, T * N - mb_size + 1, mb_size):
                idx = perm[start : start + mb_size]
                metrics = self.update(PPOBatch(*(t[idx] for t in rows)))
            if cfg.target_kl is not None and metrics["approx_kl"].item() > cfg.target_kl:
                break
        return metrics

    def state_dict(self) -> dict[str, Any]:
        return {
            "obs_dim": self.obs_dim,
            "act_dim": self.act_dim,
            "nets": self.nets.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "generator": self.generator.get_state(),
            "action_low": self.action_low.clone(),
            "action_high": self.action_high.clone(),
            "env_steps": self.env_steps,
            "num_updates": self.num_updates,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if (int(state["obs_dim"]), int(state["act_dim"])) != (self.obs_dim, self.act_dim):
            raise TrainingError(
                f"PPO state is for obs_dim={state['obs_dim']}, act_dim={state['act_dim']}; this "
                f"learner has obs_dim={self.obs_dim}, act_dim={self.act_dim}"
            )
        self.nets.load_state_dict(state["nets"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.generator.set_state(state["generator"].cpu())
        self.action_low.copy_(state["action_low"])
        self.action_high.copy_(state["action_high"])
        self.env_steps = int(state["env_steps"])
        self.num_updates = int(state["num_updates"])


def train_ppo(
    env: BatchedEnv,
    cfg: PPOConfig | None = None,
    total_steps: int = 1_000_000,
    callback: ProgressCallback | None = None,
    progress: bool = True,
    agent: PPO | None = None,
) -> TrainResult:
    """Collect `total_steps` transitions in rollouts of `num_steps` x num_envs and train PPO.

    Reports (and the callback) come once per rollout. A run resumes from the caller's checkpoint
    of `agent`, not from inside this loop.
    """
    cfg = cfg or PPOConfig()
    if agent is None:
        agent = PPO(env.obs_dim, env.act_dim, cfg, env.device, env.action_low, env.action_high)
    check_env(env, agent.obs_dim, agent.act_dim, "train_ppo")
    n, T, dev = env.num_envs, cfg.num_steps, agent.device
    episodes = EpisodeTracker(n, env.device)
    start_steps = agent.env_steps
    obs = env.reset(seed=cfg.seed + agent.env_steps)
    target_steps = start_steps + total_steps

    buf_obs = torch.zeros(T, n, env.obs_dim, device=dev)
    buf_next = torch.zeros_like(buf_obs)
    buf_act = torch.zeros(T, n, env.act_dim, device=dev)
    buf_logp, buf_rew = torch.zeros(T, n, device=dev), torch.zeros(T, n, device=dev)
    buf_term = torch.zeros(T, n, dtype=torch.bool, device=dev)
    buf_done = torch.zeros_like(buf_term)

    t0, steps0, updates0 = time.perf_counter(), agent.env_steps, agent.num_updates
    curve: list[TrainProgress] = []
    stopped = False
    bar = progress_bar(total_steps, progress, "PPO")
    while agent.env_steps < target_steps:
        if cfg.anneal_lr:
            frac = 1.0 - (agent.env_steps - start_steps) / max(total_steps, 1)
            for group in agent.optimizer.param_groups:
                group["lr"] = frac * cfg.lr
        # ALGO LOGIC: collect a rollout of T steps in every env
        for t in range(T):
            if cfg.normalize_obs:
                agent.obs_rms.update(obs)
            action, logp = agent.sample(obs)
            next_obs, reward, terminated, truncated, info = env.step(agent.to_env(action))
            if "active" in info and not bool(info["active"].all()):
                raise TrainingError(
                    "train_ppo: some envs were inside a transition primitive (info['active']); "
                    "PPO's fixed-length rollouts need start states approached beforehand "
                    "(league_ms.envs.start_pool.approach_start_states) or a SkillEnv without one"
                )
            done = terminated | truncated
            buf_obs[t], buf_act[t], buf_logp[t] = obs, action, logp
            buf_rew[t], buf_next[t] = reward.to(dev), info["final_obs"].to(dev)
            buf_term[t], buf_done[t] = terminated.to(dev), done.to(dev)
            episodes.step(reward, done, info["success"])
            obs = next_obs
        agent.env_steps += n * T
        bar.update(n * T)
        # ALGO LOGIC: GAE + clipped-objective epochs
        metrics = agent.learn(
            Rollout(buf_obs, buf_act, buf_logp, buf_rew, buf_next, buf_term, buf_done)
        )

        report = progress_report("ppo", agent, episodes, t0, steps0, updates0, metrics)
        curve.append(report)
        bar.set_postfix(ret=f"{report.return_mean:.2f}", succ=f"{report.success_rate:.2f}")
        if callback is not None and callback(report):
            stopped = True
            break
    bar.close()
    if not curve:
        curve.append(progress_report("ppo", agent, episodes, t0, steps0, updates0, {}))
    final = curve[-1]
    return TrainResult(final, curve, stopped, learner=agent)
