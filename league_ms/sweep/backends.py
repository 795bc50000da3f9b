"""Where a sweep's jobs run: local worker processes, or Ray tasks on any Ray cluster.

A job is one worker process (league_ms.sweep.worker) on one run directory. Both backends start
exactly that process, so a run's files, logs and failure markers are the same wherever it ran:

- `LocalBackend(workers)`: at most `workers` processes at a time on this machine;
- `RayBackend(address)`: one Ray task per job (it starts the worker process on its node and
  waits), with `cpus`/`gpus` per job as Ray resources; `address=None` starts a local Ray
  instance (`ray.init(num_cpus=...)`), "auto" or "ray://host:10001" joins an existing cluster.
  The sweep directory must be on storage every node sees (the runs write there).

Interrupting the sweep (Ctrl-C) stops the running workers; their runs resume next time.
"""

from __future__ import annotations

import os
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from league_ms.sweep.config import SweepError
from league_ms.sweep.rundirs import record_exit, run_worker_process, start_worker


@dataclass(frozen=True)
class Job:
    path: Path
    """Absolute run directory."""
    args: tuple[str, ...] = ("train",)
    """Worker arguments before the path: ("train",) or ("evaluate", "--episodes", ...)."""
    cpus: float = 1.0
    gpus: float = 0.0


@dataclass(frozen=True)
class JobResult:
    job: Job
    ok: bool
    exit_code: int
    wall_s: float


class Backend(Protocol):
    name: str

    def run(
        self, jobs: Sequence[Job], on_result: Callable[[JobResult], None] | None = None
    ) -> list[JobResult]: ...

    def close(self) -> None: ...


def default_workers() -> int:
    """One run per two cores (a LEAGUE run's learner and its env worker take one each)."""
    return max(1, (os.cpu_count() or 1) // 2)


class LocalBackend:
    name = "local"

    def __init__(self, workers: int | None = None, poll_s: float = 0.2) -> None:
        self.workers = workers or default_workers()
        if self.workers < 1:
            raise SweepError(f"workers must be >= 1, got {self.workers}")
        self.poll_s = poll_s

    def run(
        self, jobs: Sequence[Job], on_result: Callable[[JobResult], None] | None = None
    ) -> list[JobResult]:
        pending = deque(jobs)
        running: dict[Any, tuple[Job, float]] = {}
        results: list[JobResult] = []
        try:
            while pending or running:
                while pending and len(running) < self.workers:
                    job = pending.popleft()
                    running[start_worker(job.path, *job.args)] = (job, time.perf_counter())
                for proc in [p for p in running if p.poll() is not None]:
                    job, t0 = running.pop(proc)
                    ok = record_exit(job.path, proc.returncode, job.args[0])
                    res = JobResult(job, ok, proc.returncode, time.perf_counter() - t0)
                    results.append(res)
                    if on_result is not None:
                        on_result(res)
                time.sleep(self.poll_s)
        except BaseException:
            for proc in running:
                proc.terminate()
            for proc in running:
                proc.wait()
            raise
        return results

    def close(self) -> None:
        pass


def _ray_job(path: str, *args: str) -> tuple[int, bool, float]:
    t0 = time.perf_counter()
    code, ok = run_worker_process(path, *args)
    return code, ok, time.perf_counter() - t0


class RayBackend:
    name = "ray"

    def __init__(self, address: str | None = None, num_cpus: int | None = None) -> None:
        try:
            import ray
        except ImportError:
            raise SweepError(
                "the Ray backend needs Ray: pip install 'league-ms[ray]' (or 'ray>=2.9')"
            ) from None
        self.ray = ray
        self._owns = not ray.is_initialized()
        if self._owns:
            if address:
                ray.init(address=address, log_to_driver=False)
            else:
                ray.init(
                    num_cpus=num_cpus or os.cpu_count(),
                    include_dashboard=False,
                    log_to_driver=False,
                )
        self._task = ray.remote(_ray_job)

    def run(
        self, jobs: Sequence[Job], on_result: Callable[[JobResult], None] | None = None
    ) -> list[JobResult]:
        ray = self.ray
        refs = {
            self._task.options(num_cpus=job.cpus, num_gpus=job.gpus).remote(
                str(job.path), *job.args
            ): job
            for job in jobs
        }
        results: list[JobResult] = []
        try:
            while refs:
                ready, _ = ray.wait(list(refs), num_returns=1)
                for ref in ready:
                    job = refs.pop(ref)
                    code, ok, wall = ray.get(ref)
                    res = JobResult(job, ok, code, wall)
                    results.append(res)
                    if on_result is not None:
                        on_result(res)
        except BaseException:
            for ref in refs:
                ray.cancel(ref, force=True)
            raise
        return results

    def close(self) -> None:
        if self._owns and self.ray.is_initialized():
            self.ray.shutdown()


def make_backend(
    name: str, workers: int | None = None, address: str | None = None
) -> LocalBackend | RayBackend:
    if name == "local":
        if address:
            raise SweepError("--address is for the Ray backend (--backend ray)")
        return LocalBackend(workers)
    if name == "ray":
        return RayBackend(address, workers)
    raise SweepError(f"unknown backend {name!r} (local or ray)")
