"""LEAGUE tasks as ManiSkill3 environments; importing this package registers them with gymnasium.

Each module holds one task class (a `league_ms.envs.LeagueTaskEnv` subclass) and reads its PDDL
domain and goals from `tasks/pddl/<task>/`.
"""

from tasks.make_coffee import MakeCoffeeEnv
from tasks.peg_in_hole import PegInHoleEnv
from tasks.stack_at_target import StackAtTargetEnv
from tasks.stow_hammer import StowHammerEnv

__all__ = ["MakeCoffeeEnv", "PegInHoleEnv", "StackAtTargetEnv", "StowHammerEnv"]
from tasks.stack_three_at_target import StackThreeAtTargetEnv
from tasks.stow_object import StowObjectEnv

__all__ += ["StackThreeAtTargetEnv", "StowObjectEnv"]
