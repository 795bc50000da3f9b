"""StowHammer (paper Sec. IV-A, IV-D): stow two hammers into the drawers of two cabinets.

Objects (tasks/pddl/stow_hammer): `hammer0`, `hammer1` (type hammer, a graspable: a handle box
with a head box at its +x end, grasped by the handle) and `cabinet0`, `cabinet1` (one drawer
each). Operators Pick, Place, Pull, Push; the predicates, features and rewards are the drawer-task
contract of league_ms.envs.articulated.ArticulatedTaskEnv (docs/skill_contract.md).

The tight workspace: the two cabinets face each other across an `aisle` (cabinet0 at -y opening
toward +y, cabinet1 at +y opening toward -y) that is narrower than two open drawers with their
handles. With one drawer Open (extension >= open_extension) the other's handle runs into it
before it reaches Open, so the other drawer cannot be opened physically; symbolically Pull needs
AllClosed. The plan therefore stows one hammer and closes its drawer before opening the other.

Goals (paper Table I): `train` hammer0 -> cabinet0, hammer1 -> cabinet1, both closed;
`test_swapped` the mapping swapped; `test_hammer1_cabinet0_open` hammer1 -> cabinet0 with
cabinet1 left open.

Resets: both cabinets shift together along x by up to `cabinet_x_jitter` (the aisle stays as
built); hammers lie on the table in front of them at random positions and headings within
`hammer_yaw_range` of +x (the head away from the robot), at least `hammer_separation` apart.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import sapien
import torch
from mani_skill.envs.scene import ManiSkillScene
from mani_skill.utils.registration import register_env
from mani_skill.utils.structs import Actor, Pose

from league_ms.envs.articulated import (
    ArticulatedTaskConfig,
    ArticulatedTaskEnv,
    DrawerCabinet,
    GraspableSpec,
    build_drawer_cabinet,
)
from league_ms.envs.building import Color, add_box
from league_ms.envs.geometry import yaw_quat
from league_ms.envs.sampling import sample_xy

PDDL_DIR = Path(__file__).parent / "pddl" / "stow_hammer"


@dataclass(frozen=True)
class HammerGeometry:
    """A handle box along x with a head box at its +x end; frame at the handle's centre."""

    handle_half: tuple[float, float, float] = (0.055, 0.012, 0.012)
    """Half extents of the handle (the grasped part)."""
    head_half: tuple[float, float, float] = (0.015, 0.035, 0.015)
    """Half extents of the head; its bottom is level with the handle's."""

    @property
    def head_centre(self) -> tuple[float, float, float]:
        return (
            self.handle_half[0] + self.head_half[0],
            0.0,
            self.head_half[2] - self.handle_half[2],
        )

    @property
    def spec(self) -> GraspableSpec:
        return GraspableSpec(self.handle_half, rest_height=self.handle_half[2])


def build_hammer(
    scene: ManiSkillScene,
    name: str,
    geometry: HammerGeometry,
    colors: tuple[Color, Color],
    initial_pose: sapien.Pose,
) -> Actor:
    """A dynamic two-box hammer (handle colour, head colour)."""
    builder = scene.create_actor_builder()
    render = scene.can_render()
    add_box(builder, geometry.handle_half, color=colors[0], render=render)
    add_box(
        builder,
        geometry.head_half,
        sapien.Pose(p=list(geometry.head_centre)),
        color=colors[1],
        render=render,
    )
    builder.initial_pose = initial_pose
    return builder.build(name=name)


@dataclass
class StowHammerConfig(ArticulatedTaskConfig):
    """Layout and reset distribution of StowHammer (the contract thresholds are inherited)."""

    aisle: float = 0.334
    """Distance between the two closed drawer fronts (m). With the default cabinet (handles
    6.2 cm deep), one drawer at open_extension leaves the other 9 cm of travel, less than
    open_extension; one fully open still leaves 7 cm between the handles for the fingers."""
    cabinet_x: float = 0.07
    """x of both cabinets' centres (world frame, m)."""
    cabinet_x_jitter: float = 0.02
    """Both cabinets shift together by U(-jitter, jitter) along x at every reset (m)."""
    hammer: HammerGeometry = field(default_factory=HammerGeometry)
    """Hammer geometry (both hammers)."""
    hammer_xy_low: tuple[float, float] = (-0.23, -0.18)
    """Lower corner of the hammers' xy sampling box (world frame, m)."""
    hammer_xy_high: tuple[float, float] = (-0.16, 0.18)
    """Upper corner of that box."""
    hammer_yaw_range: float = 0.25
    """Hammer headings are uniform in [-range, range] around +x (rad)."""
    hammer_separation: float = 0.12
    """Minimum distance between the hammers' grasp points (m)."""
    colors: dict[str, list[float]] = field(
        default_factory=lambda: {
            "hammer0": [0.9, 0.5, 0.2, 1],
            "hammer1": [0.2, 0.45, 0.9, 1],
            "head": [0.35, 0.35, 0.38, 1],
            "carcass": [0.85, 0.78, 0.62, 1],
            "cabinet0": [0.75, 0.35, 0.25, 1],
            "cabinet1": [0.3, 0.55, 0.35, 1],
        }
    )
    """Render colours (RGBA); a drawer's colour matches its hammer's in the training goal."""


def cabinet_poses(cfg: StowHammerConfig, x: float) -> dict[str, sapien.Pose]:
    """Root poses of cabinet0 (at -y, opening toward +y) and cabinet1 (at +y, toward -y)."""
    y = cfg.aisle / 2 + cfg.cabinet.half_depth
    return {
        "cabinet0": sapien.Pose(p=[x, -y, 0.0], q=_yaw_q(-math.pi / 2)),
        "cabinet1": sapien.Pose(p=[x, y, 0.0], q=_yaw_q(math.pi / 2)),
    }


def _yaw_q(yaw: float) -> list[float]:
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


@register_env("StowHammer-v0", max_episode_steps=800)
class StowHammerEnv(ArticulatedTaskEnv):
    """Two hammers and two facing drawer cabinets; see the module docstring."""

    PDDL_DIR = PDDL_DIR
    CONFIG_CLASS = StowHammerConfig
    config: StowHammerConfig

    def _build_graspables(self) -> tuple[dict[str, Actor], dict[str, GraspableSpec]]:
        """The two hammers (StowObject overrides this with its own objects)."""
        cfg = self.config
        actors, specs = {}, {}
        for k, name in enumerate(("hammer0", "hammer1")):
            actors[name] = build_hammer(
                self.scene,
                name,
                cfg.hammer,
                (cfg.colors[name], cfg.colors["head"]),
                sapien.Pose(p=[-0.2, -0.1 + 0.2 * k, cfg.hammer.spec.rest_height]),
            )
            specs[name] = cfg.hammer.spec
        return actors, specs

    def _load_task_scene(self, options: dict) -> None:
        cfg = self.config
        cabinets: dict[str, DrawerCabinet] = {}
        for name, pose in cabinet_poses(cfg, cfg.cabinet_x).items():
            cabinets[name] = build_drawer_cabinet(
                self.scene, name, cfg.cabinet, cfg.colors["carcass"], cfg.colors[name], pose
            )
        actors, specs = self._build_graspables()
        self._register_pieces(actors, specs, cabinets)

    def _initialize_task(self, env_idx: torch.Tensor, options: dict) -> None:
        cfg = self.config
        b, dev = len(env_idx), self.device
        rng = self._batched_episode_rng[env_idx]
        shift = torch.as_tensor(
            rng.uniform(-cfg.cabinet_x_jitter, cfg.cabinet_x_jitter), dtype=torch.float32
        ).to(dev)
        for cab, pose in zip(
            self.cabinets, cabinet_poses(cfg, cfg.cabinet_x).values(), strict=True
        ):
            p = torch.tensor(pose.p, dtype=torch.float32, device=dev).repeat(b, 1)
            p[:, 0] += shift
            q = torch.tensor(pose.q, dtype=torch.float32, device=dev).repeat(b, 1)
            cab.articulation.set_pose(Pose.create_from_pq(p=p, q=q))
            cab.set_extension(torch.zeros(b, device=dev))
        lo, hi = cfg.hammer_xy_low, cfg.hammer_xy_high
        xy0 = sample_xy(rng, lo, hi, device=dev, what=self.graspable_names[0])
        xy1 = sample_xy(
            rng, lo, hi, [(xy0, cfg.hammer_separation)], device=dev, what=self.graspable_names[1]
        )
        yaws = torch.as_tensor(
            rng.uniform(-cfg.hammer_yaw_range, cfg.hammer_yaw_range, size=2), dtype=torch.float32
        ).to(dev)
        for k, (actor, xy) in enumerate(zip(self.graspables, (xy0, xy1), strict=True)):
            z = torch.full((b, 1), self.specs[k].rest_height, device=dev)
            actor.set_pose(Pose.create_from_pq(p=torch.cat([xy, z], 1), q=yaw_quat(yaws[:, k])))
