"""Evaluation without learning: task progress and success over fixed seeds, per goal."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from league_ms.envs.base import LeagueTaskEnv
from league_ms.league.execution import ExecutionConfig, SkillAttempt, try_solve_task
from league_ms.league.skills import SkillPolicy


@dataclass
class GoalEvaluation:
    goal: str
    progress: list[float]
    success: list[bool]
    attempts: list[SkillAttempt] = field(default_factory=list, repr=False)
    env_steps: int = 0

    @property
    def progress_mean(self) -> float:
        return sum(self.progress) / len(self.progress)

    @property
    def progress_std(self) -> float:
        m = self.progress_mean
        return math.sqrt(sum((p - m) ** 2 for p in self.progress) / len(self.progress))

    @property
    def success_rate(self) -> float:
        return sum(self.success) / len(self.success)

    def record(self) -> dict[str, Any]:
        return {
            "goal": self.goal,
            "episodes": len(self.progress),
            "progress_mean": self.progress_mean,
            "progress_std": self.progress_std,
            "success_rate": self.success_rate,
            "proficiency": skill_proficiency(self.attempts),
        }


def skill_proficiency(attempts: Sequence[SkillAttempt]) -> dict[str, float]:
    """Per skill: the average normalised reward R_psi in [0, 1] its attempts ended with (Fig. 5)."""
    sums: dict[str, list[float]] = {}
    for a in attempts:
        sums.setdefault(a.operator, []).append(a.reward)
    return {op: sum(v) / len(v) for op, v in sorted(sums.items())}


def evaluate_goal(
    env: Any,
    skills: Mapping[str, SkillPolicy],
    goal: str,
    episodes: int,
    seed: int,
    cfg: ExecutionConfig,
    on_episode: Any = None,
) -> GoalEvaluation:
    """Run `episodes` episodes of `goal` with seeds seed, seed + 1, ... (batched over num_envs;
    a last partial batch runs only the envs it needs, so E episodes mean the same at any N)."""
    import torch

    from league_ms.league.execution import make_primitives

    base: LeagueTaskEnv = env.unwrapped
    previous = base.goal_name
    base.set_goal(goal)
    out = GoalEvaluation(goal, [], [])
    primitives = make_primitives(cfg)
    # CPU: every episode starts in a freshly built scene. A reset keeps PhysX state it cannot
    # reach (contact pairs and sleep counters of the cubes resting on the table across it, and
    # solver bookkeeping that re-adding bodies did not clear), so an episode's outcome depended on
    # what the process ran before: the training goal after test_swapped gave 0.957 (28/32), alone
    # 0.919 (26/32). Rebuilding costs ~0.3 s per episode. GPU batches are not rebuilt (slow there,
    # and their history dependence was not examined).
    fresh = {} if base.gpu_sim_enabled else {"reconfigure": True}
    try:
        done = 0
        while done < episodes:
            n = base.num_envs
            seeds = [seed + done + k for k in range(n)]
            env.reset(seed=seeds if n > 1 else seeds[0], options=fresh)
            take = min(n, episodes - done)
            mask = torch.arange(n, device=base.device) < take
            result = try_solve_task(env, skills, cfg, primitives, mask=mask)
            out.progress += result.progress[:take].float().cpu().tolist()
            out.success += result.success[:take].cpu().tolist()
            out.attempts += [a for a in result.attempts if a.env_idx < take]
            out.env_steps += result.env_steps
            done += take
            if on_episode is not None:
                on_episode(done, result)
    finally:
        primitives.close()
        base.set_goal(previous)
    return out
