"""`league-ms bench motion`: the transition motion primitive over random scenes per task.

For every task and scene (`env.reset(seed=seed + i)`), one approach is planned to each of the
task's target objects: 0.04 m above it, gripper down, yaw aligned (paper Sec. III-B). With
`execute` the approaches run back to back in the simulator, each starting where the previous one
ended (as in a plan of skills), and every executed joint trace is re-checked at 1 cm resolution
against the collision model; without it every plan starts from the reset configuration.

Reported per task: success rate and the statuses of failures, median and p90 of planning +
simplification time (the issue's target: median < 50 ms), IK and dense re-check times, joint
path length, and the share of all planning time spent inside collision checks.
"""

from __future__ import annotations

import statistics
import time
from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np
from rich.progress import Progress

from league_ms.bench.tables import report_table

DEFAULT_TARGETS: dict[str, tuple[str, ...]] = {
    "StackAtTarget-v0": ("cube1", "cube2", "target", "table"),
    "PegInHole-v0": ("peg1", "peg2"),
    "StowHammer-v0": ("hammer0", "hammer1", "cabinet0", "cabinet1"),
    "StackCube-v1": ("cubeA", "cubeB"),
}
"""Objects approached per task. PegInHole's holes are left out: they lie inside the block (side
holes), so "0.04 m above" them is inside an obstacle by construction (goal_in_collision)."""

COLUMNS: dict[str, str] = {
    "task": "task",
    "plans": "plans",
    "success": "success %",
    "failures": "failures",
    "ps_median_ms": "plan+simpl med ms",
    "ps_p90_ms": "p90 ms",
    "ik_median_ms": "IK med ms",
    "check_median_ms": "dense check med ms",
    "total_median_ms": "total med ms",
    "path_rad": "path med rad",
    "collision_share": "collision share %",
    "reached": "reached %",
    "trace_free": "trace free %",
}
"""Row keys and their table headers."""


@dataclass
class BenchMotionConfig:
    """Plan (and optionally execute) approach motions over random scenes of each task."""

    tasks: tuple[str, ...] = ("StackAtTarget-v0", "PegInHole-v0", "StowHammer-v0", "StackCube-v1")
    """ManiSkill env ids (LEAGUE tasks or ManiSkill tasks with a Panda)"""
    scenes: int = 100
    """random scenes (reset seeds) per task"""
    seed: int = 0
    """first reset seed; scene i uses seed + i; also seeds OMPL"""
    planner: str = "RRTConnect"
    """OMPL geometric planner (league_ms.motion.planner.PLANNERS)"""
    time_limit: float = 1.0
    """seconds per OMPL search"""
    execute: bool = False
    """also execute the approaches in the simulator, chained, and check reach and collisions"""
    out: str | None = None
    """if set, also write the table as markdown to this path"""


def _register_league_tasks() -> None:
    """Import every module of the `tasks` package: each registers its env id with gymnasium."""
    import importlib
    import pkgutil

    import tasks

    for module in pkgutil.iter_modules(tasks.__path__):
        importlib.import_module(f"tasks.{module.name}")


def _targets(env: Any, task: str) -> tuple[str, ...]:
    if task in DEFAULT_TARGETS:
        return DEFAULT_TARGETS[task]
    base = env.unwrapped
    if hasattr(base, "objects"):
        return tuple(o.name for o in base.objects)
    skip = {"table-workspace", "ground"}
    return tuple(n for n in base.scene.actors if n not in skip)


def _percentile(values: list[float], q: float) -> float | None:
    return float(np.percentile(values, q)) if values else None


def _median(values: list[float]) -> float | None:
    return statistics.median(values) if values else None


def bench_task(task: str, cfg: BenchMotionConfig, progress: Progress | None = None) -> dict:
    """Run one task's scenes; return its table row (times in ms)."""
    import gymnasium as gym
    import mani_skill.envs  # noqa: F401 (registers ManiSkill's tasks)

    from league_ms.motion.approach import ApproachConfig, plan_approach
    from league_ms.motion.collision import CollisionChecker
    from league_ms.motion.planner import PlannerConfig, seed_ompl
    from league_ms.motion.primitive import approach_requests, execute_approaches
    from league_ms.motion.robot_model import load_panda_model

    _register_league_tasks()
    seed_ompl(cfg.seed)
    approach = ApproachConfig(planner=PlannerConfig(cfg.planner, time_limit=cfg.time_limit))
    kwargs: dict[str, Any] = {"obs_mode": "state", "render_backend": "none"}
    if task.startswith("StackCube"):
        kwargs |= {"robot_uids": "panda", "control_mode": "pd_ee_target_delta_pose"}
    env = gym.make(task, **kwargs)
    results, reached, trace_free = [], [], []
    reset_errors: list[str] = []
    try:
        targets = _targets(env, task)
        bar = progress.add_task(task, total=cfg.scenes) if progress else None
        for i in range(cfg.scenes):
            try:
                env.reset(seed=cfg.seed + i)
            except Exception as err:  # a task that cannot build this scene is not a motion failure
                reset_errors.append(f"seed {cfg.seed + i}: {type(err).__name__}")
                if progress is not None and bar is not None:
                    progress.advance(bar)
                continue
            for name in targets:
                if not cfg.execute:
                    env.reset(seed=cfg.seed + i)  # every plan from the reset configuration
                (request,) = approach_requests(env, name, approach)
                plan = plan_approach(request, approach)
                results.append(plan)
                if cfg.execute and plan.ok:
                    (report,) = execute_approaches(env, [plan], approach)
                    reached.append(report.reached)
                    checker = CollisionChecker(
                        load_panda_model(request.scene.urdf_path), request.scene
                    )
                    trace_free.append(checker.first_invalid_state(report.qpos_trace) is None)
            if progress is not None and bar is not None:
                progress.advance(bar)
    finally:
        env.close()
    ok = [r for r in results if r.ok]
    failures = Counter(r.status.value for r in results if not r.ok)
    if reset_errors:
        failures[f"scenes skipped (reset failed: {'; '.join(reset_errors[:3])})"] = len(
            reset_errors
        )
    total_time = sum(r.timings.total for r in results)
    return {
        "task": task,
        "plans": len(results),
        "success": 100.0 * len(ok) / max(1, len(results)),
        "failures": ", ".join(f"{k} {v}" for k, v in sorted(failures.items())) or "-",
        "ps_median_ms": _median([1e3 * r.timings.plan_and_simplify for r in ok]),
        "ps_p90_ms": _percentile([1e3 * r.timings.plan_and_simplify for r in ok], 90),
        "ik_median_ms": _median([1e3 * r.timings.ik for r in results]),
        "check_median_ms": _median([1e3 * r.timings.check for r in ok]),
        "total_median_ms": _median([1e3 * r.timings.total for r in ok]),
        "path_rad": _median([r.path_length for r in ok]),
        "collision_share": 100.0 * sum(r.timings.collision for r in results) / total_time
        if total_time > 0
        else None,
        "reached": 100.0 * float(np.mean(reached)) if reached else None,
        "trace_free": 100.0 * float(np.mean(trace_free)) if trace_free else None,
    }


def main(cfg: BenchMotionConfig) -> list[dict]:
    """Run the benchmark; print a table, optionally write it as markdown, return the rows."""
    if cfg.scenes < 1:
        raise ValueError(f"scenes must be >= 1, got {cfg.scenes}")
    from league_ms.motion.planner import PlannerConfig

    PlannerConfig(cfg.planner, time_limit=cfg.time_limit)  # validates the planner name early
    t0 = time.perf_counter()
    with Progress(transient=True) as progress:
        rows = [bench_task(task, cfg, progress) for task in cfg.tasks]
    report_table(
        rows,
        COLUMNS,
        f"bench motion: {cfg.scenes} scenes per task, {cfg.planner}, time limit "
        f"{cfg.time_limit:g} s, seed {cfg.seed}, execute={cfg.execute} "
        f"({time.perf_counter() - t0:.0f} s)",
        left=("task", "failures"),
        min_width=190,
        digits=1,
        out=cfg.out,
    )
    return rows


if __name__ == "__main__":
    import tyro

    main(tyro.cli(BenchMotionConfig))
