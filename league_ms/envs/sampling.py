"""Batched rejection sampling of non-overlapping tabletop placements from per-env RNGs.

Uses ManiSkill's `_batched_episode_rng` (one numpy RandomState per env), so an env's layout
depends only on its own seed: CPU and GPU runs, and partial resets, give the same scenes.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch


class PlacementError(RuntimeError):
    """No candidate placement satisfied the separation constraints in some env."""


def sample_xy(
    rng: np.random.RandomState,
    low: Sequence[float],
    high: Sequence[float],
    avoid: Sequence[tuple[torch.Tensor, float]] = (),
    num_candidates: int = 64,
    device: torch.device | str = "cpu",
    what: str = "object",
) -> torch.Tensor:
    """[b, 2] xy points uniform in [low, high], each at least `min_dist` from `avoid` points.

    `rng` is a BatchedRNG over the b envs being reset; `avoid` holds ([b, 2] points, min_dist)
    pairs. All candidates are drawn at once and the first valid one per env is kept: no Python
    loop over envs.
    """
    cand = torch.as_tensor(
        rng.uniform(low=low, high=high, size=(num_candidates, 2)), dtype=torch.float32
    ).to(device)  # [b, M, 2]
    ok = torch.ones(cand.shape[:2], dtype=torch.bool, device=cand.device)
    for pts, min_dist in avoid:
        ok &= torch.linalg.norm(cand - pts[:, None, :].to(cand.device), dim=-1) >= min_dist
    if not bool(ok.any(dim=1).all()):
        raise PlacementError(
            f"no placement for {what} in [{list(low)}, {list(high)}] among {num_candidates} "
            "candidates; widen the region or relax the separations"
        )
    first = ok.float().argmax(dim=1)
    return cand[torch.arange(cand.shape[0], device=cand.device), first]
