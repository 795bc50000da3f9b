"""Synchronise a perception estimate (and the robot's joints) into a simulator env.

Before each skill the real loop makes the simulator look like the world (paper Sec. IV-E):

1. refuse, with `MissingTaskObjectError`, when any configured object or drawer has no estimate
   (an occluded tag is the paper's failure mode; a guessed pose would send the arm into it).
   The one exception is not a guess: an object the simulator has inside a drawer that is inside
   its carcass (stowed, drawer closed) cannot be seen by any camera; it keeps its simulated
   pose and moves with the re-synced drawer (`SyncConfig.keep_enclosed`, `SyncReport.hidden`);
2. write the estimated poses (robot base frame, mapped through the env's T_world_base), drawer
   joint positions and the robot's arm and finger joints into the env's state dict, with zero
   velocities and rigid objects lifted by `drop_height` so a slightly low estimate does not
   start inside the table or the cube below;
3. restore that state (`LeagueTaskEnv.set_state_dict`), resync the arm controller's target to
   the new configuration and settle a few control steps holding the arm and the gripper
   command, so objects come to rest and the grasp detector sees fresh contacts;
4. re-parse the symbolic state and report, per object, how far settling moved it from its
   estimate. A large residual means the estimate was physically impossible (floating,
   interpenetrating); with `strict` the sync raises `SyncResidualError` instead of planning on it.

Non-perceived task objects stay as they are, except where a fix-up (`league_ms.real.fixups`)
keeps them consistent with the synced scene (StackAtTarget's parking spot must not land under a
perceived cube).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
import torch

from league_ms.envs.control import resync_controller_targets
from league_ms.perception.errors import MissingObjectError
from league_ms.perception.filtering import SceneEstimate
from league_ms.perception.geometry import (
    F64,
    make_transform,
    pose_distance,
    pose_from_pq,
    pq_from_pose,
)
from league_ms.real.bindings import BindingKind, ObjectBinding, SyncBindings
from league_ms.real.errors import MissingTaskObjectError, SyncError, SyncResidualError
from league_ms.real.fixups import Fixup, default_fixups
from league_ms.real.recording import gripper_action
from league_ms.real.robot import RobotState
from league_ms.real.trajectory import PANDA_JOINTS
from league_ms.symbolic.structs import GroundAtom

FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")


@dataclass(frozen=True)
class SyncConfig:
    """How estimates are written into the simulator and when the result is refused."""

    settle_steps: int = 8
    """Control steps (20 Hz) holding arm and gripper after the state is written."""
    drop_height: float = 0.002
    """Rigid objects are placed this much (m) above their estimate and settle down."""
    max_translation_residual: float = 0.01
    """Largest accepted distance (m) between an object's estimate and its settled pose."""
    max_rotation_residual_deg: float = 10.0
    """Largest accepted rotation (deg) between an object's estimate and its settled pose."""
    max_joint_residual: float = 0.01
    """Largest accepted drawer joint change (m) while settling."""
    strict: bool = True
    """Raise `SyncResidualError` when a residual exceeds its limit (else only report it)."""
    keep_enclosed: bool = True
    """An object perception cannot see may keep its simulated pose when that pose lies inside a
    synced drawer that is inside its carcass (stowed in a closed cabinet: no camera sees it
    there). It is carried along with the drawer; any other unseen object refuses the sync."""
    enclosure_margin: float = 0.01
    """Slack (m) of the inside-the-drawer and inside-the-carcass box tests."""

    def __post_init__(self) -> None:
        if self.settle_steps < 1:
            raise ValueError(
                f"SyncConfig.settle_steps must be >= 1 (contacts are stale until a step), got "
                f"{self.settle_steps}"
            )
        if self.drop_height < 0:
            raise ValueError(f"SyncConfig.drop_height must be >= 0, got {self.drop_height}")


@dataclass(frozen=True, eq=False)
class ObjectResidual:
    """An object's estimate against where the simulator settled it (world frame)."""

    name: str
    estimate: F64
    """4x4 world pose written (before the drop lift)."""
    settled: F64
    """4x4 world pose after settling."""
    translation: float
    """Metres between the two."""
    rotation_deg: float
    position_only: bool = False
    """The entity has no orientation in the sim (a task-state position): rotation is how far
    the estimate is from axis-aligned, for information."""


@dataclass(frozen=True)
class JointResidual:
    name: str
    estimate: float
    settled: float

    @property
    def residual(self) -> float:
        return abs(self.settled - self.estimate)


@dataclass(frozen=True, eq=False)
class SyncReport:
    """What a sync wrote, how the simulator settled it, and the re-parsed symbolic state."""

    objects: Mapping[str, ObjectResidual]
    drawers: Mapping[str, JointResidual]
    atoms: frozenset[GroundAtom]
    """Parsed symbolic state of the synced env after settling."""
    atom_row: torch.Tensor
    """bool [n_atoms] the same, as the env's atom row (columns: env.atom_index)."""
    robot_q: F64 | None
    """[7] arm joints written (None when the robot was left as it was)."""
    exceeded: tuple[str, ...]
    """Messages of residuals beyond the configured limits."""
    notes: tuple[str, ...] = ()
    """Fix-ups applied to non-perceived task state, unknown tags seen, ..."""
    settle_steps: int = 0
    hidden: Mapping[str, str] = field(default_factory=dict)
    """Unseen objects kept at their simulated pose inside a closed drawer: name -> drawer."""

    @property
    def max_translation(self) -> float:
        rigid = [r.translation for r in self.objects.values()]
        return max(rigid, default=0.0)

    def summary(self) -> list[str]:
        lines = [
            f"{r.name}: settled {1000 * r.translation:.1f} mm / {r.rotation_deg:.1f} deg from "
            f"its estimate" + (" (position only)" if r.position_only else "")
            for r in self.objects.values()
        ]
        lines += [
            f"{d.name}: joint {d.estimate:.4f} m -> {d.settled:.4f} m"
            for d in self.drawers.values()
        ]
        lines += [
            f"{name}: not seen, kept its simulated pose inside {drawer} (closed)"
            for name, drawer in self.hidden.items()
        ]
        return lines + [f"note: {n}" for n in self.notes]


def matrix_of(raw_pose: Any) -> F64:
    """4x4 of a [7] (p, wxyz) pose tensor/array."""
    v = raw_pose.detach().cpu().numpy() if hasattr(raw_pose, "detach") else np.asarray(raw_pose)
    v = np.asarray(v, dtype=np.float64).reshape(7)
    return pose_from_pq(v[:3], v[3:])


def world_from_base(env: Any, env_idx: int = 0) -> F64:
    """T_world_base: the robot root pose of env `env_idx` (perception works in the base frame)."""
    return matrix_of(env.unwrapped.agent.robot.pose.raw_pose[env_idx])


def _raw(T: F64) -> torch.Tensor:
    p, q = pq_from_pose(T)
    return torch.as_tensor(np.concatenate([p, q]), dtype=torch.float32)


def _entity_pose(env: Any, kind: BindingKind, entity: str, env_idx: int) -> F64:
    base = env.unwrapped
    if kind is BindingKind.ACTOR:
        return matrix_of(base.scene.actors[entity].pose.raw_pose[env_idx])
    if kind is BindingKind.ARTICULATION_ROOT:
        return matrix_of(base.scene.articulations[entity].pose.raw_pose[env_idx])
    p = base.get_state_dict()["task"][entity][env_idx].detach().cpu().numpy()
    return make_transform(np.eye(3), p)


def _joint_qpos(env: Any, entity: str, index: int, env_idx: int) -> float:
    return float(env.unwrapped.scene.articulations[entity].get_qpos()[env_idx, index])


def _write_robot(env: Any, state: dict, robot: RobotState, env_idx: int) -> None:
    art = env.unwrapped.agent.robot
    names = [j.name for j in art.get_active_joints()]
    dof = len(names)
    row = state["articulations"][art.name][env_idx]
    for j, name in enumerate(PANDA_JOINTS):
        row[13 + names.index(name)] = float(robot.q[j])
    finger = float(np.clip(robot.gripper_width / 2.0, 0.0, 0.04))
    for name in FINGER_JOINTS:
        row[13 + names.index(name)] = finger
    row[7:13] = 0.0
    row[13 + dof :] = 0.0


def _settle(env: Any, steps: int, gripper: float | None, env_idx: int) -> None:
    from league_ms.envs import control
    from league_ms.envs.skill_env import gripper_hold_action

    base = env.unwrapped
    if base.control_mode != control.FIVE_DOF_CONTROL_MODE:
        raise SyncError(
            f"sync settles the env with 5-DoF hold actions; env is in {base.control_mode!r} "
            f"(make it with control_mode={control.FIVE_DOF_CONTROL_MODE!r})"
        )
    for _ in range(steps):
        action = torch.zeros((base.num_envs, control.ACTION_DIM), device=base.device)
        action[:, 4] = gripper_hold_action(base)
        if gripper is not None:
            action[env_idx, 4] = gripper
        base.step(action)


def _local_aabb(component: Any) -> tuple[F64, F64] | None:
    """Axis-aligned box (in the body frame) around every box collision shape of a body."""
    corners = []
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    for shape in component.get_collision_shapes():
        half = getattr(shape, "half_size", None)
        if half is None:
            continue
        T = shape.local_pose.to_transformation_matrix()
        corners.append((signs * np.asarray(half)) @ T[:3, :3].T + T[:3, 3])
    if not corners:
        return None
    pts = np.concatenate(corners)
    return pts.min(0), pts.max(0)


def _inside(link: Any, p_world: F64, env_idx: int, margin: float) -> bool:
    box = _local_aabb(link._objs[env_idx])
    if box is None:
        return False
    T = matrix_of(link.pose.raw_pose[env_idx])
    p = T[:3, :3].T @ (p_world - T[:3, 3])
    return bool(np.all(p >= box[0] - margin) and np.all(p <= box[1] + margin))


def enclosing_drawer(
    env: Any, bindings: SyncBindings, actor: str, env_idx: int = 0, margin: float = 0.01
) -> tuple[Any, Any] | None:
    """(drawer binding, drawer link) whose drawer AND carcass boxes contain the actor's
    simulated position: the object is stowed in a closed drawer. None otherwise."""
    scene = env.unwrapped.scene
    p = matrix_of(scene.actors[actor].pose.raw_pose[env_idx])[:3, 3]
    for d in bindings.drawers:
        joint = scene.articulations[d.entity].get_active_joints()[d.joint_index]
        drawer, carcass = joint.child_link, joint.parent_link
        if _inside(drawer, p, env_idx, margin) and _inside(carcass, p, env_idx, margin):
            return d, drawer
    return None


class _Stowed(NamedTuple):
    """An unseen object kept inside a closed drawer, and where it sits in the drawer."""

    drawer: ObjectBinding
    link: Any
    """The drawer's link, whose re-synced pose carries the object along."""
    T_link_obj: F64


def sync(
    env: Any,
    estimate: SceneEstimate,
    bindings: SyncBindings,
    robot: RobotState | None = None,
    config: SyncConfig | None = None,
    fixups: Sequence[Fixup] | None = None,
    env_idx: int = 0,
) -> SyncReport:
    """Write `estimate` (and `robot`'s joints) into env `env_idx`, settle, re-parse; see module."""
    cfg = config or SyncConfig()
    base = env.unwrapped
    # 1. every task object estimated, or stowed out of sight in a closed drawer
    stowed = _stowed_objects(base, estimate, bindings, cfg, env_idx)
    _require_estimates(estimate, bindings, stowed)
    # 2. estimates, robot joints and fix-ups into a copy of the state
    state = copy.deepcopy(base.get_state_dict())
    written = _write_estimate(base, state, estimate, bindings, stowed, cfg.drop_height, env_idx)
    if robot is not None:
        _write_robot(base, state, robot, env_idx)
    notes = _fixup_notes(base, state, estimate, written, fixups, env_idx)
    # 3. restore it, stowed objects follow their drawers, settle holding arm and gripper
    base.set_state_dict(state)
    _carry_stowed(base, bindings, stowed, env_idx)
    resync_controller_targets(base.agent.controller)
    gripper = None if robot is None else gripper_action(base, robot.gripper_command)
    _settle(base, cfg.settle_steps, gripper, env_idx)
    # 4. residuals and the re-parsed symbolic state
    report = _settled_report(base, estimate, bindings, written, stowed, robot, notes, cfg, env_idx)
    if report.exceeded and cfg.strict:
        raise SyncResidualError("sync refused: " + "; ".join(report.exceeded), report)
    return report


def _stowed_objects(
    base: Any, estimate: SceneEstimate, bindings: SyncBindings, cfg: SyncConfig, env_idx: int
) -> dict[str, _Stowed]:
    """Step 1: the unseen objects the sim has stowed in a closed drawer that was seen."""
    stowed: dict[str, _Stowed] = {}
    if not cfg.keep_enclosed:
        return stowed
    for b in bindings.objects:
        if b.kind is not BindingKind.ACTOR or b.name not in estimate.missing:
            continue
        found = enclosing_drawer(base, bindings, b.entity, env_idx, cfg.enclosure_margin)
        if found is not None and found[0].name in estimate.drawers:
            T_link = matrix_of(found[1].pose.raw_pose[env_idx])
            T_obj = matrix_of(base.scene.actors[b.entity].pose.raw_pose[env_idx])
            stowed[b.name] = _Stowed(*found, np.linalg.inv(T_link) @ T_obj)
    return stowed


def _require_estimates(
    estimate: SceneEstimate, bindings: SyncBindings, stowed: Mapping[str, _Stowed]
) -> None:
    """Step 1: refuse when anything else lacks an estimate (a guess would mislead the plan)."""
    try:
        estimate.require([n for n in bindings.names if n not in stowed])
    except MissingObjectError as e:
        raise MissingTaskObjectError(e.reasons) from e


def _write_estimate(
    base: Any,
    state: dict,
    estimate: SceneEstimate,
    bindings: SyncBindings,
    stowed: Mapping[str, _Stowed],
    drop_height: float,
    env_idx: int,
) -> dict[str, F64]:
    """Step 2: estimated object poses and drawer joints into `state`, at rest; returns the
    world poses written (before the drop lift)."""
    T_wb = world_from_base(base, env_idx)
    written: dict[str, F64] = {}
    for b in bindings.objects:
        if b.name in stowed:
            continue
        T = T_wb @ estimate.objects[b.name].T_base_obj
        written[b.name] = T
        if b.kind is BindingKind.TASK_POSITION:
            state["task"][b.entity][env_idx] = torch.as_tensor(T[:3, 3], dtype=torch.float32)
            continue
        table = state["actors"] if b.kind is BindingKind.ACTOR else state["articulations"]
        lifted = T.copy()
        if b.kind is BindingKind.ACTOR:
            lifted[2, 3] += drop_height
        table[b.entity][env_idx, :7] = _raw(lifted)
        table[b.entity][env_idx, 7:13] = 0.0
    for d in bindings.drawers:
        row = state["articulations"][d.entity][env_idx]
        dof = (row.shape[0] - 13) // 2
        row[13 + d.joint_index] = float(estimate.drawers[d.name].q)
        row[13 + dof + d.joint_index] = 0.0
    return written


def _fixup_notes(
    base: Any,
    state: dict,
    estimate: SceneEstimate,
    written: Mapping[str, F64],
    fixups: Sequence[Fixup] | None,
    env_idx: int,
) -> list[str]:
    """Step 2: apply the fix-ups to non-perceived task state; their notes and unknown tags."""
    notes: list[str] = []
    if estimate.unknown_tag_ids:
        notes.append(f"unconfigured tag ids seen (ignored): {sorted(estimate.unknown_tag_ids)}")
    for fix in default_fixups(base) if fixups is None else fixups:
        notes += fix(base, state, env_idx, written)
    return notes


def _carry_stowed(
    base: Any, bindings: SyncBindings, stowed: Mapping[str, _Stowed], env_idx: int
) -> None:
    """Step 3: move stowed objects along with their (re-synced) drawers."""
    if not stowed:
        return
    state = copy.deepcopy(base.get_state_dict())
    for b in bindings.objects:
        if b.name in stowed:
            s = stowed[b.name]
            T = matrix_of(s.link.pose.raw_pose[env_idx]) @ s.T_link_obj
            state["actors"][b.entity][env_idx, :7] = _raw(T)
            state["actors"][b.entity][env_idx, 7:13] = 0.0
    base.set_state_dict(state)


def _settled_report(
    base: Any,
    estimate: SceneEstimate,
    bindings: SyncBindings,
    written: Mapping[str, F64],
    stowed: Mapping[str, _Stowed],
    robot: RobotState | None,
    notes: Sequence[str],
    cfg: SyncConfig,
    env_idx: int,
) -> SyncReport:
    """Step 4: how far settling moved what was written, and the re-parsed symbolic state."""
    objects, exceeded = _object_residuals(base, bindings, written, cfg, env_idx)
    drawers, drawers_exceeded = _drawer_residuals(base, estimate, bindings, cfg, env_idx)
    row = base.current_atoms()[env_idx].detach().cpu().clone()
    return SyncReport(
        objects,
        drawers,
        base.atom_index.row_to_atoms(row),
        row,
        None if robot is None else robot.q.copy(),
        tuple(exceeded + drawers_exceeded),
        tuple(notes),
        cfg.settle_steps,
        {name: s.drawer.name for name, s in stowed.items()},
    )


def _object_residuals(
    base: Any, bindings: SyncBindings, written: Mapping[str, F64], cfg: SyncConfig, env_idx: int
) -> tuple[dict[str, ObjectResidual], list[str]]:
    """Each written object's settled pose against its estimate, and the residuals over limits."""
    objects: dict[str, ObjectResidual] = {}
    exceeded: list[str] = []
    for b in bindings.objects:
        if b.name not in written:  # stowed: it kept its simulated pose, there is no estimate
            continue
        settled = _entity_pose(base, b.kind, b.entity, env_idx)
        dt, dr = pose_distance(written[b.name], settled)
        pos_only = b.kind is BindingKind.TASK_POSITION
        objects[b.name] = ObjectResidual(b.name, written[b.name], settled, dt, dr, pos_only)
        if dt > cfg.max_translation_residual or (
            not pos_only and dr > cfg.max_rotation_residual_deg
        ):
            exceeded.append(
                f"{b.name} moved {1000 * dt:.1f} mm / {dr:.1f} deg while settling (limits "
                f"{1000 * cfg.max_translation_residual:.0f} mm / "
                f"{cfg.max_rotation_residual_deg:.0f} deg): its estimate is not a resting pose"
            )
    return objects, exceeded


def _drawer_residuals(
    base: Any, estimate: SceneEstimate, bindings: SyncBindings, cfg: SyncConfig, env_idx: int
) -> tuple[dict[str, JointResidual], list[str]]:
    """Each drawer's settled joint against its estimate, and the residuals over the limit."""
    drawers: dict[str, JointResidual] = {}
    exceeded: list[str] = []
    for d in bindings.drawers:
        r = JointResidual(
            d.name,
            float(estimate.drawers[d.name].q),
            _joint_qpos(base, d.entity, d.joint_index, env_idx),
        )
        drawers[d.name] = r
        if r.residual > cfg.max_joint_residual:
            exceeded.append(
                f"drawer {d.name} moved {1000 * r.residual:.1f} mm while settling (limit "
                f"{1000 * cfg.max_joint_residual:.0f} mm)"
            )
    return drawers, exceeded


__all__ = [
    "JointResidual",
    "ObjectResidual",
    "SyncConfig",
    "SyncReport",
    "resync_controller_targets",
    "sync",
    "world_from_base",
]
