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
  `action_low`..`action_high` inside [-1, 1] (`SkillEnvConfig.action_bound`); for an operator
  with an object frame, observation and dx, dy are in that frame (league_ms.envs.extract);
* optionally the transition primitive the task declares for op runs at reset first: the TCP
  0.04 m from op's object, or the held object 0.04 m from its placement position
  (league_ms.envs.primitives: OMPL with a scripted fallback, or 5-DoF waypoints).

`SkillEnv` itself satisfies the learners' batched-env protocol (league_ms.learning.vec_env): torch
tensors with a leading num_envs on env.device, same-step auto-reset, `info["final_obs"]` and
`info["success"]`. EXTRACT is league_ms.envs.extract; building SkillEnvs in this process or in
CPU worker processes is league_ms.envs.factory.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import torch

from league_ms.constants import APPROACH_HEIGHT
from league_ms.envs import control
from league_ms.envs.base import LeagueTaskEnv
from league_ms.envs.extract import SkillEnvError, SkillObservation
from league_ms.envs.primitives import make_primitive
from league_ms.envs.start_pool import StartStateError, StartStatePool
from league_ms.learning.vec_env import StepResult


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


SKILL_ACTION_BOUND = (0.25, 0.25, 0.25, 0.5, 1.0)
"""|a| per 5-DoF action dimension a skill may command (x, y, z, yaw, gripper; of [-1, 1])."""


@dataclass
class SkillEnvConfig:
    """One lifted operator as an RL environment. A run's SkillEnvs are configured by
    `OperatorSpec.skill_env_config` (league_ms.league.execution), so training and execution
    agree; these defaults (the execution's horizon and verification) serve a standalone env."""

    operator: str = "Pick"
    """Lifted operator name (a PDDL action of the task)."""
    horizon: int = 80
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
    action_bound: tuple[float, float, float, float, float] = SKILL_ACTION_BOUND
    """Per-channel bound b of the skill's action box [-b, b] inside the 5-DoF box [-1, 1].

    The 5-DoF controller moves its target up to 0.1 m per step (2 m/s at 20 Hz), far faster
    than the arm follows, so full-range exploration winds the target tens of centimetres ahead
    of the TCP. 0.25 caps translation at 2.5 cm per step (the scripted skills' speed) and 0.5 the
    yaw at 0.05 rad per step. The learners map their [-1, 1] outputs onto this box
    (`action_low`/`action_high`) and save it with their weights, so an executed skill keeps it."""
    verify: str = "full"
    """"effects": success = op's effects hold. "full": also the frame atoms (true at the start,
    neither added nor deleted by op) hold, and R_psi counts as 0 while one is lost; the
    execution's `verify: full` (F(x, op) subset of PARSE(x')) seen from inside the skill."""
    sampling: str = "uniform"
    """How resets draw pool rows. "uniform": every row alike. "balanced": every ground operator
    of the pool alike (a row's weight is 1 / its ground operator's row count), so an instance
    whose failures are rare in the pool is trained as often as a frequent one (which also
    favours rare failures of easy instances)."""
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
        a = self.extract.env_action(a.reshape(self.num_envs, self.act_dim), self.op_ids)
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
        agree with `buffer.instances` (league_ms.learning.replay_buffer); raises if they cannot."""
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
