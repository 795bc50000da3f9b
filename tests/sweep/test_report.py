"""The report from recorded runs: synthesised run directories with known numbers.

The runs here are written by hand (metrics records as the methods write them, cached per-goal
evaluations), so every number in the figures' data and tables is known in advance.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import pytest

from league_ms.config import dump_config
from league_ms.league.config import LeagueConfig
from league_ms.sweep.config import SweepError, SweepSpec, TransferSpec
from league_ms.sweep.report import (
    GOAL_EVALS,
    RunInfo,
    aggregate,
    build_report,
    discover_runs,
    held_curve,
)
from league_ms.sweep.rundirs import DONE_FILE
from league_ms.sweep.sweep import SWEEP_FILE

EPISODES, SEED = 4, 20_000


def fake_run(
    root: Path,
    task: str,
    label: str,
    seed: int,
    evals: list[tuple[int, float]],
    goals: dict[str, float] | None = None,
    finished: bool = True,
    method: str | None = None,
) -> Path:
    path = root / task / label / f"seed{seed}"
    path.mkdir(parents=True)
    cfg = replace(LeagueConfig(), task=task, method=method or label, seed=seed)
    (path / "config.yaml").write_text(dump_config(cfg))
    (path / "meta.json").write_text(json.dumps({"task": task, "seed": seed}))
    lines = []
    for k, (step, progress) in enumerate(evals, 1):
        lines.append({"kind": "round", "round": k, "step": step, "progress_mean": progress})
        lines.append(
            {"kind": "eval", "round": k, "step": step, "goal": "train", "progress_mean": progress}
        )
    (path / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in lines))
    spec = {"task": task, "method": method or label, "label": label, "seed": seed}
    (path / "sweep_run.json").write_text(json.dumps(spec))
    if finished:
        (path / DONE_FILE).write_text("{}")
    if goals:
        cache = {
            f"{g}|{EPISODES}|{SEED}": {"goal": g, "progress_mean": v} for g, v in goals.items()
        }
        (path / GOAL_EVALS).write_text(json.dumps(cache))
    return path


@pytest.fixture
def sweep_dir(tmp_path) -> Path:
    s = "StackAtTarget-v0"

    def goals(train: float, test: float) -> dict[str, float]:
        return {"train": train, "test_swapped": test}

    fake_run(tmp_path, s, "league", 0, [(100, 0.2), (300, 1.0)], goals(1.0, 0.8))
    fake_run(tmp_path, s, "league", 1, [(200, 0.4)], goals(0.6, 0.4))
    fake_run(tmp_path, s, "sac", 0, [(150, 0.1), (400, 0.3)], goals(0.3, 0.1))
    fake_run(tmp_path, s, "sac", 1, [(150, 0.9)], finished=False)  # interrupted at step 150
    fake_run(tmp_path, s, "symb-mp", 0, [(0, 0.7)], goals(0.7, 0.5))
    m = "MakeCoffee-v0"
    fake_run(tmp_path, m, "league", 0, [(100, 0.1), (500, 0.3)], {"train": 0.3})
    fake_run(tmp_path, m, "league-transfer", 0, [(100, 0.6)], {"train": 0.9}, method="league")
    spec = SweepSpec(
        name="fake",
        tasks=("StackAtTarget", "MakeCoffee"),
        methods=("league", "sac", "symb-mp"),
        transfer=TransferSpec(),
    )
    (tmp_path / SWEEP_FILE).write_text(dump_config(spec))
    return tmp_path


def test_held_curves_and_their_mean_and_std_over_seeds(sweep_dir) -> None:
    runs = {(r.label, r.seed): r for r in discover_runs(sweep_dir) if r.task == "StackAtTarget-v0"}
    grid = [0, 100, 200, 300, 400]
    league0, league1 = runs[("league", 0)], runs[("league", 1)]
    assert held_curve(league0, grid)[1:] == [0.2, 0.2, 1.0, 1.0]  # held past its end: finished
    assert math.isnan(held_curve(league0, grid)[0])  # nothing evaluated before step 100
    assert held_curve(runs[("symb-mp", 0)], grid) == [0.7] * 5  # one evaluation at step 0
    unfinished = held_curve(runs[("sac", 1)], [100, 150, 200])
    assert math.isnan(unfinished[0]) and unfinished[1] == 0.9
    assert math.isnan(unfinished[2])  # not finished: the curve stops at its last record
    mean, std = aggregate([league0, league1], grid)
    assert mean[1:] == pytest.approx([0.2, 0.3, 0.7, 0.7])
    assert std[2] == pytest.approx(0.1) and std[1] == 0.0


def test_report_writes_figures_and_tables_from_recorded_runs(sweep_dir) -> None:
    report = build_report(sweep_dir, episodes=EPISODES, seed=SEED, evaluate=False, progress=False)
    out = sweep_dir / "report"
    names = sorted(p.name for p in report.figures)
    assert names == ["fig4_make_coffee.png", "fig4_stack_at_target.png", "fig7_make_coffee.png"]
    assert all(p.stat().st_size > 10_000 for p in report.figures)
    goals = report.numbers["goals"]["StackAtTarget-v0"]
    assert goals["league"]["train"]["mean"] == pytest.approx(0.8)
    assert goals["league"]["train"]["std"] == pytest.approx(0.2)
    assert goals["league"]["test_swapped"]["mean"] == pytest.approx(0.6)
    assert goals["sac"]["train"]["seeds"] == 1  # the unfinished seed is not in Table I
    assert goals["symb-mp"]["test_swapped"] == {"mean": 0.5, "std": 0.0, "seeds": 1}
    inventory = report.numbers["inventory"]["StackAtTarget-v0"]
    assert inventory["sac"]["runs"] == 2 and inventory["sac"]["finished"] == 1
    assert inventory["league"]["env_steps_mean"] == pytest.approx(250)
    table = (out / "table1.md").read_text()
    assert "| league | 0.80 +- 0.20 (n=2) | 0.60 +- 0.20 (n=2) |" in table
    assert "| method | train | test_swapped |" in table
    md = report.markdown.read_text()
    for name in names:
        assert f"({name})" in md
    assert "Table I style" in md and "Fig. 7 style" in md
    assert json.loads((out / "report.json").read_text())["episodes"] == EPISODES
    # the transfer runs are in Fig. 7, not in MakeCoffee's Fig. 4 groups
    assert "league-transfer" in report.numbers["goals"]["MakeCoffee-v0"]


def test_report_of_an_empty_folder_says_so(tmp_path) -> None:
    with pytest.raises(SweepError, match="no run directories"):
        build_report(tmp_path, evaluate=False, progress=False)
    with pytest.raises(SweepError, match="is not a directory"):
        build_report(tmp_path / "missing", evaluate=False, progress=False)


def test_run_info_reads_budget_and_wall_time(sweep_dir) -> None:
    (run,) = [r for r in discover_runs(sweep_dir) if r.label == "symb-mp"]
    assert isinstance(run, RunInfo) and run.finished and run.env_steps == 0
    assert run.evals == [(0, 0.7)] and run.train_goal == "train"
