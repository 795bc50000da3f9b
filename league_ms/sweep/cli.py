"""`league-ms sweep` and `league-ms report`: typed CLI configs and their entry functions."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import Annotated, Literal

import tyro

from league_ms.cli import debugging


@dataclass(frozen=True)
class SweepConfig:
    """Run tasks x methods x seeds (configs/sweeps/*.yaml); re-running resumes the sweep."""

    spec: Annotated[str, tyro.conf.Positional]
    """sweep file, e.g. configs/sweeps/stack_at_target_small.yaml"""
    backend: Literal["local", "ray"] = "local"
    """local: worker processes on this machine; ray: Ray tasks (local instance or --address)"""
    address: str | None = None
    """Ray cluster to join ("auto", "ray://host:10001"); default: start a local instance"""
    workers: int | None = None
    """local: runs at a time (default: the sweep file's, else one per two cores); ray with no
    --address: CPUs of the local instance"""
    out: str | None = None
    """sweep directory (default: the sweep file's `out`, else sweeps/<name>)"""
    dry_run: bool = False
    """list the runs and their status, run nothing"""
    progress: bool = True


def sweep_main(cfg: SweepConfig) -> int:
    from league_ms.sweep.backends import make_backend
    from league_ms.sweep.config import SweepError, expand, load_sweep
    from league_ms.sweep.rundirs import run_status
    from league_ms.sweep.sweep import run_sweep

    try:
        spec = load_sweep(cfg.spec)
        directory = cfg.out or spec.directory
        if cfg.dry_run:
            from pathlib import Path

            for r in expand(spec):
                print(f"{run_status(Path(directory) / r.rel):9s} {r.name}  {' '.join(r.sets)}")
            return 0
        backend = make_backend(cfg.backend, cfg.workers or spec.workers or None, cfg.address)
        try:
            summary = run_sweep(spec, backend, directory, progress=cfg.progress)
        finally:
            backend.close()
    except SweepError as e:
        if debugging():
            raise
        print(f"league-ms sweep: error: {e}", file=sys.stderr)
        return 2
    print(
        f"sweep {spec.name} in {summary.directory}: {len(summary.runs)} runs, "
        f"{len(summary.skipped)} already finished, {len(summary.finished)} finished now, "
        f"{len(summary.failed)} failed, {len(summary.blocked)} blocked; "
        f"{summary.wall_s:.0f} s ({cfg.backend} backend)"
    )
    for name in summary.failed:
        print(f"  failed: {name} (see {summary.directory / name / 'log.txt'})")
    for name in summary.blocked:
        print(f"  blocked (source run not finished): {name}")
    print(f"report: league-ms report {summary.directory}")
    return 0 if summary.ok else 1


@dataclass(frozen=True)
class ReportConfig:
    """Fig. 4 / Table I / Fig. 7-style report (PNG + Markdown) of a sweep directory."""

    sweep_dir: Annotated[str, tyro.conf.Positional]
    out: str | None = None
    """output folder (default: SWEEP_DIR/report)"""
    episodes: int | None = None
    """Table I: episodes per run and goal (default: the sweep file's report.episodes)"""
    seed: int | None = None
    """Table I: first evaluation seed (default: the sweep file's report.seed)"""
    evaluate: bool = True
    """evaluate finished runs on every goal (--no-evaluate: use cached evaluations only)"""
    workers: int = 1
    """evaluation worker processes (0: in this process)"""
    progress: bool = True


def report_main(cfg: ReportConfig) -> int:
    from league_ms.sweep.config import SweepError
    from league_ms.sweep.report import build_report

    try:
        report = build_report(
            cfg.sweep_dir,
            cfg.out,
            cfg.episodes,
            cfg.seed,
            evaluate=cfg.evaluate,
            workers=cfg.workers,
            progress=cfg.progress,
        )
    except SweepError as e:
        if debugging():
            raise
        print(f"league-ms report: error: {e}", file=sys.stderr)
        return 2
    print(f"report: {report.markdown}")
    for f in report.figures:
        print(f"figure: {f}")
    for name in report.failed_evaluations:
        print(f"  evaluation failed: {name}", file=sys.stderr)
    return 0 if not report.failed_evaluations else 1
