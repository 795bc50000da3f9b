"""A pure-torch stand-in for a batched LEAGUE task env: many envs on a CPU, no PhysX.

`StandInStackEnv` is StackAtTarget's symbolic task (its PDDL, predicates, operators, goals)
over a few tensors instead of a simulator, implementing the surface the planner-facing loop
uses: `step` / `reset(seed=[...])` / `get_state_dict` / `set_state_dict`, `step_state()`,
the controller accessors (`arm_target`, `gripper_hold_action`), scripted skills and transition
primitives. So the plan runner, per-env primitive phases, SkillEnv auto-resets and the step
accounting are tested with N > 1 envs in the default test tier, where the ManiSkill CPU backend
runs one env.

The "physics": the TCP goes where the 5-DoF target goes (no lag, no arm); the gripper opens or
closes a quarter per step; a closing gripper within 1.5 cm of a cube's centre grasps it and
carries it rigidly; an opening gripper drops it straight down onto the highest support under it
(the other cube's top, else the table). Every env is independent and deterministic given its
seed, so an env run inside a batch must do exactly what it does alone.
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path
from typing import Any, ClassVar

import torch

from league_ms.envs import control
from league_ms.envs.geometry import nearest_symmetric_yaw, yaw_of, yaw_quat
from league_ms.envs.stacking import StackingClassifiers
from league_ms.envs.symbolic_env import (
    FeatureLayout,
    StepState,
    SymbolicTaskMixin,
    TaskEnvConfig,
    _select_rows,
    operator_reward,
)
from league_ms.envs.transitions import TransitionGoal, approach_goal, carry_goal, transition

CUBE_HALF = 0.02
GRASP_RADIUS = 0.015


def _pddl_dir() -> Path:
    return Path(str(resources.files("tasks") / "pddl" / "stack_at_target"))


class StandInStackEnv(StackingClassifiers, SymbolicTaskMixin):
    """StackAtTarget's symbols over pure-torch physics (see the module docstring)."""

    PDDL_DIR = _pddl_dir()
    FEATURE_LAYOUTS: ClassVar[dict[str, FeatureLayout]] = {
        "cube": FeatureLayout((("half_size", 1),)),
        "target": FeatureLayout((("half_size", 1),)),
        "table": FeatureLayout(),
    }
    CUBES = ("cube1", "cube2")

    def __init__(
        self, num_envs: int = 8, goal: str | None = None, device: str = "cpu", seed: int = 0
    ) -> None:
        self.num_envs = num_envs
        self.device = torch.device(device)
        self._init_symbolic(goal, TaskEnvConfig())
        self._setup_symbolic_tables()
        n, dev = num_envs, self.device
        self._cubes = torch.tensor([self.object_index[c] for c in self.CUBES], device=dev)
        self._target_id = self.object_index["target"]
        self._table_id = self.object_index["table"]
        self.elapsed_steps = torch.zeros(n, dtype=torch.long, device=dev)
        self._state: dict[str, torch.Tensor] = {}
        self.reset(seed=[seed + i for i in range(n)])

    # ------------------------------------------------------------------------------ env API
    @property
    def unwrapped(self) -> StandInStackEnv:
        return self

    @property
    def control_mode(self) -> str:
        return control.FIVE_DOF_CONTROL_MODE

    def close(self) -> None:
        pass

    def reset(self, seed: int | list[int] | None = None, options: dict | None = None):
        n, dev = self.num_envs, self.device
        seeds = [seed + i for i in range(n)] if isinstance(seed, int) else seed
        seeds = seeds if seeds is not None else list(range(n))
        if len(seeds) != n:
            raise ValueError(f"reset: {len(seeds)} seeds for {n} envs")
        cubes, target, spot = [], [], []
        for s in seeds:
            g = torch.Generator().manual_seed(int(s))
            pts: list[torch.Tensor] = []
            while len(pts) < 4:  # two cubes, the target, the parking spot, 9 cm apart
                p = torch.rand(2, generator=g) * torch.tensor([0.24, 0.4]) - torch.tensor(
                    [0.12, 0.2]
                )
                if all(float((p - q).norm()) >= 0.09 for q in pts):
                    pts.append(p)
            cubes.append(torch.stack(pts[:2]))
            target.append(pts[2])
            spot.append(pts[3])
        cube_xy = torch.stack(cubes).to(dev)
        self._state = {
            "tcp": torch.tensor([0.0, 0.0, 0.2], device=dev).repeat(n, 1),
            "yaw": torch.zeros(n, device=dev),
            "opening": torch.ones(n, device=dev),
            "command": torch.ones(n, device=dev),
            "cube_pos": torch.cat([cube_xy, torch.full((n, 2, 1), CUBE_HALF, device=dev)], -1),
            "cube_yaw": torch.zeros((n, 2), device=dev),
            "held": torch.full((n,), -1, dtype=torch.long, device=dev),
            "offset": torch.zeros((n, 3), device=dev),
            "target_xy": torch.stack(target).to(dev),
            "spot_xy": torch.stack(spot).to(dev),
        }
        self.elapsed_steps.zero_()
        self.plan_stage.zero_()
        self._plan_pending = torch.arange(n, device=dev)
        self._invalidate()
        self.evaluate()
        return None, {}

    def step(self, action: torch.Tensor):
        st, n = self._state, self.num_envs
        a = torch.as_tensor(action, dtype=torch.float32, device=self.device).reshape(n, 5)
        a = a.clamp(-1.0, 1.0)
        st["tcp"] = st["tcp"] + a[:, :3] * control.POS_SCALE
        st["tcp"][:, 2] = st["tcp"][:, 2].clamp(min=0.0)
        st["yaw"] = st["yaw"] + a[:, 3] * control.YAW_SCALE
        st["command"] = (a[:, 4] + 1.0) / 2.0
        st["opening"] = st["opening"] + (st["command"] - st["opening"]).clamp(-0.25, 0.25)
        held = st["held"]
        closing = st["command"] < 0.5
        ar = torch.arange(n, device=self.device)
        # release: an opening gripper drops its cube onto the highest support under it
        drop = (held >= 0) & ~closing
        if bool(drop.any()):
            k = held.clamp(min=0)
            other = st["cube_pos"][ar, 1 - k]
            over = (st["cube_pos"][ar, k, :2] - other[:, :2]).abs().max(-1).values < CUBE_HALF
            z = torch.where(
                over, other[:, 2] + 2 * CUBE_HALF, torch.full_like(other[:, 2], CUBE_HALF)
            )
            pos = st["cube_pos"].clone()
            pos[ar[drop], k[drop], 2] = z[drop]
            st["cube_pos"] = pos
            st["held"] = torch.where(drop, -1, held)
        # grasp: a closing, half-closed gripper at a cube's centre takes it
        d = torch.linalg.norm(st["cube_pos"] - st["tcp"][:, None], dim=-1)  # [N, 2]
        near, which = d.min(-1)
        take = (st["held"] < 0) & closing & (st["opening"] <= 0.55) & (near <= GRASP_RADIUS)
        if bool(take.any()):
            st["held"] = torch.where(take, which, st["held"])
            st["offset"] = torch.where(
                take[:, None], st["tcp"] - st["cube_pos"][ar, which], st["offset"]
            )
        carry = st["held"] >= 0
        if bool(carry.any()):
            k = st["held"].clamp(min=0)
            pos, yaw = st["cube_pos"].clone(), st["cube_yaw"].clone()
            pos[ar[carry], k[carry]] = (st["tcp"] - st["offset"])[carry]
            yaw[ar[carry], k[carry]] = st["yaw"][carry]
            st["cube_pos"], st["cube_yaw"] = pos, yaw
            st["opening"] = torch.where(carry, st["opening"].clamp(min=0.5), st["opening"])
        self.elapsed_steps += 1
        self._invalidate()
        info = self.evaluate()
        return (
            None,
            torch.zeros(n, device=self.device),
            info["success"],
            torch.zeros_like(info["success"]),
            info,
        )

    def get_info(self) -> dict:
        return self.evaluate()

    def get_state_dict(self, env_idx: torch.Tensor | None = None) -> dict:
        state = {
            "standin": {k: v.clone() for k, v in self._state.items()},
            "task": {
                "plan_ops": self.plan_ops.clone(),
                "plan_len": self.plan_len.clone(),
                "plan_stage": self.plan_stage.clone(),
                "grasped": self.step_state().grasped.clone(),
            },
        }
        if env_idx is not None:
            state = _select_rows(state, torch.as_tensor(env_idx, device=self.device))
        return state

    def set_state_dict(self, state: dict, env_idx: torch.Tensor | None = None) -> None:
        idx = torch.arange(self.num_envs) if env_idx is None else torch.as_tensor(env_idx)
        idx = idx.to(self.device)
        for k, v in state["standin"].items():
            t = self._state[k].clone()
            t[idx] = v.to(self.device)
            self._state[k] = t
        task = state["task"]
        self.plan_ops[idx] = task["plan_ops"].to(self.device)
        self.plan_len[idx] = task["plan_len"].to(self.device)
        self.plan_stage[idx] = task["plan_stage"].to(self.device)
        self._invalidate()

    # ------------------------------------------------------------------------------ robot
    def arm_target(self) -> tuple[torch.Tensor, torch.Tensor]:
        return self._state["tcp"].clone(), _down_quat(self._state["yaw"])

    def gripper_hold_action(self) -> torch.Tensor:
        return self._state["command"] * 2.0 - 1.0

    def step_state(self) -> StepState:
        if self._state_cache is not None and self._state_cache[0] == self._cache_version:
            return self._state_cache[1]
        st, n, dev = self._state, self.num_envs, self.device
        pose = torch.zeros((n, len(self.objects), 7), device=dev)
        pose[..., 3] = 1.0
        for k, c in enumerate(self._cubes.tolist()):
            pose[:, c, :3] = st["cube_pos"][:, k]
            pose[:, c, 3:] = yaw_quat(st["cube_yaw"][:, k])
        pose[:, self._target_id, :2] = st["target_xy"]
        pose[:, self._table_id, :2] = st["spot_xy"]
        tcp = torch.cat([st["tcp"], _down_quat(st["yaw"])], -1)
        grasped = torch.zeros((n, len(self.objects)), dtype=torch.bool, device=dev)
        for k, c in enumerate(self._cubes.tolist()):
            grasped[:, c] = st["held"] == k
        s = StepState(pose, tcp, st["opening"], st["command"], grasped, self._relations(pose))
        self._state_cache = (self._cache_version, s)
        return s

    def _relations(self, pose: torch.Tensor) -> dict[str, torch.Tensor]:
        h, ci = CUBE_HALF, self._cubes
        cubes = pose[:, ci, :3]
        rel = cubes[:, :, None] - pose[:, None, :, :3]  # [N, 2, n, 3]
        dxy = torch.linalg.norm(rel[..., :2], dim=-1)
        resting = (cubes[..., 2] - h).abs() < 0.005
        on_target = resting & (dxy[:, :, self._target_id] <= 0.015)
        on = torch.zeros((pose.shape[0], pose.shape[1], pose.shape[1]), dtype=torch.bool)
        on = on.to(pose.device)
        on_cube = (dxy <= 0.02) & ((rel[..., 2] - 2 * h).abs() < 0.01)
        for k, c in enumerate(ci.tolist()):
            for j, d in enumerate(ci.tolist()):
                if j != k:
                    on[:, c, d] = on_cube[:, k, d]
            on[:, c, self._target_id] = on_target[:, k]
            on[:, c, self._table_id] = resting[:, k] & ~on_target[:, k]
        covered = (rel[..., :2].abs() < 2 * h).all(-1) & (rel[..., 2] > h) & (rel[..., 2] < 3 * h)
        clear = ~covered.any(1)
        region = ((rel[:, :, self._target_id, :2].abs() < 0.03 + h).all(-1)) & (
            cubes[..., 2] < 3 * h
        )
        clear[:, self._target_id] = ~region.any(1)
        clear[:, self._table_id] = ~on[:, ci, self._table_id].all(1)
        return {"on": on, "clear": clear}

    def _feature_extras(self) -> dict[str, torch.Tensor]:
        half = torch.full((self.num_envs, 1), CUBE_HALF, device=self.device)
        return {"cube1": half, "cube2": half, "target": half * 1.5}

    def support_top(self, s: StepState, sup: torch.Tensor) -> torch.Tensor:
        p = s.take(s.pose, sup)[..., :3]
        is_cube = (sup[..., None] == self._cubes).any(-1)
        up = torch.where(is_cube, 2 * CUBE_HALF, CUBE_HALF)
        return p + torch.stack([torch.zeros_like(up), torch.zeros_like(up), up], -1)

    # ------------------------------------------------------------------------------ symbols
    # HandEmpty, Holding, On, Clear: StackingClassifiers (league_ms.envs.stacking)

    @operator_reward("Pick")
    def reward_pick(self, s: StepState, c: torch.Tensor, sup: torch.Tensor) -> torch.Tensor:
        """(reach + grasp + lift) / 3, each in [0, 1] (StackAtTarget's Pick, simplified)."""
        cube = s.take(s.pose, c)[:, 0, :3]
        reach = 1.0 - torch.tanh(10.0 * torch.linalg.norm(s.tcp[:, :3] - cube, dim=-1))
        grasp = s.take(s.grasped, c)[:, 0].float()
        lift = grasp * ((cube[:, 2] - CUBE_HALF) / 0.1).clamp(0.0, 1.0)
        return (reach + grasp + lift) / 3.0

    @operator_reward("Place")
    def reward_place(self, s: StepState, c: torch.Tensor, sup: torch.Tensor) -> torch.Tensor:
        """(carry + on + release) / 3, each in [0, 1] (StackAtTarget's Place, simplified)."""
        cube = s.take(s.pose, c)[:, 0, :3]
        d = torch.linalg.norm(cube - self.support_top(s, sup)[:, 0], dim=-1)
        on = s.extra["on"][s.env_arange, c, sup][:, 0].float()
        return ((1.0 - torch.tanh(10.0 * d)) + on + on * s.gripper_command) / 3.0

    @transition("Pick", target=0)
    def transition_pick(self, s: StepState, args: torch.Tensor, height: float) -> TransitionGoal:
        cube = s.take(s.pose, args[:, :1])[:, 0]
        yaw = nearest_symmetric_yaw(yaw_of(self.arm_target()[1]), yaw_of(cube[:, 3:]), math.pi / 2)
        return approach_goal(cube[:, :3], yaw, height, control.GRIPPER_OPEN)

    @transition("Place", target=1, held=0)
    def transition_place(self, s: StepState, args: torch.Tensor, height: float) -> TransitionGoal:
        cube = s.take(s.pose, args[:, :1])[:, 0]
        return carry_goal(s.tcp, cube, self.support_top(s, args[:, 1:2])[:, 0], height)

    def waypoint_controllers(self, config: Any = None) -> dict[str, Any]:
        from league_ms.envs.scripted import GRASP_PERIOD_CUBE, PlaceOnSupport, TopDownPick

        return {
            "Pick": TopDownPick(self, GRASP_PERIOD_CUBE, lift_height=0.12, config=config),
            "Place": PlaceOnSupport(self, config),
        }


def _down_quat(yaw: torch.Tensor) -> torch.Tensor:
    """wxyz of a gripper pointing down with heading `yaw` (x axis at yaw, z axis along -z)."""
    half = 0.5 * yaw
    # Rz(yaw) * Rx(pi): (cos, 0, 0, sin) * (0, 1, 0, 0)
    return torch.stack(
        (torch.zeros_like(half), torch.cos(half), torch.sin(half), torch.zeros_like(half)), -1
    )
