"""Pieces shared by the SAC and PPO training loops: episode statistics, progress, resume files.

Episode statistics accumulate on the env's device without a host sync per step (sums and counts
of the episodes finished since the last report), so a GPU run with thousands of envs pays one
`.item()` per log interval, not per step.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import torch

from league_ms.learning.vec_env import BatchedEnv


class TrainingError(RuntimeError):
    """A training call was set up inconsistently (env vs learner sizes, resume file vs config)."""


@dataclass
class TrainProgress:
    """One report of a training loop, passed to the callback and kept in the learning curve."""

    algorithm: str
    env_steps: int
    """Transitions collected so far by this learner (summed over envs, across calls)."""
    updates: int
    """Gradient updates so far (SAC: critic+actor steps; PPO: minibatch steps)."""
    episodes: int
    """Episodes finished so far in training."""
    return_mean: float
    """Mean undiscounted return of the episodes finished since the previous report (nan if none)."""
    success_rate: float
    """Fraction of those episodes that ended with info['success'] (nan if none)."""
    elapsed_s: float
    """Wall time of this call so far."""
    env_steps_per_s: float
    updates_per_s: float
    losses: dict[str, float] = field(default_factory=dict)


@dataclass
class TrainResult:
    """What a training call returns: the last report, all reports, and the trained objects."""

    final: TrainProgress
    curve: list[TrainProgress]
    stopped_early: bool
    """True when the callback asked to stop before `total_steps`."""
    learner: Any = None
    """The SAC / PPO learner that was trained (the one passed in, or the one created)."""
    buffer: Any = None
    """SAC's replay buffer (the one passed in, or the one created); None for PPO."""
    utd: float | None = None
    """SAC: gradient updates per policy transition achieved, in minibatches of `batch_size`
    (a capped update of a k-times larger minibatch counts k); None for PPO."""


# Called after each report; returning True stops training (e.g. a success threshold was hit).
ProgressCallback = Callable[[TrainProgress], bool | None]


class EpisodeTracker:
    """Running returns per env plus sync-free sums over the episodes finished since `report()`."""

    def __init__(self, num_envs: int, device: torch.device) -> None:
        self.device = device
        self.running = torch.zeros(num_envs, device=device)
        self.ret_sum = torch.zeros((), device=device)
        self.success_sum = torch.zeros((), device=device)
        self.count = torch.zeros((), device=device)
        self.total = torch.zeros((), dtype=torch.long, device=device)
        self._last = (math.nan, math.nan)

    def step(self, reward: torch.Tensor, done: torch.Tensor, success: torch.Tensor) -> None:
        self.running += reward
        d = done.to(self.running.dtype)
        self.ret_sum += (self.running * d).sum()
        self.success_sum += (success.to(d.dtype) * d).sum()
        self.count += d.sum()
        self.total += done.sum()
        self.running *= 1.0 - d

    def report(self) -> tuple[int, float, float]:
        """(episodes so far, mean return, success rate) since the last report; one host sync."""
        count, ret, succ, total = (
            t.item() for t in (self.count, self.ret_sum, self.success_sum, self.total)
        )
        if count > 0:
            self._last = (ret / count, succ / count)
        for t in (self.count, self.ret_sum, self.success_sum):
            t.zero_()
        return int(total), *self._last


def progress_report(
    algorithm: str,
    agent: Any,
    episodes: EpisodeTracker,
    t0: float,
    steps0: int,
    updates0: int,
    losses: dict[str, torch.Tensor],
) -> TrainProgress:
    """A report of `agent`'s learning since `t0` (when it had `steps0` steps, `updates0`
    updates) and of the episodes finished since the last report."""
    count, ret, succ = episodes.report()
    dt = max(time.perf_counter() - t0, 1e-9)
    return TrainProgress(
        algorithm=algorithm,
        env_steps=agent.env_steps,
        updates=agent.num_updates,
        episodes=count,
        return_mean=ret,
        success_rate=succ,
        elapsed_s=dt,
        env_steps_per_s=(agent.env_steps - steps0) / dt,
        updates_per_s=(agent.num_updates - updates0) / dt,
        losses={k: float(v) for k, v in losses.items()},
    )


def check_env(env: BatchedEnv, obs_dim: int, act_dim: int, who: str) -> None:
    if env.obs_dim != obs_dim or env.act_dim != act_dim:
        raise TrainingError(
            f"{who}: env has obs_dim={env.obs_dim}, act_dim={env.act_dim}; learner expects "
            f"obs_dim={obs_dim}, act_dim={act_dim}"
        )


def config_dict(cfg: Any) -> dict[str, Any]:
    """A dataclass config as JSON/pickle-safe plain values (tuples become lists)."""
    from dataclasses import asdict

    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(cfg).items()}


def progress_bar(total: int, enabled: bool, desc: str) -> Any:
    from tqdm.auto import tqdm

    return tqdm(total=total, disable=not enabled, desc=desc, unit="step", dynamic_ncols=True)
