"""SkillEnv: one lifted operator of a LEAGUE task as a batched RL environment (paper Sec. III-B).

Each env resets to a recorded start state (a `StartStatePool` row: the curriculum's failure states
or states reached by other skills) together with the ground operator to run from it, e.g.
Pick(cube1, table) or Pick(cube2, target). Then

* observation = EXTRACT(x, op): the robot state followed by the features x(o) of op's parameter
  objects in parameter order and nothing else, so every ground instance of the lifted operator
  shares one policy (feudal state abstraction); `full_state=True` gives every object's features
  plus a one-hot of the binding instead (the Symb+RL ablation);
* reward = R_psi(x, op) in [0, 1] (`env.operator_reward`), see `RewardMode` for how it is fed;
* success = op's expected effects hold in the parsed state (`env.effects_hold`); the episode
  terminates there, or is truncated after the skill horizon H. With `verify="full"` (what
  the curriculum uses, as Alg. 2 verifies F(x, op) subset of PARSE(x')) the skill must also keep
  its frame, the start atoms that op neither adds nor deletes: while one of them is lost
  R_psi counts as 0 and success cannot be reached (a Place that drops its cube onto the
  target region instead of carrying it to the parking spot has failed, not succeeded);
* action = the 5-DoF [dx, dy, dz, dyaw, grip] (league_ms.envs.control), advertised as the box
  `action_low`..`action_high` inside [-1, 1] (`SkillEnvConfig.action_bound`);
* optionally the transition primitive the task declares for op runs at reset first: the TCP
  0.04 m from op's object, or the held object 0.04 m from its placement position
  (league_ms.envs.primitives: OMPL with a scripted fallback, or 5-DoF waypoints).

`SkillEnv` itself satisfies the learners' batched-env protocol (league_ms.skills.vec_env): torch
tensors with a leading num_envs on env.device, same-step auto-reset, `info["final_obs"]` and
`info["success"]`. On a GPU one SkillEnv over N ManiSkill envs is trained directly; on the CPU
each worker process runs a num_envs=1 SkillEnv inside `SkillGymEnv`, and `make_skill_vec_env`
joins them with `gymnasium.vector.AsyncVectorEnv` through the learners' `GymVectorAdapter`.
"""

from __future__ import annotations

import enum
import functools
import importlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch

from league_ms.envs import control
from league_ms.envs.base import POSE_DIM, LeagueTaskEnv
from league_ms.envs.primitives import make_primitive
from league_ms.envs.start_pool import StartStateError, StartStatePool
from league_ms.envs.transitions import APPROACH_HEIGHT
from league_ms.skills.layout import ObservationLayout
from league_ms.skills.vec_env import GymVectorAdapter, StepResult, make_gym_vector_env
from league_ms.symbolic.structs import LiftedOperator

ROBOT_SEGMENTS: tuple[tuple[str, int], ...] = (
    ("robot.tcp_pos", 3),
    ("robot.tcp_rot6d", 6),
    ("robot.gripper_opening", 1),
    ("robot.target_lead", 3),
)
"""The robot state at the head of every skill observation (robot base frame):

TCP position (m); TCP orientation as the first two columns of its rotation matrix (continuous,
unlike a quaternion of a downward gripper, whose w hovers around 0 where the sign flips); the
finger opening in [0, 1]; and how far the 5-DoF controller's target leads the TCP, in units of
one full-scale action step (0.1 m): hidden state otherwise, since pd_ee_target_delta_pose
integrates on the target, which runs ahead of a blocked or lagging arm.
"""

REL_TCP = "rel_tcp"
"""Per-object segment `<object>.rel_tcp`: object position minus TCP position (m, base frame),
robosuite's `gripper_to_<object>_pos` observable. The same numbers are in the absolute poses,
but a reaching policy learns far faster from the difference than from two ~0.6 m values."""


class SkillEnvError(RuntimeError):
    """A SkillEnv was set up inconsistently (operator, pool, control mode, config)."""


class RewardMode(str, enum.Enum):
    """How R_psi in [0, 1] becomes the learner's reward."""

    PSI = "psi"
    """reward = R_psi. With termination at success, an episode's return is larger when the
    policy hovers just short of success (shaped rewards up to 0.99 per step) than when it
    reaches it (1 once): a learner that discounts little prefers not to finish."""
    ABSORBING = "absorbing"
    """reward = R_psi - 1 (so 0 at success, where the episode terminates). This is R_psi with
    success treated as an absorbing state that keeps paying 1, shifted by the constant -1 so the
    absorbing tail is exactly the terminal's zero value: finishing is always best."""


class ApproachMode(str, enum.Enum):
    """How the transition primitive runs at reset before the policy acts."""

    NONE = "none"
    SCRIPTED = "scripted"
    """`ScriptedPrimitive`: 5-DoF waypoints (rise, over the goal, down to it)."""
    MOTION = "motion"
    """`MotionPrimitive`: an OMPL joint path (league_ms.motion), scripted where planning fails."""


@dataclass
class SkillEnvConfig:
    """One lifted operator as an RL environment."""

    operator: str = "Pick"
    """Lifted operator name (a PDDL action of the task)."""
    horizon: int = 50
    """Skill horizon H: an episode is truncated after this many policy steps."""
    full_state: bool = False
    """Observe every object (+ a one-hot of the binding) instead of EXTRACT (Symb+RL)."""
    relative_positions: bool = True
    """Add each observed object's position relative to the TCP (see REL_TCP)."""
    reward_mode: RewardMode = RewardMode.ABSORBING
    """See RewardMode; info["r_psi"] always carries the raw R_psi in [0, 1]."""
    terminate_on_success: bool = True
    """End the episode (terminated, no bootstrap) as soon as the effects hold."""
    approach: ApproachMode = ApproachMode.NONE
    """How the transition primitive the task declares for the operator runs at reset (skipped
    for pool rows recorded after one): OMPL ("motion", scripted fallback), 5-DoF waypoints
    ("scripted"), or not at all. Operators the task gives no primitive never run one."""
    approach_height: float = APPROACH_HEIGHT
    """Distance of the primitive's end from the object or placement position (m; paper: 0.04)."""
    approach_max_steps: int = 80
    """Control steps the scripted primitive may take before giving up (the env stays put)."""
    action_bound: tuple[float, float, float, float, float] = (0.25, 0.25, 0.25, 0.5, 1.0)
    """Per-channel bound b of the skill's action box [-b, b] inside the 5-DoF box [-1, 1].

    The 5-DoF controller moves its target up to 0.1 m per step (2 m/s at 20 Hz), far faster
    than the arm follows, so full-range exploration winds the target tens of centimetres ahead
    of the TCP. 0.25 caps translation at 2.5 cm per step (the scripted skills' speed) and 0.5 the
    yaw at 0.05 rad per step. The learners map their [-1, 1] outputs onto this box
    (`action_low`/`action_high`) and save it with their weights, so an executed skill keeps it."""
    verify: str = "effects"
    """"effects": success = op's effects hold. "full": also the frame atoms (true at the start,
    neither added nor deleted by op) hold, and R_psi counts as 0 while one is lost; the
    execution's `verify: full` (F(x, op) subset of PARSE(x')) seen from inside the skill."""
    sampling: str = "uniform"
    """How resets draw pool rows. "uniform": every row alike. "balanced": every ground operator
    of the pool alike (a row's weight is 1 / its ground operator's row count), so an instance
    whose failures are rare in the pool is trained as often as a frequent one. It also favours
    rare failures of easy instances: in the shipped StackAtTarget run, Place(cube2, table) held
    4 of 70 Place failure states and got a third of the resets, the stacking Place(cube2, cube1)
    28 of 70 and a third too (uniform: 40%)."""
    autoreset: bool = True
    """Reset finished envs in the same step (the batched-env contract); off inside SkillGymEnv."""

    def __post_init__(self) -> None:
        self.reward_mode = RewardMode(self.reward_mode)
        self.approach = ApproachMode(self.approach)
        self.action_bound = tuple(float(b) for b in self.action_bound)  # type: ignore[assignment]
        if self.horizon < 1:
            raise SkillEnvError(f"SkillEnvConfig.horizon={self.horizon} must be >= 1")
        if len(self.action_bound) != control.ACTION_DIM or not all(
            0.0 < b <= 1.0 for b in self.action_bound
        ):
            raise SkillEnvError(
                f"SkillEnvConfig.action_bound={self.action_bound} needs {control.ACTION_DIM} "
                "values in (0, 1]"
            )
        if self.verify not in ("effects", "full"):
            raise SkillEnvError(
                f"SkillEnvConfig.verify={self.verify!r} must be 'effects' or 'full'"
            )
        if self.sampling not in ("uniform", "balanced"):
            raise SkillEnvError(
                f"SkillEnvConfig.sampling={self.sampling!r} must be 'uniform' or 'balanced'"
            )
        if self.reward_mode is RewardMode.ABSORBING and not self.terminate_on_success:
            raise SkillEnvError(
                "reward_mode='absorbing' needs terminate_on_success=True (success is the "
                "absorbing state); use reward_mode='psi' without termination"
            )


# ------------------------------------------------------------------------------------------
# EXTRACT


def quat_to_rot6d(q: torch.Tensor) -> torch.Tensor:
    """[..., 6]: first two columns of the rotation matrix of wxyz quaternions q [..., 4]."""
    w, x, y, z = q.unbind(-1)
    c0 = torch.stack((1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)), -1)
    c1 = torch.stack((2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)), -1)
    return torch.cat((c0, c1), -1)


class SkillObservation:
    """EXTRACT(x, op) for one lifted operator of a task: a fixed layout, batched over envs.

    A parameter may be bound by objects of different types (Pick's ?s: a cube, the target or
    the table); its segments are the union of those types' feature blocks by name, in order of
    first appearance, and an object without a block gets zeros there. So the observation size
    depends on the lifted operator only, and Pick(cube1, table) and Pick(cube2, target) share
    one policy. The result is used by SkillEnv and by whoever executes the skill (the planner).
    """

    def __init__(
        self,
        env: LeagueTaskEnv,
        operator: LiftedOperator | str,
        full_state: bool = False,
        relative_positions: bool = True,
    ) -> None:
        name = operator.name if isinstance(operator, LiftedOperator) else operator
        ops = {op.name: op for op in env.operators}
        if name not in ops:
            raise SkillEnvError(f"{type(env).__name__} has no lifted operator {name!r}")
        self.env = env
        self.operator = ops[name]
        self.full_state = full_state
        self.relative_positions = relative_positions
        segments: list[tuple[str, int]] = list(ROBOT_SEGMENTS)
        # per slot: (segment-name prefix, [(block name, size)], objects that may fill it)
        self._slots: list[tuple[str, list[tuple[str, int]], list[int]]] = []
        if full_state:
            for i, o in enumerate(env.objects):
                lay = env.feature_layout(o)
                self._slots.append((o.name, [("pose", POSE_DIM), *lay.extras], [i]))
            for v in self.operator.parameters:
                segments.append((f"{v.name}.onehot", len(env.objects)))
        else:
            for v in self.operator.parameters:
                members = [i for i, o in enumerate(env.objects) if o.is_instance(v.type)]
                if not members:
                    raise SkillEnvError(
                        f"{type(env).__name__}: no object can bind {v} of {self.operator.name}"
                    )
                blocks: dict[str, int] = {"pose": POSE_DIM}
                for i in members:
                    for block, size in env.feature_layout(env.objects[i]).extras:
                        if blocks.setdefault(block, size) != size:
                            raise SkillEnvError(
                                f"feature block {block!r} has sizes {blocks[block]} and {size} "
                                f"among the objects that can bind {v} of {self.operator.name}"
                            )
                self._slots.append((v.name, list(blocks.items()), members))
        slot_segments = []
        for prefix, blocks, _ in self._slots:
            slot_segments += [(f"{prefix}.{b}", n) for b, n in blocks]
            if relative_positions:
                slot_segments.append((f"{prefix}.{REL_TCP}", 3))
        if full_state:  # objects first, then the binding one-hots after them
            segments = (
                segments[: len(ROBOT_SEGMENTS)] + slot_segments + segments[len(ROBOT_SEGMENTS) :]
            )
        else:
            segments += slot_segments
        self.layout = ObservationLayout.of(segments)
        self.dim = self.layout.dim
        self._n_objects = len(env.objects)

    def robot_state(self) -> torch.Tensor:
        env = self.env
        s = env.step_state()
        tcp = s.tcp
        target = env.arm_target()
        lead = torch.zeros_like(tcp[:, :3]) if target is None else target[0] - tcp[:, :3]
        return torch.cat(
            [
                tcp[:, :3],
                quat_to_rot6d(tcp[:, 3:]),
                s.gripper_opening[:, None],
                lead / control.POS_SCALE,
            ],
            -1,
        )

    def _slot_table(self, feats: dict[str, torch.Tensor], blocks, members) -> torch.Tensor:
        """[N, n_objects, D] features of every object laid out in one slot's blocks."""
        env = self.env
        n, dev = env.num_envs, env.device
        width = sum(size for _, size in blocks)
        table = torch.zeros((n, self._n_objects, width), device=dev)
        for i in members:
            o = env.objects[i]
            lay = env.feature_layout(o)
            x = feats[o.name]
            col = 0
            for block, size in blocks:
                if block == "pose" or block in dict(lay.extras):
                    table[:, i, col : col + size] = x[:, lay.slice(block)]
                col += size
        return table

    def __call__(self, op_ids: torch.Tensor) -> torch.Tensor:
        """[N, dim] observations for ground operators `op_ids` ([N] env.ground_operators ids)."""
        env = self.env
        ids = env.ground_operator_ids(op_ids)
        if bool((env.op_tables.lifted[ids] != env.operators.index(self.operator)).any()):
            raise SkillEnvError(f"EXTRACT of {self.operator.name} got another operator's ids")
        args = env.op_tables.args[ids]  # [N, max_arity]
        feats = env.object_features()
        robot = self.robot_state()
        parts = [robot]
        arange = torch.arange(env.num_envs, device=env.device)
        for p, (_, blocks, members) in enumerate(self._slots):
            table = self._slot_table(feats, blocks, members)
            x = table[:, members[0]] if self.full_state else table[arange, args[:, p]]
            parts.append(x)
            if self.relative_positions:
                parts.append(x[:, :3] - robot[:, :3])
        if self.full_state:
            for p in range(len(self.operator.parameters)):
                parts.append(torch.nn.functional.one_hot(args[:, p], self._n_objects).float())
        return torch.cat(parts, -1)


# ------------------------------------------------------------------------------------------
# Transition primitives (league_ms.envs.primitives)


def gripper_hold_action(env: LeagueTaskEnv) -> torch.Tensor:
    """[N] normalised gripper action that keeps the gripper's current position target."""
    return env.gripper_hold_action()


# ------------------------------------------------------------------------------------------
# The environment


class SkillEnv:
    """One lifted operator over a LeagueTaskEnv as a `BatchedEnv` (see the module docstring).

    `env` is the unwrapped task env in its 5-DoF control mode (any num_envs, CPU or GPU);
    `pool` holds the start states (all of `config.operator`). `approach` overrides the
    primitive that `config.approach` would build.
    """

    def __init__(
        self,
        env: LeagueTaskEnv,
        pool: StartStatePool,
        config: SkillEnvConfig | None = None,
        approach: Any = None,
        seed: int = 0,
    ) -> None:
        self.cfg = cfg = config or SkillEnvConfig()
        env = env.unwrapped if hasattr(env, "unwrapped") else env
        if env.control_mode != control.FIVE_DOF_CONTROL_MODE:
            raise SkillEnvError(
                f"SkillEnv acts with the 5-DoF action; env control_mode is {env.control_mode!r}"
            )
        self.env = env
        self.extract = SkillObservation(env, cfg.operator, cfg.full_state, cfg.relative_positions)
        self.operator = self.extract.operator
        self.layout = self.extract.layout
        self.num_envs = env.num_envs
        self.obs_dim = self.layout.dim
        self.act_dim = control.ACTION_DIM
        self.device = env.device
        self.action_high = torch.tensor(cfg.action_bound, device=self.device)
        self.action_low = -self.action_high
        self.approach = (
            approach
            if approach is not None
            else make_primitive(
                env,
                cfg.operator,
                cfg.approach.value,
                cfg.approach_height,
                cfg.approach_max_steps,
                seed,
            )
        )
        dev = self.device
        self.set_pool(pool)
        li = env.operators.index(self.operator)
        self.instance_ops = (env.op_tables.lifted == li).nonzero()[:, 0]
        """Ids (into env.ground_operators) of all ground instances of the lifted operator."""
        self.instance_labels = [str(env.ground_operators[i]) for i in self.instance_ops.tolist()]
        """`Pick(cube1, table)`, ...: info["instance"] indexes this list."""
        self._instance_of = torch.full((len(env.ground_operators),), -1, device=dev)
        self._instance_of[self.instance_ops] = torch.arange(len(self.instance_ops), device=dev)
        self.generator = torch.Generator()
        self.generator.manual_seed(seed)
        n = self.num_envs
        self.op_ids = torch.full((n,), int(self._entry_ops[0]), device=dev)
        """[N] ground operator (ids into env.ground_operators) each env is running."""
        self.entry = torch.zeros(n, dtype=torch.long, device=dev)
        """[N] pool row each env's episode started from."""
        self.t = torch.zeros(n, dtype=torch.long, device=dev)
        """[N] policy steps in the current episode."""
        self.approach_reached = torch.ones(n, dtype=torch.bool, device=dev)
        """[N] whether the episode's transition primitive reached its pose (True if none ran)."""
        self.frame = torch.zeros((n, env.op_tables.add.shape[1]), dtype=torch.bool, device=dev)
        """[N, atoms] the episode's frame atoms (`verify="full"`; all False otherwise)."""
        self.in_primitive = torch.zeros(n, dtype=torch.bool, device=dev)
        """[N] envs inside their transition primitive (N > 1), acting by it, not the policy."""
        self.policy_steps = 0
        """Env steps the policy acted in, summed over envs, since construction."""
        self.primitive_steps = 0
        """Env steps transition primitives took, summed over envs (resets included)."""
        self._counted = 0

    # ---------------------------------------------------------------------------------- API

    def set_pool(self, pool: StartStatePool) -> None:
        """Reset from `pool` from now on (the env copies its rows to env.device once, so rows
        added to a pool later are seen only after calling this again)."""
        if pool.operator != self.cfg.operator:
            raise SkillEnvError(f"SkillEnv for {self.cfg.operator} got a pool of {pool.operator}")
        if not len(pool):
            raise SkillEnvError(f"start-state pool of {self.cfg.operator} is empty")
        try:
            ops = pool.ground_operators(self.env)
        except StartStateError as e:
            raise SkillEnvError(str(e)) from e
        dev = self.device
        self.pool = pool
        self._entry_ops = torch.tensor(
            [self.env.ground_operator_index[op] for op in ops], device=dev
        )
        self._entry_approached = pool.approached_mask().to(dev)
        self._states = pool.rows(torch.arange(len(pool)), dev)
        # balanced reset draws weigh rows on the CPU, where the generator lives
        self._row_weights: torch.Tensor | None = None
        if self.cfg.sampling == "balanced":
            ids = self._entry_ops.cpu()
            self._row_weights = 1.0 / torch.bincount(ids)[ids].float()

    def reset(self, seed: int | None = None) -> torch.Tensor:
        """Reset every env from the pool; [N, obs_dim] observations."""
        if seed is not None:
            self.generator.manual_seed(seed)
        self._reset_envs(torch.ones(self.num_envs, dtype=torch.bool, device=self.device))
        return self.extract(self.op_ids)

    def reset_to(
        self, rows: torch.Tensor | Sequence[int], env_idx: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Reset envs `env_idx` (default all) to pool rows `rows` (no sampling); observations."""
        mask = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        mask[torch.arange(self.num_envs) if env_idx is None else env_idx] = True
        rows_t = torch.as_tensor(rows, dtype=torch.long).reshape(-1)
        if len(rows_t) != int(mask.sum()):
            raise SkillEnvError(f"reset_to: {len(rows_t)} rows for {int(mask.sum())} envs")
        self._reset_envs(mask, rows_t)
        return self.extract(self.op_ids)

    def observe(self) -> torch.Tensor:
        """The current [N, obs_dim] observation (no step)."""
        return self.extract(self.op_ids)

    def step(self, action: torch.Tensor) -> StepResult:
        """One step of every env. Envs inside their transition primitive (N > 1: a reset started
        it) take the primitive's action instead of `action` and report `info["active"]` False:
        no policy step, no reward, never done."""
        cfg, env = self.cfg, self.env
        a = torch.as_tensor(action, dtype=torch.float32, device=self.device)
        a = a.reshape(self.num_envs, self.act_dim)
        active = ~self.in_primitive
        if not bool(active.all()):
            a = torch.where(active[:, None], a, self.approach.act(env))
        env.step(a)
        self.policy_steps += int(active.sum())
        self.primitive_steps += int((~active).sum())
        if not bool(active.all()):
            ended = self.approach.after_step(env) & self.in_primitive
            if bool(ended.any()):
                reached = self.approach.reached_in(env)
                self.approach_reached = torch.where(ended, reached, self.approach_reached)
                self.in_primitive &= ~ended
                self._set_frame(ended)
        atoms = env.current_atoms()
        ids = self.op_ids.clone()
        r_psi = env.operator_reward(ids, atoms=atoms)
        frame_kept = (atoms | ~self.frame).all(-1)
        success = env.effects_hold(ids, atoms) & frame_kept & active
        self.t += active.long()
        terminated = success if cfg.terminate_on_success else torch.zeros_like(success)
        truncated = (self.t >= cfg.horizon) & ~terminated & active
        r = torch.where(frame_kept, r_psi, torch.zeros_like(r_psi))
        reward = r - 1.0 if cfg.reward_mode is RewardMode.ABSORBING else r
        reward = torch.where(active, reward, torch.zeros_like(reward))
        final_obs = self.extract(ids)
        obs = final_obs
        done = terminated | truncated
        if cfg.autoreset and bool(done.any()):
            self._reset_envs(done)
            obs = self.extract(self.op_ids)
        return StepResult(
            obs,
            reward,
            terminated,
            truncated,
            {
                "final_obs": final_obs,
                "success": success,
                "r_psi": r_psi,
                "frame_kept": frame_kept,
                "ground_op": ids,
                "instance": self._instance_of[ids],
                "active": active,
            },
        )

    def close(self) -> None:
        if self.approach is not None and hasattr(self.approach, "close"):
            self.approach.close()
        self.env.close()

    def register_instances(self, buffer: Any) -> None:
        """Register this env's ground instances in a replay buffer so `info["instance"]` ids
        agree with `buffer.instances` (league_ms.skills.replay_buffer); raises if they cannot."""
        for i, label in enumerate(self.instance_labels):
            got = buffer.instance_id(label)
            if got != i:
                raise SkillEnvError(
                    f"replay buffer {getattr(buffer, 'operator', '')!r} has instance {label} at "
                    f"{got}, this SkillEnv tags it {i}; register instances before other labels"
                )

    # ---------------------------------------------------------------------------------- resets

    def _reset_envs(self, mask: torch.Tensor, rows: torch.Tensor | None = None) -> None:
        idx = mask.nonzero()[:, 0]
        k = len(idx)
        if rows is None:
            if self._row_weights is None:
                rows = torch.randint(len(self.pool), (k,), generator=self.generator)
            else:
                rows = torch.multinomial(self._row_weights, k, True, generator=self.generator)
        rows = rows.to(self.device)
        self.env.set_state_dict(_gather(self._states, rows), idx)
        self.entry[idx] = rows
        self.op_ids[idx] = self._entry_ops[rows]
        self.t[idx] = 0
        self.approach_reached[idx] = True
        need = torch.zeros_like(mask)
        if self.approach is not None:
            need[idx] = ~self._entry_approached[rows]
        if bool(need.any()) and self.num_envs == 1:
            # nothing else to step meanwhile: run it to its end inside the reset
            reached = self.approach(self.env, self.op_ids, need)
            self.approach_reached = torch.where(need, reached, self.approach_reached)
            self.primitive_steps += int(self.approach.stats.steps - self._counted)
            self._counted = self.approach.stats.steps
            need[:] = False
        elif bool(need.any()):  # a per-env phase, stepped by `step` while the others act
            self.approach.begin(self.env, self.op_ids, need)
            self.in_primitive |= need
        self._set_frame(mask & ~need)

    def _set_frame(self, mask: torch.Tensor) -> None:
        """The atoms op leaves alone, as they are once the primitive has run (verify="full")."""
        if self.cfg.verify != "full" or not bool(mask.any()):
            return
        idx = mask.nonzero()[:, 0]
        ids = self.op_ids[idx]
        self.frame[idx] = self.env.op_tables.frame(ids, self.env.current_atoms()[idx])


def _gather(tree: Any, rows: torch.Tensor) -> Any:
    if isinstance(tree, dict):
        return {k: _gather(v, rows) for k, v in tree.items()}
    return tree[rows]


# ------------------------------------------------------------------------------------------
# Construction: task envs, CPU workers, vector envs


@dataclass
class SkillEnvSpec:
    """Everything a process needs to build a SkillEnv (picklable, for CPU worker processes)."""

    pool: StartStatePool
    """Start states (their task decides the env unless `env_id` is given)."""
    skill: SkillEnvConfig = field(default_factory=SkillEnvConfig)
    env_id: str = "StackAtTarget-v0"
    """Registered gymnasium id of the LeagueTaskEnv."""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """Extra constructor arguments of the task env (goal, config, ...)."""
    sim_backend: str = "cpu"
    """"cpu" (one env per process) or "physx_cuda" (many envs in one process)."""


def make_task_env(
    env_id: str, num_envs: int = 1, sim_backend: str = "cpu", **kwargs: Any
) -> LeagueTaskEnv:
    """The unwrapped task env for skill training: no observations of its own, no reward, no
    rendering, 5-DoF control (the SkillEnv computes observation, reward and time limit)."""
    importlib.import_module("tasks")  # registers the task envs (also inside worker processes)
    opts: dict[str, Any] = {
        "obs_mode": "none",
        "reward_mode": "none",
        "render_backend": "none",
        "control_mode": control.FIVE_DOF_CONTROL_MODE,
    }
    opts.update(kwargs)
    env = gym.make(env_id, num_envs=num_envs, sim_backend=sim_backend, **opts).unwrapped
    if not isinstance(env, LeagueTaskEnv):
        raise SkillEnvError(f"{env_id} is a {type(env).__name__}, not a LeagueTaskEnv")
    return env


def make_skill_env(spec: SkillEnvSpec, num_envs: int = 1, seed: int = 0) -> SkillEnv:
    """A SkillEnv over a fresh task env (num_envs > 1 needs a GPU sim_backend)."""
    env = make_task_env(spec.env_id, num_envs, spec.sim_backend, **spec.env_kwargs)
    try:
        spec.pool.check_env(env)
    except StartStateError as e:
        env.close()
        raise SkillEnvError(str(e)) from e
    return SkillEnv(env, spec.pool, spec.skill, seed=seed)


class SkillGymEnv(gym.Env):
    """One CPU SkillEnv (num_envs=1) as a numpy `gymnasium.Env`, for AsyncVectorEnv workers.

    Auto-reset is left to the vector env; `info` carries success and R_psi of the step.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(self, spec: SkillEnvSpec) -> None:
        skill = SkillEnvConfig(**{**spec.skill.__dict__, "autoreset": False})
        self.inner = make_skill_env(
            SkillEnvSpec(spec.pool, skill, spec.env_id, spec.env_kwargs, "cpu"), 1
        )
        d = self.inner.obs_dim
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (d,), np.float32)
        high = np.asarray(skill.action_bound, dtype=np.float32)
        self.action_space = gym.spaces.Box(-high, high, dtype=np.float32)

    @property
    def layout(self) -> ObservationLayout:
        return self.inner.layout

    @property
    def primitive_steps(self) -> int:
        """Transition-primitive steps this worker's SkillEnv took (its resets)."""
        return self.inner.primitive_steps

    def set_pool(self, pool: StartStatePool) -> None:
        """Reset from `pool` from now on (a curriculum round swaps the failure states)."""
        self.inner.set_pool(pool)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if seed is None:
            seed = int(self.np_random.integers(2**31))
        return self.inner.reset(seed)[0].cpu().numpy(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        r = self.inner.step(torch.as_tensor(action, dtype=torch.float32).reshape(1, -1))
        info = {
            "success": bool(r.info["success"][0]),
            "r_psi": float(r.info["r_psi"][0]),
            "instance": int(r.info["instance"][0]),
        }
        return (
            r.obs[0].cpu().numpy(),
            float(r.reward[0]),
            bool(r.terminated[0]),
            bool(r.truncated[0]),
            info,
        )

    def close(self) -> None:
        self.inner.close()


def make_skill_vec_env(
    spec: SkillEnvSpec, workers: int = 2, asynchronous: bool = True
) -> GymVectorAdapter:
    """CPU training env: `workers` processes with one SkillGymEnv each, as a BatchedEnv.

    Workers start with the forkserver method and import the task modules themselves; each gets
    a copy of the pool. `asynchronous=False` runs them in this process (tests, debugging).
    """
    fns = [functools.partial(SkillGymEnv, spec) for _ in range(workers)]
    return make_gym_vector_env(fns, "cpu", asynchronous, "forkserver" if asynchronous else None)
