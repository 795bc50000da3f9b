"""Videos of task executions: every simulator step is rendered, transition primitives included.

The executor steps the (wrapped) env, but transition primitives step the unwrapped env directly,
so a gymnasium recording wrapper would miss them; `record_frames` captures at the one place all
steps pass through, the unwrapped env's `step`, for as long as the context is open.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import imageio.v3 as iio
import numpy as np


@contextlib.contextmanager
def record_frames(env: Any, frames: list[np.ndarray], env_idx: int = 0) -> Iterator[None]:
    """Append an RGB frame of env `env_idx` after every step of `env` (render_mode rgb_array)."""
    base = env.unwrapped
    original = base.step

    def step(action: Any) -> Any:
        out = original(action)
        frames.append(_frame(base, env_idx))
        return out

    frames.append(_frame(base, env_idx))
    base.step = step
    try:
        yield
    finally:
        del base.step  # the instance attribute shadowed the class' method


def _frame(base: Any, env_idx: int) -> np.ndarray:
    img = base.render()
    if hasattr(img, "cpu"):
        img = img.cpu().numpy()
    img = np.asarray(img)
    if img.ndim == 4:
        img = img[env_idx]
    return img.astype(np.uint8)


def write_video(frames: list[np.ndarray], path: str | Path, fps: int = 20) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not frames:
        raise ValueError(f"{path}: no frames to write")
    iio.imwrite(path, np.stack(frames), fps=fps, codec="libx264", macro_block_size=8)
    return path
