from __future__ import annotations

import json
from pathlib import Path

import pytest

from league_ms.bench.learn import (
    TOY_PPO,
    BenchLearnConfig,
    main,
    plot_curves,
    time_to_success,
)
from league_ms.learning.toy_envs import PointReach, PointReachConfig


def test_bench_learn_main_measures_both_learners_and_writes_outputs(tmp_path: Path) -> None:
    cfg = BenchLearnConfig(
        hidden=(32, 32),
        obs_dim=10,
        act_dim=3,
        seconds=0.05,
        rounds=2,
        ppo_minibatch=64,
        toy_sac_steps=1_200,
        toy_ppo_steps=64 * 30 * 3,
        out=str(tmp_path / "learn.json"),
        plot=str(tmp_path / "curves.png"),
    )
    results = main(cfg)
    rates = results["throughput"]
    for key in (
        "sac_updates_per_s",
        "sac_reference_updates_per_s",
        "ppo_updates_per_s",
        "ppo_reference_updates_per_s",
        "single_mlp_steps_per_s",
    ):
        assert rates[key] > 0, key
    assert rates["sac_ratio"] > 0 and rates["ppo_ratio"] > 0
    assert [r["algorithm"] for r in results["toy"]] == ["sac", "ppo"]
    assert results["toy"][1]["total_env_steps"] <= 64 * 30 * 3
    assert json.loads((tmp_path / "learn.json").read_text())["config"]["hidden"] == [32, 32]
    assert (tmp_path / "curves.png").stat().st_size > 1000


def test_time_to_success_stops_at_the_top_threshold() -> None:
    cfg = PointReachConfig(num_envs=64, horizon=30)
    result = time_to_success(
        lambda: PointReach(cfg, seed=0), "ppo", TOY_PPO, 64 * 30 * 200, thresholds=(0.8, 0.5)
    )
    assert result.thresholds == (0.5, 0.8)
    s50, s80 = result.env_steps_to["0.5"], result.env_steps_to["0.8"]
    assert s50 is not None and s80 is not None and s50 <= s80
    assert result.total_env_steps == s80 < 64 * 30 * 200  # stopped early
    assert result.curve[-1]["success_rate"] >= 0.8


def test_time_to_success_rejects_a_mismatched_config(tmp_path: Path) -> None:
    with pytest.raises(TypeError, match="sac needs a SACConfig"):
        time_to_success(lambda: PointReach(), "sac", TOY_PPO, 10)
    with pytest.raises(ValueError, match="unknown algorithm 'td3'"):
        time_to_success(lambda: PointReach(), "td3", TOY_PPO, 10)
    assert plot_curves([], tmp_path / "empty.png", "nothing").exists()
