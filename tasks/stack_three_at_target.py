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

import torch
from mani_skill.utils.registration import register_env
from mani_skill.utils.structs import Pose

from league_ms.envs.geometry import yaw_quat
from league_ms.envs.sampling import sample_xy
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


@register_env("StackThreeAtTarget-v0", max_episode_steps=600)
class StackThreeAtTargetEnv(StackAtTargetEnv):
    """Three cubes, a target region and a table; see the module docstring."""

    PDDL_DIR = PDDL_DIR
    CONFIG_CLASS = StackThreeAtTargetConfig
    config: StackThreeAtTargetConfig
    CUBES = CUBES
    CUBE_COLORS = COLORS

    def _initialize_task(self, env_idx: torch.Tensor, options: dict) -> None:
        cfg = self.config
        b, dev, h = len(env_idx), self.device, cfg.cube_half_size
        rng = self._batched_episode_rng[env_idx]
        lo, hi = cfg.workspace_low, cfg.workspace_high
        sep, m = cfg.min_separation, cfg.num_candidates
        target = sample_xy(rng, lo, hi, num_candidates=m, device=dev, what="target")
        blocking = torch.as_tensor(rng.uniform() < cfg.blocking_fraction, device=dev)
        if "blocking" in options:  # force the case (tests, demos)
            blocking = torch.full((b,), bool(options["blocking"]), device=dev)
        blocker = torch.as_tensor(rng.randint(1, len(CUBES)), device=dev)  # cube2 or cube3
        if "blocker" in options:
            blocker = torch.full((b,), CUBES.index(options["blocker"]), device=dev)
        jitter = torch.as_tensor(rng.uniform(-0.004, 0.004, size=2), dtype=torch.float32).to(dev)
        avoid = [(target, sep)]
        xys = []
        for k, name in enumerate(CUBES):
            free = sample_xy(rng, lo, hi, avoid, num_candidates=m, device=dev, what=name)
            on_target = (blocking & (blocker == k))[:, None]
            xy = torch.where(on_target, target + jitter, free)
            avoid.append((xy, sep))
            xys.append(xy)
        spot = sample_xy(rng, lo, hi, avoid, num_candidates=m, device=dev, what="parking spot")
        yaws = torch.as_tensor(rng.uniform(0, torch.pi / 2, size=len(CUBES)), dtype=torch.float32)
        yaws = yaws.to(dev)
        for k, (cube, xy) in enumerate(zip(self.cubes, xys, strict=True)):
            p = torch.cat([xy, torch.full((b, 1), h, device=dev)], dim=1)
            cube.set_pose(Pose.create_from_pq(p=p, q=yaw_quat(yaws[:, k])))
        self.target_pos[env_idx] = torch.cat([target, torch.zeros((b, 1), device=dev)], 1)
        self.spot_pos[env_idx] = torch.cat([spot, torch.zeros((b, 1), device=dev)], 1)
        self._sync_marker(env_idx)

    def _object_poses_world(self) -> torch.Tensor:
        n = self.num_envs
        unit = torch.tensor([1.0, 0, 0, 0], device=self.device).expand(n, 4)
        poses: list[torch.Tensor | None] = [None] * len(self.objects)
        for col, cube in zip(self._cube_cols, self.cubes, strict=True):
            poses[col] = cube.pose.raw_pose
        poses[self._target_id] = torch.cat([self.target_pos, unit], -1)
        poses[self._table_id] = torch.cat([self.spot_pos, unit], -1)
        return torch.stack(poses, dim=1)

    def _feature_extras(self) -> dict[str, torch.Tensor]:
        n = self.num_envs
        h = torch.full((n, 1), self.config.cube_half_size, device=self.device)
        t = torch.full((n, 1), self.config.target_half_size, device=self.device)
        return {**{c: h for c in CUBES}, "target": t}
