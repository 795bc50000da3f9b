"""Sweep files: the shipped ones load and expand; bad specs fail naming what is wrong."""

from __future__ import annotations

from pathlib import Path

import pytest

from league_ms.baselines.config import BaselinesConfig
from league_ms.config import load_config
from league_ms.league.config import LeagueConfig
from league_ms.sweep.config import SweepError, SweepSpec, TransferSpec, expand, load_sweep
from league_ms.sweep.rundirs import prepare_run, read_spec, run_status

SWEEPS = Path(__file__).resolve().parents[2] / "configs" / "sweeps"
METHODS = ["league", "sac", "crl", "hrl", "symb-mp", "symb-rl"]


def test_shipped_sweeps_expand_to_their_grids() -> None:
    smoke = expand(load_sweep(SWEEPS / "smoke.yaml"))
    assert [r.method for r in smoke] == METHODS
    small = expand(load_sweep(SWEEPS / "stack_at_target_small.yaml"))
    assert len(small) == 18 and {r.seed for r in small} == {0, 1, 2}
    assert {r.task for r in small} == {"StackAtTarget-v0"}
    full = load_sweep(SWEEPS / "full.yaml")
    runs = expand(full)
    grid = [r for r in runs if r.init_from is None]
    assert len(grid) == 4 * 6 * 5
    assert {r.task for r in grid} == {
        "StackAtTarget-v0",
        "StowHammer-v0",
        "PegInHole-v0",
        "MakeCoffee-v0",
    }
    transfer = [r for r in runs if r.init_from is not None]
    assert transfer[0].name == "MakeCoffee-v0/league-transfer/seed0"
    assert transfer[0].init_from == "StowHammer-v0/league/seed0"
    assert runs[-len(transfer) :] == transfer  # transfer runs come last
    # override order: every run, then the task's, then the method's
    stack_mp = next(r for r in grid if r.task == "StackAtTarget-v0" and r.method == "symb-mp")
    assert stack_mp.sets[:2] == ("sim_backend=gpu", "num_envs=64")
    assert stack_mp.sets[-2:] == ("curriculum.budget_steps=1000000", "eval.episodes=128")


def test_transfer_adds_missing_source_and_scratch_runs() -> None:
    spec = SweepSpec(
        tasks=("StackAtTarget",),
        methods=("sac",),
        seeds=(3,),
        transfer=TransferSpec(source="StowHammer", target="MakeCoffee"),
    )
    names = [r.name for r in expand(spec)]
    assert names == [
        "StackAtTarget-v0/sac/seed3",
        "StowHammer-v0/league/seed3",
        "MakeCoffee-v0/league/seed3",
        "MakeCoffee-v0/league-transfer/seed3",
    ]


def test_bad_sweep_files_are_refused_with_file_and_line(tmp_path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nmethods: [league]\nseed: [0]\n")
    with pytest.raises(SweepError, match=r"bad\.yaml:3: unknown key 'seed'"):
        load_sweep(bad)
    bad.write_text("name: x\nseeds: [0, 0]\n")
    with pytest.raises(SweepError, match="seeds has duplicates"):
        load_sweep(bad)
    with pytest.raises(SweepError, match=r"unknown method\(s\) \['nope'\]"):
        expand(SweepSpec(methods=("nope",)))
    with pytest.raises(SweepError, match="unknown task"):
        expand(SweepSpec(tasks=("NoSuchTask",)))
    with pytest.raises(SweepError, match="expected KEY=VALUE"):
        expand(SweepSpec(method_overrides={"league": "curriculum.workers 1"}))


def test_prepared_run_is_a_train_run_dir_and_refuses_a_changed_config(tmp_path) -> None:
    spec = SweepSpec(methods=("sac",), seeds=(5,), overrides=("curriculum.budget_steps=77",))
    (run,) = expand(spec)
    path = prepare_run(run, tmp_path, BaselinesConfig())
    assert path == tmp_path / "StackAtTarget-v0" / "sac" / "seed5"
    cfg = load_config(path / "config.yaml", LeagueConfig)
    assert (cfg.method, cfg.seed, cfg.curriculum.budget_steps) == ("sac", 5, 77)
    assert read_spec(path)["label"] == "sac" and run_status(path) == "partial"
    assert prepare_run(run, tmp_path, BaselinesConfig()) == path  # same config: fine
    (changed,) = expand(SweepSpec(methods=("sac",), seeds=(5,)))
    with pytest.raises(SweepError, match=r"config\.yaml differs"):
        prepare_run(changed, tmp_path, BaselinesConfig())


def test_cli_configs_parse_as_league_ms_would() -> None:
    import tyro

    from league_ms.sweep.cli import ReportConfig, SweepConfig

    cfg = tyro.cli(
        SweepConfig,
        args=["configs/sweeps/full.yaml", "--backend", "ray", "--address", "auto"],
    )
    assert (cfg.spec, cfg.backend, cfg.address, cfg.workers) == (
        "configs/sweeps/full.yaml",
        "ray",
        "auto",
        None,
    )
    rep = tyro.cli(ReportConfig, args=["sweeps/x", "--no-evaluate", "--workers", "0"])
    assert (rep.sweep_dir, rep.evaluate, rep.workers) == ("sweeps/x", False, 0)
