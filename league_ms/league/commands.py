"""`league-ms train | eval | solve | tasks`: typed CLI configs and their entry functions."""

from __future__ import annotations

import re
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Annotated, Any

import torch
import tyro

from league_ms.config import ConfigError, apply_overrides, dump_config, load_config
from league_ms.league.config import LeagueConfig
from league_ms.methods import METHODS, method_runner

CONFIG_DIR = Path(__file__).resolve().parents[2] / "configs"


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
    raise SystemExit(f"league-ms: unknown task {name!r}; registered: {', '.join(ids)}")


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
        out[key.strip()] = yaml.safe_load(value)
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

    task: Annotated[str, tyro.conf.Positional] = "StackAtTarget"
    """task name, e.g. StackAtTarget (see `league-ms tasks`)"""
    method: str = "league"
    """league, or a baseline (listed by `league-ms tasks`)"""
    config: str | None = None
    """YAML config (default: configs/<task>.yaml)"""
    seed: int | None = None
    budget: int | None = None
    """total env steps (curriculum.budget_steps)"""
    init_skills: str | None = None
    """a skill library to start from (e.g. a StowHammer run's skills/ for MakeCoffee)"""
    resume: str | None = None
    """continue an interrupted run directory from its last checkpoint"""
    set: tuple[str, ...] = ()
    """config overrides KEY=VALUE, e.g. --set curriculum.train_steps=2000 execution.horizon=80"""
    progress: bool = True


def train_main(cfg: TrainConfig) -> int:
    from league_ms.league.plots import plot_proficiency, plot_progress
    from league_ms.league.runs import RunDir, RunError

    try:
        if cfg.resume:
            run = RunDir.open(cfg.resume)
            league = load_config(run.config_path, LeagueConfig)
            if cfg.budget is not None:
                league = apply_overrides(league, {"curriculum.budget_steps": cfg.budget})
        else:
            task_id = resolve_task(cfg.task)
            league = load_league_config(
                task_id,
                cfg.config,
                cfg.set,
                seed=cfg.seed,
                method=cfg.method,
                init_skills=cfg.init_skills,
                **{"curriculum.budget_steps": cfg.budget},
            )
            if league.method not in METHODS:
                raise ConfigError(
                    f"unknown method {league.method!r}; methods: {', '.join(METHODS)}"
                )
            run = RunDir.create(
                league.runs_dir, task_id, league.method, league.seed, dump_config(league)
            )
    except (ConfigError, RunError) as e:
        print(f"league-ms train: error: {e}", file=sys.stderr)
        return 2
    print(f"run directory: {run.path}")
    if league.sim_backend == "cpu":
        # the learner shares the cores with the env workers; one thread each is fastest
        torch.set_num_threads(1)
    runner = method_runner(league.method)
    state = runner(league, run, resume=cfg.resume is not None, progress=cfg.progress)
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


# ------------------------------------------------------------------------------- eval, solve


def load_skills(env: Any, source: str, fallback_scripted: bool = False) -> dict[str, Any]:
    """Skill policies for every operator of `env` from a library dir, a run dir, or 'scripted'."""
    from league_ms.envs.skill_env import SkillObservation
    from league_ms.league.skills import LearnedSkill, ScriptedSkill, scripted_skills
    from league_ms.skills.library import SkillLibrary

    if source == "scripted":
        return scripted_skills(env)
    root = Path(source)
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
        raise SystemExit(
            f"league-ms: {root} has no skill for {', '.join(missing)} (has: "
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
    from league_ms.envs.skill_env import make_task_env
    from league_ms.league.evaluation import evaluate_goal
    from league_ms.league.video import record_frames, write_video

    task_id = resolve_task(cfg.task)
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
    from league_ms.envs.skill_env import make_task_env
    from league_ms.league.execution import try_solve_task
    from league_ms.league.video import record_frames, write_video

    task_id = resolve_task(cfg.task)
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
    from league_ms.envs.skill_env import make_task_env
    from league_ms.league.evaluation import evaluate_goal
    from league_ms.league.plots import plot_episode_progress
    from league_ms.league.video import record_frames, write_video

    task_id = resolve_task(cfg.task)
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
