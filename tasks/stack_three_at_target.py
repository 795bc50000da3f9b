"""StackThreeAtTarget (paper Sec. IV-E, real-robot variant): three cubes stacked at a target.

The StackAtTarget domain unchanged (tasks/pddl/stack_three_at_target/domain.pddl is its copy and
tests/tasks/test_real_variants.py checks the two agree), with a third cube: the same predicates,
classifiers, Pick/Place rewards, features and scripted skills (inherited from StackAtTargetEnv),
so skills trained in StackAtTarget generalise to a different number of objects, as in the paper.

Goals: `train` cube1 on the target, cube2 on cube1, cube3 on cube2; `test_reversed` the order
reversed. Resets: the target and the cubes at random, apart from each other; with probability
`blocking_fraction` a non-bottom cube of the training stack (cube2 or cube3) starts on the
target, so the plan must park it first (8 operators instead of 6). The table's pose is a free
parking spot, as in StackAtTarget.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mani_skill.utils.registration import register_env

from tasks.stack_at_target import StackAtTargetConfig, StackAtTargetEnv

PDDL_DIR = Path(__file__).parent / "pddl" / "stack_three_at_target"

CUBES = ("cube1", "cube2", "cube3")
COLORS = ((1, 0, 0, 1), (0, 0.3, 1, 1), (1, 0.85, 0, 1))


@dataclass
class StackThreeAtTargetConfig(StackAtTargetConfig):
    """StackAtTarget's settings with a workspace that fits three cubes, a target and a spot."""

    workspace_low: tuple[float, float] = (-0.15, -0.24)
    """Lower xy corner (world frame) of the region where cubes, target and spot are sampled."""
    workspace_high: tuple[float, float] = (0.15, 0.24)
    """Upper xy corner of that region."""
    min_separation: float = 0.12
    """Minimum xy distance between sampled cubes, target and spot (m). The Panda's palm reaches
    10 cm to either side of the fingers, 3.4 cm above them: picking a cube closer than this to
    a two-cube stack would hit the stack."""
    num_candidates: int = 256
    """Candidates per sampled point (five points must keep min_separation)."""
    blocking_fraction: float = 0.3
    """Probability that cube2 or cube3 (drawn) starts on the target region."""


@register_env("StackThreeAtTarget-v0", max_episode_steps=600)
class StackThreeAtTargetEnv(StackAtTargetEnv):
    """Three cubes, a target region and a table; see the module docstring."""

    PDDL_DIR = PDDL_DIR
    CONFIG_CLASS = StackThreeAtTargetConfig
    config: StackThreeAtTargetConfig
    CUBES = CUBES
    CUBE_COLORS = COLORS
