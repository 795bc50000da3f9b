"""The OMPL transition primitive: a collision-free joint path to the task's goal, per env.

`MotionPrimitive` is a per-env phase (league_ms.envs.primitives): an env prepares (an approach
opens the gripper and, from below the safe height, rises; a carry lifts the object), its
snapshot is planned with OMPL (league_ms.motion: IK, collision-free joint path with the held
object in the collision model, time parameterisation, optionally in worker processes), then its
arm joints are driven along the path step by step while every env stays in the 5-DoF control
mode (so no control-mode switch touches the other envs); envs whose plan fails, ends off the
goal or drops the carried object continue with the scripted primitive (`fallback`), counted in
`stats`. Why the preparation: a Pull ends with the fingers round the handle and a learned one
1 cm over the table at the drawer, a start OMPL timed out in; a Pick ends with the object barely
off its support, from where a planned path can drag it through a tray wall.
"""

from __future__ import annotations

import concurrent.futures as cf
import math
from collections.abc import Collection
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from league_ms.constants import APPROACH_HEIGHT
from league_ms.envs import control
from league_ms.envs.primitives import (
    NUDGE_LEAD,
    NUDGE_STEPS,
    OPEN_STEPS,
    SETTLE_LAG,
    SETTLE_STEP,
    SETTLE_STEPS,
    PrimitiveStats,
    ScriptedPrimitive,
    _args,
    closing_nudge,
    release_grip,
    run_to_end,
    target_lag,
)
from league_ms.envs.transitions import SAFE_HEIGHT, TransitionGoal

LIFT = 0.05
"""A carry first lifts the held object this far straight up (m); an approach that starts below
SAFE_HEIGHT rises as far."""
LIFT_STEPS = 12
"""...within at most this many control steps."""


def _toward_tcp(env: Any) -> torch.Tensor:
    """[N, 3] position actions that move the controller's target onto the measured TCP. Why: a
    Pull or Push that ended pressing against the drawer leaves the target centimetres off the
    TCP, and holding (or lifting from) that target drags the drawer along."""
    target = env.arm_target()
    tcp = env.step_state().tcp[:, :3]
    if target is None:
        return torch.zeros_like(tcp)
    step = (tcp - target[0]) / control.POS_SCALE
    norm = torch.linalg.norm(step, dim=-1, keepdim=True).clamp(min=1e-9)
    return step * (SETTLE_STEP / control.POS_SCALE / norm).clamp(max=1.0)


def goal_matrices(env: Any, goal: TransitionGoal) -> np.ndarray:
    """[N, 4, 4] env-frame TCP poses of a goal (gripper down, yawed), for the motion planner."""
    from league_ms.motion.ik import _GRIPPER_DOWN
    from league_ms.motion.scene_model import pose_to_matrix

    base = env.agent.robot.pose.raw_pose.detach().cpu().numpy()
    pos = goal.tcp_pos.detach().cpu().numpy()
    yaw = goal.tcp_yaw.detach().cpu().numpy()
    out = np.zeros((len(pos), 4, 4))
    for i in range(len(pos)):
        c, s = math.cos(float(yaw[i])), math.sin(float(yaw[i]))
        local = np.eye(4)
        local[:3, :3] = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ _GRIPPER_DOWN
        local[:3, 3] = pos[i]
        out[i] = pose_to_matrix(base[min(i, len(base) - 1)]) @ local
    return out


# the stages of an env inside a MotionPrimitive
_IDLE, _PREP, _WAIT, _MOVE, _FALLBACK = range(5)


@dataclass
class _MotionRun:
    """Per-env phase state of a motion primitive in one env batch."""

    stage: np.ndarray
    op_ids: torch.Tensor
    prep_steps: np.ndarray
    lift_steps: np.ndarray
    lift: np.ndarray
    """The env lifts the TCP first (a carry always; an approach that starts below the safe
    height, e.g. at a drawer handle)."""
    z0: np.ndarray
    opening: np.ndarray
    """The approach opens the gripper first (it holds it more closed than the goal's)."""
    grip: np.ndarray
    """The gripper command while the approach opens and lifts (capped by the task's
    `release_grip` at a handle bar)..."""
    goal_grip: np.ndarray
    """...and while it moves: its goal's."""
    nudge_first: np.ndarray
    """The approach first pushes a just-closed drawer in (`closing_nudge`)."""
    settle_first: np.ndarray
    """The approach first snaps the controller's target onto the TCP (it lags by more than
    `SETTLE_LAG`)."""
    futures: dict[int, cf.Future]
    samples: dict[int, np.ndarray]
    target: dict[int, np.ndarray]
    cursor: np.ndarray
    settle: np.ndarray
    reached: torch.Tensor
    active: torch.Tensor


class MotionPrimitive:
    """The task's transition primitive for `operator`, planned with OMPL and executed as a joint
    path; envs the planner cannot serve run `fallback` (the scripted primitive) instead.

    `workers` > 0 plans in that many processes (league_ms.motion.PlanningPool); an env starts
    moving as soon as its own plan is ready and holds still until then.
    """

    def __init__(
        self,
        operator: str,
        height: float = APPROACH_HEIGHT,
        workers: int = 0,
        seed: int = 0,
        fallback: ScriptedPrimitive | None = None,
        ignore: Collection[str] = (),
    ) -> None:
        from league_ms.motion.approach import ApproachConfig, PlanningPool

        self.operator, self.height = operator, height
        self.config = ApproachConfig(height=height, yaw_symmetry=1)
        self.pool = PlanningPool(self.config, workers, seed)
        self.fallback = fallback
        self.ignore = tuple(ignore)
        self.stats = PrimitiveStats()
        self._runs: dict[int, _MotionRun] = {}

    # -------------------------------------------------------------------------- state
    def _run(self, env: Any) -> _MotionRun:
        key = id(env)
        if key not in self._runs:
            n, dev = env.num_envs, env.device
            self._runs[key] = _MotionRun(
                np.zeros(n, dtype=np.int64),
                torch.zeros(n, dtype=torch.long, device=dev),
                np.zeros(n, dtype=np.int64),
                np.zeros(n, dtype=np.int64),
                np.zeros(n, dtype=bool),
                np.zeros(n),
                np.zeros(n, dtype=bool),
                np.zeros(n),
                np.zeros(n),
                np.zeros(n, dtype=bool),
                np.zeros(n, dtype=bool),
                {},
                {},
                {},
                np.zeros(n, dtype=np.int64),
                np.zeros(n, dtype=np.int64),
                torch.zeros(n, dtype=torch.bool, device=dev),
                torch.zeros(n, dtype=torch.bool, device=dev),
            )
        return self._runs[key]

    def active_in(self, env: Any) -> torch.Tensor:
        return self._run(env).active

    def reached_in(self, env: Any) -> torch.Tensor:
        return self._run(env).reached

    def _carry(self, env: Any) -> bool:
        return env.transitions[self.operator].held is not None

    def _held_actor(self, env: Any, args: torch.Tensor, i: int) -> str | None:
        spec = env.transitions[self.operator]
        if spec.held is None:
            return None
        name = env.objects[int(args[i, spec.held])].name
        return name if name in env.scene.actors else None

    # -------------------------------------------------------------------------- phase API
    def begin(self, env: Any, op_ids: torch.Tensor, mask: torch.Tensor) -> None:
        r = self._run(env)
        idx = mask.nonzero()[:, 0].cpu().numpy()
        r.op_ids = torch.where(mask, op_ids, r.op_ids)
        r.active |= mask
        r.reached &= ~mask
        r.stage[idx] = _PREP
        r.prep_steps[idx] = 0
        r.lift_steps[idx] = 0
        s = env.step_state()
        r.z0[idx] = s.tcp[:, 2].cpu().numpy()[idx]
        if self._carry(env):
            r.lift[idx] = True
            r.opening[idx] = False
            r.settle_first[idx] = False
            r.nudge_first[idx] = False
        else:
            grip = env.transition_goal(self.operator, _args(env, op_ids), self.height).grip
            first = np.minimum(grip, release_grip(env, s).cpu().numpy())
            hold = env.gripper_hold_action().cpu().numpy()
            r.grip[idx] = first[idx]
            r.goal_grip[idx] = grip
            lag = target_lag(env, s).cpu().numpy()
            r.settle_first[idx] = lag[idx] > SETTLE_LAG
            near = (closing_nudge(env, s).norm(dim=-1) > 0).cpu().numpy()
            r.nudge_first[idx] = near[idx]
            r.opening[idx] = hold[idx] < first[idx] - 0.1
            r.lift[idx] = r.z0[idx] < SAFE_HEIGHT
        self.stats.runs += len(idx)
        self._advance(env)

    def act(self, env: Any) -> torch.Tensor:
        """[N, 5] actions (meaningful in the active envs); the joint targets of moving envs are
        handed to the env for its next step."""
        r = self._run(env)
        self._advance(env)
        n, dev = env.num_envs, env.device
        action = torch.zeros((n, control.ACTION_DIM), device=dev)
        action[:, 4] = env.gripper_hold_action()
        prep = r.stage == _PREP
        if prep.any():
            holding = self._holding(env, r)
            opening = torch.as_tensor(prep & self._still_opening(r), device=dev)
            lifting = torch.as_tensor(prep & ~holding & r.lift, device=dev)
            action[:, 2] = torch.where(lifting, 0.25, 0.0)  # 2.5 cm per step at most
            # in place: where the TCP is, not the controller's target (`_toward_tcp`)
            still = torch.as_tensor(prep & holding, device=dev)
            if still.any():
                nudge = torch.as_tensor(r.nudge_first & (r.prep_steps < NUDGE_STEPS), device=dev)
                push = closing_nudge(env) * (NUDGE_LEAD / control.POS_SCALE) * nudge[:, None]
                hold = (_toward_tcp(env) + push).clamp(-1.0, 1.0)
                action[:, :3] = torch.where(still[:, None], hold, action[:, :3])
            if not self._carry(env):
                grip = torch.as_tensor(r.grip, dtype=torch.float32, device=dev)
                action[:, 4] = torch.where(opening | lifting, grip, action[:, 4])
        moving = np.flatnonzero(r.stage == _MOVE)
        if len(moving):
            q = np.zeros((n, 7), dtype=np.float32)
            for i in moving:
                samples = r.samples[i]
                q[i] = samples[min(r.cursor[i], len(samples) - 1)]
            mask = torch.zeros(n, dtype=torch.bool, device=dev)
            mask[torch.as_tensor(moving, device=dev)] = True
            env.drive_arm_joints(mask, torch.as_tensor(q, device=dev))
            if not self._carry(env):  # off the bar now: open to the goal's grip
                goal_grip = torch.as_tensor(r.goal_grip, dtype=torch.float32, device=dev)
                action[:, 4] = torch.where(mask, goal_grip, action[:, 4])
        if self.fallback is not None and (r.stage == _FALLBACK).any():
            fb = torch.as_tensor(r.stage == _FALLBACK, device=dev)
            action = torch.where(fb[:, None], self.fallback.act(env), action)
        return action

    def after_step(self, env: Any) -> torch.Tensor:
        """Count the step and end the phase where it is done; bool [N] ended this step."""
        r = self._run(env)
        dev = env.device
        self.stats.steps += int(r.active.sum())
        ended = torch.zeros_like(r.active)
        prep = r.stage == _PREP
        r.lift_steps[prep & ~self._holding(env, r) & r.lift] += 1
        r.prep_steps[prep] += 1
        moving = np.flatnonzero(r.stage == _MOVE)
        if len(moving):
            self._check_moves(env, moving, ended)
        if self.fallback is not None and (r.stage == _FALLBACK).any():
            done = self.fallback.after_step(env) & torch.as_tensor(r.stage == _FALLBACK, device=dev)
            if bool(done.any()):
                r.reached |= done & self.fallback.reached_in(env)
                ended |= done
                r.stage[done.cpu().numpy()] = _IDLE
        r.active &= ~ended
        self.stats.reached += int((ended & r.reached).sum())
        return ended

    def __call__(self, env: Any, op_ids: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Run to the end in envs `mask` ([N] bool); bool [N] reached."""
        return run_to_end(self, env, op_ids, mask)

    def close(self) -> None:
        self.pool.close()

    # -------------------------------------------------------------------------- internals
    def _advance(self, env: Any) -> None:
        """Move envs on: prepared ones plan, planned ones move or fall back."""
        r = self._run(env)
        prep = np.flatnonzero(r.stage == _PREP)
        if len(prep):
            z = env.step_state().tcp[:, 2].cpu().numpy()
            lifted = ~r.lift | (z >= r.z0 + LIFT) | (r.lift_steps >= LIFT_STEPS)
            ready = prep[~self._holding(env, r)[prep] & lifted[prep]]
            if len(ready):
                self._submit(env, ready)
        waiting = np.flatnonzero(r.stage == _WAIT)
        for i in waiting:
            fut = r.futures[i]
            if not fut.done():
                continue
            del r.futures[i]
            result = fut.result()
            if result.ok and result.trajectory is not None:
                r.samples[i] = result.trajectory.samples
                r.target[i] = result.target_pose
                r.cursor[i] = 0
                r.settle[i] = 0
                r.stage[i] = _MOVE
            else:
                self._fall_back(env, [i], result.status.value)

    @staticmethod
    def _still_opening(r: _MotionRun) -> np.ndarray:
        """bool [N]: envs opening the gripper before anything else (first OPEN_STEPS steps)."""
        return r.opening & (r.prep_steps < OPEN_STEPS)

    def _holding(self, env: Any, r: _MotionRun) -> np.ndarray:
        """bool [N]: envs that hold still at the TCP (opening the gripper, or easing the
        controller's target onto the TCP: at most SETTLE_STEPS steps) before they lift."""
        holding = self._still_opening(r) | (r.nudge_first & (r.prep_steps < NUDGE_STEPS))
        settling = r.settle_first & (r.prep_steps < SETTLE_STEPS)
        if settling.any():  # the live lag, only where a settle may still be under way
            settling &= target_lag(env).cpu().numpy() > SETTLE_LAG
        return holding | settling

    def _submit(self, env: Any, rows: np.ndarray) -> None:
        from league_ms.motion.approach import ApproachRequest
        from league_ms.motion.scene_model import snapshot_scene

        r = self._run(env)
        args = _args(env, r.op_ids)
        targets = goal_matrices(env, env.transition_goal(self.operator, args, self.height))
        requests = [
            ApproachRequest(
                snapshot_scene(
                    env, int(i), held=self._held_actor(env, args, int(i)), ignore=self.ignore
                ),
                targets[i],
            )
            for i in rows
        ]
        for i, fut in zip(rows, self.pool.submit(requests), strict=True):
            r.futures[int(i)] = fut
            r.stage[i] = _WAIT

    def _check_moves(self, env: Any, moving: np.ndarray, ended: torch.Tensor) -> None:
        """After a step: cursors on; moves past their last sample settle, then end or fall back."""
        from league_ms.motion.ik import pose_error
        from league_ms.motion.scene_model import pose_to_matrix

        r = self._run(env)
        cfg = self.config
        tcp = env.agent.tcp.pose.raw_pose.detach().cpu().numpy()
        finished: list[int] = []
        for i in moving:
            if r.cursor[i] < len(r.samples[i]):
                r.cursor[i] += 1
                if r.cursor[i] < len(r.samples[i]):
                    continue
            else:
                r.settle[i] += 1
            dp, da = pose_error(pose_to_matrix(tcp[i]), r.target[i])
            close = dp < 0.2 * cfg.position_tolerance and da < 0.2 * cfg.angle_tolerance
            if close or r.settle[i] >= cfg.settle_steps:
                finished.append(int(i))
        if not finished:
            return
        done = torch.zeros_like(r.active)
        done[torch.as_tensor(finished, device=env.device)] = True
        env.resync_arm_target(done)
        spec = env.transitions[self.operator]
        held = None
        if spec.held is not None:
            args = _args(env, r.op_ids)
            held = env.step_state().grasped[torch.arange(env.num_envs), args[:, spec.held]]
        for i in finished:
            dp, da = pose_error(pose_to_matrix(tcp[i]), r.target[i])
            ok = dp <= cfg.position_tolerance and da <= cfg.angle_tolerance
            if held is not None and ok and not bool(held[i]):
                self._fall_back(env, [i], "dropped")  # a carry that lost its object
            elif ok:
                r.stage[i] = _IDLE
                r.reached[i] = True
                ended[i] = True
                self.stats.planned += 1
            else:
                self._fall_back(env, [i], "not_reached")

    def _fall_back(self, env: Any, rows: list[int], why: str) -> None:
        r = self._run(env)
        self.stats.fallback_reasons[why] += len(rows)
        self.stats.fallbacks += len(rows)
        if self.fallback is None:
            for i in rows:
                r.stage[i] = _IDLE
                r.active[i] = False
            return
        mask = torch.zeros_like(r.active)
        mask[torch.as_tensor(rows, device=env.device)] = True
        for i in rows:
            r.stage[i] = _FALLBACK
        self.fallback.begin(env, r.op_ids, mask)
