"""Fix-ups of non-perceived task state, so it stays consistent with a synced scene.

Perception writes what it sees; a task env's state may hold more that no camera sees (free
table space the planner may use, say) and that the planning env drew at its own reset. A fix-up
edits the state dict the sync is about to write, after the estimates are in it, and returns
notes on what it changed; `default_fixups` picks those a task env needs.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import torch

from league_ms.perception.geometry import F64

Fixup = Callable[[Any, dict, int, Mapping[str, F64]], list[str]]
"""(env, state dict being written, env_idx, perceived world poses) -> notes; edits the state."""


def relocate_parking_spot(
    env: Any, state: dict, env_idx: int, placed: Mapping[str, F64], grid: float = 0.01
) -> list[str]:
    """StackAtTarget family: keep the table's parking spot `min_separation` from what was synced.

    The spot is not perceived (it is free table space the planner may park a cube on); the
    planning env drew it at its own reset, so it may lie under a perceived cube. If so it moves
    to the point of the task's sampling region farthest from every synced object.
    """
    cfg = env.config
    spot = state["task"]["spot_pos"][env_idx].detach().cpu().numpy().astype(np.float64)
    xy = np.array([T[:2, 3] for T in placed.values()])
    if len(xy) == 0:
        return []
    sep = float(cfg.min_separation)
    if np.linalg.norm(xy - spot[:2], axis=1).min() >= sep:
        return []
    lo, hi = np.asarray(cfg.workspace_low), np.asarray(cfg.workspace_high)
    gx, gy = np.meshgrid(np.arange(lo[0], hi[0] + 1e-9, grid), np.arange(lo[1], hi[1] + 1e-9, grid))
    cand = np.stack([gx.ravel(), gy.ravel()], 1)
    clearance = np.linalg.norm(cand[:, None] - xy[None], axis=2).min(1)
    best = cand[int(np.argmax(clearance - 1e-3 * np.linalg.norm(cand - spot[:2], axis=1)))]
    state["task"]["spot_pos"][env_idx, :2] = torch.as_tensor(best, dtype=torch.float32)
    c = float(clearance.max())
    warn = "" if c >= sep else f" (less than min_separation {sep} m: the table is crowded)"
    return [
        f"parking spot moved from ({spot[0]:.3f}, {spot[1]:.3f}) to ({best[0]:.3f}, "
        f"{best[1]:.3f}), {c:.3f} m from the nearest synced object{warn}"
    ]


def default_fixups(env: Any) -> list[Fixup]:
    """The fix-ups a task env needs (by what its task state holds)."""
    task = env.unwrapped.get_state_dict().get("task", {})
    out: list[Fixup] = []
    if "spot_pos" in task and hasattr(env.unwrapped.config, "min_separation"):
        out.append(relocate_parking_spot)
    return out
