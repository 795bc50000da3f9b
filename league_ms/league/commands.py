"""`league-ms train | eval | solve | tasks`: typed CLI configs and their entry functions."""

from __future__ import annotations

import re
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Annotated, Any

import torch
import tyro

from league_ms.cli import debugging
from league_ms.config import ConfigError, apply_overrides, dump_config, load_config, to_dict
from league_ms.league.config import LeagueConfig
from league_ms.methods import METHODS, method_runner

CONFIG_DIR = Path(__file__).resolve().parents[2] / "configs"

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


class UnknownTaskError(ConfigError):
    """A task name that no registered task matches."""


def registered_tasks() -> dict[str, type]:
    """Env id -> class of every registered LEAGUE task."""
    from mani_skill.utils.registration import REGISTERED_ENVS

    import tasks  # noqa: F401  (registers the task envs)
    from league_ms.envs.base import LeagueTaskEnv

    return {
        uid: spec.cls
        for uid, spec in sorted(REGISTERED_ENVS.items())
        if isinstance(spec.cls, type) and issubclass(spec.cls, LeagueTaskEnv)
    }


def resolve_task(name: str) -> str:
    """'StackAtTarget', 'stack_at_target' or 'StackAtTarget-v0' -> the registered env id."""
    ids = registered_tasks()
    if name in ids:
        return name
    key = name.replace("_", "").replace("-", "").lower()
    for uid in ids:
        if uid.split("-v")[0].lower() == key or uid.replace("-", "").lower() == key:
            return uid
    raise UnknownTaskError(f"unknown task {name!r}; registered: {', '.join(ids)}")


def snake(task_id: str) -> str:
    stem = task_id.split("-v")[0]
    return re.sub(r"(?<!^)(?=[A-Z])", "_", stem).lower()


def _parse_sets(sets: tuple[str, ...]) -> dict[str, Any]:
    import yaml

    out = {}
    for item in sets:
        if "=" not in item:
            raise ConfigError(
                f"--set {item!r}: expected KEY=VALUE (e.g. curriculum.train_steps=2000)"
            )
        key, value = item.split("=", 1)
        key = key.strip()
        if not key or any(not part for part in key.split(".")):
            raise ConfigError(f"--set {item!r}: the key is empty (expected e.g. sac.gamma=0.9)")
        try:
            out[key] = yaml.safe_load(value)
        except yaml.YAMLError as e:
            problem = getattr(e, "problem", None) or str(e).splitlines()[0]
            raise ConfigError(f"--set {item!r}: the value is not valid YAML ({problem})") from None
    return out


def load_league_config(
    task_id: str, config: str | None, sets: tuple[str, ...] = (), **overrides: Any
) -> LeagueConfig:
    """configs/<task>.yaml (or `config`), then `--set` overrides, then explicit flags."""
    path = Path(config) if config else CONFIG_DIR / f"{snake(task_id)}.yaml"
    if config is None and not path.is_file():
        cfg = LeagueConfig()
    else:
        cfg = load_config(path, LeagueConfig)
    cfg = replace(cfg, task=task_id)
    cfg = apply_overrides(cfg, _parse_sets(sets), "--set")
    flags = {k: v for k, v in overrides.items() if v is not None}
    return apply_overrides(cfg, flags, "command line")


# ------------------------------------------------------------------------------------ train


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


# ------------------------------------------------------------------------------- eval, solve


def load_skills(env: Any, source: str, fallback_scripted: bool = False) -> dict[str, Any]:
    """Skill policies for every operator of `env` from a library dir, a run dir, or 'scripted'."""
    from league_ms.envs.extract import SkillObservation
    from league_ms.league.skills import LearnedSkill, ScriptedSkill, scripted_skills
    from league_ms.learning.library import SkillLibrary, SkillLibraryError

    if source == "scripted":
        return scripted_skills(env)
    root = Path(source)
    if not root.is_dir():
        raise SkillLibraryError(
            f"{source}: no such skill library or run directory (or pass 'scripted')"
        )
    full_state = False
    if (root / "config.yaml").is_file():  # the training run's config: what the skills observe
        full_state = load_config(root / "config.yaml", LeagueConfig).curriculum.full_state
    if (root / "skills").is_dir():  # a run directory
        root = root / "skills"
    library = SkillLibrary(root)
    skills: dict[str, Any] = {}
    for op in env.operators:
        if op.name in library:
            layout = SkillObservation(env, op.name, full_state).layout
            learner = library.load(op, layout, env.device).learner
            skills[op.name] = LearnedSkill(op.name, learner, full_state)
        elif fallback_scripted:
            skills[op.name] = ScriptedSkill(op.name)
    missing = [op.name for op in env.operators if op.name not in skills]
    if missing:
        raise SkillLibraryError(
            f"{root} has no skill for {', '.join(missing)} (has: "
            f"{', '.join(library.names()) or 'nothing'}); pass --scripted-fallback to use "
            f"scripted skills for those"
        )
    return skills


@dataclass(frozen=True)
class EvalCLIConfig:
    """Evaluate skills (a run directory or a skill library) on a task's goals, without learning."""

    skills: Annotated[str, tyro.conf.Positional]
    """a run directory, a skill library, or 'scripted'"""
    task: str = "StackAtTarget"
    goal: tuple[str, ...] = ()
    """goals to evaluate (default: every goal of the task)"""
    episodes: int = 10
    seed: int = 10_000
    horizon: int | None = None
    """skill horizon H (default: the task config's)"""
    video: bool = False
    """write a video of each goal's first episode next to the results"""
    out: str | None = None
    """write the results table (Markdown) here"""
    scripted_fallback: bool = False


def _task_goals(task_id: str) -> tuple[str, ...]:
    """The goals of a registered task, read from its PDDL files (no simulator)."""
    from league_ms.envs.base import load_task_symbols

    return tuple(load_task_symbols(Path(registered_tasks()[task_id].PDDL_DIR)).problems)


def _check_run_args(
    command: str,
    task_id: str,
    goals: tuple[str, ...] = (),
    episodes: int | None = None,
    seed: int | None = None,
    horizon: int | None = None,
    skills: str = "scripted",
) -> None:
    """eval / solve / demo arguments, checked before any env is made (ConfigError naming the
    flag and its value)."""
    from league_ms.learning.library import SkillLibraryError

    if skills != "scripted" and not Path(skills).is_dir():
        raise SkillLibraryError(
            f"{skills}: no such skill library or run directory (or pass 'scripted')"
        )
    if episodes is not None and episodes < 1:
        raise ConfigError(f"{command} --episodes must be >= 1, got {episodes}")
    if seed is not None and seed < 0:
        raise ConfigError(f"{command} --seed must be >= 0 (episode seeds are seed + e), got {seed}")
    if horizon is not None and horizon < 1:
        raise ConfigError(f"{command} --horizon must be >= 1, got {horizon}")
    known = _task_goals(task_id)
    unknown = [g for g in goals if g not in known]
    if unknown:
        raise ConfigError(
            f"{command} --goal {unknown[0]!r} is not a goal of {task_id} (goals: "
            f"{', '.join(known)})"
        )


def _exec_config(task_id: str, horizon: int | None, skills: str = "scripted"):
    """How to execute `skills`: as the run that trained them did (its config.yaml beside the
    library or the run's skills/ folder), else as the task's shipped config says."""
    trained = Path(skills) / "config.yaml"
    if skills != "scripted" and trained.is_file():
        league = load_config(trained, LeagueConfig)
    else:
        league = load_league_config(task_id, None)
    return league.execution if horizon is None else replace(league.execution, horizon=horizon)


def eval_main(cfg: EvalCLIConfig) -> int:
    from league_ms.envs.factory import make_task_env
    from league_ms.league.evaluation import evaluate_goal
    from league_ms.league.video import record_frames, write_video

    task_id = resolve_task(cfg.task)
    _check_run_args("eval", task_id, cfg.goal, cfg.episodes, cfg.seed, cfg.horizon, cfg.skills)
    exec_cfg = _exec_config(task_id, cfg.horizon, cfg.skills)
    kwargs: dict[str, Any] = {}
    if cfg.video:
        kwargs = {"render_mode": "rgb_array", "render_backend": "cpu"}
    env = make_task_env(task_id, **kwargs)
    skills = load_skills(env, cfg.skills, cfg.scripted_fallback)
    goals = cfg.goal or env.goal_names
    rows = []
    out_dir = (
        Path(cfg.out).parent if cfg.out else Path(cfg.skills if cfg.skills != "scripted" else ".")
    )
    for goal in goals:
        frames: list = []
        if cfg.video:
            env.set_goal(goal)
            env.reset(seed=cfg.seed)
            with record_frames(env, frames):
                evaluate_goal(env, skills, goal, 1, cfg.seed, exec_cfg)
            path = write_video(frames, out_dir / f"eval_{snake(task_id)}_{goal}.mp4")
            print(f"video: {path}")
        ev = evaluate_goal(env, skills, goal, cfg.episodes, cfg.seed, exec_cfg)
        rows.append(ev.record())
        print(
            f"{task_id} goal {goal}: task progress {ev.progress_mean:.3f} "
            f"+- {ev.progress_std:.3f}, success {ev.success_rate:.2f} over {cfg.episodes} episodes"
        )
    env.close()
    if cfg.out:
        lines = ["| goal | episodes | task progress | success |", "|---|---|---|---|"]
        lines += [
            f"| {r['goal']} | {r['episodes']} | {r['progress_mean']:.3f} "
            f"+- {r['progress_std']:.3f} | {r['success_rate']:.2f} |"
            for r in rows
        ]
        Path(cfg.out).parent.mkdir(parents=True, exist_ok=True)
        Path(cfg.out).write_text("\n".join(lines) + "\n")
    return 0


@dataclass(frozen=True)
class SolveConfig:
    """Plan and execute a task once, printing the plan and each skill's outcome."""

    task: Annotated[str, tyro.conf.Positional] = "StackAtTarget"
    skills: str = "scripted"
    """a skill library / run directory, or 'scripted'"""
    goal: str = "train"
    seed: int = 0
    video: str | None = None
    """write an mp4 of the execution here"""
    horizon: int | None = None
    scripted_fallback: bool = False


def solve_main(cfg: SolveConfig) -> int:
    from league_ms.envs.factory import make_task_env
    from league_ms.league.execution import try_solve_task
    from league_ms.league.video import record_frames, write_video

    task_id = resolve_task(cfg.task)
    _check_run_args("solve", task_id, (cfg.goal,), None, cfg.seed, cfg.horizon, cfg.skills)
    exec_cfg = _exec_config(task_id, cfg.horizon, cfg.skills)
    kwargs: dict[str, Any] = {"goal": cfg.goal}
    if cfg.video:
        kwargs.update(render_mode="rgb_array", render_backend="cpu")
    env = make_task_env(task_id, **kwargs)
    skills = load_skills(env, cfg.skills, cfg.scripted_fallback)
    env.reset(seed=cfg.seed)
    print(f"{task_id}, goal {cfg.goal}, seed {cfg.seed}")
    print(f"initial state: {', '.join(sorted(map(str, env.symbolic_state(0))))}")
    frames: list = []
    if cfg.video:
        with record_frames(env, frames):
            result = try_solve_task(env, skills, exec_cfg)
    else:
        result = try_solve_task(env, skills, exec_cfg)
    if 0 in result.plan_errors:
        print(f"no plan: {result.plan_errors[0]}")
    print(f"plan ({len(result.plans[0])} steps): {', '.join(map(str, result.plans[0]))}")
    for a in result.attempts:
        status = "ok" if a.success else "FAILED"
        print(f"  {a.ground_op!s:<28} {status:<6} {a.steps:4d} steps  R_psi {a.reward:.3f}")
    print(
        f"success {bool(result.success[0])}, task progress {float(result.progress[0]):.3f}, "
        f"env steps {result.env_steps}"
    )
    if cfg.video:
        print(f"video: {write_video(frames, cfg.video)}")
    env.close()
    return 0 if bool(result.success[0]) else 1


@dataclass(frozen=True)
class TasksConfig:
    """List the registered LEAGUE tasks, their operators and goals."""

    verbose: bool = field(default=False)
    """also print each operator's PRE / EFF+ / EFF-"""


def tasks_main(cfg: TasksConfig) -> int:
    from league_ms.envs.base import load_task_symbols

    for uid, cls in registered_tasks().items():
        symbols = load_task_symbols(Path(cls.PDDL_DIR))
        ops = symbols.domain.operators.values()
        print(f"{uid}  ({cls.__name__}, PDDL {cls.PDDL_DIR})")
        print(f"  operators: {', '.join(str(op) for op in ops)}")
        if cfg.verbose:
            for op in ops:
                print(f"    {op.name}: PRE {sorted(map(str, op.preconditions))}")
                print(f"      EFF+ {sorted(map(str, op.add_effects))}")
                print(f"      EFF- {sorted(map(str, op.delete_effects))}")
        print(f"  goals: {', '.join(symbols.problems)}")
    print(f"methods: {', '.join(METHODS)}")
    return 0


# ------------------------------------------------------------------------------------ demo


@dataclass(frozen=True)
class DemoConfig:
    """The demo: shipped StackAtTarget skills solve seeded episodes; a video and a plot."""

    skills: str = "skills/stack_at_target"
    """the skill library to load"""
    task: str = "StackAtTarget"
    episodes: int = 10
    seed: int = 0
    out: str = "demo"
    """folder for stack_at_target.mp4 and progress.png"""
    video: bool = True
    resolution: int = 320
    """video frame size (px); rendering runs on the CPU here"""


def demo_main(cfg: DemoConfig) -> int:
    from league_ms.envs.factory import make_task_env
    from league_ms.league.evaluation import evaluate_goal
    from league_ms.league.plots import plot_episode_progress
    from league_ms.league.video import record_frames, write_video

    task_id = resolve_task(cfg.task)
    _check_run_args("demo", task_id, (), cfg.episodes, cfg.seed)
    if cfg.resolution < 16:
        raise ConfigError(f"demo --resolution must be >= 16 px, got {cfg.resolution}")
    if cfg.skills != "scripted" and not Path(cfg.skills).is_dir():
        print(
            f"league-ms demo: no skill library at {cfg.skills}; train one with "
            f"`league-ms train {cfg.task}` and point --skills at its run's skills/ folder",
            file=sys.stderr,
        )
        return 2
    exec_cfg = _exec_config(task_id, None, cfg.skills)
    out = Path(cfg.out)
    kwargs: dict[str, Any] = {}
    if cfg.video:
        size = {"width": cfg.resolution, "height": cfg.resolution}
        kwargs = {
            "render_mode": "rgb_array",
            "render_backend": "cpu",
            "human_render_camera_configs": size,
        }
    env = make_task_env(task_id, **kwargs)
    skills = load_skills(env, cfg.skills)
    print(f"{task_id}: skills {', '.join(skills)} from {cfg.skills}")

    def report(done: int, result: Any) -> None:
        plan = ", ".join(map(str, result.plans[0]))
        print(
            f"  episode {done:2d} (seed {cfg.seed + done - 1}): progress "
            f"{float(result.progress[0]):.2f}, success {bool(result.success[0])}  [{plan}]"
        )

    frames: list = []
    if cfg.video:  # the first episode is filmed (every simulator step, approach included)
        with record_frames(env, frames):
            first = evaluate_goal(env, skills, env.goal_name, 1, cfg.seed, exec_cfg, report)
        rest = evaluate_goal(
            env,
            skills,
            env.goal_name,
            cfg.episodes - 1,
            cfg.seed + 1,
            exec_cfg,
            lambda d, r: report(d + 1, r),
        )
        progress, success = first.progress + rest.progress, first.success + rest.success
    else:
        ev = evaluate_goal(env, skills, env.goal_name, cfg.episodes, cfg.seed, exec_cfg, report)
        progress, success = ev.progress, ev.success
    env.close()
    mean = sum(progress) / len(progress)
    print(
        f"task progress {mean:.3f} (mean over {len(progress)} episodes), "
        f"success {sum(success)}/{len(success)}"
    )
    plot = plot_episode_progress(progress, success, out / "progress.png", f"{task_id} demo")
    print(f"plot: {plot}")
    if cfg.video:
        print(f"video: {write_video(frames, out / f'{snake(task_id)}.mp4')}")
    return 0
