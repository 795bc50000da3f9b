"""Policy evaluation on a batched env: success rate and return over a fixed number of episodes.

Kept apart from training so that a separate evaluation env can judge a deterministic policy
without disturbing the training env's episodes (and its exact-resume state).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

from league_ms.learning.vec_env import BatchedEnv


@dataclass(frozen=True)
class EvalResult:
    episodes: int
    success_rate: float
    """Fraction of episodes with info['success'] at their last step."""
    return_mean: float
    length_mean: float


@torch.no_grad()
def evaluate_policy(
    env: BatchedEnv,
    policy: Callable[[torch.Tensor], torch.Tensor],
    num_episodes: int,
    seed: int | None = None,
    max_steps: int = 100_000,
) -> EvalResult:
    """Run `policy(obs) -> env action` until `num_episodes` episodes have finished.

    Each env contributes at most ceil(num_episodes / num_envs) episodes, so short and long
    episodes are weighted as they occur rather than the fastest env filling the quota.
    """
    n = env.num_envs
    quota = -(-num_episodes // n)
    obs = env.reset(seed=seed)
    ret = torch.zeros(n, device=env.device)
    length = torch.zeros(n, device=env.device)
    done_count = torch.zeros(n, dtype=torch.long, device=env.device)
    totals = torch.zeros(4, device=env.device)  # episodes, successes, return, length
    for _ in range(max_steps):
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        ret += reward
        length += 1
        done = (terminated | truncated) & (done_count < quota)
        d = done.float()
        totals += torch.stack(
            [d.sum(), (info["success"].float() * d).sum(), (ret * d).sum(), (length * d).sum()]
        )
        done_count += done.long()
        ret *= 1.0 - (terminated | truncated).float()
        length *= 1.0 - (terminated | truncated).float()
        if int(totals[0].item()) >= num_episodes or bool((done_count >= quota).all()):
            break
    eps, succ, r, ln = totals.tolist()
    eps = max(eps, 1.0)
    return EvalResult(int(totals[0].item()), succ / eps, r / eps, ln / eps)
