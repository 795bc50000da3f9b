"""Slow tier: SAC learns Pick in StackAtTarget on CPU from the approach pose (>= 80 % success)."""

from __future__ import annotations

import pytest

from league_ms.bench.learn_skill import BenchLearnSkillConfig, main


@pytest.mark.slow
def test_sac_learns_pick_from_the_approach_pose(tmp_path):
    cfg = BenchLearnSkillConfig(
        algos=("sac",),
        budget_steps=40_000,
        workers=2,
        seed=0,
        out_dir=str(tmp_path),
        stop_at=0.9,
        progress=False,
    )
    (row,) = main(cfg)
    assert row["steps_to_80"] is not None, row
    assert (tmp_path / "learn_StackAtTarget_Pick.png").is_file()
