"""TensorBoard view of a run: its metrics.jsonl as scalars, x axis = env steps.

metrics.jsonl stays the one record of a run (resumption truncates it, plots and reports read
it); this writes a TensorBoard log from it, so a run can be exported while it trains (rerun the
export to refresh it) or long after. Needs the optional `tensorboard` package (`pip install
tensorboard`, part of the `dev` extra).

Scalars (tag: value):

- round/progress, round/success: mean task progress and success of the round's N executions;
- round/<op>/proficiency, round/<op>/success: each skill's proficiency and success rate there;
- round/wall_s: wall time of the run so far;
- eval/<goal>/progress, eval/<goal>/success, eval/<goal>/<op>/proficiency: evaluations.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import tyro

EVENTS_GLOB = "events.out.tfevents.*"


def record_scalars(record: dict[str, Any]) -> Iterator[tuple[str, float]]:
    """(tag, value) pairs of one metrics record (round or eval); other kinds give none."""
    kind = record.get("kind")
    if kind == "round":
        yield "round/progress", float(record["progress_mean"])
        yield "round/success", float(record["success_rate"])
        for op, s in sorted(record.get("skills", {}).items()):
            if "proficiency" in s:
                yield f"round/{op}/proficiency", float(s["proficiency"])
            if s.get("attempts"):
                yield f"round/{op}/success", s["successes"] / s["attempts"]
        if "wall_s" in record:
            yield "round/wall_s", float(record["wall_s"])
    elif kind == "eval":
        goal = record.get("goal", "train")
        yield f"eval/{goal}/progress", float(record["progress_mean"])
        yield f"eval/{goal}/success", float(record["success_rate"])
        for op, value in sorted(record.get("proficiency", {}).items()):
            yield f"eval/{goal}/{op}/proficiency", float(value)


def write_tensorboard(records: Iterable[dict[str, Any]], log_dir: str | Path) -> int:
    """Write `records` as scalars under `log_dir`, replacing an earlier export; returns the count.

    Only TensorBoard event files are removed from `log_dir`, so pointing it at a folder with
    other files loses nothing.
    """
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError as e:  # torch imports tensorboard lazily, only here
        raise RuntimeError(
            "TensorBoard export needs the `tensorboard` package: pip install tensorboard"
        ) from e
    log_dir = Path(log_dir)
    if log_dir.is_dir():
        for old in log_dir.glob(EVENTS_GLOB):
            old.unlink()
    log_dir.mkdir(parents=True, exist_ok=True)
    writer = SummaryWriter(log_dir=str(log_dir))
    count = 0
    try:
        for record in records:
            step = int(record["step"])
            for tag, value in record_scalars(record):
                writer.add_scalar(tag, value, global_step=step)
                count += 1
    finally:
        writer.close()
    return count


@dataclass(frozen=True)
class TensorBoardConfig:
    """Export runs' metrics to TensorBoard (a run dir, or a folder of runs such as a sweep)."""

    paths: Annotated[tuple[str, ...], tyro.conf.Positional]
    """run directories, or folders searched for runs (every metrics.jsonl below them)"""
    out: str | None = None
    """log root (default: <path>/tensorboard); a folder of runs gets one sub-log per run"""


def find_runs(path: Path) -> list[Path]:
    """`path` itself when it is a run, else every run directory below it (sorted)."""
    if (path / "metrics.jsonl").is_file():
        return [path]
    return sorted(p.parent for p in path.rglob("metrics.jsonl"))


def tensorboard_main(cfg: TensorBoardConfig) -> int:
    from league_ms.league.runs import RunDir, RunError

    for raw in cfg.paths:
        root = Path(raw)
        runs = find_runs(root) if root.is_dir() else []
        if not runs:
            print(
                f"league-ms tensorboard: error: {root}: no run (metrics.jsonl) found",
                file=sys.stderr,
            )
            return 2
        log_root = Path(cfg.out) if cfg.out else root / "tensorboard"
        for path in runs:
            log_dir = log_root if path == root else log_root / path.relative_to(root)
            try:
                n = write_tensorboard(RunDir(path).metrics(), log_dir)
            except (RunError, KeyError, RuntimeError) as e:
                print(f"league-ms tensorboard: error: {path}: {e}", file=sys.stderr)
                return 2
            print(f"{path}: {n} scalars -> {log_dir}")
        print(f"view: tensorboard --logdir {log_root}")
    return 0
