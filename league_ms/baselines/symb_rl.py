"""Symb+RL baseline (paper Sec. IV-C): LEAGUE without the state abstraction.

The curriculum, planner, rewards, shared replay buffers and transition primitive are LEAGUE's
(league_ms.league.curriculum); only the skills observe every object (plus a one-hot of their
binding) instead of EXTRACT(x, op): `curriculum.full_state=True`.

`evaluate_skills` evaluates the skill library of a LEAGUE-loop run (league and symb-rl) on any
goal of its task, with the observation the skills were trained on.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

from league_ms.league.config import LeagueConfig
from league_ms.league.curriculum import CurriculumState, run_curriculum
from league_ms.league.evaluation import GoalEvaluation, evaluate_goal
from league_ms.league.runs import RunDir, RunError


def symb_rl_config(cfg: LeagueConfig) -> LeagueConfig:
    return replace(cfg, curriculum=replace(cfg.curriculum, full_state=True))


def run_symb_rl(
    cfg: LeagueConfig, run: RunDir, resume: bool = False, progress: bool = True
) -> CurriculumState:
    """`league-ms train TASK --method symb-rl`."""
    return run_curriculum(symb_rl_config(cfg), run, resume=resume, progress=progress)


def evaluate_skills(
    run: RunDir, cfg: LeagueConfig, goals: Sequence[str], episodes: int, seed: int
) -> list[GoalEvaluation]:
    """The run's skills/ library (scripted stand-ins where the config has them) on each goal."""
    from league_ms.envs.extract import SkillObservation
    from league_ms.league.curriculum import make_execution_env
    from league_ms.league.skills import LearnedSkill, ScriptedSkill
    from league_ms.learning.library import SkillLibrary

    full_state = cfg.curriculum.full_state or cfg.method == "symb-rl"
    library = SkillLibrary(run.path / "skills")
    env = make_execution_env(cfg)
    try:
        skills: dict = {}
        for op in env.operators:
            if op.name in cfg.curriculum.scripted:
                skills[op.name] = ScriptedSkill(op.name)
            elif op.name in library:
                layout = SkillObservation(env, op.name, full_state).layout
                learner = library.load(op, layout, env.device).learner
                skills[op.name] = LearnedSkill(op.name, learner, full_state)
        missing = [op.name for op in env.operators if op.name not in skills]
        if missing:
            raise RunError(
                f"{run.path}: skills/ has no skill for {', '.join(missing)} "
                f"(has: {', '.join(library.names()) or 'nothing'})"
            )
        return [evaluate_goal(env, skills, g, episodes, seed, cfg.execution) for g in goals]
    finally:
        env.close()
