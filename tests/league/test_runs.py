"""Run directories (issue 17): stale temporary files of a killed write are swept on resume, a
failed start leaves no directory, a resume applies only the resume-safe keys and records them."""

from __future__ import annotations

import json

import pytest

from league_ms.config import ConfigError, dump_config, load_config
from league_ms.league.config import LeagueConfig
from league_ms.league.runs import RunDir
from league_ms.league.train_command import RESUME_SAFE, TrainConfig, _resume_changes
from league_ms.learning.checkpoint import atomic_write_text


def _run(tmp_path, cfg: LeagueConfig | None = None) -> RunDir:
    cfg = cfg or LeagueConfig(task="StackAtTarget-v0")
    return RunDir.create(tmp_path / "runs", cfg.task, "league", 0, dump_config(cfg))


def test_stale_temp_files_of_killed_writes_are_swept(tmp_path):
    run = _run(tmp_path)
    run.checkpoint_dir.mkdir()
    atomic_write_text(run.latest_checkpoint, "whole")
    stale = [
        run.checkpoint_dir / ".latest.ckpt.ab12cd_9.tmp",  # a write killed before its rename
        run.path / ".metrics.jsonl.zz99yy00.tmp",
        run.path / "skills" / "Pick" / ".manifest.json.q1w2e3r4.tmp",
    ]
    stale[2].parent.mkdir(parents=True)
    for p in stale:
        p.write_text("partial")
    keep = [run.checkpoint_dir / "notes.tmp", run.path / "skills" / "Pick" / "manifest.json"]
    for p in keep:
        p.write_text("mine")
    assert sorted(run.sweep_temp_files()) == sorted(stale)
    assert not any(p.exists() for p in stale) and all(p.exists() for p in keep)
    assert run.latest_checkpoint.read_text() == "whole"
    assert run.sweep_temp_files() == []


def test_a_failed_start_leaves_no_run_directory(tmp_path):
    run = _run(tmp_path)
    (run.path / "plots").mkdir()  # an empty folder a method made before failing
    assert run.discard_if_unused()
    assert not run.path.exists() and not (tmp_path / "runs" / "StackAtTarget-v0").exists()
    assert (tmp_path / "runs").is_dir()  # runs_dir itself stays


@pytest.mark.parametrize("what", ["record", "checkpoint", "other file"])
def test_a_run_that_wrote_anything_is_kept(tmp_path, what):
    run = _run(tmp_path)
    if what == "record":
        run.log({"kind": "round", "step": 1})
    elif what == "checkpoint":
        run.checkpoint_dir.mkdir()
        atomic_write_text(run.latest_checkpoint, "x")
    else:
        (run.path / "notes.txt").write_text("mine")
    assert not run.discard_if_unused()
    assert run.config_path.is_file()


def test_resume_applies_only_resume_safe_keys(tmp_path):
    league = LeagueConfig(task="StackAtTarget-v0")
    cfg = TrainConfig(
        resume="R",
        budget=5000,
        set=("curriculum.workers=1", "eval.every_rounds=3"),
    )
    changes = _resume_changes(cfg, league, "R")
    assert changes == {
        "curriculum.workers": 1,
        "eval.every_rounds": 3,
        "curriculum.budget_steps": 5000,
    }
    assert set(changes) <= set(RESUME_SAFE)
    # the same values as the run's are no change: a --config identical on those keys passes
    same = tmp_path / "same.yaml"
    same.write_text(f"sac:\n  gamma: {league.sac.gamma}\ncurriculum:\n  max_rounds: 7\n")
    changes = _resume_changes(TrainConfig(resume="R", config=str(same)), league, "R")
    assert changes == {"curriculum.max_rounds": 7}
    made = rf"--set sac.gamma: not safe .*made with sac.gamma={league.sac.gamma}\)"
    with pytest.raises(ConfigError, match=made):
        _resume_changes(TrainConfig(resume="R", set=("sac.gamma=0.5",)), league, "R")
    with pytest.raises(ConfigError, match=r"the run's task is 'StackAtTarget-v0', not 'PegIn"):
        _resume_changes(TrainConfig(task="peg_in_hole", resume="R"), league, "R")


def test_a_resume_that_changes_keys_records_them(tmp_path):
    run = _run(tmp_path)
    league = load_config(run.config_path, LeagueConfig)
    league2 = LeagueConfig(
        task=league.task,
        curriculum=type(league.curriculum)(budget_steps=league.curriculum.budget_steps * 2),
    )
    run.record_resume(dump_config(league2), ["curriculum.budget_steps"])
    assert load_config(run.config_path, LeagueConfig) == league2
    (entry,) = json.loads((run.path / "meta.json").read_text())["resumes"]
    assert entry["changed"] == ["curriculum.budget_steps"] and entry["at"]
