"""Kinematic and collision model of ManiSkill's Panda, built with pinocchio + coal.

It loads the URDF that ManiSkill itself simulates (`agent.urdf_path`, shipped in the wheel) with its
collision meshes replaced by their precomputed convex hulls (`*.stl.convex.stl`, the shapes PhysX
collides with), which halves the cost of a collision check (~30 us instead of ~50 us per Panda
query) without changing which configurations collide. Self-collision pairs listed as disabled in
the SRDF (adjacent or never-touching links) are removed, as MoveIt does.

The model is expressed in the robot base frame (`panda_link0`); scene geometry is transformed into
that frame by `scene_model`. Nothing here touches SAPIEN, so worker processes can build it cheaply.
"""

from __future__ import annotations

import functools
import importlib.util
from dataclasses import dataclass
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

from league_ms.motion.result import MotionError

ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
"""The 7 planned joints, in ManiSkill's active-joint order."""
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
"""Finger joints: held fixed at their current opening while planning."""
TCP_FRAME = "panda_hand_tcp"
"""ManiSkill's `agent.tcp` link: between the fingertips, z pointing out of the hand."""
HAND_LINKS = ("panda_hand", "panda_leftfinger", "panda_rightfinger")
"""Links that may touch a held object (their pairs with it are not checked)."""


def default_panda_urdf() -> Path:
    """ManiSkill's `panda` robot URDF (the one `robot_uids="panda"` simulates).

    Located via the import system without importing mani_skill (seconds of start-up that a
    planning worker does not need).
    """
    spec = importlib.util.find_spec("mani_skill")
    if spec is None or spec.origin is None:
        raise MotionError("mani_skill is not installed: cannot locate the Panda URDF")
    return Path(spec.origin).parent / "assets" / "robots" / "panda" / "panda_v2.urdf"


@dataclass
class PandaModel:
    """Pinocchio model + convex collision geometry of the Panda, robot-only (no scene)."""

    urdf_path: Path
    """URDF the model was built from."""
    model: pin.Model
    """Kinematic tree with 9 joints (7 arm + 2 fingers), rooted at `panda_link0`."""
    geometry: pin.GeometryModel
    """Collision geometry with SRDF-filtered self-collision pairs."""
    arm_q_idx: np.ndarray
    """[7] indices of the arm joints in pinocchio's q vector."""
    finger_q_idx: np.ndarray
    """[2] indices of the finger joints in pinocchio's q vector."""
    tcp_frame_id: int
    """Pinocchio frame id of the TCP."""
    hand_joint_id: int
    """Pinocchio joint the hand and held objects move with (panda_joint7)."""
    lower: np.ndarray
    """[7] arm joint lower limits (rad)."""
    upper: np.ndarray
    """[7] arm joint upper limits (rad)."""

    def full_q(self, arm_q: np.ndarray, finger_q: np.ndarray) -> np.ndarray:
        """Pinocchio's q vector from 7 arm joints and the 2 finger joints."""
        q = np.zeros(self.model.nq)
        q[self.arm_q_idx] = arm_q
        q[self.finger_q_idx] = finger_q
        return q

    def tcp_pose(self, arm_q: np.ndarray, finger_q: np.ndarray | None = None) -> np.ndarray:
        """[4, 4] TCP pose in the robot base frame."""
        data = self.model.createData()
        q = self.full_q(arm_q, np.zeros(2) if finger_q is None else finger_q)
        pin.framesForwardKinematics(self.model, data, q)
        return data.oMf[self.tcp_frame_id].homogeneous.copy()


def _convexify(geometry: pin.GeometryModel) -> None:
    """Swap each mesh for its convex hull (the `.convex.stl` ManiSkill ships, else computed)."""
    loader = coal.MeshLoader()
    for obj in geometry.geometryObjects:
        if not isinstance(obj.geometry, coal.BVHModelBase):
            continue
        convex_file = Path(str(obj.meshPath) + ".convex.stl")
        bvh = loader.load(str(convex_file), obj.meshScale) if convex_file.exists() else obj.geometry
        bvh.buildConvexHull(True, "Qt")
        obj.geometry = bvh.convex


@functools.lru_cache(maxsize=4)
def load_panda_model(urdf_path: str | None = None) -> PandaModel:
    """Build (once per process and URDF) the Panda model from a ManiSkill Panda URDF + SRDF."""
    urdf = Path(urdf_path) if urdf_path else default_panda_urdf()
    srdf = urdf.with_suffix(".srdf")
    if not urdf.exists():
        raise MotionError(f"Panda URDF not found at {urdf}")
    model = pin.buildModelFromUrdf(str(urdf))
    geometry = pin.buildGeomFromUrdf(
        model, str(urdf), pin.GeometryType.COLLISION, package_dirs=[str(urdf.parent)]
    )
    _convexify(geometry)
    geometry.addAllCollisionPairs()
    if srdf.exists():
        pin.removeCollisionPairs(model, geometry, str(srdf))
    names = list(model.names)
    missing = [j for j in ARM_JOINTS + FINGER_JOINTS if j not in names]
    if missing:
        raise MotionError(f"{urdf} is not a Panda: joints {missing} are missing")
    arm_idx = np.array([model.joints[model.getJointId(j)].idx_q for j in ARM_JOINTS])
    finger_idx = np.array([model.joints[model.getJointId(j)].idx_q for j in FINGER_JOINTS])
    if not model.existFrame(TCP_FRAME):
        raise MotionError(f"{urdf} has no frame {TCP_FRAME!r}")
    return PandaModel(
        urdf_path=urdf,
        model=model,
        geometry=geometry,
        arm_q_idx=arm_idx,
        finger_q_idx=finger_idx,
        tcp_frame_id=model.getFrameId(TCP_FRAME),
        hand_joint_id=model.getJointId(ARM_JOINTS[-1]),
        lower=model.lowerPositionLimit[arm_idx].copy(),
        upper=model.upperPositionLimit[arm_idx].copy(),
    )
