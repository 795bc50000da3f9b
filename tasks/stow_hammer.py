"""StowHammer (paper Sec. IV-A, IV-D): stow two hammers into the drawers of two cabinets.

Objects (tasks/pddl/stow_hammer): `hammer0`, `hammer1` (type hammer, a graspable: a handle box
with a head box at its +x end, grasped by the handle) and `cabinet0`, `cabinet1` (one drawer
each). Operators Pick, Place, Pull, Push; the predicates, features and rewards are the drawer-task
contract of league_ms.envs.articulated.ArticulatedTaskEnv (docs/skill_contract.md).

The tight workspace: the cabinets stand at right angles, cabinet0 opening toward the robot (-x)
and cabinet1, in front of it and to the left, opening toward -y, so that each drawer slides out
across the other's path. An Open drawer (extension >= open_extension) stops the other one after
about 8 cm, short of Open, and it does so by pushing sideways on the open drawer, which its joint
holds (drawers facing each other head-on would just push each other shut). Symbolically Pull
needs AllClosed. The plan therefore stows one hammer and closes its drawer before opening the
other.

Goals (paper Table I): `train` hammer0 -> cabinet0, hammer1 -> cabinet1, both closed;
`test_swapped` the mapping swapped; `test_hammer1_cabinet0_open` hammer1 -> cabinet0 with
cabinet1 left open.

Resets: both cabinets shift together by up to `cabinet_jitter` in x and y (their relative
placement stays as built); the hammers lie on the table to the robot's right, clear of both
drawers' paths, at random positions and headings within `hammer_yaw_range` of +x (the head away
from the robot), at least `hammer_separation` apart.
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
    GraspableSpec,
)
from league_ms.envs.building import Color, add_box
from league_ms.envs.geometry import yaw_quat
from league_ms.envs.pieces import DrawerCabinet, build_drawer_cabinet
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

    cabinet0_xy: tuple[float, float] = (0.23, -0.1)
    """Centre of cabinet0 (world frame, m); it opens toward the robot (-x)."""
    cabinet1_xy: tuple[float, float] = (-0.05, 0.18)
    """Centre of cabinet1; it opens toward -y. With the default cabinet, 28 cm from cabinet0
    along both axes: each drawer, open, stops the other after 8.3 cm, and closed, clears it."""
    cabinet_jitter: float = 0.02
    """Both cabinets shift together by U(-jitter, jitter) in x and in y at every reset (m)."""
    hammer: HammerGeometry = field(default_factory=HammerGeometry)
    """Hammer geometry (both hammers)."""
    hammer_xy_low: tuple[float, float] = (-0.28, -0.36)
    """Lower corner of the hammers' xy sampling box (world frame, m)."""
    hammer_xy_high: tuple[float, float] = (-0.24, -0.1)
    """Upper corner of that box: clear of both drawers' paths, fully open. Narrow in x, so
    hammer_separation keeps the (side by side) hammers apart along y."""
    hammer_yaw_range: float = 0.25
    """Hammer headings are uniform in [-range, range] around +x (rad)."""
    hammer_separation: float = 0.1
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


def cabinet_poses(cfg: StowHammerConfig) -> dict[str, sapien.Pose]:
    """Root poses of cabinet0 (opening toward -x) and cabinet1 (opening toward -y), unshifted."""
    return {
        "cabinet0": sapien.Pose(p=[*cfg.cabinet0_xy, 0.0], q=_yaw_q(0.0)),
        "cabinet1": sapien.Pose(p=[*cfg.cabinet1_xy, 0.0], q=_yaw_q(math.pi / 2)),
    }


def build_xy(cfg: StowHammerConfig, k: int) -> list[float]:
    """Where graspable k is built (before the first reset places it): inside the reset box,
    clear of both cabinets. Overlapping build poses make the GPU solver push bodies apart at
    the first step, in every env at once."""
    lo, hi = cfg.hammer_xy_low, cfg.hammer_xy_high
    return [0.5 * (lo[0] + hi[0]), lo[1] + (0.25 + 0.5 * k) * (hi[1] - lo[1])]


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
                sapien.Pose(p=[*build_xy(cfg, k), cfg.hammer.spec.rest_height]),
            )
            specs[name] = cfg.hammer.spec
        return actors, specs

    def _load_task_scene(self, options: dict) -> None:
        cfg = self.config
        cabinets: dict[str, DrawerCabinet] = {}
        for name, pose in cabinet_poses(cfg).items():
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
            rng.uniform(-cfg.cabinet_jitter, cfg.cabinet_jitter, size=2), dtype=torch.float32
        ).to(dev)
        for cab, pose in zip(self.cabinets, cabinet_poses(cfg).values(), strict=True):
            p = torch.tensor(pose.p, dtype=torch.float32, device=dev).repeat(b, 1)
            p[:, :2] += shift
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
