"""`league-ms report SWEEP_DIR`: the paper's artefacts from a sweep's recorded runs.

- Fig. 4 style, per task (`fig4_<task>.png`): evaluated task progress on the training goal vs env
  steps, mean and std over seeds, every method. Each run's curve is held at its latest
  evaluation (a finished run, e.g. a converged LEAGUE run or Symb+MP's single evaluation at step
  0, keeps its last value to the right; an unfinished one stops at its last record).
- Table I style (`table1.md`): each finished run's policy evaluated on every goal of its task
  (training goal first) with fixed seeds, without learning; mean +- std over seeds of the runs'
  mean task progress. Evaluations are cached per run (goal_evals.json), so a report re-runs fast.
- Fig. 7 style (`fig7_<task>.png`): the transfer target trained from scratch vs from the source
  task's skills, when the sweep has transfer runs.
- `report.md` gathers the figures and tables with the run inventory (budget used per method);
  `report.json` holds the numbers.

Everything is read from the run directories (league_ms.sweep.rundirs), so a report can be built
from any folder laid out as <dir>/<task id>/<label>/seed<k>/ with `league-ms train` run files.
"""

from __future__ import annotations

import datetime as dt
import json
import math
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from league_ms.learning.checkpoint import atomic_write_text
from league_ms.sweep.config import ReportSpec, SweepError, SweepSpec, TransferSpec
from league_ms.sweep.rundirs import DONE_FILE, read_spec

GOAL_EVALS = "goal_evals.json"
MEASURE_NOTE = (
    "Task progress is the paper's measure (completed oracle-plan stages plus the current stage's "
    "reward, normalised to 1); env steps count every simulator step of training (evaluations "
    "excluded)."
)
METHOD_ORDER = ("league", "symb-rl", "symb-mp", "hrl", "crl", "sac")
"""Legend and table order (the paper's methods first); other labels follow alphabetically."""


@dataclass
class RunInfo:
    """One run directory as the report sees it."""

    path: Path
    task: str
    label: str
    method: str
    seed: Any
    finished: bool
    records: list[dict[str, Any]] = field(repr=False, default_factory=list)

    @property
    def evals(self) -> list[tuple[int, float]]:
        """(env steps, progress) of the training-goal evaluations."""
        return [
            (int(r["step"]), float(r["progress_mean"]))
            for r in self.records
            if r.get("kind") == "eval" and r.get("goal", "train") == self.train_goal
        ]

    @property
    def train_goal(self) -> str:
        return str(self.meta_config().get("goal", "train"))

    @property
    def env_steps(self) -> int:
        return max((int(r.get("step", 0)) for r in self.records), default=0)

    @property
    def wall_s(self) -> float:
        rounds = [r for r in self.records if r.get("kind") == "round"]
        return float(rounds[-1].get("wall_s", 0.0)) if rounds else 0.0

    def meta_config(self) -> dict[str, Any]:
        import yaml

        if not hasattr(self, "_config"):
            self._config = yaml.safe_load((self.path / "config.yaml").read_text()) or {}
        return self._config


def discover_runs(sweep_dir: str | Path) -> list[RunInfo]:
    """Every <sweep_dir>/<task>/<label>/<seed>/ holding a config.yaml (finished or not)."""
    from league_ms.league.runs import RunDir, RunError

    out = []
    for cfg_path in sorted(Path(sweep_dir).glob("*/*/*/config.yaml")):
        path = cfg_path.parent
        spec = read_spec(path)
        try:
            records = RunDir.open(path).metrics()
        except RunError as e:
            raise SweepError(f"report: {e}") from None
        out.append(
            RunInfo(
                path,
                str(spec.get("task", path.parent.parent.name)),
                str(spec.get("label", path.parent.name)),
                str(spec.get("method", path.parent.name)),
                spec.get("seed", path.name),
                (path / DONE_FILE).is_file(),
                records,
            )
        )
    return out


def _order(labels: Sequence[str]) -> list[str]:
    rank = {m: i for i, m in enumerate(METHOD_ORDER)}
    return sorted(set(labels), key=lambda s: (rank.get(s, len(rank)), s))


def mean_std(values: Sequence[float]) -> tuple[float, float]:
    """Mean and population std (0 for a single value)."""
    m = sum(values) / len(values)
    return m, math.sqrt(sum((v - m) ** 2 for v in values) / len(values))


# ------------------------------------------------------------------------------------------
# Curves (Fig. 4, Fig. 7)


def held_curve(run: RunInfo, grid: Sequence[int]) -> list[float]:
    """The run's evaluated progress at each grid step, held at its latest evaluation (nan before
    its first one, and past its last record if it did not finish)."""
    evals = sorted(run.evals)
    end = math.inf if run.finished else run.env_steps
    out = []
    j, value = 0, math.nan
    for x in grid:
        while j < len(evals) and evals[j][0] <= x:
            value = evals[j][1]
            j += 1
        out.append(value if x <= end else math.nan)
    return out


def aggregate(runs: Sequence[RunInfo], grid: Sequence[int]) -> tuple[list[float], list[float]]:
    """Mean and std over the runs (seeds) at each grid step, over the runs with a value there."""
    curves = [held_curve(r, grid) for r in runs]
    mean, std = [], []
    for i in range(len(grid)):
        vals = [c[i] for c in curves if not math.isnan(c[i])]
        m, s = mean_std(vals) if vals else (math.nan, math.nan)
        mean.append(m)
        std.append(s)
    return mean, std


def plot_curves(
    groups: dict[str, list[RunInfo]], out: Path, title: str, xlabel: str = "env steps"
) -> Path:
    steps = sorted({s for runs in groups.values() for r in runs for s, _ in r.evals})
    end = max((r.env_steps for runs in groups.values() for r in runs), default=0)
    grid = sorted(set(steps) | {0, end})
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for label in _order(list(groups)):
        runs = groups[label]
        if not any(r.evals for r in runs):
            continue
        mean, std = aggregate(runs, grid)
        lo = [m - s for m, s in zip(mean, std, strict=True)]
        hi = [m + s for m, s in zip(mean, std, strict=True)]
        (line,) = ax.step(grid, mean, where="post", label=f"{label} (n={len(runs)})")
        ax.fill_between(grid, lo, hi, step="post", alpha=0.18, color=line.get_color())
    ax.set_xlabel(xlabel)
    ax.set_ylabel("task progress (training goal)")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    if groups:
        ax.legend(loc="best", fontsize=8)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


# ------------------------------------------------------------------------------------------
# Per-goal evaluation (Table I)


def _cache_key(goal: str, episodes: int, seed: int) -> str:
    return f"{goal}|{episodes}|{seed}"


def cached_goal_evals(path: Path) -> dict[str, Any]:
    f = path / GOAL_EVALS
    return json.loads(f.read_text()) if f.is_file() else {}


def evaluate_goals(
    run_dir: str | Path, episodes: int, seed: int, goals: Sequence[str] | None = None
) -> dict[str, Any]:
    """Evaluate a finished run on `goals` (default: all of its task), caching the records."""
    from league_ms.baselines.evaluation import evaluate_run, goal_names

    path = Path(run_dir)
    spec = read_spec(path)
    goals = list(goals) if goals else goal_names(str(spec["task"]))
    cache = cached_goal_evals(path)
    todo = [g for g in goals if _cache_key(g, episodes, seed) not in cache]
    if todo:
        for ev in evaluate_run(path, todo, episodes, seed):
            cache[_cache_key(ev.goal, episodes, seed)] = ev.record()
        atomic_write_text(path / GOAL_EVALS, json.dumps(cache, indent=2, sort_keys=True) + "\n")
    return {g: cache[_cache_key(g, episodes, seed)] for g in goals}


def run_goal_evaluations(
    runs: Sequence[RunInfo], episodes: int, seed: int, workers: int, progress: bool
) -> list[str]:
    """Fill every finished run's goal cache; in worker processes when workers >= 1.
    Returns the runs whose evaluation failed (see their log.txt / evaluate_failed.json)."""
    from league_ms.baselines.evaluation import goal_names

    todo = []
    for r in runs:
        if not r.finished:
            continue
        cache = cached_goal_evals(r.path)
        goals = goal_names(r.task)
        if any(_cache_key(g, episodes, seed) not in cache for g in goals):
            todo.append(r)
    if not todo:
        return []
    if workers <= 0:
        from tqdm import tqdm

        for r in tqdm(todo, desc="evaluate goals", unit="run", disable=not progress):
            evaluate_goals(r.path, episodes, seed)
        return []
    from league_ms.sweep.backends import Job, LocalBackend

    args = ("evaluate", "--episodes", str(episodes), "--seed", str(seed))
    results = LocalBackend(workers).run([Job(r.path.resolve(), args) for r in todo])
    return [str(res.job.path) for res in results if not res.ok]


def goal_table(
    runs: Sequence[RunInfo], episodes: int, seed: int
) -> tuple[list[str], dict[str, Any]]:
    """(Markdown lines, numbers) of the Table I-style comparison, one table per task."""
    from league_ms.baselines.evaluation import goal_names

    lines: list[str] = []
    numbers: dict[str, Any] = {}
    by_task: dict[str, list[RunInfo]] = defaultdict(list)
    for r in runs:
        by_task[r.task].append(r)
    for task in sorted(by_task):
        goals = goal_names(task)
        lines += [
            f"**{task}** (task progress, mean +- std over seeds; {episodes} episodes per run "
            f"and goal, seeds {seed}..{seed + episodes - 1})",
            "",
            "| method | " + " | ".join(goals) + " |",
            "|---|" + "---|" * len(goals),
        ]
        labels = _order([r.label for r in by_task[task]])
        for label in labels:
            cells = []
            for goal in goals:
                vals = []
                for r in by_task[task]:
                    rec = cached_goal_evals(r.path).get(_cache_key(goal, episodes, seed))
                    if r.label == label and r.finished and rec is not None:
                        vals.append(float(rec["progress_mean"]))
                if vals:
                    m, s = mean_std(vals)
                    cells.append(f"{m:.2f} +- {s:.2f} (n={len(vals)})")
                    numbers.setdefault(task, {}).setdefault(label, {})[goal] = {
                        "mean": m,
                        "std": s,
                        "seeds": len(vals),
                    }
                else:
                    cells.append("n/a")
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
        lines.append("")
    return lines, numbers


def inventory_table(runs: Sequence[RunInfo]) -> tuple[list[str], dict[str, Any]]:
    """Runs per task and method: finished seeds, budget used, wall time, final training eval."""
    lines = [
        "| task | method | finished / runs | env steps (mean) | wall s (mean) "
        "| final eval progress (train goal) |",
        "|---|---|---|---|---|---|",
    ]
    numbers: dict[str, Any] = {}
    groups: dict[tuple[str, str], list[RunInfo]] = defaultdict(list)
    for r in runs:
        groups[(r.task, r.label)].append(r)
    for task in sorted({t for t, _ in groups}):
        for label in _order([lb for t, lb in groups if t == task]):
            rs = groups[(task, label)]
            done = [r for r in rs if r.finished]
            steps = mean_std([r.env_steps for r in rs])[0]
            wall = mean_std([r.wall_s for r in rs])[0]
            finals = [r.evals[-1][1] for r in done if r.evals]
            final = "n/a"
            if finals:
                m, s = mean_std(finals)
                final = f"{m:.2f} +- {s:.2f}"
            lines.append(
                f"| {task} | {label} | {len(done)} / {len(rs)} | {steps:,.0f} | {wall:,.0f} "
                f"| {final} |"
            )
            numbers.setdefault(task, {})[label] = {
                "runs": len(rs),
                "finished": len(done),
                "env_steps_mean": steps,
                "wall_s_mean": wall,
                "final_eval": mean_std(finals) if finals else None,
            }
    return lines, numbers


# ------------------------------------------------------------------------------------------
# The report


@dataclass
class Report:
    markdown: Path
    figures: list[Path]
    numbers: dict[str, Any]
    failed_evaluations: list[str]


def _snake(task: str) -> str:
    from league_ms.league.commands import snake

    return snake(task)


def _sweep_spec(sweep_dir: Path) -> SweepSpec | None:
    from league_ms.sweep.config import load_sweep
    from league_ms.sweep.sweep import SWEEP_FILE

    f = sweep_dir / SWEEP_FILE
    return load_sweep(f) if f.is_file() else None


def _progress_figures(
    runs: list[RunInfo], transfer_labels: set[str], out_dir: Path
) -> list[tuple[str, Path]]:
    """(task, plot) of every method's progress curves per task (transfer runs have their own)."""
    figures = []
    for task in sorted({r.task for r in runs}):
        groups: dict[str, list[RunInfo]] = defaultdict(list)
        for r in runs:
            if r.task == task and r.label not in transfer_labels:
                groups[r.label].append(r)
        if groups:
            path = out_dir / f"fig4_{_snake(task)}.png"
            figures.append((task, plot_curves(groups, path, f"{task}: all methods")))
    return figures


def build_report(
    sweep_dir: str | Path,
    out: str | Path | None = None,
    episodes: int | None = None,
    seed: int | None = None,
    evaluate: bool = True,
    workers: int = 0,
    progress: bool = True,
) -> Report:
    """Write the report of `sweep_dir` into `out` (default SWEEP_DIR/report); see the module
    docstring. `evaluate=False` uses only cached per-goal evaluations; `workers` >= 1 evaluates
    in that many worker processes, 0 in this process."""
    sweep_dir = Path(sweep_dir)
    if not sweep_dir.is_dir():
        raise SweepError(f"report: {sweep_dir} is not a directory")
    runs = discover_runs(sweep_dir)
    if not runs:
        raise SweepError(f"report: no run directories (<task>/<method>/<seed>/) in {sweep_dir}")
    spec = _sweep_spec(sweep_dir)
    rspec = spec.report if spec is not None else ReportSpec()
    episodes = episodes or rspec.episodes
    seed = rspec.seed if seed is None else seed
    out_dir = Path(out) if out else sweep_dir / "report"
    out_dir.mkdir(parents=True, exist_ok=True)
    transfer = spec.transfer if spec is not None and spec.transfer is not None else None
    transfer_labels = (
        {transfer.label} if transfer else {r.label for r in runs if "-transfer" in r.label}
    )

    figures: list[Path] = []
    stamp = dt.datetime.now().isoformat(timespec="seconds")
    md = [
        f"# Sweep report: {spec.name if spec else sweep_dir.name}",
        "",
        f"Sweep directory `{sweep_dir}`; generated {stamp} by `league-ms report {sweep_dir}`.",
        MEASURE_NOTE,
        "",
        "## Runs and budget used",
        "",
    ]
    inv_lines, inv_numbers = inventory_table(runs)
    md += [*inv_lines, ""]

    md += ["## Task progress vs env steps (Fig. 4 style)", ""]
    for task, fig in _progress_figures(runs, transfer_labels, out_dir):
        figures.append(fig)
        md += [f"![{task}]({fig.name})", ""]

    failed: list[str] = []
    if evaluate:
        failed = run_goal_evaluations(runs, episodes, seed, workers, progress)
    table_lines, table_numbers = goal_table(runs, episodes, seed)
    atomic_write_text(out_dir / "table1.md", "\n".join(table_lines) + "\n")
    md += [
        "## Training goal vs test goals (Table I style)",
        "",
        "Each finished run's final policy, evaluated without learning on every goal of its task.",
        "",
        *table_lines,
    ]
    if failed:
        md += [f"Evaluation failed for: {', '.join(failed)} (see their log.txt).", ""]

    tr_figs = _transfer_figures(runs, transfer, transfer_labels, out_dir)
    figures += tr_figs
    if tr_figs:
        md += ["## Transfer to a new domain (Fig. 7 style)", ""]
        md += [f"![transfer]({f.name})" for f in tr_figs] + [""]

    numbers = {"inventory": inv_numbers, "goals": table_numbers, "episodes": episodes, "seed": seed}
    atomic_write_text(out_dir / "report.json", json.dumps(numbers, indent=2, default=str) + "\n")
    report_md = out_dir / "report.md"
    atomic_write_text(report_md, "\n".join(md) + "\n")
    return Report(report_md, figures, numbers, failed)


def _transfer_figures(
    runs: Sequence[RunInfo],
    transfer: TransferSpec | None,
    labels: set[str],
    out_dir: Path,
) -> list[Path]:
    figs = []
    for label in sorted(labels):
        moved = [r for r in runs if r.label == label]
        if not moved:
            continue
        task = moved[0].task
        method = transfer.method if transfer else moved[0].method
        scratch = [r for r in runs if r.task == task and r.label == method]
        source = transfer.source if transfer else "source task"
        groups = {f"{method} from scratch": scratch, f"{label} (skills from {source})": moved}
        title = f"{task}: from scratch vs transferred skills"
        figs.append(plot_curves(groups, out_dir / f"fig7_{_snake(task)}.png", title))
    return figs
