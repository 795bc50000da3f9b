"""Procedural scene pieces built from boxes: no asset downloads, no per-env geometry.

Every builder adds render visuals only when the scene can render (`scene.can_render()`): with
`render_backend="none"` there is no render system, and creating a `sapien.render.RenderMaterial`
would need a Vulkan device anyway. Geometry is identical in every parallel env, so each piece is
built once per reconfiguration and moved per episode with `set_pose`, which keeps resets cheap
(ManiSkill's PegInsertionSide rebuilds its scene on every reset: `league-ms bench sim`).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import sapien
from mani_skill.envs.scene import ManiSkillScene
from mani_skill.utils.building.actor_builder import ActorBuilder
from mani_skill.utils.structs import Actor

Color = Sequence[float]


def add_box(
    builder: ActorBuilder,
    half_size: Sequence[float],
    pose: sapien.Pose | None = None,
    color: Color | None = None,
    render: bool = True,
    collision: bool = True,
) -> None:
    """Add one box (collision and, if `render`, a coloured visual) to an actor builder."""
    pose = pose if pose is not None else sapien.Pose()
    if collision:
        builder.add_box_collision(pose=pose, half_size=list(half_size))
    if render:
        rgba = list(color) if color is not None else [0.6, 0.6, 0.6, 1.0]
        builder.add_box_visual(
            pose=pose,
            half_size=list(half_size),
            material=sapien.render.RenderMaterial(base_color=rgba),
        )


def build_box_actor(
    scene: ManiSkillScene,
    name: str,
    half_size: Sequence[float],
    color: Color,
    initial_pose: sapien.Pose,
    body_type: str = "dynamic",
) -> Actor:
    """A single box actor (cube, peg, ...); body_type is dynamic, kinematic or static."""
    builder = scene.create_actor_builder()
    add_box(builder, half_size, color=color, render=scene.can_render())
    builder.initial_pose = initial_pose
    return _build(builder, name, body_type)


def build_marker(
    scene: ManiSkillScene,
    name: str,
    half_size: Sequence[float],
    color: Color,
    initial_pose: sapien.Pose,
) -> Actor | None:
    """A visual-only kinematic marker (e.g. a target region); None when the scene cannot render.

    Markers carry no physics, so callers keep the marked pose as task state and only mirror it
    onto the marker for the cameras.
    """
    if not scene.can_render():
        return None
    builder = scene.create_actor_builder()
    add_box(builder, half_size, color=color, render=True, collision=False)
    builder.initial_pose = initial_pose
    return builder.build_kinematic(name=name)


@dataclass(frozen=True)
class SideHoleBlockGeometry:
    """A block with horizontal blind holes entering through its -x face (the face toward the robot).

    Block frame: origin at the centre of the block's bottom face, x along the hole axes. Holes are
    square, side by side along y at `hole_y`, centred at height `hole_z`.
    """

    half_extents: tuple[float, float, float] = (0.04, 0.11, 0.045)
    """Half depth (x), half width (y), half height (z) of the block."""
    hole_half_size: float = 0.019
    """Half side of each square hole (peg half width + clearance)."""
    hole_depth: float = 0.065
    """How deep each blind hole goes into the block from the -x face."""
    hole_y: tuple[float, ...] = (-0.055, 0.055)
    """Lateral centre of each hole in the block frame."""
    hole_z: float = 0.05
    """Height of the hole axes above the block's bottom face."""

    def __post_init__(self) -> None:
        hx, hy, hz = self.half_extents
        h = self.hole_half_size
        if not 0 < self.hole_depth < 2 * hx:
            raise ValueError(f"hole_depth {self.hole_depth} must lie in (0, {2 * hx})")
        if not h < self.hole_z < 2 * hz - h:
            raise ValueError(f"hole_z {self.hole_z} leaves no wall above/below the holes")
        ys = sorted(self.hole_y)
        if ys[0] - h <= -hy or ys[-1] + h >= hy:
            raise ValueError(f"holes at y={ys} (half size {h}) cut through the block's sides")
        if any(b - a <= 2 * h for a, b in itertools.pairwise(ys)):
            raise ValueError(f"holes at y={ys} (half size {h}) overlap")

    def boxes(self) -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
        """(half_size, centre) of the boxes whose union is the block minus the holes."""
        hx, hy, hz = self.half_extents
        h, z0 = self.hole_half_size, self.hole_z
        out = []
        lo, hi = z0 - h, z0 + h  # the band of heights the holes occupy
        out.append(((hx, hy, lo / 2), (0.0, 0.0, lo / 2)))  # below the holes
        top = 2 * hz - hi
        out.append(((hx, hy, top / 2), (0.0, 0.0, hi + top / 2)))  # above the holes
        front = self.hole_depth  # walls between holes, from the -x face to the hole bottoms
        edges = [-hy] + [e for y in sorted(self.hole_y) for e in (y - h, y + h)] + [hy]
        for a, b in zip(edges[0::2], edges[1::2], strict=True):
            out.append(((front / 2, (b - a) / 2, h), (-hx + front / 2, (a + b) / 2, z0)))
        back = 2 * hx - front  # the blind ends: one plate behind all holes
        out.append(((back / 2, hy, h), (hx - back / 2, 0.0, z0)))
        return out

    def hole_mouths(self) -> list[tuple[float, float, float]]:
        """Centre of each hole's opening on the -x face, in the block frame."""
        hx = self.half_extents[0]
        return [(-hx, y, self.hole_z) for y in self.hole_y]


def build_side_hole_block(
    scene: ManiSkillScene,
    name: str,
    geometry: SideHoleBlockGeometry,
    color: Color,
    initial_pose: sapien.Pose,
) -> Actor:
    """The fixed PegInHole block: kinematic (the robot cannot move it, resets can)."""
    builder = scene.create_actor_builder()
    render = scene.can_render()
    for half, centre in geometry.boxes():
        add_box(builder, half, sapien.Pose(p=list(centre)), color=color, render=render)
    builder.initial_pose = initial_pose
    return builder.build_kinematic(name=name)


def _build(builder: ActorBuilder, name: str, body_type: str) -> Actor:
    if body_type == "dynamic":
        return builder.build(name=name)
    if body_type == "kinematic":
        return builder.build_kinematic(name=name)
    if body_type == "static":
        return builder.build_static(name=name)
    raise ValueError(f"body_type must be dynamic, kinematic or static, got {body_type!r}")
