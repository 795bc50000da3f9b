"""StowObject (paper Sec. IV-E, real-robot variant): stow two objects into two cabinets.

StowHammer with two plain box objects (`item0`, a long bar; `item1`, a shorter block) instead of
hammers: the same cabinets at right angles (each open drawer blocks the other), the same
StowHammer operators (Pick, Place, Pull, Push; tasks/pddl/stow_object/domain.pddl differs from
stow_hammer's only in the graspable subtype, which tests/tasks/test_real_variants.py checks), the
same contract predicates, features and rewards. Skills trained in StowHammer therefore run here
unchanged, as on the real robot.

Goals: `train` item0 -> cabinet0, item1 -> cabinet1, both closed; `test_swapped` the mapping
swapped. Resets as in StowHammer (the items take the hammers' sampling region and headings).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import sapien
from mani_skill.utils.registration import register_env
from mani_skill.utils.structs import Actor

from league_ms.envs.articulated import GraspableSpec
from league_ms.envs.building import build_box_actor
from tasks.stow_hammer import StowHammerConfig, StowHammerEnv, build_xy

PDDL_DIR = Path(__file__).parent / "pddl" / "stow_object"


@dataclass
class StowObjectConfig(StowHammerConfig):
    """StowHammer's layout and thresholds with box items instead of hammers."""

    item_half_sizes: dict[str, tuple[float, float, float]] = field(
        default_factory=lambda: {
            "item0": (0.05, 0.015, 0.015),
            "item1": (0.03, 0.02, 0.015),
        }
    )
    """Half extents of each item (x along its length; the fingers close across y)."""
    item_colors: dict[str, list[float]] = field(
        default_factory=lambda: {"item0": [0.9, 0.5, 0.2, 1], "item1": [0.2, 0.45, 0.9, 1]}
    )
    """Render colours (RGBA)."""


@register_env("StowObject-v0", max_episode_steps=800)
class StowObjectEnv(StowHammerEnv):
    """Two box items and two facing drawer cabinets; see the module docstring."""

    PDDL_DIR = PDDL_DIR
    CONFIG_CLASS = StowObjectConfig
    config: StowObjectConfig

    def _build_graspables(self) -> tuple[dict[str, Actor], dict[str, GraspableSpec]]:
        cfg = self.config
        actors, specs = {}, {}
        for k, (name, half) in enumerate(sorted(cfg.item_half_sizes.items())):
            actors[name] = build_box_actor(
                self.scene,
                name,
                list(half),
                cfg.item_colors[name],
                sapien.Pose(p=[*build_xy(cfg, k), half[2]]),
            )
            specs[name] = GraspableSpec(half, rest_height=half[2])
        return actors, specs
