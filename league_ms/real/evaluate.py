"""Measure the real loop against ground truth: the simulator as the real robot, several seeds.

    python -m league_ms.real.evaluate StackThreeAtTarget --seeds 0 1 2 3 4

Per seed, the loop of `league-ms real --source sim --dry-run` runs with scripted (or library)
skills; after every sync the synced object poses are compared with the true poses of the
stand-in env, which a real setup never knows. Prints a Markdown table (success, skills, sync
error, tracking error, seconds per stage) that docs/benchmarks.md can take.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Annotated, Any

import numpy as np
import tyro

from league_ms.real.bindings import BindingKind, ObjectBinding
from league_ms.real.cli import RealConfig, RealSession


@dataclass(frozen=True)
class EvaluateConfig:
    """Run the sim-as-robot dry run over seeds and compare syncs with the true poses."""

    task: Annotated[str, tyro.conf.Positional] = "StackThreeAtTarget"
    """task name (its configs/real/<task>.yaml is used)"""
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    """seeds of the simulated real scene, one run each"""
    skills: str = "scripted"
    """a skill library / run directory, or 'scripted'"""
    max_steps: int = 20
    """skills executed at most per run"""
    horizon: int | None = None
    """skill horizon H (default: the task's league config)"""
    time_scale: float = 2.0
    """execute trajectories this many times slower than simulated"""
    supersample: int = 2
    """render supersampling of the simulated camera"""


@dataclass
class SeedResult:
    seed: int
    status: str
    skills: int
    confirmed: int
    sync_error_mm: list[float]
    sync_error_deg: list[float]
    tracking_rad: list[float]
    seconds: dict[str, list[float]]
    wall_s: float


def _true_pose(env: Any, binding: ObjectBinding) -> np.ndarray:
    from league_ms.real.sync import matrix_of

    scene = env.scene
    if binding.kind is BindingKind.ACTOR:
        return matrix_of(scene.actors[binding.entity].pose.raw_pose[0])
    return matrix_of(scene.articulations[binding.entity].pose.raw_pose[0])


def run_seed(cfg: EvaluateConfig, seed: int) -> SeedResult:
    from league_ms.perception.geometry import pose_distance
    from league_ms.real.loop import RealLoop

    real_cfg = RealConfig(
        cfg.task,
        skills=cfg.skills,
        seed=seed,
        dry_run=True,
        max_steps=cfg.max_steps,
        horizon=cfg.horizon,
        time_scale=cfg.time_scale,
        supersample=cfg.supersample,
    )
    session = RealSession(real_cfg)
    errs_mm: list[float] = []
    errs_deg: list[float] = []
    env = session.robot.env  # the stand-in: its poses are the ground truth

    def on_sync(rec: Any) -> None:
        if rec.sync is None:
            return
        for b in session.bindings.objects:
            if b.kind not in (BindingKind.ACTOR, BindingKind.ARTICULATION_ROOT):
                continue  # task-state positions have no orientation to compare
            if b.name not in rec.sync.objects:
                continue  # stowed in a closed drawer: kept at its simulated pose, not estimated
            dt, dr = pose_distance(rec.sync.objects[b.name].estimate, _true_pose(env, b))
            errs_mm.append(1000 * dt)
            errs_deg.append(dr)

    t0 = time.perf_counter()
    try:
        loop = RealLoop(
            session.env,
            session.skills,
            session.perceiver,
            session.source,
            session.robot,
            session.bindings,
            replace(session.loop_config, out_dir=None),
            on_sync=on_sync,
        )
        report = loop.run()
    finally:
        session.close()
    seconds: dict[str, list[float]] = {}
    for s in report.steps:
        for k, v in s.seconds.items():
            seconds.setdefault(k, []).append(v)
    executed = report.executed
    return SeedResult(
        seed,
        report.status.name,
        len(executed),
        sum(bool(s.confirmed) for s in executed),
        errs_mm,
        errs_deg,
        [s.execution.max_tracking_error for s in executed if s.execution is not None],
        seconds,
        time.perf_counter() - t0,
    )


def _fmt(values: list[float], digits: int = 1) -> str:
    if not values:
        return "-"
    return f"{np.median(values):.{digits}f} / {np.max(values):.{digits}f}"


def main(cfg: EvaluateConfig) -> int:
    from tqdm import tqdm

    results = [run_seed(cfg, s) for s in tqdm(cfg.seeds, desc=f"{cfg.task} seeds", unit="seed")]
    print(
        f"\n{cfg.task}, skills {cfg.skills}, time scale {cfg.time_scale}, supersample "
        f"{cfg.supersample}"
    )
    print(
        "| seed | status | skills (confirmed) | sync error mm med/max | deg med/max "
        "| tracking rad med/max | s/step perceive | sync | simulate | execute | wall s |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in results:
        sec = {k: f"{np.mean(v):.2f}" for k, v in r.seconds.items()}
        print(
            f"| {r.seed} | {r.status} | {r.skills} ({r.confirmed}) | {_fmt(r.sync_error_mm, 2)} "
            f"| {_fmt(r.sync_error_deg, 2)} | {_fmt(r.tracking_rad, 3)} "
            f"| {sec.get('perceive', '-')} | {sec.get('sync', '-')} | {sec.get('simulate', '-')} "
            f"| {sec.get('execute', '-')} | {r.wall_s:.0f} |"
        )
    ok = sum(r.status == "SUCCESS" for r in results)
    print(f"\nsuccess {ok}/{len(results)}")
    return 0 if ok == len(results) else 1


if __name__ == "__main__":
    raise SystemExit(main(tyro.cli(EvaluateConfig)))
