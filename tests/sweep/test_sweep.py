"""A 2-run sweep on both backends (local worker processes, a local Ray instance): runs to the
end, resumes an interrupted run from its checkpoint, skips finished runs, records failures, and
the report evaluates the finished runs on every goal."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

from league_ms.baselines.config import BaselinesConfig, SymbMPConfig
from league_ms.config import dump_config, load_config
from league_ms.league.config import LeagueConfig
from league_ms.league.runs import RunDir
from league_ms.methods import method_runner
from league_ms.sweep.backends import LocalBackend, RayBackend
from league_ms.sweep.cli import SweepConfig, sweep_main
from league_ms.sweep.config import ReportSpec, SweepSpec, expand
from league_ms.sweep.report import build_report
from league_ms.sweep.rundirs import DONE_FILE, FAILED_FILE, prepare_run, train_run
from league_ms.sweep.sweep import run_sweep

TINY = (
    "curriculum.budget_steps=120",
    "curriculum.train_steps=60",
    "curriculum.max_rounds=2",
    "curriculum.workers=1",
    "curriculum.asynchronous=false",
    "execution.horizon=5",
    "sac.hidden=[16,16]",
    "sac.learning_starts=20",
    "sac.batch_size=16",
    "sac.buffer_size=500",
    "eval.episodes=1",
    "eval.every_rounds=1",
)
SPEC = SweepSpec(
    name="two",
    tasks=("StackAtTarget",),
    methods=("sac", "symb-mp"),
    seeds=(0,),
    overrides=TINY,
    baselines=BaselinesConfig(symb_mp=SymbMPConfig(approach="scripted")),
    report=ReportSpec(episodes=1),
)


def rounds(path) -> list[int]:
    return [r["round"] for r in RunDir.open(path).metrics() if r["kind"] == "round"]


def test_local_sweep_resumes_an_interrupted_run_and_skips_finished_ones(tmp_path, capsys) -> None:
    sweep_dir = tmp_path / "two"
    sac, mp = (prepare_run(r, sweep_dir, SPEC.baselines) for r in expand(SPEC))
    # before the sweep: symb-mp finished, sac interrupted after its first round's checkpoint
    train_run(mp)
    cfg = load_config(sac / "config.yaml", LeagueConfig)
    one = replace(cfg, curriculum=replace(cfg.curriculum, max_rounds=1))
    method_runner("sac")(one, RunDir.open(sac), resume=False, progress=False)
    assert rounds(sac) == [1] and not (sac / DONE_FILE).exists()

    summary = run_sweep(SPEC, LocalBackend(2), sweep_dir, progress=False)
    assert summary.skipped == ["StackAtTarget-v0/symb-mp/seed0"]
    assert summary.finished == ["StackAtTarget-v0/sac/seed0"] and summary.ok
    done = json.loads((sac / DONE_FILE).read_text())
    assert done["resumed"] and done["rounds"] == 2 and done["env_steps"] == 120
    assert rounds(sac) == [1, 2]  # continued from the checkpoint: no gap, no repeat
    assert (sac / "plots" / "progress.png").is_file() and (sac / "log.txt").is_file()

    again = run_sweep(SPEC, LocalBackend(2), sweep_dir, progress=False)
    assert sorted(again.skipped) == sorted(summary.runs) and not again.finished

    spec_file = tmp_path / "two.yaml"
    spec_file.write_text(dump_config(SPEC))
    assert sweep_main(SweepConfig(str(spec_file), out=str(sweep_dir), dry_run=True)) == 0
    out = capsys.readouterr().out
    assert "finished  StackAtTarget-v0/sac/seed0" in out

    # the report evaluates both finished runs on both goals of the task (1 episode each)
    report = build_report(sweep_dir, workers=0, progress=False)
    goals = report.numbers["goals"]["StackAtTarget-v0"]
    assert set(goals) == {"sac", "symb-mp"}
    assert set(goals["sac"]) == {"train", "test_swapped"}
    assert all(0.0 <= g["mean"] <= 1.0 for m in goals.values() for g in m.values())
    assert (sweep_dir / "report" / "fig4_stack_at_target.png").is_file()


def test_failed_run_is_recorded_and_retried(tmp_path) -> None:
    bad = replace(SPEC, methods=("symb-mp",), method_overrides={"symb-mp": "goal=no_such_goal"})
    summary = run_sweep(bad, LocalBackend(1), tmp_path, progress=False)
    assert summary.failed == ["StackAtTarget-v0/symb-mp/seed0"] and not summary.ok
    failed = json.loads((tmp_path / summary.failed[0] / FAILED_FILE).read_text())
    assert failed["exit_code"] == 1
    assert any("no_such_goal" in line for line in failed["log_tail"])


@pytest.fixture
def ray_backend():
    backend = RayBackend(num_cpus=2)
    yield backend
    backend.close()


def test_ray_sweep_runs_both_and_resumes(tmp_path, ray_backend) -> None:
    summary = run_sweep(SPEC, ray_backend, tmp_path, progress=False)
    assert sorted(summary.finished) == sorted(summary.runs) and summary.ok
    for name in summary.runs:
        done = json.loads((tmp_path / name / DONE_FILE).read_text())
        assert not done["resumed"] and done["eval_progress"] is not None
    assert rounds(tmp_path / "StackAtTarget-v0" / "sac" / "seed0") == [1, 2]
    again = run_sweep(SPEC, ray_backend, tmp_path, progress=False)
    assert sorted(again.skipped) == sorted(summary.runs) and not again.finished
