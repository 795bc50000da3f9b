"""`league-ms bench sim` end to end on a tiny budget (the numbers themselves are not asserted)."""

from __future__ import annotations

import pytest

from league_ms.bench.sim import REFERENCE, BenchSimConfig, main


def test_bench_sim_reports_ratios(tmp_path) -> None:
    out = tmp_path / "sim.md"
    cfg = BenchSimConfig(
        tasks=("StackAtTarget-v0", REFERENCE),
        steps=6,
        rounds=1,
        episode_steps=4,
        chunk=3,
        out=str(out),
    )
    rows = main(cfg)
    by_task = {r["task"]: r for r in rows}
    assert set(by_task) == {"StackAtTarget-v0", REFERENCE}
    assert by_task[REFERENCE]["ratio"] == 1.0
    assert by_task["StackAtTarget-v0"]["control"] == "pd_ee_5dof"
    for r in rows:
        assert r["steps_per_s"] > 0 and r["reset_ms"] > 0
        assert r["with_resets"] < r["steps_per_s"]
    text = out.read_text()
    assert "StackAtTarget-v0" in text and "| task |" in text


def test_cpu_backend_rejects_batched_envs() -> None:
    with pytest.raises(ValueError, match="one env per process"):
        main(BenchSimConfig(num_envs=4))
