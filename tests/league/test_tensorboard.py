"""TensorBoard export of a run's metrics: tags, steps and values read back; re-export replaces."""

from __future__ import annotations

from pathlib import Path

from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from league_ms.league.runs import RunDir
from league_ms.league.tensorboard import (
    TensorBoardConfig,
    tensorboard_main,
    write_tensorboard,
)

RECORDS = [
    {
        "kind": "round",
        "round": 1,
        "step": 3000,
        "progress_mean": 0.25,
        "success_rate": 0.0,
        "skills": {"Pick": {"attempts": 4, "successes": 1, "proficiency": 0.5}},
        "wall_s": 12.5,
    },
    {
        "kind": "eval",
        "round": 1,
        "step": 3000,
        "goal": "train",
        "progress_mean": 0.4,
        "success_rate": 0.25,
        "proficiency": {"Pick": 0.75, "Place": 0.1},
    },
    {
        "kind": "round",
        "round": 2,
        "step": 7000,
        "progress_mean": 0.5,
        "success_rate": 0.5,
        "skills": {"Pick": {"attempts": 4, "successes": 4, "proficiency": 1.0}},
    },
]


def scalars(log_dir: Path) -> dict[str, list[tuple[int, float]]]:
    acc = EventAccumulator(str(log_dir))
    acc.Reload()
    return {
        tag: [(e.step, round(e.value, 6)) for e in acc.Scalars(tag)]
        for tag in acc.Tags()["scalars"]
    }


def test_records_become_scalars_at_their_env_step(tmp_path) -> None:
    n = write_tensorboard(RECORDS, tmp_path / "tb")
    got = scalars(tmp_path / "tb")
    assert got["round/progress"] == [(3000, 0.25), (7000, 0.5)]
    assert got["round/Pick/success"] == [(3000, 0.25), (7000, 1.0)]
    assert got["round/Pick/proficiency"] == [(3000, 0.5), (7000, 1.0)]
    assert got["eval/train/progress"] == [(3000, 0.4)]
    assert got["eval/train/Place/proficiency"] == [(3000, 0.1)]
    assert n == sum(len(v) for v in got.values())


def test_reexport_replaces_the_old_log_and_keeps_other_files(tmp_path) -> None:
    log = tmp_path / "tb"
    write_tensorboard(RECORDS, log)
    (log / "notes.txt").write_text("mine")
    write_tensorboard(RECORDS[:1], log)
    assert scalars(log)["round/progress"] == [(3000, 0.25)]
    assert (log / "notes.txt").read_text() == "mine"


def test_cli_exports_every_run_of_a_folder(tmp_path, capsys) -> None:
    for seed in (0, 1):
        run = RunDir.create(tmp_path / "sweep", "StackAtTarget-v0", "league", seed, "seed: 0\n")
        for r in RECORDS:
            run.log(r)
    assert tensorboard_main(TensorBoardConfig(paths=(str(tmp_path / "sweep"),))) == 0
    logs = sorted(p.parent for p in (tmp_path / "sweep" / "tensorboard").rglob("events.*"))
    assert [p.parent.name for p in logs] == ["league", "league"]
    assert scalars(logs[0])["round/progress"] == [(3000, 0.25), (7000, 0.5)]
    assert "tensorboard --logdir" in capsys.readouterr().out


def test_cli_refuses_a_folder_without_runs(tmp_path, capsys) -> None:
    assert tensorboard_main(TensorBoardConfig(paths=(str(tmp_path),))) == 2
    assert f"{tmp_path}: no run" in capsys.readouterr().err
