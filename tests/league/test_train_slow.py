"""`league-ms train StackAtTarget` on a small budget raises task progress above its initial value.

The initial value is the first round's N task executions, run with the untrained policies before
any learning; the trained value is the run's last evaluation on the training goal (fixed seeds,
no learning). Budget and settings are the `league` runs of configs/sweeps/stack_at_target_small.yaml
(seed 0 here), measured in docs/benchmarks.md: Pick is learned first, so the progress it adds (a
quarter of the two-cube plan, plus Place's partial reward) is what this test sees at this budget.
"""

from __future__ import annotations

import pytest

from league_ms.league.runs import RunDir
from league_ms.league.train_command import TrainConfig, train_main

BUDGET = 30_000


@pytest.mark.slow
def test_league_train_raises_task_progress(tmp_path, capsys) -> None:
    rc = train_main(
        TrainConfig(
            task="StackAtTarget",
            budget=BUDGET,
            seed=0,
            set=(
                f"runs_dir={tmp_path}",
                "curriculum.train_steps=3000",
                "curriculum.workers=1",
                "eval.episodes=5",
                "eval.every_rounds=1",
            ),
            progress=False,
        )
    )
    assert rc == 0, capsys.readouterr().err
    (path,) = (tmp_path / "StackAtTarget-v0" / "league").iterdir()
    records = RunDir(path).metrics()
    rounds = [r for r in records if r["kind"] == "round"]
    evals = [r for r in records if r["kind"] == "eval"]
    assert rounds and evals and rounds[-1]["step"] >= BUDGET
    initial = rounds[0]["progress_mean"]
    final = evals[-1]["progress_mean"]
    assert final > initial + 0.05, (initial, final)
    # the curriculum trained Pick (the first skill of every plan) from its failure states
    assert "Pick" in rounds[0]["trained"]
    assert evals[-1]["proficiency"]["Pick"] > rounds[0]["skills"]["Pick"]["proficiency"]
