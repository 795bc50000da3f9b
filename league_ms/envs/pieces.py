"""Procedural articulated pieces built from boxes: a cabinet with one drawer, a coffee machine
with a hinged lid, and the points on them that tasks and skills read.

Everything is SAPIEN boxes (no assets) with the same geometry in every parallel env; resets only
move the fixed roots and set joint positions. Frames:

- Cabinet (carcass) frame: origin at the centre of the carcass bottom, the drawer opens along
  -x, z up. The drawer link has the carcass orientation and sits at the carcass origin when the
  drawer is closed; its prismatic joint position is the *extension* e in [0, travel] (m).
- Handle frame (a cabinet object's pose x(c)): origin at the centre of the handle bar, x axis
  along the pull direction (out of the drawer front), y along the bar, z up. It moves with the
  drawer; the tray interior is at a fixed offset behind it (`interior_in_handle`).
- Holder frame (a coffee machine object's pose): origin at the centre of the holder cavity's
  mouth on the machine top, axes of the machine body. The lid hinges about the body's y axis at
  the back top edge; lid angle 0 is closed (flat over the holder), positive angles lift its front.

Render visuals are only added when the scene can render (see league_ms.envs.building).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import sapien
import torch
from mani_skill.envs.scene import ManiSkillScene
from mani_skill.utils.structs import Articulation, ArticulationJoint, Link

from league_ms.envs.building import Color, add_box
from league_ms.envs.geometry import compose, from_local, pose_tensor

_ROT_Z_180 = [0.0, 0.0, 0.0, 1.0]
_ROT_Z_90 = [math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)]


class GeometryError(ValueError):
    """Procedural geometry whose parts do not fit together (names the parts and sizes)."""


# --------------------------------------------------------------------------------------------
# Drawer cabinet


@dataclass(frozen=True)
class DrawerCabinetGeometry:
    """A box carcass open at its -x face with one sliding tray (the drawer) and a bar handle."""

    half_depth: float = 0.075
    """Carcass half extent along x (the drawer's sliding axis)."""
    half_width: float = 0.13
    """Carcass half extent along y."""
    height: float = 0.055
    """Carcass height (m above the table). Low on purpose: the Panda's palm is only 3.4 cm
    above its TCP and about 20 cm long, and it must pass over the carcass while the fingers
    hold the handle or an object on the tray floor."""
    plate: float = 0.006
    """Thickness of the carcass plates."""
    tray_depth: float = 0.12
    """Inner depth of the tray along the sliding axis."""
    tray_width: float = 0.2
    """Inner width of the tray along y."""
    tray_wall_height: float = 0.03
    """Height of the tray walls above its floor."""
    tray_wall: float = 0.006
    """Thickness of the tray's back and side walls."""
    tray_floor: float = 0.006
    """Thickness of the tray floor."""
    front_thickness: float = 0.008
    """Thickness of the drawer front (the tray's -x wall)."""
    floor_gap: float = 0.002
    """Gap between the carcass bottom plate and the tray floor."""
    handle_standoff: float = 0.05
    """Length of the handle posts: the gap between the drawer front and the bar. A Panda finger
    is 2.8 cm thick, so the one that goes behind the bar needs this much room."""
    handle_bar: float = 0.012
    """Side of the handle bar's square cross-section."""
    handle_length: float = 0.1
    """Length of the handle bar along y."""
    handle_height: float = 0.03
    """Height of the bar's centre above the table (on the drawer front)."""
    travel: float = 0.14
    """Joint range of the drawer: extension from 0 (closed) to `travel` (fully open)."""
    damping: float = 5.0
    """Joint damping (N s/m): a released drawer stops within millimetres."""

    def __post_init__(self) -> None:
        inner_back = self.half_depth - self.plate
        tray_back = -self.half_depth + self.front_thickness + self.tray_depth + self.tray_wall
        if tray_back > inner_back:
            raise GeometryError(
                f"tray (front {self.front_thickness} + depth {self.tray_depth} + wall "
                f"{self.tray_wall}) is deeper than the carcass cavity ({2 * self.half_depth} - "
                f"plate {self.plate})"
            )
        if self.tray_width / 2 + self.tray_wall > self.half_width - self.plate:
            raise GeometryError(
                f"tray width {self.tray_width} + walls does not fit the carcass half width "
                f"{self.half_width} - plate {self.plate}"
            )
        if self.tray_top > self.height - self.plate - 0.002:
            raise GeometryError(
                f"tray top {self.tray_top:.3f} m reaches the carcass top plate at "
                f"{self.height - self.plate:.3f} m"
            )
        b = self.handle_bar / 2
        if not self.floor_bottom + b <= self.handle_height <= self.tray_top - b:
            raise GeometryError(
                f"handle bar at {self.handle_height} m is off the drawer front "
                f"[{self.floor_bottom:.3f}, {self.tray_top:.3f}] m"
            )
        if not 0 < self.travel <= 2 * self.half_depth:
            raise GeometryError(f"travel {self.travel} must lie in (0, {2 * self.half_depth}]")

    @property
    def floor_bottom(self) -> float:
        return self.plate + self.floor_gap

    @property
    def floor_top(self) -> float:
        """Height of the tray floor's upper face (what stowed objects rest on)."""
        return self.floor_bottom + self.tray_floor

    @property
    def tray_top(self) -> float:
        return self.floor_top + self.tray_wall_height

    @property
    def handle_x(self) -> float:
        """x of the bar centre in the drawer link frame (in front of the -x face)."""
        return -self.half_depth - self.handle_standoff - self.handle_bar / 2

    @property
    def interior_x(self) -> float:
        """x of the tray interior's centre in the drawer link frame."""
        return -self.half_depth + self.front_thickness + self.tray_depth / 2

    @property
    def handle_in_link(self) -> sapien.Pose:
        """The handle frame in the drawer link frame."""
        return sapien.Pose(p=[self.handle_x, 0.0, self.handle_height], q=_ROT_Z_180)

    @property
    def interior_in_handle(self) -> tuple[float, float, float]:
        """Centre of the tray floor's upper face in the handle frame (behind the handle)."""
        return (self.handle_x - self.interior_x, 0.0, self.floor_top - self.handle_height)

    @property
    def handle_protrusion(self) -> float:
        """How far the handle sticks out of the drawer front."""
        return self.handle_standoff + self.handle_bar


@dataclass
class DrawerCabinet:
    """A built cabinet: the articulation, its drawer link and joint, and its geometry."""

    articulation: Articulation
    drawer: Link
    joint: ArticulationJoint
    geometry: DrawerCabinetGeometry
    _handle: torch.Tensor | None = field(default=None, repr=False)

    @property
    def extension(self) -> torch.Tensor:
        """[N] drawer extension (m): 0 closed, geometry.travel fully open."""
        return self.joint.qpos

    def handle_pose(self) -> torch.Tensor:
        """[N, 7] world poses of the handle frame."""
        raw = self.drawer.pose.raw_pose
        if self._handle is None or self._handle.device != raw.device:
            self._handle = pose_tensor(self.geometry.handle_in_link, raw.device)
        return compose(raw, self._handle)

    def set_extension(self, extension: torch.Tensor) -> None:
        """Set the drawer extension [b] of the envs being reset (zero velocity)."""
        qpos = extension.reshape(-1, 1).to(torch.float32)
        self.articulation.set_qpos(qpos)
        self.articulation.set_qvel(torch.zeros_like(qpos))


def _drawer_boxes(drawer: Any, g: DrawerCabinetGeometry, drawer_color: Color, render: bool) -> None:
    """The drawer link's tray (floor, back and side walls), front plate and handle."""
    dx, wy, t = g.half_depth, g.half_width, g.plate

    def box(link, half, centre, color):
        add_box(link, half, sapien.Pose(p=list(centre)), color=color, render=render)

    x_in = -dx + g.front_thickness  # inner face of the drawer front
    w2 = g.tray_width / 2
    fz = (g.floor_bottom + g.floor_top) / 2
    wall_z = g.floor_top + g.tray_wall_height / 2
    box(
        drawer,
        (g.tray_depth / 2 + g.tray_wall / 2, w2 + g.tray_wall, g.tray_floor / 2),
        (x_in + g.tray_depth / 2 + g.tray_wall / 2, 0, fz),
        drawer_color,
    )
    front_half_width = wy - t - 0.002
    front_half_height = (g.tray_top - g.floor_bottom) / 2
    box(
        drawer,
        (g.front_thickness / 2, front_half_width, front_half_height),
        (-dx + g.front_thickness / 2, 0, g.floor_bottom + front_half_height),
        drawer_color,
    )
    box(
        drawer,
        (g.tray_wall / 2, w2 + g.tray_wall, g.tray_wall_height / 2),
        (x_in + g.tray_depth + g.tray_wall / 2, 0, wall_z),
        drawer_color,
    )
    for sign in (1, -1):
        box(
            drawer,
            (g.tray_depth / 2, g.tray_wall / 2, g.tray_wall_height / 2),
            (x_in + g.tray_depth / 2, sign * (w2 + g.tray_wall / 2), wall_z),
            drawer_color,
        )
    handle_color = [0.15, 0.15, 0.15, 1.0]
    b = g.handle_bar
    box(drawer, (b / 2, g.handle_length / 2, b / 2), (g.handle_x, 0, g.handle_height), handle_color)
    for sign in (1, -1):
        box(
            drawer,
            (g.handle_standoff / 2, b / 2, b / 2),
            (-dx - g.handle_standoff / 2, sign * (g.handle_length / 2 - b / 2), g.handle_height),
            handle_color,
        )


def build_drawer_cabinet(
    scene: ManiSkillScene,
    name: str,
    geometry: DrawerCabinetGeometry,
    carcass_color: Color,
    drawer_color: Color,
    initial_pose: sapien.Pose,
) -> DrawerCabinet:
    """A fixed-root articulation: carcass (root) + drawer (prismatic along the carcass -x)."""
    g = geometry
    render = scene.can_render()
    ab = scene.create_articulation_builder()
    ab.initial_pose = initial_pose
    body = ab.create_link_builder()
    body.set_name(f"{name}_carcass")
    dx, wy, h, t = g.half_depth, g.half_width, g.height, g.plate

    def box(link, half, centre, color):
        add_box(link, half, sapien.Pose(p=list(centre)), color=color, render=render)

    box(body, (dx, wy, t / 2), (0, 0, t / 2), carcass_color)  # bottom
    box(body, (dx, wy, t / 2), (0, 0, h - t / 2), carcass_color)  # top
    side_half = (dx, t / 2, h / 2 - t)
    box(body, side_half, (0, wy - t / 2, h / 2), carcass_color)
    box(body, side_half, (0, -wy + t / 2, h / 2), carcass_color)
    box(body, (t / 2, wy - t, h / 2 - t), (dx - t / 2, 0, h / 2), carcass_color)  # back

    drawer = ab.create_link_builder(body)
    drawer.set_name(f"{name}_drawer")
    _drawer_boxes(drawer, g, drawer_color, render)
    drawer.set_joint_name(f"{name}_drawer_joint")
    drawer.set_joint_properties(
        "prismatic",
        limits=[[0.0, g.travel]],
        pose_in_parent=sapien.Pose(q=_ROT_Z_180),
        pose_in_child=sapien.Pose(q=_ROT_Z_180),
        friction=0.0,
        damping=g.damping,
    )
    art = ab.build(name=name, fix_root_link=True)
    return DrawerCabinet(
        art, art.links_map[f"{name}_drawer"], art.joints_map[f"{name}_drawer_joint"], g
    )


# --------------------------------------------------------------------------------------------
# Coffee machine with a hinged lid


@dataclass(frozen=True)
class CoffeeMachineGeometry:
    """A box body with a square pod holder (a blind cavity) in its top, and a hinged lid."""

    half_depth: float = 0.06
    """Body half extent along x (the robot-facing front is at -x)."""
    half_width: float = 0.06
    """Body half extent along y."""
    height: float = 0.1
    """Body height (its top face, m above the table)."""
    holder_half_size: float = 0.021
    """Half side of the square holder cavity."""
    holder_depth: float = 0.036
    """Depth of the holder cavity below the top face."""
    holder_x: float = -0.012
    """x of the cavity axis in the body frame (toward the front)."""
    lid_length: float = 0.1
    """Lid plate length from the hinge toward the front (closed)."""
    lid_width: float = 0.1
    """Lid plate width along y."""
    lid_thickness: float = 0.008
    """Lid plate thickness."""
    lid_max_angle: float = 1.95
    """Upper joint limit (rad): past vertical, so an open lid rests there under gravity."""
    damping: float = 0.02
    """Hinge damping (N m s/rad)."""

    def __post_init__(self) -> None:
        a = self.holder_half_size
        if self.holder_x - a <= -self.half_depth or self.holder_x + a >= self.half_depth:
            raise GeometryError(
                f"holder at x={self.holder_x} (half size {a}) cuts through the body's front or "
                f"back (half depth {self.half_depth})"
            )
        if a >= self.half_width:
            raise GeometryError(f"holder half size {a} is not inside half width {self.half_width}")
        if not 0 < self.holder_depth < self.height:
            raise GeometryError(f"holder depth {self.holder_depth} must lie in (0, {self.height})")
        if self.lid_length > 2 * self.half_depth:
            raise GeometryError(f"lid length {self.lid_length} overhangs the body front")

    @property
    def hinge(self) -> tuple[float, float, float]:
        """The hinge axis point (body frame): back top edge."""
        return (self.half_depth, 0.0, self.height)

    @property
    def holder_mouth(self) -> tuple[float, float, float]:
        return (self.holder_x, 0.0, self.height)

    def body_boxes(self) -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
        """(half size, centre) of the boxes whose union is the body minus the cavity."""
        dx, wy, h = self.half_depth, self.half_width, self.height
        a, d, cx = self.holder_half_size, self.holder_depth, self.holder_x
        base_h = h - d
        out = [((dx, wy, base_h / 2), (0.0, 0.0, base_h / 2))]
        zc = base_h + d / 2
        front = (cx - a) - (-dx)
        back = dx - (cx + a)
        out.append(((front / 2, wy, d / 2), (-dx + front / 2, 0.0, zc)))
        out.append(((back / 2, wy, d / 2), (dx - back / 2, 0.0, zc)))
        side = wy - a
        for sign in (1, -1):
            out.append(((a, side / 2, d / 2), (cx, sign * (a + side / 2), zc)))
        return out


@dataclass
class CoffeeMachine:
    """A built coffee machine: articulation, body (root) and lid links, lid joint, geometry."""

    articulation: Articulation
    body: Link
    lid: Link
    joint: ArticulationJoint
    geometry: CoffeeMachineGeometry
    _holder: torch.Tensor | None = field(default=None, repr=False)

    @property
    def lid_angle(self) -> torch.Tensor:
        """[N] lid angle (rad): 0 closed, positive opens."""
        return self.joint.qpos

    def holder_pose(self) -> torch.Tensor:
        """[N, 7] world poses of the holder frame (cavity mouth centre, body axes)."""
        raw = self.body.pose.raw_pose
        if self._holder is None or self._holder.device != raw.device:
            self._holder = pose_tensor(sapien.Pose(p=list(self.geometry.holder_mouth)), raw.device)
        return compose(raw, self._holder)

    def set_lid_angle(self, angle: torch.Tensor) -> None:
        """Set the lid angle [b] of the envs being reset (zero velocity)."""
        qpos = angle.reshape(-1, 1).to(torch.float32)
        self.articulation.set_qpos(qpos)
        self.articulation.set_qvel(torch.zeros_like(qpos))


def build_coffee_machine(
    scene: ManiSkillScene,
    name: str,
    geometry: CoffeeMachineGeometry,
    body_color: Color,
    lid_color: Color,
    initial_pose: sapien.Pose,
) -> CoffeeMachine:
    """A fixed-root articulation: body with the holder cavity (root) + lid (revolute about y)."""
    g = geometry
    render = scene.can_render()
    ab = scene.create_articulation_builder()
    ab.initial_pose = initial_pose
    body = ab.create_link_builder()
    body.set_name(f"{name}_body")
    for half, centre in g.body_boxes():
        add_box(body, half, sapien.Pose(p=list(centre)), color=body_color, render=render)
    lid = ab.create_link_builder(body)
    lid.set_name(f"{name}_lid")
    add_box(
        lid,
        (g.lid_length / 2, g.lid_width / 2, g.lid_thickness / 2),
        sapien.Pose(p=[-g.lid_length / 2, 0.0, g.lid_thickness / 2]),
        color=lid_color,
        render=render,
    )
    lid.set_joint_name(f"{name}_lid_joint")
    # revolute joints turn about the joint frame's x axis: rotate it onto the body's y axis
    lid.set_joint_properties(
        "revolute",
        limits=[[0.0, g.lid_max_angle]],
        pose_in_parent=sapien.Pose(p=list(g.hinge), q=_ROT_Z_90),
        pose_in_child=sapien.Pose(q=_ROT_Z_90),
        friction=0.0,
        damping=g.damping,
    )
    art = ab.build(name=name, fix_root_link=True)
    return CoffeeMachine(
        art,
        art.links_map[f"{name}_body"],
        art.links_map[f"{name}_lid"],
        art.joints_map[f"{name}_lid_joint"],
        g,
    )


def lid_edge(
    holder: torch.Tensor, angle: torch.Tensor, geometry: CoffeeMachineGeometry
) -> torch.Tensor:
    """[..., 3] centre of the lid's free edge (hinge + L (-cos a, 0, sin a) in body axes).

    `holder` [..., 7] is the holder frame (body axes), `angle` [...] the lid angle.
    """
    g = geometry
    hinge = torch.tensor(g.hinge, device=holder.device) - torch.tensor(
        g.holder_mouth, device=holder.device
    )
    a = angle[..., None]
    d = torch.cat([-torch.cos(a), torch.zeros_like(a), torch.sin(a)], dim=-1) * g.lid_length
    return from_local(holder, hinge + d)


def lid_point(
    holder: torch.Tensor,
    phi: torch.Tensor,
    r: float,
    eps: float,
    geometry: CoffeeMachineGeometry,
) -> torch.Tensor:
    """[N, 3] the point P(phi, r, eps) = hinge + r (-cos phi, 0, sin phi) + eps (sin phi, 0,
    cos phi) (body axes) of a lid at angle phi: r along the lid from the hinge, eps along the
    normal of its top face. `holder` [N, 7] is the holder frame."""
    g = geometry
    hinge = torch.tensor(g.hinge, device=holder.device) - torch.tensor(
        g.holder_mouth, device=holder.device
    )
    cos, sin, zero = torch.cos(phi), torch.sin(phi), torch.zeros_like(phi)
    d = torch.stack([-cos, zero, sin], -1) * r + torch.stack([sin, zero, cos], -1) * eps
    return from_local(holder, hinge + d)
