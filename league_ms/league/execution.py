"""TRYSOLVETASK (paper Alg. 2), batched: plan, then run each plan step's skill, verify, record.

For every env (envs may differ in symbolic state, so each gets its own plan):

    x_Psi = PARSE(x);  plan = SEARCH(x_Psi, g, GROUND(O, Omega))
    for each ground operator w_l of the plan:
        s* = the simulator state now                       (recorded if the skill fails)
        transition primitive: TCP to 0.04 m from w_l's object, or the held object to 0.04 m
                from its placement position (what the task declares for lifted(w_l))
        roll out pi[lifted(w_l)] on EXTRACT(x, w_l) until w_l's effects hold or H steps
        verify: F(x_Psi^(l-1), w_l) is a subset of PARSE(x*)   (config.verify = "full"), or only
                EFF+ hold and EFF- do not                      (config.verify = "effects")

Each env follows its own plan through one `PlanRunner` (league_ms.envs.plan_runner): an env in its
primitive phase takes primitive actions while the others' skills act in the same step; envs that
run the same lifted operator share one policy call per step; envs that are done hold still, and
only the steps of envs that run are counted. Alg. 2 leaves open what follows a failed skill;
here it is `ExecutionConfig.on_failure`:

- "end": the env's episode ends at its first failure (the paper's curriculum setting: the failure
  and its start state go to the curriculum, the env stops);
- "retry": the skill is retried up to `max_retries` times from where it stopped; with
  `replan=True` the planner replans first when the parsed state no longer satisfies the failed
  operator's preconditions (e.g. a dropped cube is back on the table).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import partial
from typing import Any, Literal

import torch

from league_ms.constants import APPROACH_HEIGHT
from league_ms.envs.base import LeagueTaskEnv
from league_ms.envs.plan_runner import PlanRunner
from league_ms.envs.primitives import PRIMITIVE_MODES, Primitives
from league_ms.envs.skill_env import SKILL_ACTION_BOUND, SkillEnvConfig
from league_ms.envs.start_pool import _tree_map
from league_ms.league.skills import SkillPolicy
from league_ms.symbolic.search import PlanningFailure, PlanningTimeout, plan_task
from league_ms.symbolic.structs import GroundOperator


@dataclass(frozen=True)
class ExecutionConfig:
    """How TRYSOLVETASK executes a plan (hyper-parameter H and the failure policy)."""

    horizon: int = 80
    """Skill horizon H: policy steps per plan step before the skill counts as failed."""
    on_failure: Literal["end", "retry"] = "end"
    """What follows a failed skill (see the module docstring)."""
    max_retries: int = 1
    """With on_failure="retry": retries per env and episode, over all its plan steps."""
    replan: bool = True
    """With on_failure="retry": replan when the failed operator's preconditions no longer hold."""
    verify: Literal["full", "effects"] = "full"
    """"full": F(x_{l-1}, w) subset of PARSE(x*) (paper); "effects": EFF+ hold, EFF- do not."""
    approach: Literal["none", "scripted", "motion"] = "motion"
    """How the transition primitive that the task declares for each operator runs: an OMPL
    joint path with the scripted waypoints as fallback ("motion"), the waypoints alone, or none
    (league_ms.envs.primitives)."""
    approach_height: float = APPROACH_HEIGHT
    """Distance of the primitive's end from the object or placement position (m; paper: 0.04)."""
    no_primitive: tuple[str, ...] = ()
    """Operators that run without their primitive (an ablation)."""
    search: str = "astar"
    heuristic: str = "hmax"

    def __post_init__(self) -> None:
        if self.horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {self.horizon}")
        if self.on_failure not in ("end", "retry"):
            raise ValueError(f"on_failure must be 'end' or 'retry', got {self.on_failure!r}")
        if self.verify not in ("full", "effects"):
            raise ValueError(f"verify must be 'full' or 'effects', got {self.verify!r}")
        if self.approach not in PRIMITIVE_MODES:
            raise ValueError(f"approach must be none, scripted or motion, got {self.approach!r}")
        if not 0.0 <= self.approach_height <= 0.2:
            raise ValueError(f"approach_height must lie in [0, 0.2] m, got {self.approach_height}")
        if self.max_retries < 0:
            raise ValueError(f"max_retries must be >= 0, got {self.max_retries}")


@dataclass
class SkillFailure:
    """One failed skill execution: what the curriculum trains from (Alg. 1's D)."""

    operator: str
    """Lifted operator (the skill)."""
    ground_op: GroundOperator
    env_idx: int
    state: dict
    """Simulator + task state of that env before the skill started (batch of 1, CPU)."""
    reason: Literal["horizon", "side_effects"]
    """"horizon": effects not reached in H steps; "side_effects": reached, but other atoms of
    the expected state F(x_{l-1}, w) were lost (full verification)."""


@dataclass
class SkillAttempt:
    operator: str
    ground_op: GroundOperator
    env_idx: int
    success: bool
    steps: int
    reward: float
    """R_psi at the end of the attempt, in [0, 1] (1 exactly when the effects hold)."""
    state: dict | None = field(default=None, repr=False)
    """Simulator + task state before the skill started (batch of 1, CPU); kept for successful
    attempts only where `try_solve_task(keep_success_states=True)`."""


@dataclass
class ExecutionResult:
    success: torch.Tensor
    """bool [N]: the goal holds at the end."""
    progress: torch.Tensor
    """float [N]: task progress in [0, 1] along each env's oracle plan."""
    plans: list[list[GroundOperator]]
    attempts: list[SkillAttempt]
    failures: list[SkillFailure]
    plan_errors: dict[int, str]
    """env -> why no plan was found (such envs execute nothing)."""
    env_steps: int
    """Steps of the envs that ran, summed over envs: policy steps + primitive steps (envs
    that finished, stopped or were not run cost nothing, whatever the batch did)."""
    policy_steps: int = 0
    """...of which the skills acted."""
    primitive_steps: int = 0
    """...of which transition primitives moved the robot."""


def _plan(env: LeagueTaskEnv, i: int, cfg: ExecutionConfig) -> list[GroundOperator]:
    return plan_task(env.task(i), env.operators, search=cfg.search, heuristic=cfg.heuristic).plan


@dataclass(frozen=True)
class OperatorSpec:
    """How the skill of one lifted operator runs, resolved once from a run's execution config
    (`operator_spec`): the same in execution (Alg. 2) and in the SkillEnv that trains it."""

    operator: str
    horizon: int
    """H: policy steps before the skill counts as failed."""
    verify: Literal["full", "effects"]
    primitive: Literal["none", "scripted", "motion"]
    """Its transition primitive's mode ("none" where the config lists it in `no_primitive`)."""
    approach_height: float
    action_bound: tuple[float, ...] = SKILL_ACTION_BOUND

    def skill_env_config(self, **training: Any) -> SkillEnvConfig:
        """The SkillEnv that trains this skill; `training`: reward_mode, full_state, sampling."""
        return SkillEnvConfig(
            operator=self.operator,
            horizon=self.horizon,
            verify=self.verify,
            approach=self.primitive,
            approach_height=self.approach_height,
            action_bound=self.action_bound,
            **training,
        )


def operator_spec(cfg: ExecutionConfig, operator: str) -> OperatorSpec:
    primitive = "none" if operator in cfg.no_primitive else cfg.approach
    return OperatorSpec(operator, cfg.horizon, cfg.verify, primitive, cfg.approach_height)


def make_primitives(cfg: ExecutionConfig, seed: int = 0) -> Primitives:
    """The transition primitives `cfg` runs, one per lifted operator, built on first use; the
    same ones a SkillEnv of each operator runs at reset (both read `operator_spec`)."""
    return Primitives(partial(operator_spec, cfg), seed)


def try_solve_task(
    env: Any,
    skills: Mapping[str, SkillPolicy],
    cfg: ExecutionConfig | None = None,
    approaches: Primitives | None = None,
    keep_success_states: bool = False,
    mask: torch.Tensor | None = None,
) -> ExecutionResult:
    """Run Alg. 2 in the envs of `mask` (default all) of `env` (a LeagueTaskEnv, possibly
    wrapped) from their current states; the other envs hold still and cost nothing.

    `skills` maps lifted operator names to policies. Steps go through the wrappers of `env` (so a
    video recorder sees them). With `keep_success_states`, successful attempts keep their start
    state too (rehearsal pools).
    """
    cfg = cfg or ExecutionConfig()
    base: LeagueTaskEnv = env.unwrapped
    n = base.num_envs
    run_env = torch.ones(n, dtype=torch.bool) if mask is None else mask.cpu().bool()
    approaches = approaches or make_primitives(cfg)
    # x_Psi = PARSE(x); plan = SEARCH(x_Psi, g, GROUND(O, Omega)), per env
    plans, plan_errors = _plan_envs(base, run_env, cfg, skills)

    start_atoms = base.current_atoms().clone()
    start_states: dict[int, dict] = {}

    def record_start(idx: torch.Tensor, ops: list[GroundOperator]) -> None:
        """s* and x_Psi before the stage's primitive moves the env (recorded for failures)."""
        snapshot = base.get_state_dict(idx)
        for k, i in enumerate(idx.tolist()):
            start_states[i] = _tree_map(snapshot, lambda t, k=k: t[k : k + 1].cpu().clone())
        start_atoms[idx] = base.current_atoms()[idx]

    runner = PlanRunner(base, skills, approaches, cfg.horizon, record_start, stepper=env)
    runner.load(plans)
    retries = [0] * n
    attempts: list[SkillAttempt] = []
    failures: list[SkillFailure] = []
    while bool(runner.running.any()):
        # for each w_l: primitive, then pi[lifted(w_l)] until EFF holds or H steps
        for end in runner.step():
            i, op = end.env, end.op
            atoms = base.current_atoms()[i]
            # verify: F(x_Psi^(l-1), w_l) subset of PARSE(x*)
            verified = end.effects and (
                cfg.verify == "effects" or _expected_holds(base, op, start_atoms[i], atoms)
            )
            kept = start_states[i] if verified and keep_success_states else None
            attempts.append(SkillAttempt(op.name, op, i, verified, end.steps, end.reward, kept))
            if verified:
                runner.advance(i)
                continue
            reason = "side_effects" if end.effects else "horizon"
            failures.append(SkillFailure(op.name, op, i, start_states[i], reason))
            if cfg.on_failure == "retry" and retries[i] < cfg.max_retries:
                retries[i] += 1
                if cfg.replan and not op.applicable(base.symbolic_state(i)):
                    try:
                        runner.restart(i, _plan(base, i, cfg))
                    except (PlanningFailure, PlanningTimeout) as e:
                        plan_errors[i] = f"replanning after {op} failed: {e}"
                        runner.stop(i)
                else:
                    runner.restart(i)
            else:
                runner.stop(i)
    last_info = runner.last_info
    info = last_info or base.get_info()  # get_info() evaluates again: only if nothing ran
    return ExecutionResult(
        success=base.goal_holds().clone(),
        progress=info["task_progress"].clone(),
        plans=plans,
        attempts=attempts,
        failures=failures,
        plan_errors=plan_errors,
        env_steps=int((runner.policy_steps + runner.primitive_steps).sum()),
        policy_steps=int(runner.policy_steps.sum()),
        primitive_steps=int(runner.primitive_steps.sum()),
    )


def _plan_envs(
    env: LeagueTaskEnv, run_env: torch.Tensor, cfg: ExecutionConfig, skills: Mapping[str, Any]
) -> tuple[list[list[GroundOperator]], dict[int, str]]:
    """Each running env's plan (empty where none was found: the reason is in the dict)."""
    plans: list[list[GroundOperator]] = [[] for _ in range(env.num_envs)]
    plan_errors: dict[int, str] = {}
    for i in range(env.num_envs):
        if not bool(run_env[i]):
            continue
        try:
            plans[i] = _plan(env, i, cfg)
        except (PlanningFailure, PlanningTimeout) as e:
            plan_errors[i] = str(e)
    needed = sorted({op.name for p in plans for op in p} - set(skills))
    if needed:
        raise KeyError(f"no skill policy for operator(s) {needed} (have {sorted(skills)})")
    return plans, plan_errors


def _expected_holds(
    env: LeagueTaskEnv, op: GroundOperator, before: torch.Tensor, now: torch.Tensor
) -> bool:
    """F(x_before, op) subset of x_now, on one env's atom rows."""
    index = env.atom_index
    expected = index.row_to_atoms(before.cpu())
    return op.apply(expected) <= index.row_to_atoms(now.cpu())
