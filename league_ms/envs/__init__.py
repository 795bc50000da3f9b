"""ManiSkill3 side of league_ms: the LEAGUE task base, 5-DoF control, procedural building and
privileged scripted skills. Task classes live in the top-level `tasks` package."""

from league_ms.envs.base import (
    FeatureLayout,
    LeagueTaskEnv,
    StepState,
    TaskDefinitionError,
    TaskEnvConfig,
    TaskPlanError,
    classifier,
    operator_reward,
)
from league_ms.envs.control import FIVE_DOF_CONTROL_MODE

__all__ = [
    "FIVE_DOF_CONTROL_MODE",
    "FeatureLayout",
    "LeagueTaskEnv",
    "StepState",
    "TaskDefinitionError",
    "TaskEnvConfig",
    "TaskPlanError",
    "classifier",
    "operator_reward",
]
