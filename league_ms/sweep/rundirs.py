"""Run directories of a sweep: creation, status, and the worker that trains one run.

A sweep run is exactly a `league-ms train` run directory (config.yaml, meta.json, metrics.jsonl,
checkpoints/, skills/, plots/) at a fixed place, plus:

    baselines.yaml   the baselines' hyper-parameters (league_ms.baselines.config)
    sweep_run.json   task, method, label, seed and the init-skills source
    log.txt          the worker's stdout and stderr
    done.json        the completion marker: written last, atomically, once the run finished
    failed.json      the last failure (exit code, log tail); the next sweep retries the run
    goal_evals.json  the report's per-goal evaluations (league_ms.sweep.report), cached

A run is finished exactly when done.json exists. An unfinished run resumes from its last
checkpoint (the methods' `resume=True`); one killed before its first checkpoint starts over.
"""

from __future__ import annotations

import datetime as dt
import json
import subprocess
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any, Literal

from league_ms.learning.checkpoint import atomic_write_text
from league_ms.sweep.config import RunSpec, SweepError

DONE_FILE = "done.json"
FAILED_FILE = "failed.json"
LOG_FILE = "log.txt"
SPEC_FILE = "sweep_run.json"

Status = Literal["finished", "failed", "partial", "new"]


def run_status(path: str | Path) -> Status:
    """finished (done.json), failed (failed.json), partial (started), or new."""
    path = Path(path)
    if (path / DONE_FILE).is_file():
        return "finished"
    if (path / FAILED_FILE).is_file():
        return "failed"
    if (path / "config.yaml").is_file():
        return "partial"
    return "new"


def resolve_config(spec: RunSpec, sweep_dir: Path) -> Any:
    """The run's LeagueConfig: the task's config file, then the sweep's overrides."""
    from league_ms.config import ConfigError
    from league_ms.league.commands import load_league_config

    init = str((sweep_dir / spec.init_from / "skills").resolve()) if spec.init_from else None
    try:
        return load_league_config(
            spec.task,
            None,
            spec.sets,
            seed=spec.seed,
            method=spec.method,
            init_skills=init,
        )
    except ConfigError as e:
        raise SweepError(f"run {spec.name}: {e}") from None


def prepare_run(spec: RunSpec, sweep_dir: Path, baselines: Any) -> Path:
    """Create the run directory (or check that an existing one was made for the same config)."""
    from league_ms.config import dump_config
    from league_ms.league.runs import git_revision, package_versions

    cfg = resolve_config(spec, sweep_dir)
    path = sweep_dir / spec.rel
    text = dump_config(cfg)
    btext = dump_config(baselines)
    if (path / "config.yaml").is_file():
        for name, want in (("config.yaml", text), ("baselines.yaml", btext)):
            have = (path / name).read_text() if (path / name).is_file() else ""
            if have != want:
                raise SweepError(
                    f"{path}: {name} differs from what the sweep file gives this run now; "
                    "resume with the sweep file it was started with, or use another --out"
                )
        return path
    path.mkdir(parents=True, exist_ok=True)
    meta = {
        "task": spec.task,
        "method": spec.method,
        "seed": spec.seed,
        "started": dt.datetime.now().isoformat(timespec="seconds"),
        "git_revision": git_revision(Path(__file__).parent),
        "packages": package_versions(),
        "argv": sys.argv,
    }
    atomic_write_text(path / "baselines.yaml", btext)
    atomic_write_text(path / SPEC_FILE, json.dumps(asdict(spec), indent=2) + "\n")
    atomic_write_text(path / "meta.json", json.dumps(meta, indent=2) + "\n")
    (path / "metrics.jsonl").touch()
    atomic_write_text(path / "config.yaml", text)  # last: its presence marks a prepared run
    return path


def read_spec(path: str | Path) -> dict[str, Any]:
    """sweep_run.json of a run (label/method/seed), or what its location implies."""
    path = Path(path)
    f = path / SPEC_FILE
    if f.is_file():
        return json.loads(f.read_text())
    seed = path.name.removeprefix("seed")
    return {
        "task": path.parent.parent.name,
        "label": path.parent.name,
        "method": path.parent.name,
        "seed": int(seed) if seed.isdigit() else seed,
    }


# ------------------------------------------------------------------------------------------
# The worker (runs in its own process: `python -m league_ms.sweep.worker train RUN_DIR`)


def train_run(path: str | Path, progress: bool = False) -> dict[str, Any]:
    """Train (or resume) the run at `path` to the end; writes plots and done.json."""
    import torch

    from league_ms.config import load_config
    from league_ms.league.config import LeagueConfig
    from league_ms.league.plots import plot_proficiency, plot_progress
    from league_ms.league.runs import RunDir
    from league_ms.methods import method_runner

    run = RunDir.open(path)
    if (run.path / DONE_FILE).is_file():
        return json.loads((run.path / DONE_FILE).read_text())
    cfg = load_config(run.config_path, LeagueConfig)
    if cfg.sim_backend == "cpu":
        torch.set_num_threads(1)  # the sweep runs one process per core
    resume = run.latest_checkpoint.is_file()
    if not resume:
        run.truncate_metrics(0)
    (run.path / FAILED_FILE).unlink(missing_ok=True)
    state = method_runner(cfg.method)(cfg, run, resume=resume, progress=progress)
    records = run.metrics()
    label = read_spec(run.path)["label"]
    plot_progress(records, run.plots_dir / "progress.png", f"{label} {cfg.task} seed {cfg.seed}")
    plot_proficiency(records, run.plots_dir / "proficiency.png", f"skills in {cfg.task}")
    evals = [r for r in records if r.get("kind") == "eval"]
    done = {
        "finished": dt.datetime.now().isoformat(timespec="seconds"),
        "rounds": int(state.round),
        "env_steps": int(state.env_steps),
        "converged": bool(state.converged),
        "wall_s": round(float(state.wall_s), 2),
        "resumed": resume,
        "eval_progress": evals[-1]["progress_mean"] if evals else None,
    }
    atomic_write_text(run.path / DONE_FILE, json.dumps(done, indent=2) + "\n")
    return done


def worker_command(path: Path, *args: str) -> list[str]:
    return [sys.executable, "-m", "league_ms.sweep.worker", *args, str(path)]


def start_worker(path: Path, *args: str) -> subprocess.Popen:
    """`python -m league_ms.sweep.worker ARGS PATH` with its output appended to PATH/log.txt."""
    log = (path / LOG_FILE).open("ab")
    try:
        return subprocess.Popen(
            worker_command(path, *args), stdout=log, stderr=subprocess.STDOUT, cwd=Path.cwd()
        )
    finally:
        log.close()


def record_exit(path: Path, code: int, what: str = "train") -> bool:
    """After a worker exited: True when it succeeded, else failed.json (with the log tail)."""
    if code == 0 and (what != "train" or (path / DONE_FILE).is_file()):
        return True
    log = path / LOG_FILE
    tail = log.read_text(errors="replace").splitlines()[-30:] if log.is_file() else []
    atomic_write_text(
        path / (FAILED_FILE if what == "train" else f"{what}_{FAILED_FILE}"),
        json.dumps({"job": what, "exit_code": code, "log_tail": tail}, indent=2) + "\n",
    )
    return False


def run_worker_process(path: str, *args: str) -> tuple[int, bool]:
    """Blocking: one worker process (the Ray backend's task body); (exit code, success)."""
    p = Path(path)
    proc = start_worker(p, *args)
    code = proc.wait()
    return code, record_exit(p, code, args[0] if args else "train")
