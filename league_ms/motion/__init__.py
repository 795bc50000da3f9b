"""Transition motion primitive: OMPL approach motions with pinocchio/coal collision checking.

Typical use (one env or a batch; the skill then continues in its own control mode)::

    prim = ApproachPrimitive(ApproachConfig(), workers=0)
    plans, reports = prim(env, "cubeA")          # 0.04 m above cubeA, gripper down, yaw aligned
    if not plans[0].ok: log(plans[0].status, plans[0].message)

Lower level: `snapshot_scene` -> `ApproachRequest` -> `plan_approach` / `PlanningPool` ->
`execute_approaches`.
"""

from league_ms.motion.collision import CollisionChecker, CollisionConfig
from league_ms.motion.ik import IKConfig, approach_pose, object_yaw, pose_error, solve_ik
from league_ms.motion.planner import PLANNERS, PlannerConfig, plan_joint_path, seed_ompl
from league_ms.motion.primitive import (
    ApproachConfig,
    ApproachPrimitive,
    ApproachRequest,
    PlanningPool,
    approach_requests,
    entity_pose,
    execute_approaches,
    plan_approach,
    plan_approaches,
)
from league_ms.motion.result import (
    ExecutionReport,
    MotionError,
    MotionResult,
    MotionStatus,
    MotionTimings,
)
from league_ms.motion.robot_model import PandaModel, load_panda_model
from league_ms.motion.scene_model import ObstacleShape, SceneSnapshot, ShapeKind, snapshot_scene
from league_ms.motion.trajectory import Trajectory, TrajectoryConfig, time_parameterize

__all__ = [
    "PLANNERS",
    "ApproachConfig",
    "ApproachPrimitive",
    "ApproachRequest",
    "CollisionChecker",
    "CollisionConfig",
    "ExecutionReport",
    "IKConfig",
    "MotionError",
    "MotionResult",
    "MotionStatus",
    "MotionTimings",
    "ObstacleShape",
    "PandaModel",
    "PlannerConfig",
    "PlanningPool",
    "SceneSnapshot",
    "ShapeKind",
    "Trajectory",
    "TrajectoryConfig",
    "approach_pose",
    "approach_requests",
    "entity_pose",
    "execute_approaches",
    "load_panda_model",
    "object_yaw",
    "plan_approach",
    "plan_approaches",
    "plan_joint_path",
    "pose_error",
    "seed_ompl",
    "snapshot_scene",
    "solve_ik",
    "time_parameterize",
]
