"""The run's figures, from metrics.jsonl alone (so any figure can be regenerated from a run).

- progress.png: evaluated task progress vs env steps (the paper's Fig. 4), with the training
  executions' progress beside it;
- proficiency.png: each skill's proficiency (average normalised reward at the end of its attempts)
  per curriculum round (the paper's Fig. 5).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt


def plot_progress(records: Sequence[dict[str, Any]], out: str | Path, title: str = "") -> Path:
    rounds = [r for r in records if r.get("kind") == "round"]
    evals = [r for r in records if r.get("kind") == "eval"]
    fig, ax = plt.subplots(figsize=(6, 4))
    if rounds:
        ax.plot(
            [r["step"] for r in rounds],
            [r["progress_mean"] for r in rounds],
            ".-",
            alpha=0.5,
            label="training executions",
        )
    if evals:
        _eval_band(ax, evals, "evaluation", alpha=0.2)
    ax.set_xlabel("env steps")
    ax.set_ylabel("task progress")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(title or "LEAGUE task progress")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    return _save(fig, out)


def plot_proficiency(records: Sequence[dict[str, Any]], out: str | Path, title: str = "") -> Path:
    rounds = [r for r in records if r.get("kind") == "round"]
    skills = sorted({op for r in rounds for op in r.get("skills", {})})
    fig, ax = plt.subplots(figsize=(6, 4))
    for op in skills:
        xs = [r["round"] for r in rounds if op in r["skills"]]
        ys = [r["skills"][op].get("proficiency", 0.0) for r in rounds if op in r["skills"]]
        ax.plot(xs, ys, "o-", label=op)
    ax.set_xlabel("curriculum round")
    ax.set_ylabel("skill proficiency (mean final R_psi)")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(title or "skill proficiency")
    ax.grid(alpha=0.3)
    if skills:
        ax.legend(loc="lower right")
    return _save(fig, out)


def _eval_band(
    ax: Any, evals: Sequence[dict[str, Any]], label: str, alpha: float, ms: float = 6
) -> None:
    """Evaluated progress vs env steps, mean line and a +- std band in its colour."""
    steps = [r["step"] for r in evals]
    mean = [r["progress_mean"] for r in evals]
    std = [r.get("progress_std", 0.0) for r in evals]
    (line,) = ax.plot(steps, mean, "o-", ms=ms, label=label)
    ax.fill_between(
        steps,
        [m - s for m, s in zip(mean, std, strict=True)],
        [m + s for m, s in zip(mean, std, strict=True)],
        color=line.get_color(),
        alpha=alpha,
    )


def _save(fig: Any, out: str | Path) -> Path:
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def plot_episode_progress(
    progress: Sequence[float], success: Sequence[bool], out: str | Path, title: str = ""
) -> Path:
    """One bar per evaluated episode: its task progress, green where the goal was reached."""
    fig, ax = plt.subplots(figsize=(6, 3.5))
    colors = ["tab:green" if s else "tab:orange" for s in success]
    ax.bar(range(1, len(progress) + 1), progress, color=colors)
    mean = sum(progress) / max(len(progress), 1)
    ax.axhline(mean, color="k", ls="--", lw=1, label=f"mean {mean:.2f}")
    ax.set_xlabel("episode")
    ax.set_ylabel("task progress")
    ax.set_ylim(0, 1.05)
    ax.set_title(title or "task progress per episode")
    ax.legend(loc="lower right")
    return _save(fig, out)


def plot_runs_progress(
    curves: Mapping[str, Sequence[dict[str, Any]]], out: str | Path, title: str = ""
) -> Path:
    """Evaluated task progress vs env steps of several runs in one plot (the paper's Fig. 7:
    MakeCoffee from scratch vs from the StowHammer skills), mean +- std of each evaluation."""
    fig, ax = plt.subplots(figsize=(6.5, 4))
    for label, records in curves.items():
        evals = [r for r in records if r.get("kind") == "eval"]
        if evals:
            _eval_band(ax, evals, label, alpha=0.15, ms=3)
    ax.set_xlabel("env steps (this task)")
    ax.set_ylabel("task progress (evaluation)")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(title or "task progress")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    return _save(fig, out)
