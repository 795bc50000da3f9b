"""`league-ms bench motion` smoke run: one scene, executed, table written."""

from __future__ import annotations

import pytest

from league_ms.bench.motion import COLUMNS, BenchMotionConfig, main
from league_ms.motion.result import MotionError


def test_bench_motion_runs_and_writes_markdown(tmp_path):
    out = tmp_path / "motion.md"
    cfg = BenchMotionConfig(tasks=("StackAtTarget-v0",), scenes=1, execute=True, out=str(out))
    (row,) = main(cfg)
    assert row["plans"] == 4 and row["success"] == 100.0
    assert row["reached"] == 100.0 and row["trace_free"] == 100.0
    assert 0 < row["collision_share"] < 100
    assert row["ps_median_ms"] > 0
    text = out.read_text()
    assert text.startswith("| " + " | ".join(COLUMNS.values()))
    assert "StackAtTarget-v0" in text


def test_bench_motion_rejects_bad_configs():
    with pytest.raises(ValueError, match="scenes"):
        main(BenchMotionConfig(scenes=0))
    with pytest.raises(MotionError, match="unknown OMPL planner"):
        main(BenchMotionConfig(planner="nope", scenes=1))
