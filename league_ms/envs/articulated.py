"""Procedural articulated pieces built from boxes: a cabinet with one drawer, a coffee machine
with a hinged lid; and their joint features.

Everything is SAPIEN boxes (no assets) with the same geometry in every parallel env; resets only
move the fixed roots and set joint positions. Frames used by the tasks:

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
from typing import ClassVar

import sapien
import torch
from mani_skill.envs.scene import ManiSkillScene
from mani_skill.utils.structs import Actor, Articulation, ArticulationJoint, Link

from league_ms.envs import control
from league_ms.envs.base import (
    FeatureLayout,
    LeagueTaskEnv,
    StepState,
    TaskDefinitionError,
    TaskEnvConfig,
    classifier,
    operator_reward,
)
from league_ms.envs.building import Color, add_box
from league_ms.envs.geometry import (
    quat_apply,
    reduce_angle,
    wrap_angle,
    wrist_neutral_yaw,
    yaw_of,
)
from league_ms.envs.grasp import GraspDetector, PairwiseContactForces
from league_ms.envs.scripted import ScriptedSkillConfig, WaypointSkill
from league_ms.envs.transitions import TransitionGoal, approach_goal, carry_goal, transition

HANDLE_GRIP = 0.0
"""Gripper command at a handle: half open (3 cm between the fingers), because the bar stands
only 3 cm off the drawer front and another drawer's handle can be a few centimetres away."""

_ROT_Z_180 = [0.0, 0.0, 0.0, 1.0]
_ROT_Z_90 = [math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)]


def quat_multiply(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Hamilton product of wxyz quaternions [..., 4] (broadcasting)."""
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack(
        (
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ),
        dim=-1,
    )


def compose(frame: torch.Tensor, local: sapien.Pose | torch.Tensor) -> torch.Tensor:
    """[N, 7] poses `frame` [N, 7] (position + wxyz) followed by a constant `local` pose
    (a sapien.Pose, or a [7] tensor on frame's device, which saves a host copy per call).

    The same as ManiSkill's `Pose * Pose` at a fifth of its cost (it runs on every step)."""
    if isinstance(local, sapien.Pose):
        local = pose_tensor(local, frame.device)
    n = frame.shape[0]
    pos = frame[:, :3] + quat_apply(frame[:, 3:], local[:3].expand(n, 3))
    return torch.cat([pos, quat_multiply(frame[:, 3:], local[3:].expand(n, 4))], dim=-1)


def pose_tensor(pose: sapien.Pose, device: torch.device | str) -> torch.Tensor:
    """[7] position + wxyz of a sapien.Pose on `device`."""
    return torch.tensor([*pose.p, *pose.q], dtype=torch.float32, device=device)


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


# --------------------------------------------------------------------------------------------
# Joint-feature and frame helpers (batched, robot base frame)


def quat_conjugate(q: torch.Tensor) -> torch.Tensor:
    """Inverse rotation of unit wxyz quaternions [..., 4]."""
    return q * torch.tensor([1.0, -1.0, -1.0, -1.0], device=q.device, dtype=q.dtype)


def to_local(frame: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """Points [..., 3] expressed in frames [..., 7] (position + wxyz), broadcasting."""
    rel = points - frame[..., :3]
    q = quat_conjugate(frame[..., 3:]).expand(*rel.shape[:-1], 4)
    return quat_apply(q, rel)


def from_local(frame: torch.Tensor, offset: torch.Tensor) -> torch.Tensor:
    """Points given in frames [..., 7] (offset [..., 3] or [3]) back in the parent frame."""
    off = offset.expand(*frame.shape[:-1], 3)
    return frame[..., :3] + quat_apply(frame[..., 3:], off)


def body_z_axis(q: torch.Tensor) -> torch.Tensor:
    """The body z axis [..., 3] of orientations q [..., 4] (wxyz)."""
    w, x, y, z = q.unbind(-1)
    return torch.stack(
        (2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)), dim=-1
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


# --------------------------------------------------------------------------------------------
# The skill contract shared by the drawer tasks (docs/skill_contract.md)

GRASPABLE_TYPE = "graspable"
"""PDDL type of everything Pick takes (hammers, pods, items are its subtypes)."""
CABINET_TYPE = "cabinet"
"""PDDL type of everything Pull and Push take."""

GRASPABLE_LAYOUT = FeatureLayout((("half_size", 3),))
"""x(o) of a graspable: grasp-frame pose (7), half extents of the grasped part (3)."""
CABINET_LAYOUT = FeatureLayout((("extension", 1), ("travel", 1)))
"""x(c) of a cabinet: handle-frame pose (7), drawer extension (1, m), joint travel (1, m)."""


@dataclass(frozen=True)
class GraspableSpec:
    """Geometry of one graspable object that the contract's predicates and rewards need."""

    half_size: tuple[float, float, float]
    """Half extents of the grasped part (hammer handle, pod body) about the grasp frame."""
    rest_height: float
    """Height of the grasp frame above a surface the object lies upright on."""


@dataclass
class ArticulatedTaskConfig(TaskEnvConfig):
    """Thresholds and reward constants of the drawer-task contract (equal in every such task)."""

    cabinet: DrawerCabinetGeometry = field(default_factory=DrawerCabinetGeometry)
    """Geometry of every cabinet of the task."""
    open_extension: float = 0.12
    """Open(c): the drawer extension is at least this (m); most of the tray is then outside."""
    closed_extension: float = 0.01
    """Closed(c): the drawer extension is at most this (m)."""
    rest_tolerance: float = 0.01
    """Resting(o): the grasp frame is within this of its rest height over the support (m)."""
    upright_tolerance: float = math.radians(20)
    """Resting(o) also needs the object's z axis within this angle of vertical (rad)."""
    lift_height: float = 0.05
    """Clearance above the support (m) that completes the Pick reward's lift term."""
    reach_scale: float = 10.0
    """Distance scale of the reach terms 1 - tanh(scale * d) (1/m; robosuite's 10)."""
    contact_force: float = 0.5
    """Minimum finger contact force (N) that counts as touching a drawer."""
    pick_lift: float = 0.12
    """Height (m, base frame) the scripted Pick lifts to."""


class ArticulatedTaskEnv(LeagueTaskEnv):
    """Base of StowHammer, StowObject and MakeCoffee: graspables, drawer cabinets, the contract.

    The predicates HandEmpty, Holding, Resting, InCabinet, Open, Closed, AllClosed, DrawerOpen
    and the rewards of Pick, Place, Pull and Push are defined here once, so they mean the same in
    every subclass (docs/skill_contract.md). A subclass builds its pieces in `_load_task_scene`
    and hands them to `_register_pieces`; it adds its own objects through `_other_poses_world`,
    `_other_feature_extras` and `_other_relations`.
    """

    FEATURE_LAYOUTS: ClassVar[dict[str, FeatureLayout]] = {
        GRASPABLE_TYPE: GRASPABLE_LAYOUT,
        CABINET_TYPE: CABINET_LAYOUT,
    }
    CONFIG_CLASS = ArticulatedTaskConfig
    PICK_YAW_PERIOD: ClassVar[float] = math.pi
    """Grasp symmetry of the scripted Pick (pi: elongated objects grasped across their axis)."""
    config: ArticulatedTaskConfig

    # ----------------------------------------------------------------------------------------
    # Pieces

    def _register_pieces(
        self,
        graspables: dict[str, Actor],
        specs: dict[str, GraspableSpec],
        cabinets: dict[str, DrawerCabinet],
    ) -> None:
        """Bind the built actors and cabinets to the PDDL objects of the graspable/cabinet types."""
        want_g = {o.name for o in self.objects if o.is_instance(self.types[GRASPABLE_TYPE])}
        want_c = {o.name for o in self.objects if o.is_instance(self.types[CABINET_TYPE])}
        for what, got, want in (
            ("graspables", set(graspables), want_g),
            ("graspable specs", set(specs), want_g),
            ("cabinets", set(cabinets), want_c),
        ):
            if got != want:
                raise TaskDefinitionError(
                    f"{type(self).__name__}: {what} built for {sorted(got)} but the PDDL objects "
                    f"are {sorted(want)}"
                )
        dev = self.device
        self.graspable_names = sorted(want_g)
        self.cabinet_names = sorted(want_c)
        self.graspables = [graspables[n] for n in self.graspable_names]
        self.cabinets = [cabinets[n] for n in self.cabinet_names]
        self.specs = [specs[n] for n in self.graspable_names]
        self._g_cols = [self.object_index[n] for n in self.graspable_names]
        self._c_cols = [self.object_index[n] for n in self.cabinet_names]
        self._g_ids = torch.tensor(self._g_cols, device=dev)
        self._c_ids = torch.tensor(self._c_cols, device=dev)
        n_obj = len(self.objects)
        self._g_slot = torch.zeros(n_obj, dtype=torch.long, device=dev)
        self._g_slot[self._g_ids] = torch.arange(len(self._g_ids), device=dev)
        self._c_slot = torch.zeros(n_obj, dtype=torch.long, device=dev)
        self._c_slot[self._c_ids] = torch.arange(len(self._c_ids), device=dev)
        self._half = torch.tensor([s.half_size for s in self.specs], device=dev)  # [G, 3]
        self._rest = torch.tensor([s.rest_height for s in self.specs], device=dev)  # [G]
        g = self.config.cabinet
        self._interior = torch.tensor(g.interior_in_handle, device=dev)
        drawers = [c.drawer for c in self.cabinets]
        # one contact scan per step for grasps of objects and handles, one for handle touches
        self._grasp = GraspDetector(self.agent, [*self.graspables, *drawers])
        self._touch = PairwiseContactForces(
            self.scene,
            [(f, d) for f in (self.agent.finger1_link, self.agent.finger2_link) for d in drawers],
        )
        n_cab = len(self.cabinets)
        self._handle_known = torch.zeros((self.num_envs, 2, n_cab), dtype=torch.bool, device=dev)
        self._handle_flags = self._handle_known.clone()

    # ----------------------------------------------------------------------------------------
    # Hooks for subclasses with more objects

    def _other_poses_world(self) -> dict[str, torch.Tensor]:
        """Object name -> [N, 7] world pose for objects that are neither graspable nor cabinet."""
        return {}

    def _other_feature_extras(self) -> dict[str, torch.Tensor]:
        """Object name -> [N, d] extras for the other objects (their layout order)."""
        return {}

    def _other_relations(self, pose: torch.Tensor) -> dict[str, torch.Tensor]:
        """More StepState.extra entries (given base-frame poses)."""
        return {}

    # ----------------------------------------------------------------------------------------
    # Features

    def _object_poses_world(self) -> torch.Tensor:
        n = self.num_envs
        out = torch.zeros((n, len(self.objects), 7), device=self.device)
        for i, actor in zip(self._g_cols, self.graspables, strict=True):
            out[:, i] = actor.pose.raw_pose
        for i, cab in zip(self._c_cols, self.cabinets, strict=True):
            out[:, i] = cab.handle_pose()
        for name, p in self._other_poses_world().items():
            out[:, self.object_index[name]] = p
        return out

    def _object_grasped(self) -> torch.Tensor:
        """Graspable flags; the handle grasp and touch flags of the same contacts are kept for
        `_step_state_extra` (the base calls both, in this order, once per step)."""
        n_g, n_c = len(self.graspables), len(self.cabinets)
        flags = self._grasp()
        forces = torch.linalg.norm(self._touch.forces(), dim=-1)  # [N, 2 * C]
        touched = (forces >= self.config.contact_force).reshape(-1, 2, n_c).any(1)
        fresh = torch.stack([flags[:, n_g:], touched.expand(self.num_envs, n_c)], dim=1)
        # right after a reset or restore the contacts are stale: use the flags known then
        self._handle_flags = torch.where(
            self._grasp_stale[:, None, None], self._handle_known, fresh
        )
        out = torch.zeros((self.num_envs, len(self.objects)), dtype=torch.bool, device=self.device)
        out[:, self._g_ids] = flags[:, :n_g]
        return out

    def extensions(self) -> torch.Tensor:
        """[N, n_cabinets] drawer extensions (m), cabinets in name order."""
        return torch.stack([c.extension for c in self.cabinets], dim=1)

    def _feature_extras(self) -> dict[str, torch.Tensor]:
        n = self.num_envs
        out = {name: self._half[k].expand(n, 3) for k, name in enumerate(self.graspable_names)}
        ext = self.extensions()
        travel = torch.full((n, 1), self.config.cabinet.travel, device=self.device)
        for k, name in enumerate(self.cabinet_names):
            out[name] = torch.cat([ext[:, k : k + 1], travel], dim=-1)
        out.update(self._other_feature_extras())
        return out

    def _task_state(self) -> dict[str, torch.Tensor]:
        """Handle grasp/touch flags [N, 2, C]: contacts are stale right after a restore."""
        self.step_state()
        return {"handle_flags": self._handle_flags}

    def _set_task_state(self, state, env_idx: torch.Tensor) -> None:
        if "handle_flags" in state:
            self._handle_known[env_idx] = state["handle_flags"].to(self.device)

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict) -> None:
        super()._initialize_episode(env_idx, options)
        self._handle_known[env_idx] = False  # episodes start with the gripper off every handle

    def _step_state_extra(self, pose: torch.Tensor) -> dict[str, torch.Tensor]:
        """Contract relations once per step (all [N, ...], cabinets and graspables in name order).

        ext [N, C] extension; tray [N, C, 3] centre of the tray floor (top face); local
        [N, G, C, 3] each graspable's grasp point in each handle frame, relative to that centre;
        in_cab [N, G, C]; support [N, G] height of the surface under each graspable (the table
        top 0, or the floor of the tray it is over); clearance [N, G] grasp-frame height above
        its rest height on that surface; resting [N, G]; handle_grasped / handle_touched [N, C].
        """
        cfg, geo = self.config, self.config.cabinet
        g = pose[:, self._g_ids]  # [N, G, 7]
        h = pose[:, self._c_ids]  # [N, C, 7]
        tray = from_local(h, self._interior)  # [N, C, 3]
        tray_frame = torch.cat([tray, h[..., 3:]], dim=-1)
        local = to_local(tray_frame[:, None], g[:, :, None, :3])  # [N, G, C, 3]
        inside_xy = (local[..., 0].abs() <= geo.tray_depth / 2) & (
            local[..., 1].abs() <= geo.tray_width / 2
        )
        above_floor = local[..., 2] >= -0.005
        in_cab = inside_xy & above_floor & (local[..., 2] <= geo.tray_wall_height + 0.01)
        over_tray = inside_xy & above_floor
        tray_z = tray[..., 2][:, None].expand_as(local[..., 2])
        support = torch.where(over_tray, tray_z, torch.zeros_like(tray_z)).amax(-1)  # [N, G]
        support = torch.maximum(support, torch.zeros_like(support))
        clearance = g[..., 2] - self._rest - support
        upright = body_z_axis(g[..., 3:])[..., 2] >= math.cos(cfg.upright_tolerance)
        resting = (clearance.abs() < cfg.rest_tolerance) & upright
        extra = {
            "ext": self.extensions(),
            "tray": tray,
            "in_cab": in_cab,
            "support": support,
            "clearance": clearance,
            "resting": resting,
            "handle_grasped": self._handle_flags[:, 0],
            "handle_touched": self._handle_flags[:, 1],
        }
        extra.update(self._other_relations(pose))
        return extra

    # ----------------------------------------------------------------------------------------
    # Predicates (the contract vocabulary)

    def _gs(self, o: torch.Tensor) -> torch.Tensor:
        return self._g_slot[o]

    def _cs(self, c: torch.Tensor) -> torch.Tensor:
        return self._c_slot[c]

    @classifier("HandEmpty")
    def classify_hand_empty(self, s: StepState) -> torch.Tensor:
        """The Panda grasps no graspable object (a drawer handle does not count)."""
        return ~s.grasped.any(-1)

    @classifier("Holding")
    def classify_holding(self, s: StepState, o: torch.Tensor) -> torch.Tensor:
        """Both fingers push on o along their closing direction (league_ms.envs.grasp)."""
        return s.take(s.grasped, o)

    @classifier("Resting")
    def classify_resting(self, s: StepState, o: torch.Tensor) -> torch.Tensor:
        """o lies upright on the table top or a tray floor: grasp frame within rest_tolerance of
        its rest height over the surface under it, z axis within upright_tolerance of vertical."""
        return s.extra["resting"][s.env_arange, self._gs(o)]

    @classifier("InCabinet")
    def classify_in_cabinet(self, s: StepState, o: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        """o's grasp point is inside c's tray: within its inner footprint and below its walls
        (+1 cm), whether the drawer is open or closed."""
        return s.extra["in_cab"][s.env_arange, self._gs(o), self._cs(c)]

    @classifier("Open")
    def classify_open(self, s: StepState, c: torch.Tensor) -> torch.Tensor:
        """c's drawer extension >= open_extension."""
        return s.extra["ext"][s.env_arange, self._cs(c)] >= self.config.open_extension

    @classifier("Closed")
    def classify_closed(self, s: StepState, c: torch.Tensor) -> torch.Tensor:
        """c's drawer extension <= closed_extension."""
        return s.extra["ext"][s.env_arange, self._cs(c)] <= self.config.closed_extension

    @classifier("AllClosed")
    def classify_all_closed(self, s: StepState) -> torch.Tensor:
        """Every cabinet is Closed."""
        return (s.extra["ext"] <= self.config.closed_extension).all(-1)

    @classifier("DrawerOpen")
    def classify_drawer_open(self, s: StepState) -> torch.Tensor:
        """Some cabinet is Open (the STRIPS complement of AllClosed while one drawer is open)."""
        return (s.extra["ext"] >= self.config.open_extension).any(-1)

    # ----------------------------------------------------------------------------------------
    # Operator rewards (the contract: identical in every drawer task)

    def _reach(self, d: torch.Tensor) -> torch.Tensor:
        return 1.0 - torch.tanh(self.config.reach_scale * d)

    @operator_reward("Pick")
    def reward_pick(self, s: StepState, o: torch.Tensor) -> torch.Tensor:
        """Pick(o), robosuite-style stages, each in [0, 1], sum / 3:

        - reach = 1 - tanh(10 d), d = |TCP - o's grasp point| (m);
        - grasp = 1 if Holding(o);
        - lift = grasp * clip(clearance / lift_height, 0, 1), clearance = height of o's grasp
          frame above its rest height on the surface under it (table top or tray floor).
        1 exactly when the effects hold (Holding(o), not HandEmpty, not Resting(o)).
        """
        obj = s.take(s.pose, o)[:, 0, :3]
        reach = self._reach(torch.linalg.norm(s.tcp[:, :3] - obj, dim=-1))
        grasp = s.take(s.grasped, o)[:, 0].float()
        clearance = s.extra["clearance"][s.env_arange, self._gs(o)][:, 0]
        lift = grasp * (clearance / self.config.lift_height).clamp(0.0, 1.0)
        return (reach + grasp + lift) / 3.0

    @operator_reward("Place")
    def reward_place(self, s: StepState, o: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        """Place(o, c), stages each in [0, 1], sum / 3:

        - carry = (1 - tanh(10 d)) while Holding(o) or InCabinet(o, c), d = |o's grasp point -
          its rest point in c's tray| (m; the tray floor centre raised by o's rest height);
        - stowed = 1 if InCabinet(o, c) and Resting(o);
        - release = stowed * commanded gripper opening (0 closing .. 1 fully open;
          `StepState.gripper_command`).
        1 exactly when the effects hold (HandEmpty, InCabinet(o, c), Resting(o), not Holding(o)).
        """
        gs, cs = self._gs(o), self._cs(c)
        obj = s.take(s.pose, o)[:, 0, :3]
        goal = s.extra["tray"][s.env_arange, cs][:, 0].clone()
        goal[:, 2] = goal[:, 2] + self._rest[gs][:, 0]
        d = torch.linalg.norm(obj - goal, dim=-1)
        inside = s.extra["in_cab"][s.env_arange, gs, cs][:, 0]
        held = s.take(s.grasped, o)[:, 0]
        carry = (held | inside).float() * self._reach(d)
        stowed = (inside & s.extra["resting"][s.env_arange, gs][:, 0]).float()
        return (carry + stowed + stowed * s.gripper_command) / 3.0

    @operator_reward("Pull")
    def reward_pull(self, s: StepState, c: torch.Tensor) -> torch.Tensor:
        """Pull(c) (open the drawer), stages each in [0, 1], sum / 3:

        - reach = 1 - tanh(10 d), d = |TCP - handle bar centre| (m);
        - grasp = 1 while both fingers grasp c's drawer (handle);
        - opened = clip(extension / open_extension, 0, 1).
        1 exactly when the effects hold (Open(c), DrawerOpen, not Closed(c), not AllClosed).
        """
        cs = self._cs(c)
        handle = s.take(s.pose, c)[:, 0, :3]
        reach = self._reach(torch.linalg.norm(s.tcp[:, :3] - handle, dim=-1))
        grasp = s.extra["handle_grasped"][s.env_arange, cs][:, 0].float()
        ext = s.extra["ext"][s.env_arange, cs][:, 0]
        opened = (ext / self.config.open_extension).clamp(0.0, 1.0)
        return (reach + grasp + opened) / 3.0

    @operator_reward("Push")
    def reward_push(self, s: StepState, c: torch.Tensor) -> torch.Tensor:
        """Push(c) (close the drawer), stages each in [0, 1], sum / 3:

        - reach = 1 - tanh(10 d), d = |TCP - handle bar centre| (m);
        - touch = 1 while a finger pushes on c's drawer (>= contact_force);
        - closed = clip((open_extension - extension) / (open_extension - closed_extension), 0, 1).
        1 exactly when the effects hold (Closed(c), AllClosed, not Open(c), not DrawerOpen).
        """
        cfg, cs = self.config, self._cs(c)
        handle = s.take(s.pose, c)[:, 0, :3]
        reach = self._reach(torch.linalg.norm(s.tcp[:, :3] - handle, dim=-1))
        touch = s.extra["handle_touched"][s.env_arange, cs][:, 0].float()
        ext = s.extra["ext"][s.env_arange, cs][:, 0]
        span = cfg.open_extension - cfg.closed_extension
        closed = ((cfg.open_extension - ext) / span).clamp(0.0, 1.0)
        return (reach + touch + closed) / 3.0

    # ----------------------------------------------------------------------------------------
    # Transition primitives of the contract operators (paper Sec. III-B)

    @transition("Pick", target=0)
    def transition_pick(self, s: StepState, args: torch.Tensor, height: float) -> TransitionGoal:
        """TCP `height` above ?o's grasp point, open, at the grasp yaw (symmetry
        `PICK_YAW_PERIOD`) nearest the wrist's centre, as the scripted Pick grasps."""
        obj = s.take(s.pose, args[:, :1])[:, 0]
        yaw = wrist_neutral_yaw(yaw_of(obj[:, 3:]), self.PICK_YAW_PERIOD, obj[:, :3])
        return approach_goal(obj[:, :3], yaw, height, control.GRIPPER_OPEN)

    @transition("Place", target=1, held=0)
    def transition_place(self, s: StepState, args: torch.Tensor, height: float) -> TransitionGoal:
        """The held ?o carried, closed, to `height` above its rest point in ?c's open tray (the
        tray floor centre raised by o's rest height), its x axis turned onto the tray's long
        axis by the smaller of the two equivalent turns, wrist-neutral."""
        o, cab = args[:, :1], args[:, 1:2]
        obj = s.take(s.pose, o)[:, 0]
        handle = s.take(s.pose, cab)[:, 0]
        rest = s.extra["tray"][s.env_arange, self._cs(cab)][:, 0].clone()
        rest[:, 2] = rest[:, 2] + self._rest[self._gs(o)][:, 0]
        turn = reduce_angle(
            wrap_angle(yaw_of(handle[:, 3:]) + math.pi / 2 - yaw_of(obj[:, 3:])), math.pi
        )
        tcp_yaw = yaw_of(s.tcp[:, 3:])
        turn = wrap_angle(wrist_neutral_yaw(tcp_yaw + turn, math.pi, rest) - tcp_yaw)
        return carry_goal(s.tcp, obj, rest, height, turn=turn)

    def _handle_goal(self, s: StepState, args: torch.Tensor, height: float) -> TransitionGoal:
        handle = s.take(s.pose, args[:, :1])[:, 0]
        hp = handle[:, :3]
        yaw = wrist_neutral_yaw(yaw_of(handle[:, 3:]) + math.pi / 2, math.pi, hp)
        return approach_goal(hp, yaw, height, HANDLE_GRIP)

    @transition("Pull", target=0)
    def transition_pull(self, s: StepState, args: torch.Tensor, height: float) -> TransitionGoal:
        """TCP `height` above the centre of ?c's handle bar, fingers across the bar, half
        open (`HANDLE_GRIP`), as the scripted Pull grasps it."""
        return self._handle_goal(s, args, height)

    @transition("Push", target=0)
    def transition_push(self, s: StepState, args: torch.Tensor, height: float) -> TransitionGoal:
        """As Pull: `height` above ?c's handle bar (of the open drawer), fingers across it."""
        return self._handle_goal(s, args, height)

    # ----------------------------------------------------------------------------------------
    # Scripted skills

    def scripted_skills(
        self, config: ScriptedSkillConfig | None = None
    ) -> dict[str, WaypointSkill]:
        """Privileged waypoint skills for the contract operators in this task's domain."""
        from league_ms.envs import scripted_articulated as sa

        skills: dict[str, WaypointSkill] = {
            "Pick": sa.WristNeutralPick(
                self, self.PICK_YAW_PERIOD, lift_height=self.config.pick_lift, config=config
            ),
            "Place": sa.PlaceInDrawer(self, config),
            "Pull": sa.PullDrawer(self, config),
            "Push": sa.PushDrawer(self, config),
        }
        return {k: v for k, v in skills.items() if k in self.symbols.domain.operators}
