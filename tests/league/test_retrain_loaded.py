"""`league-ms bench retrain-loaded`: its refusals, and one tiny run end to end (slow)."""

from __future__ import annotations

import json

import pytest

from league_ms.bench.retrain_loaded import (
    BenchRetrainLoadedConfig,
    BenchRetrainLoadedError,
    main,
    run,
)

POOL = "docs/training/transfer_without_collapse/make_coffee_pick_pool.pt"


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"anchors": ()}, "anchors is empty"),
        ({"anchors": (1.0, -0.5)}, "-0.5 is not a weight"),
        ({"anchors": (float("nan"),)}, "nan is not a weight"),
        ({"rounds": 0}, "rounds must be >= 1"),
        ({"eval_episodes": 0}, "eval_episodes"),
    ],
)
def test_bad_settings_are_refused_by_name(kwargs, match) -> None:
    with pytest.raises(BenchRetrainLoadedError, match=match):
        BenchRetrainLoadedConfig(**kwargs)


def test_a_pool_of_another_operator_is_refused() -> None:
    with pytest.raises(BenchRetrainLoadedError, match=r"a pool of Pick start states, not of Pull"):
        run(BenchRetrainLoadedConfig(skill="Pull", pool=POOL, progress=False))


@pytest.mark.slow
def test_a_tiny_run_evaluates_the_loaded_skill_and_each_round(tmp_path) -> None:
    cfg = BenchRetrainLoadedConfig(
        anchors=(0.0, 1.0),
        rounds=1,
        train_steps=40,
        eval_episodes=2,
        out_dir=str(tmp_path),
        progress=False,
    )
    assert main(cfg) == 0
    rows = json.loads((tmp_path / "retrain_loaded_MakeCoffee_Pick.json").read_text())["rows"]
    assert [(r["anchor"], r["round"]) for r in rows] == [(0.0, 0), (0.0, 1), (1.0, 0), (1.0, 1)]
    # round 0 is the loaded skill itself: the same for both weights, on the same pool draws
    assert rows[0]["success"] == rows[2]["success"]
    assert all(r["env_steps"] == 40 for r in rows if r["round"] == 1)
    assert (tmp_path / "retrain_loaded_MakeCoffee_Pick.png").stat().st_size > 0
