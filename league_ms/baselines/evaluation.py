"""Evaluate any finished run's policy on any goal of its task (the report's Table I).

Each method names its evaluator here ("module:function", imported on use, like
league_ms.methods.METHODS); an evaluator is
`evaluate(run: RunDir, cfg: LeagueConfig, goals, episodes, seed) -> list[GoalEvaluation]` and
runs the fixed evaluation seeds seed, seed + 1, ... on each goal, scoring task progress along
the goal's oracle plan, whatever the method.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Sequence
from typing import Any

from league_ms.league.evaluation import GoalEvaluation
from league_ms.league.runs import RunDir

EVALUATORS: dict[str, str] = {
    "league": "league_ms.baselines.symb_rl:evaluate_skills",
    "symb-rl": "league_ms.baselines.symb_rl:evaluate_skills",
    "symb-mp": "league_ms.baselines.symb_mp:evaluate_run",
    "sac": "league_ms.baselines.sac:evaluate_run",
    "crl": "league_ms.baselines.sac:evaluate_run",
    "hrl": "league_ms.baselines.hrl:evaluate_run",
}


class EvaluationError(RuntimeError):
    """A run cannot be evaluated (unknown method, missing policy, ...)."""


def evaluator(method: str) -> Callable[..., list[GoalEvaluation]]:
    if method not in EVALUATORS:
        raise EvaluationError(
            f"no evaluator for method {method!r}; methods with one: {', '.join(EVALUATORS)}"
        )
    module, func = EVALUATORS[method].split(":")
    return getattr(importlib.import_module(module), func)


def evaluate_run(
    run: RunDir | str, goals: Sequence[str], episodes: int, seed: int
) -> list[GoalEvaluation]:
    """Evaluate the run directory's trained policy (method from its config.yaml) on `goals`."""
    from league_ms.config import load_config
    from league_ms.league.config import LeagueConfig

    run = run if isinstance(run, RunDir) else RunDir.open(run)
    cfg = load_config(run.config_path, LeagueConfig)
    return evaluator(cfg.method)(run, cfg, list(goals), episodes, seed)


def goal_names(task_id: str) -> list[str]:
    """The task's goals, training goal first (then the test goals in file order)."""
    from pathlib import Path

    from league_ms.envs.base import load_task_symbols
    from league_ms.league.commands import registered_tasks

    cls: Any = registered_tasks()[task_id]
    names = list(load_task_symbols(Path(cls.PDDL_DIR)).problems)
    train = cls.TRAIN_GOAL
    return [train, *[g for g in names if g != train]]
