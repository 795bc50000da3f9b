"""Run a sweep: prepare every run directory, skip the finished ones, run the rest on a backend.

Phases: the grid first, then the transfer runs (they start from skills the grid's runs learned;
a transfer run whose source did not finish is not started). Re-running the same sweep resumes
it: finished runs (done.json) are skipped, unfinished ones continue from their checkpoints,
failed ones are retried.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from league_ms.config import dump_config
from league_ms.learning.checkpoint import atomic_write_text
from league_ms.sweep.backends import Backend, Job, JobResult
from league_ms.sweep.config import RunSpec, SweepSpec, expand
from league_ms.sweep.rundirs import prepare_run, resolve_config, run_status

SWEEP_FILE = "sweep.yaml"
"""The sweep's resolved spec, written into the sweep directory (what `league-ms report` reads)."""


@dataclass
class SweepSummary:
    directory: Path
    runs: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    """Already finished before this call."""
    finished: list[str] = field(default_factory=list)
    """Finished by this call."""
    failed: list[str] = field(default_factory=list)
    blocked: list[str] = field(default_factory=list)
    """Transfer runs not started because their source run did not finish."""
    wall_s: float = 0.0

    @property
    def ok(self) -> bool:
        return not self.failed and not self.blocked


def job_resources(run: RunSpec, sweep: SweepSpec, sweep_dir: Path) -> tuple[float, float]:
    """(cpus, gpus) a run asks a Ray cluster for (the local backend counts runs only)."""
    cfg = resolve_config(run, sweep_dir)
    gpus = sweep.gpus_per_run if cfg.sim_backend == "gpu" else 0.0
    if sweep.cpus_per_run:
        return sweep.cpus_per_run, gpus
    looped = run.method in ("league", "symb-rl") and cfg.curriculum.asynchronous
    cpus = float(max(1, cfg.curriculum.workers)) if looped and not gpus else 1.0
    return cpus, gpus


def run_sweep(
    spec: SweepSpec,
    backend: Backend,
    directory: str | Path | None = None,
    progress: bool = True,
    on_result: Callable[[JobResult], None] | None = None,
) -> SweepSummary:
    """Every run of `spec` to its end (see the module docstring); returns what happened."""
    t0 = time.perf_counter()
    sweep_dir = Path(directory or spec.directory).resolve()
    sweep_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(sweep_dir / SWEEP_FILE, dump_config(spec))
    runs = expand(spec)
    summary = SweepSummary(sweep_dir, [r.name for r in runs])
    paths = {r.name: prepare_run(r, sweep_dir, spec.baselines) for r in runs}
    bar = tqdm(total=len(runs), desc=f"sweep {spec.name}", unit="run", disable=not progress)

    def done(res: JobResult) -> None:
        name = str(res.job.path.relative_to(sweep_dir))
        (summary.finished if res.ok else summary.failed).append(name)
        bar.update(1)
        bar.set_postfix(failed=len(summary.failed))
        if on_result is not None:
            on_result(res)

    try:
        for phase in (
            [r for r in runs if r.init_from is None],
            [r for r in runs if r.init_from is not None],
        ):
            jobs = []
            for r in phase:
                if run_status(paths[r.name]) == "finished":
                    summary.skipped.append(r.name)
                    bar.update(1)
                    continue
                if r.init_from is not None and run_status(sweep_dir / r.init_from) != "finished":
                    summary.blocked.append(r.name)
                    bar.update(1)
                    continue
                cpus, gpus = job_resources(r, spec, sweep_dir)
                jobs.append(Job(paths[r.name], ("train",), cpus, gpus))
            if jobs:
                backend.run(jobs, done)
    finally:
        bar.close()
    summary.wall_s = time.perf_counter() - t0
    return summary
