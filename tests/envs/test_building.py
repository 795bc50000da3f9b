"""Procedural side-hole block: the boxes tile exactly the block minus its blind holes."""

from __future__ import annotations

import numpy as np
import pytest

from league_ms.envs.building import SideHoleBlockGeometry


def _inside(points: np.ndarray, half: tuple, centre: tuple) -> np.ndarray:
    return np.all(np.abs(points - np.asarray(centre)) < np.asarray(half), axis=-1)


@pytest.mark.parametrize(
    "geometry",
    [
        SideHoleBlockGeometry(),
        SideHoleBlockGeometry(
            half_extents=(0.05, 0.2, 0.06),
            hole_half_size=0.01,
            hole_depth=0.04,
            hole_y=(-0.1, 0.0, 0.12),
            hole_z=0.03,
        ),
    ],
)
def test_boxes_tile_block_minus_holes(geometry: SideHoleBlockGeometry) -> None:
    hx, hy, hz = geometry.half_extents
    rng = np.random.default_rng(0)
    pts = rng.uniform([-hx, -hy, 0], [hx, hy, 2 * hz], size=(40_000, 3))
    h = geometry.hole_half_size
    in_hole = np.zeros(len(pts), dtype=bool)
    for mx, my, mz in geometry.hole_mouths():
        in_hole |= (
            (pts[:, 0] > mx)
            & (pts[:, 0] < mx + geometry.hole_depth)
            & (np.abs(pts[:, 1] - my) < h)
            & (np.abs(pts[:, 2] - mz) < h)
        )
    count = sum(_inside(pts, half, c).astype(int) for half, c in geometry.boxes())
    assert np.all(count[in_hole] == 0), "a box fills part of a hole"
    assert np.all(count[~in_hole] == 1), "solid block not covered exactly once"


def test_mouths_sit_on_the_minus_x_face() -> None:
    g = SideHoleBlockGeometry()
    for x, _y, z in g.hole_mouths():
        assert x == -g.half_extents[0] and z == g.hole_z
    assert [m[1] for m in g.hole_mouths()] == list(g.hole_y)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"hole_depth": 0.2}, "hole_depth"),
        ({"hole_z": 0.01}, "hole_z"),
        ({"hole_y": (-0.1, 0.1)}, "cut through"),
        ({"hole_y": (-0.01, 0.01)}, "overlap"),
    ],
)
def test_invalid_geometry_is_rejected(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        SideHoleBlockGeometry(**kwargs)
