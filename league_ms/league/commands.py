"""`league-ms eval | solve | tasks | demo` and what every command shares: task names, the run
config of a task (`load_league_config`), skills from a library or the task's scripts.

`league-ms train` is league_ms.league.train_command."""

from __future__ import annotations

import re
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Annotated, Any, Literal

import tyro

from league_ms.config import ConfigError, apply_overrides, load_config
from league_ms.league.config import LeagueConfig
from league_ms.methods import METHODS

CONFIG_DIR = Path(__file__).resolve().parents[2] / "configs"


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
    approach: Literal["motion", "scripted", "none"] | None = None
    """transition primitives: motion (OMPL), scripted or none (default: as the skills were
    trained, from the config.yaml beside them, else the task config's)"""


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


def _exec_config(
    task_id: str, horizon: int | None, skills: str = "scripted", approach: str | None = None
):
    """How to execute `skills`: as the run that trained them did (its config.yaml beside the
    library or the run's skills/ folder), else as the task's shipped config says; `horizon` and
    `approach` override it."""
    trained = Path(skills) / "config.yaml"
    if skills != "scripted" and trained.is_file():
        league = load_config(trained, LeagueConfig)
    else:
        league = load_league_config(task_id, None)
    execution = league.execution if horizon is None else replace(league.execution, horizon=horizon)
    return execution if approach is None else replace(execution, approach=approach)


def eval_main(cfg: EvalCLIConfig) -> int:
    from league_ms.envs.factory import make_task_env
    from league_ms.league.evaluation import evaluate_goal, format_attempts
    from league_ms.league.video import record_frames, write_video

    task_id = resolve_task(cfg.task)
    _check_run_args("eval", task_id, cfg.goal, cfg.episodes, cfg.seed, cfg.horizon, cfg.skills)
    exec_cfg = _exec_config(task_id, cfg.horizon, cfg.skills, cfg.approach)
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
        print(f"  skill successes / attempts: {format_attempts(ev.attempts)}")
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
