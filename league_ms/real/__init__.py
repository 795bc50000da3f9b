"""The real-robot loop (paper Sec. IV-E): perceive, sync into the simulator, run the skill there,
execute its joint trajectory open-loop on the robot.

    perception (league_ms.perception) -> `sync` (poses, drawer joints, robot joints; settle;
    re-parse) -> plan -> `SimSkillRunner` (one ground operator in sim, trajectory recorded)
    -> `check_trajectory` (joint / velocity / workspace limits) -> `RobotInterface.execute`

Modules: `trajectory` (JointTrajectory, limits, JSON/CSV), `recording` (record a sim env's
joints), `robot` (RobotInterface, SimRobot, RecordingRobot, FrankaRobot), `bindings` (which sim
entity a perceived object is), `sync`, `sim_camera` (tagged renders of a sim env: `--source
sim`), `skill_run`, `annotate`, `loop` (RealLoop) and `cli` (`league-ms real`).

Names are imported lazily (PEP 562): loading a trajectory file or the CLI's config class does
not start SAPIEN or torch. The sync function is `league_ms.real.sync.sync` (the package does not
re-export it: the name is its module's).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from league_ms.real.bindings import BindingKind as BindingKind
    from league_ms.real.bindings import ObjectBinding as ObjectBinding
    from league_ms.real.bindings import SyncBindings as SyncBindings
    from league_ms.real.bindings import resolve_bindings as resolve_bindings
    from league_ms.real.cli import RealConfig as RealConfig
    from league_ms.real.cli import real_main as real_main
    from league_ms.real.errors import BindingError as BindingError
    from league_ms.real.errors import MissingDependencyError as MissingDependencyError
    from league_ms.real.errors import MissingTaskObjectError as MissingTaskObjectError
    from league_ms.real.errors import RealError as RealError
    from league_ms.real.errors import RobotError as RobotError
    from league_ms.real.errors import SyncError as SyncError
    from league_ms.real.errors import SyncResidualError as SyncResidualError
    from league_ms.real.errors import TrajectoryFormatError as TrajectoryFormatError
    from league_ms.real.errors import TrajectoryLimitError as TrajectoryLimitError
    from league_ms.real.loop import LoopStatus as LoopStatus
    from league_ms.real.loop import RealLoop as RealLoop
    from league_ms.real.loop import RealLoopConfig as RealLoopConfig
    from league_ms.real.loop import RealRunReport as RealRunReport
    from league_ms.real.loop import StepRecord as StepRecord
    from league_ms.real.loop import run_real_loop as run_real_loop
    from league_ms.real.recording import record_trajectory as record_trajectory
    from league_ms.real.robot import ExecutionReport as ExecutionReport
    from league_ms.real.robot import FrankaConfig as FrankaConfig
    from league_ms.real.robot import FrankaRobot as FrankaRobot
    from league_ms.real.robot import RecordingRobot as RecordingRobot
    from league_ms.real.robot import RobotInterface as RobotInterface
    from league_ms.real.robot import RobotState as RobotState
    from league_ms.real.robot import SimRobot as SimRobot
    from league_ms.real.robot import SimRobotConfig as SimRobotConfig
    from league_ms.real.sim_camera import SimTagSource as SimTagSource
    from league_ms.real.skill_run import SimSkillRunner as SimSkillRunner
    from league_ms.real.skill_run import SkillRun as SkillRun
    from league_ms.real.sync import SyncConfig as SyncConfig
    from league_ms.real.sync import SyncReport as SyncReport
    from league_ms.real.trajectory import JointTrajectory as JointTrajectory
    from league_ms.real.trajectory import LimitKind as LimitKind
    from league_ms.real.trajectory import LimitViolation as LimitViolation
    from league_ms.real.trajectory import TrajectoryLimits as TrajectoryLimits
    from league_ms.real.trajectory import check_trajectory as check_trajectory
    from league_ms.real.trajectory import require_within_limits as require_within_limits

_EXPORTS = {
    "bindings": ("BindingKind", "ObjectBinding", "SyncBindings", "resolve_bindings"),
    "cli": ("RealConfig", "real_main"),
    "errors": (
        "BindingError",
        "MissingDependencyError",
        "MissingTaskObjectError",
        "RealError",
        "RobotError",
        "SyncError",
        "SyncResidualError",
        "TrajectoryFormatError",
        "TrajectoryLimitError",
    ),
    "loop": (
        "LoopStatus",
        "RealLoop",
        "RealLoopConfig",
        "RealRunReport",
        "StepRecord",
        "run_real_loop",
    ),
    "recording": ("record_trajectory",),
    "robot": (
        "ExecutionReport",
        "FrankaConfig",
        "FrankaRobot",
        "RecordingRobot",
        "RobotInterface",
        "RobotState",
        "SimRobot",
        "SimRobotConfig",
    ),
    "sim_camera": ("SimTagSource",),
    "skill_run": ("SimSkillRunner", "SkillRun"),
    "sync": ("SyncConfig", "SyncReport"),
    "trajectory": (
        "JointTrajectory",
        "LimitKind",
        "LimitViolation",
        "TrajectoryLimits",
        "check_trajectory",
        "require_within_limits",
    ),
}
_WHERE = {name: module for module, names in _EXPORTS.items() for name in names}
__all__ = sorted(_WHERE)


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module 'league_ms.real' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"league_ms.real.{_WHERE[name]}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
