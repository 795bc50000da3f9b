"""RL (SAC) baseline (paper Sec. IV-C): flat SAC on the whole task with the staged reward.

    repeat until out of budget:
        train SAC for K env steps on the FlatTaskEnv (full state, staged oracle-plan reward)
        every E rounds: evaluate the deterministic policy on the training goal (fixed seeds)
        log, save the policy, checkpoint

The learner is league_ms.learning.sac (the skills' learner, same hyper-parameters `cfg.sac`), one
policy for the whole task. A "round" is `curriculum.train_steps` env steps, so the budget, the
evaluation schedule and the metrics match a LEAGUE run with the same config. CRL
(league_ms.baselines.crl) is this loop with a reverse curriculum over the start states.

On the CPU the env runs in this process (num_envs=1): a sweep parallelises over runs, which uses
the cores better than splitting one run over worker processes; on a GPU it is one batched env.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import replace
from typing import Any, Protocol

import torch
from tqdm import tqdm

from league_ms.baselines.common import (
    BaselineState,
    EpisodeLog,
    RecordingEnv,
    config_from_dict,
    eval_due,
    fresh_metrics,
    load_policy,
    load_state,
    log_eval,
    out_of_budget,
    round_record,
    save_policy,
    save_state,
)
from league_ms.baselines.config import baselines_config
from league_ms.baselines.flat_env import StartSampler, evaluate_flat, flat_env_from_config
from league_ms.league.config import LeagueConfig
from league_ms.league.evaluation import GoalEvaluation
from league_ms.league.runs import RunDir
from league_ms.learning.replay_buffer import ReplayBuffer
from league_ms.learning.sac import SAC, SACConfig, train_sac

CHECKPOINT_KIND = "baseline-flat-sac"

TRAIN_SEED = 100_000_000
"""Training episodes reset with seeds TRAIN_SEED * (run seed + 1) + the learner's step count, so
they never coincide with the evaluation seeds (eval.seed + e)."""


class StartCurriculum(Protocol):
    """What CRL plugs into the flat SAC loop: a start sampler that learns from outcomes."""

    sampler: StartSampler

    def setup(self, flat: Any, progress: bool) -> int:
        """Prepare (e.g. record the start-state ladder); returns the env steps it used."""

    def on_done(self, tags: torch.Tensor, success: torch.Tensor) -> None: ...

    def record(self) -> dict[str, Any]:
        """Extra keys for the round record."""

    def state_dict(self) -> dict[str, Any]: ...

    def load_state_dict(self, state: dict[str, Any]) -> None: ...


def _sac_config(cfg: LeagueConfig) -> SACConfig:
    return replace(cfg.sac, seed=cfg.sac.seed + cfg.seed * 1000)


def run_flat_sac(
    cfg: LeagueConfig,
    run: RunDir,
    resume: bool = False,
    progress: bool = True,
    method: str = "sac",
    curriculum: StartCurriculum | None = None,
) -> BaselineState:
    """The flat SAC loop (module docstring); `curriculum` makes it CRL."""
    torch.manual_seed(cfg.seed)
    bcfg = baselines_config(cfg, run.path)
    sampler = curriculum.sampler if curriculum is not None else None
    flat = flat_env_from_config(cfg, bcfg, sampler)
    sac_cfg = _sac_config(cfg)
    learner = SAC(
        flat.obs_dim, flat.act_dim, sac_cfg, flat.device, flat.action_low, flat.action_high
    )
    buffer = ReplayBuffer(
        sac_cfg.buffer_size, flat.obs_dim, flat.act_dim, flat.device, f"{method}:task", cfg.seed
    )
    if resume:
        state, data = load_state(run, CHECKPOINT_KIND)
        learner.load_state_dict(data["learner"])
        buffer.load_state_dict(data["buffer"])
        if curriculum is not None:
            curriculum.load_state_dict(data["curriculum"])
    else:
        fresh_metrics(run)
        state = BaselineState()
        if curriculum is not None:
            state.env_steps += curriculum.setup(flat, progress)
    cur = cfg.curriculum
    bar = tqdm(
        total=cur.budget_steps,
        initial=min(state.env_steps, cur.budget_steps),
        desc=f"{method.upper()} {cfg.task}",
        unit="step",
        disable=not progress,
    )

    def policy(obs: torch.Tensor) -> torch.Tensor:
        return learner.act(obs, deterministic=True)

    try:
        while not out_of_budget(cfg, state):
            t0 = time.perf_counter()
            state.round += 1
            log = EpisodeLog()
            on_done = curriculum.on_done if curriculum is not None else None
            env = RecordingEnv(flat, log, on_done, seed_offset=TRAIN_SEED * (cfg.seed + 1))
            steps = max(min(cur.train_steps, cur.budget_steps - state.env_steps), flat.num_envs)
            before = learner.env_steps
            train_sac(env, sac_cfg, total_steps=steps, buffer=buffer, agent=learner, progress=False)
            state.env_steps += learner.env_steps - before
            state.episodes += len(log)
            state.wall_s += time.perf_counter() - t0
            extra = curriculum.record() if curriculum is not None else {}
            record = round_record(state, log, ["task"], **extra)
            run.log(record)
            if eval_due(cfg, state):
                ev = evaluate_flat(flat, policy, cfg.goal, cfg.eval.episodes, cfg.eval.seed)
                record["eval_progress"] = log_eval(run, state, ev)["progress_mean"]
            save_policy(run, method, "sac", learner, layout=flat.layout.to_json())
            payload: dict[str, Any] = {
                "learner": learner.state_dict(),
                "buffer": buffer.state_dict(),
            }
            if curriculum is not None:
                payload["curriculum"] = curriculum.state_dict()
            save_state(run, CHECKPOINT_KIND, state, payload)
            bar.n = min(state.env_steps, cur.budget_steps)
            bar.set_postfix(round=state.round, progress=f"{record['progress_mean']:.2f}")
            bar.refresh()
    finally:
        bar.close()
        flat.close()
    return state


def run_sac(
    cfg: LeagueConfig, run: RunDir, resume: bool = False, progress: bool = True
) -> BaselineState:
    """`league-ms train TASK --method sac`."""
    return run_flat_sac(cfg, run, resume, progress, method="sac")


def evaluate_run(
    run: RunDir, cfg: LeagueConfig, goals: Sequence[str], episodes: int, seed: int
) -> list[GoalEvaluation]:
    """The run's saved flat SAC policy (sac, crl) on each goal, from true initial states."""
    from league_ms.baselines.flat_env import flat_env_from_config

    flat = flat_env_from_config(cfg, baselines_config(cfg, run.path))
    try:
        data = load_policy(run, flat.device)
        sac_cfg = config_from_dict(SACConfig, data["config"])
        learner = SAC(flat.obs_dim, flat.act_dim, sac_cfg, flat.device)
        learner.load_state_dict(data["learner"])
        return [
            evaluate_flat(flat, lambda o: learner.act(o, deterministic=True), g, episodes, seed)
            for g in goals
        ]
    finally:
        flat.close()
