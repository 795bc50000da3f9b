"""`league-ms train`: one LEAGUE (or baseline) run from a task's config, or the resume of one."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import torch
import tyro

from league_ms.cli import debugging
from league_ms.config import ConfigError, apply_overrides, dump_config, load_config, to_dict
from league_ms.league.commands import (
    _parse_sets,
    load_league_config,
    registered_tasks,
    resolve_task,
)
from league_ms.league.config import LeagueConfig
from league_ms.methods import METHODS, method_runner

EXIT_INTERRUPTED = 130
"""`league-ms train` after Ctrl-C (128 + SIGINT), once it has said where the run resumes from."""

RESUME_SAFE: dict[str, str] = {
    # only *when to stop or evaluate* and *how many processes do the work*: none of these
    # changes what a checkpointed learner, buffer or pool means, nor what a metrics record means
    "curriculum.budget_steps": "when the run stops (also --budget)",
    "curriculum.max_rounds": "when the run stops",
    "curriculum.converge_rounds": "when the run counts as converged",
    "eval.every_rounds": "how often the training goal is evaluated",
    "curriculum.workers": "CPU worker processes (the continuation is then not bit-identical)",
    "curriculum.asynchronous": "workers in subprocesses or in-process (as workers)",
    "curriculum.reuse_skill_envs": "keep training envs across rounds (as workers)",
    "runs_dir": "where new runs go; a resumed run stays in its directory",
}
"""Keys `train --resume` may change (with --set, --budget or a --config that differs there).
Every other key (the task, method, seed, learner, curriculum sizes, execution, evaluation
episodes and seeds) is the run's: a resume that asks for another value is refused, naming it."""


@dataclass(frozen=True)
class TrainConfig:
    """Train skills with a method on a task; writes runs/<task>/<method>/<seed>-<time>/."""

    task: Annotated[str | None, tyro.conf.Positional] = None
    """task name, e.g. StackAtTarget (see `league-ms tasks`; default StackAtTarget; with
    --resume: the run's, and another is refused)"""
    method: str | None = None
    """league (default), or a baseline (listed by `league-ms tasks`)"""
    config: str | None = None
    """YAML config (default: configs/<task>.yaml)"""
    seed: int | None = None
    budget: int | None = None
    """total env steps (curriculum.budget_steps)"""
    init_skills: str | None = None
    """a skill library to start from (e.g. a StowHammer run's skills/ for MakeCoffee)"""
    resume: str | None = None
    """continue an interrupted run directory from its last checkpoint; the task, method, seed
    and config are the run's (a different one is refused), --set/--budget may change only
    the keys in RESUME_SAFE: curriculum.budget_steps, max_rounds, converge_rounds, workers,
    asynchronous, reuse_skill_envs, eval.every_rounds, runs_dir"""
    set: tuple[str, ...] = ()
    """config overrides KEY=VALUE, e.g. --set curriculum.train_steps=2000 execution.horizon=80"""
    progress: bool = True


def _leaves(tree: Any, prefix: str = "") -> dict[str, Any]:
    """{"a.b": value} for every leaf of a nested mapping (lists are leaves)."""
    if not isinstance(tree, dict) or (prefix and not tree):
        return {prefix: tree}
    out: dict[str, Any] = {}
    for key, value in tree.items():
        out.update(_leaves(value, f"{prefix}.{key}" if prefix else str(key)))
    return out


def _resume_changes(cfg: TrainConfig, league: LeagueConfig, where: str) -> dict[str, Any]:
    """What `train --resume` may change in the run's `league` config, or ConfigError naming the
    first flag or key that asks for something the run cannot honour."""
    import yaml

    task = resolve_task(cfg.task) if cfg.task is not None else league.task
    asked = {"task": task, "method": cfg.method, "seed": cfg.seed}
    asked["init_skills"] = cfg.init_skills
    for name, value in asked.items():
        if value is not None and value != getattr(league, name):
            raise ConfigError(
                f"--resume {where}: the run's {name} is {getattr(league, name)!r}, not "
                f"{value!r}; resume without it, or start a new run"
            )
    changes: dict[str, Any] = {}
    if cfg.config is not None:
        # every key the file sets must be the run's value, or one that is safe to change
        path = Path(cfg.config)
        from_file = load_config(path, LeagueConfig)  # refuses a malformed file first
        present = _leaves(yaml.safe_load(path.read_text()) or {})
        mine, theirs = _leaves(to_dict(league)), _leaves(to_dict(from_file))
        for key in present:
            if key == "task" or key not in theirs:
                continue  # the task is the positional's (checked above)
            if theirs[key] == mine.get(key):
                continue
            if key not in RESUME_SAFE:
                raise ConfigError(
                    f"--config {path}: {key} is {theirs[key]!r} but the run {where} has "
                    f"{mine.get(key)!r}; a resumed run keeps its config (safe to change: "
                    f"{', '.join(RESUME_SAFE)})"
                )
            changes[key] = theirs[key]
    for key, value in _parse_sets(cfg.set).items():
        if key not in RESUME_SAFE:
            raise ConfigError(
                f"--set {key}: not safe to change when resuming {where} (the checkpoint was "
                f"made with {key}={_leaves(to_dict(league)).get(key, '?')!r}); safe: "
                f"{', '.join(RESUME_SAFE)}"
            )
        changes[key] = value
    if cfg.budget is not None:
        changes["curriculum.budget_steps"] = cfg.budget
    return changes


def _check_start(league: LeagueConfig) -> None:
    """Everything a run needs that can be checked before its directory exists: the method, the
    task's goal and operators named by the curriculum, and the skill library it starts from."""
    from league_ms.envs.base import load_task_symbols
    from league_ms.learning.library import SkillLibrary, SkillLibraryError

    if league.method not in METHODS:
        raise ConfigError(f"unknown method {league.method!r}; methods: {', '.join(METHODS)}")
    cls = registered_tasks()[resolve_task(league.task)]
    symbols = load_task_symbols(Path(cls.PDDL_DIR))
    if league.goal not in symbols.problems:
        raise ConfigError(
            f"goal {league.goal!r} is not a goal of {league.task} (goals: "
            f"{', '.join(symbols.problems)})"
        )
    ops = set(symbols.domain.operators)
    for key in ("scripted", "frozen"):
        unknown = [op for op in getattr(league.curriculum, key) if op not in ops]
        if unknown:
            raise ConfigError(
                f"curriculum.{key}: {', '.join(unknown)} is not an operator of {league.task} "
                f"(operators: {', '.join(sorted(ops))})"
            )
    if league.init_skills is not None:
        root = Path(league.init_skills)
        if (root / "skills").is_dir():
            root = root / "skills"
        library = SkillLibrary(root)
        if not library.names():
            raise SkillLibraryError(
                f"init_skills {league.init_skills}: no skill library there (no "
                f"<operator>/manifest.json)"
            )
        for name in library.names():
            library.verify(name)  # the manifest parses and its weights file is the one it names
        missing = [op for op in league.curriculum.frozen if op not in library]
        if missing:
            raise ConfigError(
                f"curriculum.frozen: {', '.join(missing)} is not in init_skills {root} (has: "
                f"{', '.join(library.names())})"
            )


def train_main(cfg: TrainConfig) -> int:
    from league_ms.league.plots import plot_proficiency, plot_progress
    from league_ms.league.runs import RunDir, RunError
    from league_ms.learning.library import SkillLibraryError

    try:
        if cfg.resume:
            run = RunDir.open(cfg.resume)
            league = load_config(run.config_path, LeagueConfig)
            if not run.latest_checkpoint.is_file():
                raise RunError(
                    f"{run.path}: no checkpoint to resume from ({run.latest_checkpoint} is "
                    f"missing: the run stopped before its first round ended); start a new run"
                )
            changes = _resume_changes(cfg, league, str(run.path))
            league = apply_overrides(league, changes, "--resume")
            _check_start(league)
            swept = run.sweep_temp_files()
            if swept:
                print(
                    f"removed {len(swept)} stale temporary file(s) of an interrupted write: "
                    f"{', '.join(p.name for p in swept)}"
                )
            if changes:
                run.record_resume(dump_config(league), sorted(changes))
        else:
            task_id = resolve_task(cfg.task or "StackAtTarget")
            league = load_league_config(
                task_id,
                cfg.config,
                cfg.set,
                seed=cfg.seed,
                method=cfg.method or "league",
                init_skills=cfg.init_skills,
                **{"curriculum.budget_steps": cfg.budget},
            )
            _check_start(league)  # before the run directory exists
            run = RunDir.create(
                league.runs_dir, task_id, league.method, league.seed, dump_config(league)
            )
    except (ConfigError, RunError, SkillLibraryError) as e:
        if debugging():
            raise
        print(f"league-ms train: error: {e}", file=sys.stderr)
        return 2
    print(f"run directory: {run.path}")
    if league.sim_backend == "cpu":
        # the learner shares the cores with the env workers; one thread each is fastest
        torch.set_num_threads(1)
    runner = method_runner(league.method)
    try:
        state = runner(league, run, resume=cfg.resume is not None, progress=cfg.progress)
    except KeyboardInterrupt:
        print(_interrupted(run, fresh=cfg.resume is None), file=sys.stderr)
        return EXIT_INTERRUPTED
    except BaseException:
        if cfg.resume is None:
            run.discard_if_unused()  # a failed start leaves no empty run directory behind
        raise
    records = run.metrics()
    plot_progress(records, run.plots_dir / "progress.png", f"LEAGUE {league.task}")
    plot_proficiency(records, run.plots_dir / "proficiency.png", f"skills in {league.task}")
    evals = [r for r in records if r["kind"] == "eval"]
    last = evals[-1] if evals else None
    print(
        f"rounds {state.round}, env steps {state.env_steps}, converged {state.converged}, "
        f"wall {state.wall_s:.0f} s"
        + (
            f", eval progress {last['progress_mean']:.3f}, success {last['success_rate']:.2f}"
            if last
            else ""
        )
    )
    if (run.path / "skills").is_dir():
        print(f"skills: {run.path / 'skills'}")
    print(f"plots: {run.plots_dir}")
    return 0


def _interrupted(run: Any, fresh: bool) -> str:
    """What Ctrl-C left: the last checkpoint (written atomically, so it is whole: an interrupted
    write removed its temporary file, or left it for --resume to sweep) and how to resume."""
    import datetime as dt

    ckpt = run.latest_checkpoint
    if ckpt.is_file():
        saved = dt.datetime.fromtimestamp(ckpt.stat().st_mtime).strftime("%H:%M:%S")
        return (
            f"league-ms train: interrupted; the last checkpoint {ckpt} (saved {saved}) is "
            f"intact\n  resume with: league-ms train --resume {run.path}"
        )
    if fresh and run.discard_if_unused():
        return f"league-ms train: interrupted before the first checkpoint; removed {run.path}"
    return f"league-ms train: interrupted before the first checkpoint of {run.path}; no resume"
