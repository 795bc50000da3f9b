"""`league-ms real TASK --config configs/real/<task>.yaml --skills DIR|scripted
[--source images:DIR|sim|realsense] [--dry-run] [--out DIR]`.

Sources and robots:

- `sim` (default): a second simulator env, reset with `--seed`, is the "real" scene and the robot
  (`SimRobot`); its tagged renders are what perception sees. The planning env starts from a
  different seed, so it knows only what it perceives.
- `images:DIR`: recorded frames (`ImageFolderSource`), `--frames` per step in file order.
- `realsense`: a RealSense colour stream at the config camera's resolution (`pyrealsense2`).

With `--dry-run` and a camera source, no robot is connected: a `RecordingRobot` starts at the
rest pose and "arrives" at each trajectory's end. Without it, `--robot-ip` names the Franka
(`pylibfranka`). Every run writes, per step, the checked joint trajectory (JSON + CSV) and an
annotated image, plus `report.json` and `meta.json`, to `--out` (default
runs/real/<task>/<time>).
"""

from __future__ import annotations

import datetime as dt
import json
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Annotated, Any

import tyro

CONFIG_DIR = Path(__file__).resolve().parents[2] / "configs" / "real"
"""configs/real/ of the repository (the default `--config` is <task>.yaml there)."""


@dataclass(frozen=True)
class RealConfig:
    """Run a task on the real robot (or its simulated stand-in): perceive, sync, plan, simulate
    each skill, execute its joint trajectory open-loop."""

    task: Annotated[str, tyro.conf.Positional]
    """task name, e.g. StackThreeAtTarget or StowObject"""
    config: str | None = None
    """perception YAML (default: configs/real/<task>.yaml)"""
    skills: str = "scripted"
    """a skill library / run directory, or 'scripted'"""
    source: str = "sim"
    """images:DIR | sim | realsense"""
    dry_run: bool = False
    """never connect to a robot (camera sources drive a RecordingRobot)"""
    out: str | None = None
    """output directory (default runs/real/<task>/<time>)"""
    goal: str = "train"
    seed: int = 0
    """seed of the simulated real scene (--source sim) and of the planning env (+1)"""
    max_steps: int = 20
    """skills executed at most"""
    frames: int | None = None
    """frames perceived per step (default: the config's filter window)"""
    horizon: int | None = None
    """skill horizon H (default: the task's league config)"""
    time_scale: float = 2.0
    """execute trajectories this many times slower than simulated"""
    max_stretch: float = 4.0
    """slow the parts the robot's limits refuse down by at most this much more"""
    robot_ip: str | None = None
    """Franka controller address (needed without --dry-run for camera sources)"""
    supersample: int = 2
    """render supersampling of --source sim (2: sharper tag edges, 4x the render time)"""
    scripted_fallback: bool = False
    """use scripted skills for operators the skill library lacks"""


def _source_kind(source: str) -> tuple[str, str | None]:
    if source in ("sim", "realsense"):
        return source, None
    if source.startswith("images:") and len(source) > len("images:"):
        return "images", source[len("images:") :]
    raise ValueError(f"--source {source!r}: expected images:DIR, sim or realsense")


def default_out_dir(task_id: str) -> Path:
    from league_ms.league.commands import snake

    stamp = dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    return Path("runs") / "real" / snake(task_id) / stamp


class RealSession:
    """Everything one `league-ms real` run builds; `close()` releases envs and devices."""

    def __init__(self, cfg: RealConfig) -> None:
        from league_ms.envs.base import REST_QPOS
        from league_ms.envs.factory import make_task_env
        from league_ms.league.commands import _exec_config, load_skills, resolve_task, snake
        from league_ms.perception import Perceiver, load_perception_config
        from league_ms.perception.sources import ImageFolderSource, RealSenseSource
        from league_ms.real.bindings import required_objects, resolve_bindings
        from league_ms.real.dry_run import RecordingRobot
        from league_ms.real.franka import FrankaConfig, FrankaRobot
        from league_ms.real.loop import RealLoopConfig
        from league_ms.real.sim_camera import SimTagSource
        from league_ms.real.sim_robot import SimRobot

        self.cfg = cfg
        self._closers: list[Any] = []
        kind, folder = _source_kind(cfg.source)
        if kind != "sim" and not cfg.dry_run and not cfg.robot_ip:
            raise ValueError(
                f"--source {cfg.source} without --dry-run drives the Franka: pass --robot-ip"
            )
        self.task_id = resolve_task(cfg.task)
        path = Path(cfg.config) if cfg.config else CONFIG_DIR / f"{snake(self.task_id)}.yaml"
        self.env = make_task_env(self.task_id, goal=cfg.goal)
        self._closers.append(self.env)
        self.env.reset(seed=cfg.seed + 1)
        self.perception = load_perception_config(path, required_objects(self.env))
        self.config_path = path
        self.bindings = resolve_bindings(self.env, self.perception)
        self.skills = load_skills(self.env, cfg.skills, cfg.scripted_fallback)
        cam = self.perception.camera
        if kind == "sim":
            self.robot: Any = SimRobot.make(self.task_id, cfg.seed, goal=cfg.goal)
            self.source: Any = SimTagSource(
                self.robot.env,
                self.perception,
                resolve_bindings(self.robot.env, self.perception),
                cfg.supersample,
            )
        else:
            if kind == "images":
                self.source = ImageFolderSource(folder)
            else:
                self.source = RealSenseSource(cam.width, cam.height)
            self._closers.append(self.source)
            if cfg.dry_run:
                self.robot = RecordingRobot(REST_QPOS[:7])
            else:
                self.robot = FrankaRobot(FrankaConfig(cfg.robot_ip or ""))
        self._closers.append(self.robot)
        # the skills run as the run that trained them ran them (its primitives, horizon)
        execution = _exec_config(self.task_id, cfg.horizon, cfg.skills)
        self.out_dir = Path(cfg.out) if cfg.out else default_out_dir(self.task_id)
        self.loop_config = RealLoopConfig(
            max_steps=cfg.max_steps,
            frames=cfg.frames,
            execution=execution,
            time_scale=cfg.time_scale,
            max_stretch=cfg.max_stretch,
            out_dir=self.out_dir,
        )
        self.perceiver = Perceiver(self.perception)

    def write_meta(self) -> Path:
        from league_ms.league.runs import git_revision, package_versions

        self.out_dir.mkdir(parents=True, exist_ok=True)
        meta = {
            "command": sys.argv,
            "config": asdict(self.cfg),
            "task": self.task_id,
            "perception_config": str(self.config_path),
            "bindings": self.bindings.describe(),
            "robot": self.robot.name,
            "git": git_revision(Path(__file__).parent),
            "packages": package_versions(),
            "started": dt.datetime.now().isoformat(timespec="seconds"),
        }
        path = self.out_dir / "meta.json"
        path.write_text(json.dumps(meta, indent=1))
        return path

    def close(self) -> None:
        while self._closers:
            self._closers.pop().close()


def _print_step(rec: Any) -> None:
    op = rec.operator
    what = f"{op}" if op is not None else "(no skill)"
    times = ", ".join(f"{k} {v:.1f}s" for k, v in rec.seconds.items())
    line = f"step {rec.index:2d}: {what:<28} {times}"
    if rec.execution is not None:
        line += f", tracking {rec.execution.max_tracking_error:.3f} rad"
    if rec.error:
        line += f"\n         {rec.error}"
    print(line, flush=True)


def real_main(cfg: RealConfig) -> int:
    """0: the goal holds; 1: the loop ended without it; 2: refused before or while running."""
    from league_ms.perception.errors import PerceptionError
    from league_ms.real.errors import RealError
    from league_ms.real.loop import LoopStatus, RealLoop

    try:
        session = RealSession(cfg)
    except (PerceptionError, RealError, ValueError) as e:
        from league_ms.cli import debugging

        if debugging():
            raise
        print(f"league-ms real: error: {e}", file=sys.stderr)
        return 2
    try:
        session.write_meta()
        print(
            f"{session.task_id} goal {cfg.goal}: source {cfg.source}, robot {session.robot.name}, "
            f"out {session.out_dir}"
        )
        for line in session.bindings.describe():
            print(f"  sync {line}")
        loop = RealLoop(
            session.env,
            session.skills,
            session.perceiver,
            session.source,
            session.robot,
            session.bindings,
            session.loop_config,
            on_step=_print_step,
        )
        report = loop.run()
    finally:
        session.close()
    print(f"{report.status.name}: {report.status.value}")
    if report.error is not None:
        print(f"league-ms real: {type(report.error).__name__}: {report.error}", file=sys.stderr)
    print(f"report: {session.out_dir / 'report.json'}")
    if report.status is LoopStatus.REFUSED:
        return 2
    return 0 if report.success else 1
