"""StackAtTarget (paper Sec. IV-A): stack two cubes on a tight target region in a given order.

Objects (tasks/pddl/stack_at_target): `cube1` (red) and `cube2` (blue) of type cube, `target` (a
square region marked on the table) and `table`; all four are `support`s, so one Place(?c, ?s)
serves the target, the table and a cube. Training goal: On(cube1, target), On(cube2, cube1).

Resets: the target and both cubes are placed at random, apart from each other; with probability
`blocking_fraction` (default 0.3 >= 25 %) cube2, the top cube, starts ON the target, so the plan
must first move it away (6 operators instead of 4). The table's pose is a free parking spot,
sampled per episode away from the target and the cubes: where Place(?, table) puts a cube.

Predicates (all heights relative to the table top, h = cube half size):
- On(c, s): c rests on s. s = cube: xy offset <= `stack_xy_tolerance` and z offset 2h +- 1 cm;
  s = target: c rests on the table (|z - h| < 5 mm) with its centre within
  `target_tolerance` of the target centre; s = table: c rests on the table and not On the target.
- Clear(s): s can take one more cube. cube: no other cube above its footprint within 3h;
  target: no cube below z = 3h overlaps the region; table: some cube is not On(., table).
  The table rule is the STRIPS reading of "the table has room": with one Place for every
  support, Place(c, table) deletes Clear(table) and Pick(c, table) adds it, which is exactly
  true when the table holds all cubes but one (the only state in which a plan parks a cube).
- Holding(c): the Panda grasps c (contact forces on both fingers); HandEmpty(): it grasps none.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import sapien
import torch
from mani_skill.utils.registration import register_env
from mani_skill.utils.structs import Pose

from league_ms.envs import control
from league_ms.envs.base import (
    FeatureLayout,
    LeagueTaskEnv,
    StepState,
    TaskEnvConfig,
    operator_reward,
)
from league_ms.envs.building import build_box_actor, build_marker
from league_ms.envs.geometry import nearest_symmetric_yaw, yaw_of, yaw_quat
from league_ms.envs.grasp import GraspDetector
from league_ms.envs.sampling import sample_xy
from league_ms.envs.scripted import (
    GRASP_PERIOD_CUBE,
    PlaceOnSupport,
    ScriptedSkillConfig,
    TopDownPick,
    WaypointController,
)
from league_ms.envs.stacking import StackingClassifiers
from league_ms.envs.transitions import TransitionGoal, approach_goal, carry_goal, transition

PDDL_DIR = Path(__file__).parent / "pddl" / "stack_at_target"


@dataclass
class StackAtTargetConfig(TaskEnvConfig):
    """Geometry, tolerances and reset distribution of StackAtTarget."""

    cube_half_size: float = 0.02
    """Half side of both cubes (m)."""
    target_half_size: float = 0.03
    """Half side of the square target marker (m); only 1 cm wider than a cube on each side."""
    target_tolerance: float = 0.015
    """On(c, target) needs the cube centre within this xy distance of the target centre (m)."""
    stack_xy_tolerance: float = 0.02
    """On(c1, c2) needs the xy offset of the cubes' centres below this (m)."""
    blocking_fraction: float = 0.3
    """Probability that cube2 (the top cube) starts on the target region."""
    workspace_low: tuple[float, float] = (-0.12, -0.2)
    """Lower xy corner (world frame) of the region where cubes, target and spot are sampled."""
    workspace_high: tuple[float, float] = (0.12, 0.2)
    """Upper xy corner of that region."""
    min_separation: float = 0.09
    """Minimum xy distance between sampled cubes, target and parking spot (m)."""
    place_height: float = 0.1
    """Lift height (m above the support) that completes the Pick reward's lift term."""
    num_candidates: int = 64
    """Candidates per sampled point (more cubes need more to keep min_separation)."""


@register_env("StackAtTarget-v0", max_episode_steps=400)
class StackAtTargetEnv(StackingClassifiers, LeagueTaskEnv):
    """Two cubes, a target region and a table; see the module docstring."""

    PDDL_DIR = PDDL_DIR
    CONFIG_CLASS = StackAtTargetConfig
    FEATURE_LAYOUTS: ClassVar[dict[str, FeatureLayout]] = {
        "cube": FeatureLayout((("half_size", 1),)),
        "target": FeatureLayout((("half_size", 1),)),
        "table": FeatureLayout(),
    }
    config: StackAtTargetConfig
    CUBES: ClassVar[tuple[str, ...]] = ("cube1", "cube2")
    """Cube objects (names in the PDDL problems), bottom of the training stack first."""
    CUBE_COLORS: ClassVar[tuple[tuple[float, ...], ...]] = ((1, 0, 0, 1), (0, 0.3, 1, 1))

    # ----------------------------------------------------------------------------------------
    # Scene

    def _load_task_scene(self, options: dict) -> None:
        h = self.config.cube_half_size
        n_cubes = len(self.CUBES)
        self.cubes = [  # in a row along y at load; resets place them
            build_box_actor(
                self.scene,
                name,
                [h] * 3,
                color,
                sapien.Pose(p=[0.0, -0.1 + 0.2 * k / (n_cubes - 1), h]),
                "dynamic",
            )
            for k, (name, color) in enumerate(zip(self.CUBES, self.CUBE_COLORS, strict=True))
        ]
        t = self.config.target_half_size
        self.target_marker = build_marker(
            self.scene,
            "target_marker",
            [t, t, 0.001],
            [0.1, 0.8, 0.1, 1],
            sapien.Pose(p=[0, 0, 0.001]),
        )
        self._grasp = GraspDetector(self.agent, self.cubes)
        n, dev = self.num_envs, self.device
        self.target_pos = torch.zeros((n, 3), device=dev)
        self.spot_pos = torch.zeros((n, 3), device=dev)
        self._cube_cols = [self.object_index[c] for c in self.CUBES]
        self._cube_ids = torch.tensor(self._cube_cols, device=dev)
        self._cube_range = torch.arange(n_cubes, device=dev)
        self._target_id = self.object_index["target"]
        self._table_id = self.object_index["table"]
        kinds = torch.zeros(len(self.objects), dtype=torch.long)  # 0 cube, 1 target, 2 table
        kinds[self._target_id], kinds[self._table_id] = 1, 2
        self._kind = kinds.to(dev)

    def _initialize_task(self, env_idx: torch.Tensor, options: dict) -> None:
        """Target, then each cube apart from the target and the cubes before it, then the
        parking spot apart from all; with probability `blocking_fraction` one non-bottom cube
        (the top one with two cubes, else drawn) is put on the target instead. Options
        `blocking` (bool) and `blocker` (a cube name) force that case (tests, demos)."""
        cfg = self.config
        b, dev, h = len(env_idx), self.device, cfg.cube_half_size
        rng = self._batched_episode_rng[env_idx]
        lo, hi, sep, m = (
            cfg.workspace_low,
            cfg.workspace_high,
            cfg.min_separation,
            cfg.num_candidates,
        )
        n_cubes = len(self.CUBES)
        target = sample_xy(rng, lo, hi, num_candidates=m, device=dev, what="target")
        blocking = torch.as_tensor(rng.uniform() < cfg.blocking_fraction, device=dev)
        if "blocking" in options:
            blocking = torch.full((b,), bool(options["blocking"]), device=dev)
        blocker = torch.full((b,), n_cubes - 1, device=dev)
        if n_cubes > 2:  # any cube but the bottom one of the training stack
            blocker = torch.as_tensor(rng.randint(1, n_cubes), device=dev)
        if "blocker" in options:
            blocker = torch.full((b,), self.CUBES.index(options["blocker"]), device=dev)
        avoid = [(target, sep)]
        free = []
        for name in self.CUBES:
            free.append(sample_xy(rng, lo, hi, avoid, num_candidates=m, device=dev, what=name))
            avoid.append((free[-1], sep))
        jitter = torch.as_tensor(
            rng.uniform(-0.004, 0.004, size=2), dtype=torch.float32, device=dev
        )
        xys = [
            torch.where((blocking & (blocker == k))[:, None], target + jitter, xy)
            for k, xy in enumerate(free)
        ]
        spot = sample_xy(
            rng,
            lo,
            hi,
            [(target, sep), *[(xy, sep) for xy in xys]],
            num_candidates=m,
            device=dev,
            what="parking spot",
        )
        yaws = torch.as_tensor(
            rng.uniform(0, torch.pi / 2, size=n_cubes), dtype=torch.float32, device=dev
        )
        for k, (cube, xy) in enumerate(zip(self.cubes, xys, strict=True)):
            p = torch.cat([xy, torch.full((b, 1), h, device=dev)], dim=1)
            cube.set_pose(Pose.create_from_pq(p=p, q=yaw_quat(yaws[:, k])))
        self.target_pos[env_idx] = torch.cat([target, torch.zeros((b, 1), device=dev)], 1)
        self.spot_pos[env_idx] = torch.cat([spot, torch.zeros((b, 1), device=dev)], 1)
        self._sync_marker(env_idx)

    def _sync_marker(self, env_idx: torch.Tensor) -> None:
        """Mirror target_pos onto the visual marker (called where the reset mask is env_idx)."""
        if self.target_marker is not None:
            p = self.target_pos[env_idx] + torch.tensor([0, 0, 0.001], device=self.device)
            self.target_marker.set_pose(Pose.create_from_pq(p=p))

    def _task_state(self) -> dict[str, torch.Tensor]:
        return {"target_pos": self.target_pos, "spot_pos": self.spot_pos}

    def _set_task_state(self, state, env_idx: torch.Tensor) -> None:
        self.target_pos[env_idx] = state["target_pos"].to(self.device)
        self.spot_pos[env_idx] = state["spot_pos"].to(self.device)
        self._sync_marker(env_idx)

    # ----------------------------------------------------------------------------------------
    # Features

    def _object_poses_world(self) -> torch.Tensor:
        n = self.num_envs
        unit = torch.tensor([1.0, 0, 0, 0], device=self.device).expand(n, 4)
        poses: list[torch.Tensor | None] = [None] * len(self.objects)
        for col, cube in zip(self._cube_cols, self.cubes, strict=True):
            poses[col] = cube.pose.raw_pose
        poses[self._target_id] = torch.cat([self.target_pos, unit], -1)
        poses[self._table_id] = torch.cat([self.spot_pos, unit], -1)
        return torch.stack(poses, dim=1)

    def _object_grasped(self) -> torch.Tensor:
        out = torch.zeros((self.num_envs, len(self.objects)), dtype=torch.bool, device=self.device)
        out[:, self._cube_ids] = self._grasp()
        return out

    def _feature_extras(self) -> dict[str, torch.Tensor]:
        n = self.num_envs
        h = torch.full((n, 1), self.config.cube_half_size, device=self.device)
        t = torch.full((n, 1), self.config.target_half_size, device=self.device)
        return {**dict.fromkeys(self.CUBES, h), "target": t}

    def _step_state_extra(self, pose: torch.Tensor) -> dict[str, torch.Tensor]:
        """All relations once per step: on [N, n, n] (On(i, j)), clear [N, n] (Clear(j))."""
        cfg, h = self.config, self.config.cube_half_size
        ci = self._cube_ids
        p = pose[..., :3]
        cubes = p[:, ci]  # [N, 2, 3]
        rel = cubes[:, :, None, :] - p[:, None, :, :]  # [N, 2, n, 3] cube minus support
        dxy = torch.linalg.norm(rel[..., :2], dim=-1)
        resting = (cubes[..., 2] - h).abs() < 0.005  # [N, 2]
        on_target = resting & (dxy[:, :, self._target_id] <= cfg.target_tolerance)
        on_table = resting & ~on_target
        on_cube = (dxy <= cfg.stack_xy_tolerance) & ((rel[..., 2] - 2 * h).abs() < 0.01)
        is_cube = self._kind == 0
        on_rows = on_cube & is_cube[None, None, :]
        on_rows[:, self._cube_range, ci] = False  # a cube is never on itself
        on_rows[:, :, self._target_id] = on_target
        on_rows[:, :, self._table_id] = on_table
        on = torch.zeros((p.shape[0], p.shape[1], p.shape[1]), dtype=torch.bool, device=p.device)
        on[:, ci] = on_rows
        # Clear: cubes (something within one footprint above them), target, table.
        over = (rel[..., :2].abs() < 2 * h).all(-1)  # footprints overlap [N, 2, n]
        above = (rel[..., 2] > h) & (rel[..., 2] < 3 * h)
        covered = (over & above).any(1)  # [N, n]: some cube sits above object j
        t_rel = rel[:, :, self._target_id]
        on_region = (t_rel[..., :2].abs() < cfg.target_half_size + h).all(-1) & (
            cubes[..., 2] < 3 * h
        )
        clear = ~covered
        clear[:, self._target_id] = ~on_region.any(1)
        clear[:, self._table_id] = ~on_table.all(1)
        return {"on": on, "clear": clear}

    # ----------------------------------------------------------------------------------------
    # Predicates

    # HandEmpty, Holding, On, Clear: StackingClassifiers (league_ms.envs.stacking)

    # ----------------------------------------------------------------------------------------
    # Scripted skills and operator rewards

    def waypoint_controllers(
        self, config: ScriptedSkillConfig | None = None
    ) -> dict[str, WaypointController]:
        """Privileged waypoint controllers per lifted operator (league_ms.envs.scripted)."""
        return {
            "Pick": TopDownPick(self, GRASP_PERIOD_CUBE, lift_height=0.12, config=config),
            "Place": PlaceOnSupport(self, config),
        }

    def support_top(self, s: StepState, sup: torch.Tensor) -> torch.Tensor:
        """[N, K, 3] where a cube's centre sits when it rests on support `sup` (base frame)."""
        h = self.config.cube_half_size
        p = s.take(s.pose, sup)[..., :3]
        is_cube = self._kind[sup] == 0
        return p + torch.stack(
            [
                torch.zeros_like(p[..., 0]),
                torch.zeros_like(p[..., 0]),
                torch.where(is_cube, 2 * h, h),
            ],
            -1,
        )

    # ----------------------------------------------------------------------------------------
    # Transition primitives (paper Sec. III-B)

    @transition("Pick", target=0)
    def transition_pick(self, s: StepState, args: torch.Tensor, height: float) -> TransitionGoal:
        """TCP `height` above cube ?c's centre, open, at the cube's grasp yaw nearest the
        controller's (a cube's top-down grasp repeats every quarter turn)."""
        cube = s.take(s.pose, args[:, :1])[:, 0]
        target_yaw = yaw_of(self.arm_target()[1])
        yaw = nearest_symmetric_yaw(target_yaw, yaw_of(cube[:, 3:]), GRASP_PERIOD_CUBE)
        return approach_goal(cube[:, :3], yaw, height, control.GRIPPER_OPEN)

    @transition("Place", target=1, held=0)
    def transition_place(self, s: StepState, args: torch.Tensor, height: float) -> TransitionGoal:
        """The held cube ?c carried, closed and unturned, to `height` above its resting point
        on ?s (`support_top`: the target's or the parking spot's centre, the lower cube's top)."""
        cube = s.take(s.pose, args[:, :1])[:, 0]
        rest = self.support_top(s, args[:, 1:2])[:, 0]
        return carry_goal(s.tcp, cube, rest, height)

    @operator_reward("Pick")
    def reward_pick(self, s: StepState, c: torch.Tensor, sup: torch.Tensor) -> torch.Tensor:
        """Pick(c, s), robosuite-style stages, each term in [0, 1], sum / 3:

        - reach = 1 - tanh(10 d), d = |TCP - cube centre| (m);
        - grasp = 1 if Holding(c) else 0;
        - lift = grasp * clip((z_c - z_rest) / place_height, 0, 1), z_rest = resting height of c
          on s, so a lift of `place_height` (0.1 m) completes it.
        The base class caps the sum at 0.99 and returns 1 exactly when the effects hold
        (Holding(c), Clear(s), not HandEmpty, not On(c, s)).
        """
        cube = s.take(s.pose, c)[:, 0, :3]
        d = torch.linalg.norm(s.tcp[:, :3] - cube, dim=-1)
        reach = 1.0 - torch.tanh(10.0 * d)
        grasp = s.take(s.grasped, c)[:, 0].float()
        rest = self.support_top(s, sup)[:, 0, 2]
        lift = grasp * ((cube[:, 2] - rest) / self.config.place_height).clamp(0.0, 1.0)
        return (reach + grasp + lift) / 3.0

    @operator_reward("Place")
    def reward_place(self, s: StepState, c: torch.Tensor, sup: torch.Tensor) -> torch.Tensor:
        """Place(c, s), stages each in [0, 1], sum / 3:

        - carry = (1 - tanh(10 d)) while Holding(c) or On(c, s), d = |cube - resting point on s|
          (m; the resting point is s's top centre: cube top, target centre or parking spot);
        - on = 1 if On(c, s);
        - release = on * commanded gripper opening (0 closing .. 1 fully open; the finger
          target, `StepState.gripper_command`, which keeps rising while the fingers stall on
          the cube).
        1 exactly when the effects hold (On(c, s), HandEmpty, not Holding(c), not Clear(s)).
        """
        cube = s.take(s.pose, c)[:, 0, :3]
        goal = self.support_top(s, sup)[:, 0]
        d = torch.linalg.norm(cube - goal, dim=-1)
        on = s.extra["on"][s.env_arange, c, sup][:, 0]
        held = s.take(s.grasped, c)[:, 0]
        carry = (held | on).float() * (1.0 - torch.tanh(10.0 * d))
        release = on.float() * s.gripper_command
        return (carry + on.float() + release) / 3.0
