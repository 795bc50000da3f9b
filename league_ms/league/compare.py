"""`league-ms compare`: several runs' evaluated task progress vs env steps in one plot + table.

    league-ms compare RUN_A RUN_B --labels scratch "from StowHammer" --out docs/fig7.png

Reads only each run's metrics.jsonl (a run directory, or a shipped skill library that carries
one), so the figure can be regenerated from committed metrics alone.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import tyro


@dataclass(frozen=True)
class CompareConfig:
    """Plot several runs' evaluated task progress against env steps."""

    runs: Annotated[tuple[str, ...], tyro.conf.Positional]
    """run directories or skill libraries holding a metrics.jsonl"""
    labels: tuple[str, ...] = ()
    """one legend label per run (default: the folder names)"""
    out: str = "compare.png"
    """the PNG to write (a Markdown table goes beside it, .md)"""
    title: str = ""
    threshold: float = 0.9
    """the table reports the first env step whose evaluation reaches this progress"""


def read_metrics(path: str | Path) -> list[dict[str, Any]]:
    """The records of `path`/metrics.jsonl; a malformed line is refused with its number."""
    file = Path(path) / "metrics.jsonl"
    if not file.is_file():
        raise FileNotFoundError(f"{path}: no metrics.jsonl (is it a run directory?)")
    records = []
    for n, line in enumerate(file.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError as e:
            raise ValueError(f"{file}:{n}: not a JSON record ({e.msg})") from None
    return records


def summary(records: list[dict[str, Any]], threshold: float) -> dict[str, Any]:
    """Final and best evaluation, first env step at `threshold`, env steps and wall time."""
    evals = [r for r in records if r.get("kind") == "eval"]
    rounds = [r for r in records if r.get("kind") == "round"]
    hit = next((r for r in evals if r["progress_mean"] >= threshold), None)
    return {
        "rounds": len(rounds),
        "env_steps": rounds[-1]["step"] if rounds else 0,
        "wall_min": round(rounds[-1].get("wall_s", 0.0) / 60, 1) if rounds else 0.0,
        "final": evals[-1]["progress_mean"] if evals else None,
        "best": max((r["progress_mean"] for r in evals), default=None),
        "first_at_threshold": hit["step"] if hit else None,
    }


def compare_main(cfg: CompareConfig) -> int:
    from league_ms.league.plots import plot_runs_progress

    if cfg.labels and len(cfg.labels) != len(cfg.runs):
        print(
            f"league-ms compare: error: {len(cfg.labels)} labels for {len(cfg.runs)} runs",
            file=sys.stderr,
        )
        return 2
    labels = cfg.labels or tuple(Path(r).name for r in cfg.runs)
    try:
        curves = {label: read_metrics(run) for label, run in zip(labels, cfg.runs, strict=True)}
    except (FileNotFoundError, ValueError) as e:
        print(f"league-ms compare: error: {e}", file=sys.stderr)
        return 2
    out = plot_runs_progress(curves, cfg.out, cfg.title)
    lines = [
        f"| run | rounds | env steps | wall (min) | final eval | best eval | "
        f"first step at {cfg.threshold:g} |",
        "|---|---|---|---|---|---|---|",
    ]
    for label, records in curves.items():
        s = summary(records, cfg.threshold)

        def fmt(v: Any) -> str:
            return "-" if v is None else (f"{v:.3f}" if isinstance(v, float) else str(v))

        lines.append(
            f"| {label} | {s['rounds']} | {s['env_steps']} | {s['wall_min']} | "
            f"{fmt(s['final'])} | {fmt(s['best'])} | {fmt(s['first_at_threshold'])} |"
        )
    table = "\n".join(lines) + "\n"
    Path(out).with_suffix(".md").write_text(table)
    print(table, end="")
    print(f"plot: {out}")
    return 0
