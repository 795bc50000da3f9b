"""Transition motion primitive: OMPL approach motions with pinocchio/coal collision checking.

Typical use (one env or a batch; the skill then continues in its own control mode)::

    prim = ApproachPrimitive(ApproachConfig(), workers=0)
    plans, reports = prim(env, "cubeA")          # 0.04 m above cubeA, gripper down, yaw aligned
    if not plans[0].ok: log(plans[0].status, plans[0].message)

Lower level: `snapshot_scene` -> `ApproachRequest` -> `plan_approach` / `PlanningPool` ->
`execute_approaches`.

Names are imported lazily (PEP 562), so that planning worker processes, which unpickle functions
of `league_ms.motion.approach`, import neither torch nor SAPIEN through this package.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # static analysers see the eager imports
    from league_ms.motion.approach import ApproachConfig as ApproachConfig
    from league_ms.motion.approach import ApproachRequest as ApproachRequest
    from league_ms.motion.approach import PlanningPool as PlanningPool
    from league_ms.motion.approach import plan_approach as plan_approach
    from league_ms.motion.approach import plan_approaches as plan_approaches
    from league_ms.motion.collision import CollisionChecker as CollisionChecker
    from league_ms.motion.collision import CollisionConfig as CollisionConfig
    from league_ms.motion.ik import IKConfig as IKConfig
    from league_ms.motion.ik import approach_pose as approach_pose
    from league_ms.motion.ik import object_yaw as object_yaw
    from league_ms.motion.ik import pose_error as pose_error
    from league_ms.motion.ik import solve_ik as solve_ik
    from league_ms.motion.planner import PLANNERS as PLANNERS
    from league_ms.motion.planner import PlannerConfig as PlannerConfig
    from league_ms.motion.planner import plan_joint_path as plan_joint_path
    from league_ms.motion.planner import seed_ompl as seed_ompl
    from league_ms.motion.primitive import ApproachPrimitive as ApproachPrimitive
    from league_ms.motion.primitive import approach_requests as approach_requests
    from league_ms.motion.primitive import entity_pose as entity_pose
    from league_ms.motion.primitive import execute_approaches as execute_approaches
    from league_ms.motion.result import ExecutionReport as ExecutionReport
    from league_ms.motion.result import MotionError as MotionError
    from league_ms.motion.result import MotionResult as MotionResult
    from league_ms.motion.result import MotionStatus as MotionStatus
    from league_ms.motion.result import MotionTimings as MotionTimings
    from league_ms.motion.robot_model import PandaModel as PandaModel
    from league_ms.motion.robot_model import load_panda_model as load_panda_model
    from league_ms.motion.scene_model import ObstacleShape as ObstacleShape
    from league_ms.motion.scene_model import SceneSnapshot as SceneSnapshot
    from league_ms.motion.scene_model import ShapeKind as ShapeKind
    from league_ms.motion.scene_model import snapshot_scene as snapshot_scene
    from league_ms.motion.trajectory import Trajectory as Trajectory
    from league_ms.motion.trajectory import TrajectoryConfig as TrajectoryConfig
    from league_ms.motion.trajectory import time_parameterize as time_parameterize

_EXPORTS = {
    "approach": (
        "ApproachConfig",
        "ApproachRequest",
        "PlanningPool",
        "plan_approach",
        "plan_approaches",
    ),
    "collision": ("CollisionChecker", "CollisionConfig"),
    "ik": ("IKConfig", "approach_pose", "object_yaw", "pose_error", "solve_ik"),
    "planner": ("PLANNERS", "PlannerConfig", "plan_joint_path", "seed_ompl"),
    "primitive": ("ApproachPrimitive", "approach_requests", "entity_pose", "execute_approaches"),
    "result": ("ExecutionReport", "MotionError", "MotionResult", "MotionStatus", "MotionTimings"),
    "robot_model": ("PandaModel", "load_panda_model"),
    "scene_model": ("ObstacleShape", "SceneSnapshot", "ShapeKind", "snapshot_scene"),
    "trajectory": ("Trajectory", "TrajectoryConfig", "time_parameterize"),
}
_WHERE = {name: module for module, names in _EXPORTS.items() for name in names}
__all__ = sorted(_WHERE)


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module 'league_ms.motion' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"league_ms.motion.{_WHERE[name]}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
