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
            "attempts": attempt_counts(self.attempts),
        }


def skill_proficiency(attempts: Sequence[SkillAttempt]) -> dict[str, float]:
    """Per skill: the average normalised reward R_psi in [0, 1] its attempts ended with (Fig. 5)."""
    sums: dict[str, list[float]] = {}
    for a in attempts:
        sums.setdefault(a.operator, []).append(a.reward)
    return {op: sum(v) / len(v) for op, v in sorted(sums.items())}


def attempt_counts(attempts: Sequence[SkillAttempt]) -> dict[str, list[int]]:
    """Per ground operator, in order of first attempt: [successes, attempts]. Where a plan
    stops is where the successes fall short of the attempts."""
    counts: dict[str, list[int]] = {}
    for a in attempts:
        c = counts.setdefault(str(a.ground_op), [0, 0])
        c[0] += int(a.success)
        c[1] += 1
    return counts


def format_attempts(attempts: Sequence[SkillAttempt]) -> str:
    """`Pull(cabinet0) 4/4, Pick(hammer0, cabinet0) 4/4, ...`: successes / attempts."""
    return ", ".join(f"{op} {ok}/{n}" for op, (ok, n) in attempt_counts(attempts).items())


def fresh_episode_options(env: LeagueTaskEnv) -> dict[str, Any]:
    """The reset options that start an evaluation episode as the first one of a process: on the
    CPU a rebuilt scene (`reconfigure`), so the same seed gives the same episode whatever ran
    before (issue 17); on the GPU none (a rebuild is slow there, and the history dependence of
    GPU batches was not examined).

    Why a plain reset is not enough (measured on StackAtTarget with the shipped skills): the
    first difference after a reset is always the moment the resting cubes fall asleep. In a
    fresh scene they do at control step 8 (PhysX's 0.4 s wake counter); after some histories
    one sleeps a sub-step or two steps later, 1e-7 m lower, and from there the episode differs
    (`league-ms eval` of the training goal after test_swapped: 0.957, 28/32; alone 0.919, 26/32).
    What decides it is PhysX state that pose and velocity writes leave alone and SAPIEN does not
    expose. Part of it is each body's sleep filter (accumulated velocities: `put_to_sleep()` +
    `wake_up()` of every body after the reset removes the difference after a whole episode),
    but not all: after a reset with cube2 held in the fingers the cubes still fall asleep late,
    and no per-body call restores that (re-adding bodies perturbs the scene further).
    ManiSkill's own state is not it: the controller targets are reset, the joint drive targets
    of the last episode (different at the reset) are overwritten by the first action before any
    physics step, the task RNG is seeded per episode and the skills act deterministically (an
    open-loop replay of a fresh episode's actions after a whole earlier episode is bit-identical
    once the sleep filters are cleared, with those still different). A rebuild costs ~0.4 s per
    episode (a reset alone 0.02 s; an episode of the shipped StackAtTarget skills ~4 s)."""
    return {} if env.gpu_sim_enabled else {"reconfigure": True}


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
    a last partial batch runs only the envs it needs, so E episodes mean the same at any N).
    Each batch starts from `fresh_episode_options`: an episode does not depend on what the
    process ran before."""
    import torch

    from league_ms.league.execution import make_primitives

    base: LeagueTaskEnv = env.unwrapped
    previous = base.goal_name
    base.set_goal(goal)
    out = GoalEvaluation(goal, [], [])
    primitives = make_primitives(cfg)
    fresh = fresh_episode_options(base)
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
