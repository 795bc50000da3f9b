"""Picklable snapshot of one env's collision scene, read from a live ManiSkill env.

`snapshot_scene` walks `env.unwrapped.scene.actors` and `.articulations` (skipping the robot), reads
every PhysX collision shape (box, sphere, capsule, cylinder, convex mesh, triangle mesh, plane) with
its pose *now*, and stores it in the robot base frame together with the robot's current joint
positions. Planning works on this snapshot only, so it can run in worker processes while the
simulator keeps stepping, and the planner never touches SAPIEN.

Shape frames follow coal's conventions (capsule/cylinder axis = local z; half-space = local
{x : n.x <= d}); PhysX uses the local x axis for both, which `_shape_record` rotates away.
"""

from __future__ import annotations

import enum
from collections.abc import Collection
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from league_ms.motion.result import MotionError
from league_ms.motion.robot_model import ARM_JOINTS, FINGER_JOINTS

_X_TO_Z = np.array(
    [[0.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [-1.0, 0.0, 0.0, 0.0], [0, 0, 0, 1.0]]
)
"""Rotation about y by +90 deg: maps coal's local z axis onto PhysX's local x axis."""


class ShapeKind(enum.Enum):
    """Collision primitive types that the snapshot can carry."""

    BOX = "box"
    SPHERE = "sphere"
    CAPSULE = "capsule"
    CYLINDER = "cylinder"
    CONVEX = "convex"
    MESH = "mesh"
    HALFSPACE = "halfspace"


@dataclass(frozen=True)
class ObstacleShape:
    """One collision shape of the scene in the robot base frame."""

    owner: str
    """Actor name, or `articulation/link` for articulation links; pairs are filtered per owner."""
    kind: ShapeKind
    """Primitive type."""
    pose: np.ndarray
    """[4, 4] shape frame in the robot base frame (coal axis conventions)."""
    size: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """box: half sizes [3]; sphere: [radius]; capsule/cylinder: [radius, half_length]."""
    vertices: np.ndarray | None = None
    """[n, 3] scaled vertices in the shape frame (convex / mesh)."""
    triangles: np.ndarray | None = None
    """[m, 3] vertex indices (convex / mesh)."""

    @property
    def bounding_radius(self) -> float:
        """Radius of a sphere about the shape origin that contains the shape (inf for halfspace)."""
        if self.kind is ShapeKind.BOX:
            return float(np.linalg.norm(self.size))
        if self.kind is ShapeKind.SPHERE:
            return float(self.size[0])
        if self.kind in (ShapeKind.CAPSULE, ShapeKind.CYLINDER):
            return float(np.hypot(self.size[0], self.size[1]) + self.size[0])
        if self.kind is ShapeKind.HALFSPACE:
            return float("inf")
        assert self.vertices is not None
        return float(np.linalg.norm(self.vertices, axis=1).max())


@dataclass(frozen=True)
class SceneSnapshot:
    """Everything a plan needs about one env: robot state and scene geometry, in the base frame."""

    env_idx: int
    """Index of the env in the batched ManiSkill env."""
    urdf_path: str
    """Robot URDF (ManiSkill's `agent.urdf_path`)."""
    base_pose: np.ndarray
    """[4, 4] robot base pose in the env frame; converts targets into the base frame."""
    arm_qpos: np.ndarray
    """[7] current arm joint positions (panda_joint1..7)."""
    finger_qpos: np.ndarray
    """[2] current finger joint positions (held fixed while planning)."""
    shapes: tuple[ObstacleShape, ...]
    """Collision shapes of everything except the robot."""
    held: str | None = None
    """Owner whose shapes move rigidly with the hand (a grasped object), or None."""

    def owners(self) -> list[str]:
        return sorted({s.owner for s in self.shapes})

    def without(self, owners: Collection[str]) -> SceneSnapshot:
        """The same snapshot with the given owners' shapes removed."""
        drop = set(owners)
        keep = tuple(s for s in self.shapes if s.owner not in drop)
        held = None if self.held in drop else self.held
        return SceneSnapshot(
            self.env_idx,
            self.urdf_path,
            self.base_pose,
            self.arm_qpos,
            self.finger_qpos,
            keep,
            held,
        )

    def world_to_base(self, pose_world: np.ndarray) -> np.ndarray:
        """Express a [4, 4] env-frame pose in the robot base frame."""
        return np.linalg.inv(self.base_pose) @ pose_world


def pose_to_matrix(raw: Any) -> np.ndarray:
    """[4, 4] from a 7-vector [x, y, z, qw, qx, qy, qz] (ManiSkill raw_pose) or a sapien.Pose."""
    if hasattr(raw, "to_transformation_matrix"):
        return np.asarray(raw.to_transformation_matrix(), dtype=float)
    v = np.asarray(raw, dtype=float).reshape(7)
    w, x, y, z = v[3:] / np.linalg.norm(v[3:])
    rot = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    m = np.eye(4)
    m[:3, :3] = rot
    m[:3, 3] = v[:3]
    return m


def _shape_record(owner: str, shape: Any, body_in_base: np.ndarray) -> ObstacleShape | None:
    """Convert one PhysX collision shape into an ObstacleShape (None for unsupported kinds)."""
    import sapien

    px = sapien.physx
    pose = body_in_base @ pose_to_matrix(shape.get_local_pose())
    if isinstance(shape, px.PhysxCollisionShapeBox):
        return ObstacleShape(owner, ShapeKind.BOX, pose, np.asarray(shape.half_size, dtype=float))
    if isinstance(shape, px.PhysxCollisionShapeSphere):
        return ObstacleShape(owner, ShapeKind.SPHERE, pose, np.array([shape.radius], dtype=float))
    if isinstance(shape, px.PhysxCollisionShapeCapsule | px.PhysxCollisionShapeCylinder):
        kind = (
            ShapeKind.CAPSULE
            if isinstance(shape, px.PhysxCollisionShapeCapsule)
            else ShapeKind.CYLINDER
        )
        size = np.array([shape.radius, shape.half_length], dtype=float)
        return ObstacleShape(owner, kind, pose @ _X_TO_Z, size)
    if isinstance(shape, px.PhysxCollisionShapeConvexMesh | px.PhysxCollisionShapeTriangleMesh):
        kind = (
            ShapeKind.CONVEX
            if isinstance(shape, px.PhysxCollisionShapeConvexMesh)
            else ShapeKind.MESH
        )
        verts = np.asarray(shape.get_vertices(), dtype=float) * np.asarray(shape.scale, dtype=float)
        tris = np.asarray(shape.get_triangles(), dtype=np.int64).reshape(-1, 3)
        return ObstacleShape(owner, kind, pose, vertices=verts, triangles=tris)
    if isinstance(shape, px.PhysxCollisionShapePlane):
        return ObstacleShape(owner, ShapeKind.HALFSPACE, pose)
    return None


def _component_shapes(owner: str, component: Any, body_in_base: np.ndarray) -> list[ObstacleShape]:
    out = []
    for shape in component.get_collision_shapes():
        record = _shape_record(owner, shape, body_in_base)
        if record is None:
            raise MotionError(
                f"collision shape {type(shape).__name__} of {owner!r} is not supported by the "
                "motion scene model"
            )
        out.append(record)
    return out


def _obj_index(struct: Any, env_idx: int) -> int | None:
    """Position of env `env_idx` in a ManiSkill struct's `_objs` (None if absent in that env)."""
    idxs = struct._scene_idxs.cpu().numpy()
    hits = np.flatnonzero(idxs == env_idx)
    return int(hits[0]) if len(hits) else None


def snapshot_scene(
    env: Any,
    env_idx: int = 0,
    held: str | None = None,
    ignore: Collection[str] = (),
) -> SceneSnapshot:
    """Read the collision scene of env `env_idx` from a live ManiSkill env with a Panda agent.

    `held` names an actor that is grasped and moves with the hand; `ignore` lists owners (actor
    names or `articulation/link`) to leave out, e.g. objects the approach is meant to touch.
    """
    import sapien

    base = env.unwrapped
    agent = getattr(base, "agent", None)
    robot = getattr(agent, "robot", None)
    if robot is None:
        raise MotionError(f"{type(base).__name__} has no single ManiSkill agent with a robot")
    joint_names = [j.name for j in robot.get_active_joints()]
    missing = [j for j in ARM_JOINTS + FINGER_JOINTS if j not in joint_names]
    if missing:
        raise MotionError(f"agent {robot.name!r} is not a Panda: joints {missing} are missing")
    qpos = robot.get_qpos()[env_idx].detach().cpu().numpy().astype(float)
    arm_q = np.array([qpos[joint_names.index(j)] for j in ARM_JOINTS])
    finger_q = np.array([qpos[joint_names.index(j)] for j in FINGER_JOINTS])
    base_pose = pose_to_matrix(robot.pose.raw_pose[env_idx].detach().cpu().numpy())
    to_base = np.linalg.inv(base_pose)
    skip = set(ignore)
    shapes: list[ObstacleShape] = []
    for name, actor in base.scene.actors.items():
        i = _obj_index(actor, env_idx)
        if name in skip or i is None:
            continue
        comp = actor._objs[i].find_component_by_type(sapien.physx.PhysxRigidBaseComponent)
        if comp is None:
            continue
        body = to_base @ pose_to_matrix(actor.pose.raw_pose[i].detach().cpu().numpy())
        shapes += _component_shapes(name, comp, body)
    for art_name, art in base.scene.articulations.items():
        if art_name == robot.name:
            continue
        for link in art.links:
            owner = f"{art_name}/{link.name}"
            i = _obj_index(link, env_idx)
            if owner in skip or art_name in skip or i is None:
                continue
            body = to_base @ pose_to_matrix(link.pose.raw_pose[i].detach().cpu().numpy())
            shapes += _component_shapes(owner, link._objs[i], body)
    if held is not None and held not in {s.owner for s in shapes}:
        raise MotionError(f"held object {held!r} has no collision shapes in env {env_idx}")
    return SceneSnapshot(
        env_idx=env_idx,
        urdf_path=str(agent.urdf_path),
        base_pose=base_pose,
        arm_qpos=arm_q,
        finger_qpos=finger_q,
        shapes=tuple(shapes),
        held=held,
    )
