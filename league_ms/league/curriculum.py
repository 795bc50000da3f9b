"""SKILLCURRICULUM (paper Alg. 1): the task planner as an automatic curriculum.

    initialise a policy per lifted operator
    repeat until converged or out of budget:
        D = failures of N task executions (TRYSOLVETASK, league_ms.league.execution)
        for every skill that failed at least once (strict scheduling):
            train it K env steps with SAC in a SkillEnv whose resets sample its failure states
        evaluate on the training goal, log, checkpoint

Ground instances of one lifted operator share one policy and one replay buffer, kept across
rounds. Budget accounting counts every simulator step of executions and training (evaluation
is not counted). A run checkpoints atomically after every round; `run_curriculum(resume=True)`
continues from the last checkpoint exactly, truncating any metrics written after it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import torch
from tqdm import tqdm

from league_ms.envs import control
from league_ms.envs.base import LeagueTaskEnv
from league_ms.envs.extract import SkillObservation
from league_ms.envs.factory import SkillEnvSpec, make_skill_env, make_skill_vec_env, make_task_env
from league_ms.envs.skill_env import SkillEnvConfig
from league_ms.envs.start_pool import StartStatePool
from league_ms.league.config import LeagueConfig
from league_ms.league.evaluation import evaluate_goal, skill_proficiency
from league_ms.league.execution import (
    ExecutionResult,
    make_primitives,
    operator_spec,
    try_solve_task,
)
from league_ms.league.runs import RunDir, RunError
from league_ms.league.skills import LearnedSkill, ScriptedSkill, SkillPolicy
from league_ms.learning.checkpoint import load_checkpoint, save_checkpoint
from league_ms.learning.library import SkillLibrary
from league_ms.learning.replay_buffer import OperatorBuffers
from league_ms.learning.sac import SAC, train_sac

CHECKPOINT_KIND = "league-run"


@dataclass
class CurriculumState:
    """Everything a resumed run needs (besides the config); saved after every round."""

    round: int = 0
    env_steps: int = 0
    episodes: int = 0
    converged_streak: int = 0
    converged: bool = False
    wall_s: float = 0.0
    metrics_lines: int = 0
    learners: dict[str, SAC] = field(default_factory=dict)
    pools: dict[str, StartStatePool] = field(default_factory=dict)
    steps: dict[str, int] = field(default_factory=lambda: dict.fromkeys(STEP_KINDS, 0))
    """Env steps by kind, summed over the envs that ran (see STEP_KINDS)."""


STEP_KINDS = ("execution_policy", "execution_primitive", "training_policy", "training_primitive")
"""How env steps are reported apart: Alg. 2 executions (skills acting / transition primitives
moving the robot) and skill training in SkillEnvs (policy steps / primitives at resets). The
budget counts all but `training_primitive` (as it did before primitives were counted apart)."""


def _backend(cfg: LeagueConfig) -> str:
    return "physx_cuda" if cfg.sim_backend == "gpu" else "cpu"


def make_execution_env(cfg: LeagueConfig, **kwargs: Any) -> LeagueTaskEnv:
    return make_task_env(cfg.task, cfg.num_envs, _backend(cfg), goal=cfg.goal, **kwargs)


def init_learners(
    env: LeagueTaskEnv, cfg: LeagueConfig, state: CurriculumState
) -> dict[str, SkillObservation]:
    """One SAC learner per trained lifted operator (from `cfg.init_skills` where it has one)."""
    library = SkillLibrary(cfg.init_skills) if cfg.init_skills else None
    extracts = {}
    for op in env.operators:
        if op.name in cfg.curriculum.scripted:
            continue
        extract = SkillObservation(env, op.name, cfg.curriculum.full_state)
        extracts[op.name] = extract
        if op.name in state.learners:
            continue
        if library is not None and op.name in library:
            learner = library.load(op, extract.layout, env.device).learner
            if op.name not in cfg.curriculum.frozen:  # a resumed run keeps its saved anchor
                learner.anchor_to_current(cfg.curriculum.anchor_loaded)
            state.learners[op.name] = learner
        elif op.name in cfg.curriculum.frozen:
            where = f"init_skills {cfg.init_skills}" if cfg.init_skills else "no init_skills"
            raise ValueError(
                f"curriculum.frozen lists {op.name}, but {where} has no {op.name} skill to keep"
            )
        else:
            sac_cfg = replace(cfg.sac, seed=cfg.sac.seed + cfg.seed * 1000 + len(extracts))
            # the policy acts inside the SkillEnv's action bounds, as every skill learner does
            high = torch.tensor(operator_spec(cfg.execution, op.name).action_bound)
            state.learners[op.name] = SAC(
                extract.dim, control.ACTION_DIM, sac_cfg, env.device, -high, high
            )
    return extracts


def skill_policies(env: LeagueTaskEnv, cfg: LeagueConfig, state: CurriculumState):
    skills: dict[str, SkillPolicy] = {}
    for op in env.operators:
        if op.name in cfg.curriculum.scripted:
            skills[op.name] = ScriptedSkill(op.name)
        else:
            skills[op.name] = LearnedSkill(
                op.name, state.learners[op.name], cfg.curriculum.full_state
            )
    return skills


def _skill_env_config(cfg: LeagueConfig, operator: str) -> SkillEnvConfig:
    return operator_spec(cfg.execution, operator).skill_env_config(
        reward_mode=cfg.curriculum.reward_mode,
        full_state=cfg.curriculum.full_state,
        sampling=cfg.curriculum.pool_sampling,
    )


class SkillEnvs:
    """The training env of every lifted operator, kept across rounds where `reuse` (one SkillEnv
    per operator whose pool is swapped with `set_pool`), else built and closed per call."""

    def __init__(self, cfg: LeagueConfig) -> None:
        self.cfg = cfg
        mode = cfg.curriculum.reuse_skill_envs
        self.reuse = mode == "always" or (mode == "auto" and cfg.sim_backend == "gpu")
        self._envs: dict[str, Any] = {}

    def _build(self, operator: str, pool: StartStatePool) -> Any:
        cfg = self.cfg
        spec = SkillEnvSpec(
            pool=pool,
            skill=_skill_env_config(cfg, operator),
            env_id=cfg.task,
            env_kwargs={"goal": cfg.goal},
            sim_backend=_backend(cfg),
        )
        if cfg.sim_backend == "gpu":
            return make_skill_env(spec, cfg.num_envs, seed=cfg.seed)
        return make_skill_vec_env(spec, cfg.curriculum.workers, cfg.curriculum.asynchronous)

    def get(self, operator: str, pool: StartStatePool) -> Any:
        if not self.reuse:
            return self._build(operator, pool)
        if operator not in self._envs:
            self._envs[operator] = self._build(operator, pool)
        else:
            env = self._envs[operator]
            if hasattr(env, "set_pool"):
                env.set_pool(pool)
            else:  # CPU workers: each holds its SkillEnv
                env.env.call("set_pool", pool)
        return self._envs[operator]

    def done(self, operator: str, env: Any) -> None:
        if not self.reuse:
            env.close()

    def close(self) -> None:
        for env in self._envs.values():
            env.close()
        self._envs.clear()


def primitive_steps(env: Any) -> int:
    """Primitive steps a training env has taken so far (summed over its envs / workers)."""
    if hasattr(env, "primitive_steps"):
        return int(env.primitive_steps)
    return int(sum(env.env.get_attr("primitive_steps")))


def train_skill(
    cfg: LeagueConfig,
    operator: str,
    pool: StartStatePool,
    learner: SAC,
    buffers: OperatorBuffers,
    progress: bool,
    envs: SkillEnvs | None = None,
) -> tuple[int, int]:
    """K env steps of SAC on `operator` from `pool`; (policy steps, primitive steps) used."""
    envs = envs or SkillEnvs(
        replace(cfg, curriculum=replace(cfg.curriculum, reuse_skill_envs="never"))
    )
    env = envs.get(operator, pool)
    try:
        buffer = buffers.get(operator, learner.obs_dim, learner.act_dim)
        before, prim0 = learner.env_steps, primitive_steps(env)
        train_sac(
            env,
            learner.cfg,
            total_steps=cfg.curriculum.train_steps,
            buffer=buffer,
            agent=learner,
            progress=progress,
        )
        return learner.env_steps - before, primitive_steps(env) - prim0
    finally:
        envs.done(operator, env)


def _round_record(
    r: int, state: CurriculumState, results: list[ExecutionResult], trained: list[str]
) -> dict[str, Any]:
    attempts = [a for res in results for a in res.attempts]
    failures = [f for res in results for f in res.failures]
    progress = [p for res in results for p in res.progress.float().cpu().tolist()]
    success = [s for res in results for s in res.success.cpu().tolist()]
    skills: dict[str, dict[str, float]] = {}
    for a in attempts:
        s = skills.setdefault(a.operator, {"attempts": 0, "successes": 0})
        s["attempts"] += 1
        s["successes"] += int(a.success)
    for op, value in skill_proficiency(attempts).items():
        skills[op]["proficiency"] = value
    return {
        "kind": "round",
        "round": r,
        "step": state.env_steps,
        "episodes": state.episodes,
        "progress_mean": sum(progress) / max(len(progress), 1),
        "success_rate": sum(success) / max(len(success), 1),
        "skills": skills,
        "failures": {f.operator: sum(g.operator == f.operator for g in failures) for f in failures},
        "trained": trained,
        "steps_by_kind": dict(state.steps),
        "wall_s": round(state.wall_s, 2),
    }


def save_state(run: RunDir, state: CurriculumState, buffers: OperatorBuffers) -> None:
    payload = {
        "round": state.round,
        "env_steps": state.env_steps,
        "episodes": state.episodes,
        "converged_streak": state.converged_streak,
        "converged": state.converged,
        "wall_s": state.wall_s,
        "metrics_lines": run.metrics_line_count(),
        "learners": {op: lr.state_dict() for op, lr in state.learners.items()},
        "learner_dims": {op: [lr.obs_dim, lr.act_dim] for op, lr in state.learners.items()},
        "pools": {op: p.state_dict() for op, p in state.pools.items()},
        "buffers": buffers.state_dict(),
        "torch_rng": torch.get_rng_state(),
        "steps_by_kind": dict(state.steps),
    }
    save_checkpoint(run.latest_checkpoint, payload, CHECKPOINT_KIND)


def load_state(
    run: RunDir, cfg: LeagueConfig, buffers: OperatorBuffers, device: Any
) -> CurriculumState:
    if not run.latest_checkpoint.is_file():
        raise RunError(f"{run.path}: no checkpoint to resume from ({run.latest_checkpoint})")
    data = load_checkpoint(run.latest_checkpoint, CHECKPOINT_KIND)
    state = CurriculumState(
        round=int(data["round"]),
        env_steps=int(data["env_steps"]),
        episodes=int(data["episodes"]),
        converged_streak=int(data["converged_streak"]),
        converged=bool(data["converged"]),
        wall_s=float(data["wall_s"]),
        metrics_lines=int(data["metrics_lines"]),
    )
    state.steps.update({k: int(v) for k, v in data.get("steps_by_kind", {}).items()})
    for op, sd in data["learners"].items():
        obs_dim, act_dim = data["learner_dims"][op]
        learner = SAC(int(obs_dim), int(act_dim), cfg.sac, device)
        learner.load_state_dict(sd)
        state.learners[op] = learner
    state.pools = {op: StartStatePool.from_state_dict(p) for op, p in data["pools"].items()}
    buffers.load_state_dict(data["buffers"])
    torch.set_rng_state(data["torch_rng"])
    run.truncate_metrics(state.metrics_lines)
    return state


def save_skills(
    run: RunDir, env: LeagueTaskEnv, state: CurriculumState, full_state: bool = False
) -> None:
    library = SkillLibrary(run.path / "skills")
    ops = {op.name: op for op in env.operators}
    for name, learner in state.learners.items():
        layout = SkillObservation(env, name, full_state).layout
        library.save(ops[name], learner, layout, type(env).__name__)


def run_curriculum(
    cfg: LeagueConfig,
    run: RunDir,
    resume: bool = False,
    progress: bool = True,
    on_round: Callable[[dict[str, Any]], None] | None = None,
) -> CurriculumState:
    """Alg. 1 until converged, out of rounds or out of budget; writes metrics + checkpoints."""
    torch.manual_seed(cfg.seed)
    env = make_execution_env(cfg)
    buffers = OperatorBuffers(cfg.sac.buffer_size, env.device, seed=cfg.seed)
    state = load_state(run, cfg, buffers, env.device) if resume else CurriculumState()
    init_learners(env, cfg, state)
    skills = skill_policies(env, cfg, state)
    approaches = make_primitives(cfg.execution, cfg.seed)
    skill_envs = SkillEnvs(cfg)
    cur = cfg.curriculum
    library = SkillLibrary(cfg.init_skills) if cfg.init_skills else None
    rehearse = {
        op.name
        for op in env.operators
        if cur.rehearse_loaded and library is not None and op.name in library
    } - set(cur.frozen)
    bar = tqdm(
        total=cur.budget_steps,
        initial=min(state.env_steps, cur.budget_steps),
        desc=f"LEAGUE {cfg.task}",
        unit="step",
        disable=not progress,
    )
    try:
        while (
            not state.converged
            and state.round < cur.max_rounds
            and state.env_steps < cur.budget_steps
        ):
            t0 = time.perf_counter()
            state.round += 1
            # -- N task executions (Alg. 2), failures into D
            results = _execute_round(env, skills, approaches, cfg, state, bool(rehearse))
            failures = [f for res in results for f in res.failures]
            planless = any(res.plan_errors for res in results)
            state.converged_streak = 0 if (failures or planless) else state.converged_streak + 1
            state.converged = state.converged_streak >= cur.converge_rounds
            # -- a loaded skill also pools the starts where it succeeds (rehearsal)
            _pool_rehearsals(env, state, results, rehearse, cur.pool_size)
            # -- train every skill that failed at least once, from its failure states
            trained = _train_failed(cfg, env, state, failures, buffers, skill_envs)
            state.wall_s += time.perf_counter() - t0
            record = _round_record(state.round, state, results, trained)
            record["primitives"] = approaches.stats()
            run.log(record)
            if cfg.eval.every_rounds and state.round % cfg.eval.every_rounds == 0:
                ev = evaluate_goal(
                    env, skills, cfg.goal, cfg.eval.episodes, cfg.eval.seed, cfg.execution
                )
                run.log(
                    {"kind": "eval", "round": state.round, "step": state.env_steps, **ev.record()}
                )
                record["eval_progress"] = ev.progress_mean
            save_skills(run, env, state, cur.full_state)
            save_state(run, state, buffers)
            bar.n = min(state.env_steps, cur.budget_steps)
            progress_mean, failed = f"{record['progress_mean']:.2f}", ",".join(trained) or "-"
            bar.set_postfix(round=state.round, progress=progress_mean, failed=failed)
            bar.refresh()
            if on_round is not None:
                on_round(record)
    finally:
        bar.close()
        approaches.close()
        skill_envs.close()
        env.close()
    return state


def _execute_round(
    env: Any,
    skills: dict[str, SkillPolicy],
    approaches: Any,
    cfg: LeagueConfig,
    state: CurriculumState,
    keep_success_states: bool,
) -> list[ExecutionResult]:
    """Exactly `episodes_per_round` task executions, whatever the batch size."""
    cur = cfg.curriculum
    results: list[ExecutionResult] = []
    done = 0
    while done < cur.episodes_per_round:
        n = env.num_envs
        take = min(n, cur.episodes_per_round - done)
        seeds = [cfg.seed * 1_000_000 + state.episodes + k for k in range(n)]
        env.reset(seed=seeds if n > 1 else seeds[0])
        mask = torch.arange(n, device=env.device) < take
        res = try_solve_task(env, skills, cfg.execution, approaches, keep_success_states, mask)
        results.append(res)
        state.episodes += take
        state.env_steps += res.env_steps
        state.steps["execution_policy"] += res.policy_steps
        state.steps["execution_primitive"] += res.primitive_steps
        done += take
    return results


def _pool_rehearsals(
    env: Any,
    state: CurriculumState,
    results: list[ExecutionResult],
    rehearse: set[str],
    pool_size: int,
) -> None:
    for a in (a for res in results for a in res.attempts):
        if a.operator in rehearse and a.state is not None:
            pool = state.pools.setdefault(
                a.operator, StartStatePool.for_env(env, a.operator, max_size=pool_size)
            )
            pool.add(a.state, [a.ground_op], approached=False, source="rehearse")


def _train_failed(
    cfg: LeagueConfig,
    env: Any,
    state: CurriculumState,
    failures: list,
    buffers: OperatorBuffers,
    skill_envs: SkillEnvs,
) -> list[str]:
    """Train every learned, unfrozen skill that failed this round from its pooled failures."""
    cur = cfg.curriculum
    trained: list[str] = []
    for op in sorted({f.operator for f in failures} - set(cur.scripted) - set(cur.frozen)):
        pool = state.pools.setdefault(op, StartStatePool.for_env(env, op, max_size=cur.pool_size))
        for f in (f for f in failures if f.operator == op):
            pool.add(f.state, [f.ground_op], approached=False, source=f"round{state.round}")
        learner = state.learners[op]
        policy, primitive = train_skill(cfg, op, pool, learner, buffers, False, skill_envs)
        if learner.anchor is not None:  # saved with the learner: a resumed run decays alike
            learner.anchor_weight *= cur.anchor_decay
        state.env_steps += policy
        state.steps["training_policy"] += policy
        state.steps["training_primitive"] += primitive
        trained.append(op)
    return trained
