"""Symb+MP baseline (paper Sec. IV-C): a vanilla TAMP pipeline, no learning.

Every env plans with the task planner (A*) from its parsed state and executes the plan open
loop: before each operator the motion primitive (league_ms.motion, OMPL) brings the gripper
above the operator's object, then the task's privileged scripted skill (league_ms.envs.scripted)
runs the operator, which is the "trajectory controller" of the paper. A failed step ends the
episode (`execution.on_failure` as configured; "end" in the shipped configs).

Nothing is trained, so the run is one evaluation on the training goal with the fixed seeds, logged
as one "round" and one "eval" record at env step 0: a report draws it as a flat line over the
other methods' budgets.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import replace

import torch

from league_ms.baselines.common import BaselineState, fresh_metrics, log_eval
from league_ms.baselines.config import baselines_config
from league_ms.league.config import LeagueConfig
from league_ms.league.evaluation import GoalEvaluation, evaluate_goal, skill_proficiency
from league_ms.league.execution import ExecutionConfig
from league_ms.league.runs import RunDir
from league_ms.league.skills import scripted_skills


def execution_config(cfg: LeagueConfig, run_path: object = None) -> ExecutionConfig:
    """The run's execution config with Symb+MP's transition primitive."""
    return replace(cfg.execution, approach=baselines_config(cfg, run_path).symb_mp.approach)


def run_symb_mp(
    cfg: LeagueConfig, run: RunDir, resume: bool = False, progress: bool = True
) -> BaselineState:
    """`league-ms train TASK --method symb-mp`: one evaluation (resuming simply redoes it)."""
    from league_ms.league.curriculum import make_execution_env

    torch.manual_seed(cfg.seed)
    fresh_metrics(run)
    exec_cfg = execution_config(cfg, run.path)
    env = make_execution_env(cfg)
    t0 = time.perf_counter()
    try:
        skills = scripted_skills(env)
        ev = evaluate_goal(env, skills, cfg.goal, cfg.eval.episodes, cfg.eval.seed, exec_cfg)
    finally:
        env.close()
    state = BaselineState(round=1, episodes=len(ev.progress), converged=True)
    state.wall_s = time.perf_counter() - t0
    skill_stats: dict[str, dict[str, float]] = {}
    for a in ev.attempts:
        s = skill_stats.setdefault(a.operator, {"attempts": 0, "successes": 0})
        s["attempts"] += 1
        s["successes"] += int(a.success)
    for op, value in skill_proficiency(ev.attempts).items():
        skill_stats[op]["proficiency"] = value
    run.log(
        {
            "kind": "round",
            "round": 1,
            "step": 0,
            "episodes": state.episodes,
            "progress_mean": ev.progress_mean,
            "success_rate": ev.success_rate,
            "skills": skill_stats,
            "failures": {},
            "trained": [],
            "wall_s": round(state.wall_s, 2),
            "approach": exec_cfg.approach,
        }
    )
    log_eval(run, state, ev)
    return state


def evaluate_run(
    run: RunDir, cfg: LeagueConfig, goals: Sequence[str], episodes: int, seed: int
) -> list[GoalEvaluation]:
    """The scripted skills behind the run's transition primitive, on each goal."""
    from league_ms.league.curriculum import make_execution_env

    exec_cfg = execution_config(cfg, run.path)
    env = make_execution_env(cfg)
    try:
        skills = scripted_skills(env)
        return [evaluate_goal(env, skills, g, episodes, seed, exec_cfg) for g in goals]
    finally:
        env.close()
