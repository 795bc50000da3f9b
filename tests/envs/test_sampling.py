"""Batched placement sampling: separations hold, bounds hold, per-env seeds decide the result."""

from __future__ import annotations

import pytest
import torch
from mani_skill.envs.utils.randomization.batched_rng import BatchedRNG

from league_ms.envs.sampling import PlacementError, sample_xy


def test_samples_respect_bounds_and_separation() -> None:
    rng = BatchedRNG.from_seeds(list(range(64)))
    first = sample_xy(rng, (-0.1, -0.2), (0.1, 0.2))
    second = sample_xy(rng, (-0.1, -0.2), (0.1, 0.2), [(first, 0.12)])
    for pts in (first, second):
        assert pts.shape == (64, 2)
        assert torch.all(pts >= torch.tensor([-0.1, -0.2])) and torch.all(
            pts <= torch.tensor([0.1, 0.2])
        )
    assert torch.all(torch.linalg.norm(first - second, dim=-1) >= 0.12)


def test_each_env_depends_only_on_its_own_seed() -> None:
    all_envs = sample_xy(BatchedRNG.from_seeds([5, 6, 7]), (0, 0), (1, 1))
    one_env = sample_xy(BatchedRNG.from_seeds([6]), (0, 0), (1, 1))
    torch.testing.assert_close(all_envs[1:2], one_env)


def test_impossible_separation_raises_with_context() -> None:
    rng = BatchedRNG.from_seeds([0, 1])
    anchor = torch.zeros(2, 2)
    with pytest.raises(PlacementError, match="cube"):
        sample_xy(rng, (-0.01, -0.01), (0.01, 0.01), [(anchor, 1.0)], what="cube")
