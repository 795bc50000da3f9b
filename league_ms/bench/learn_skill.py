"""`league-ms bench learn --skill Pick --task StackAtTarget`: learning one skill in a SkillEnv.

Each algorithm trains the lifted operator's skill from start states at the transition primitive's
end pose (0.04 m above the object, paper Sec. III-B) on `workers` CPU processes
(`gymnasium.vector.AsyncVectorEnv`, one num_envs=1 SkillEnv each). Start states are collected by
the task's scripted skills along the oracle plan (`collect_start_states`) and approached once
up front; the evaluation states come from other seeds than the training states.

Every `eval_every` env steps the deterministic policy (tanh of the mean action) runs
`eval_episodes` episodes on the held-out states in this process. The table reports the env steps
and the training wall time (evaluation excluded) at which that success rate first reached 50 %
and 80 %, or "not reached within budget"; the PNG shows success vs env steps per algorithm.
"""

from __future__ import annotations

import functools
import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import torch
from rich.console import Console
from rich.table import Table

from league_ms.envs.factory import SkillEnvSpec, make_skill_vec_env, make_task_env
from league_ms.envs.primitives import make_primitive
from league_ms.envs.skill_env import ApproachMode, SkillEnv, SkillEnvConfig
from league_ms.envs.start_pool import (
    CollectConfig,
    StartStatePool,
    approach_start_states,
    collect_start_states,
)
from league_ms.learning.evaluate import evaluate_policy
from league_ms.learning.ppo import PPO, PPOConfig, train_ppo
from league_ms.learning.sac import SAC, SACConfig, train_sac
from league_ms.learning.training import TrainProgress

THRESHOLDS = (0.5, 0.8)
"""Success rates whose first crossing the table reports."""

EVAL_SEED_OFFSET = 1_000_000
"""Evaluation start states are collected from seeds seed + this (never used for training)."""


class BenchLearnSkillError(ValueError):
    """The benchmark was configured with an unknown algorithm, task or an empty budget."""


def default_sac() -> SACConfig:
    """SAC sized for a 2-core CPU: 2x256 MLPs, a short warm-up, one update per two env steps.

    The entropy temperature starts at 0.1, not 1: rewards are R_psi - 1 in [-1, 0] per step,
    and with alpha = 1 the entropy bonus of the 5-D action swamps them until autotuning has
    brought alpha down, which takes thousands of updates at lr 3e-4.
    """
    return SACConfig(
        hidden=(256, 256),
        gamma=0.95,
        batch_size=256,
        learning_starts=2_000,
        buffer_size=200_000,
        init_alpha=0.1,
        updates_per_step=0.5,
    )


def default_ppo() -> PPOConfig:
    """PPO for 2 CPU workers: long rollouts per env, few minibatches, more epochs."""
    return PPOConfig(
        hidden=(256, 256),
        num_steps=200,
        gamma=0.95,
        gae_lambda=0.95,
        num_minibatches=4,
        update_epochs=8,
        normalize_obs=True,
        target_kl=0.2,
    )


@dataclass
class BenchLearnSkillConfig:
    """Train one skill of a task with SAC and PPO on CPU workers; time to 50 % / 80 % success."""

    skill: str = "Pick"
    """lifted operator whose skill is learned"""
    task: str = "StackAtTarget"
    """task whose env (`<task>-v0`) provides the states, reward and effects"""
    algos: tuple[str, ...] = ("sac", "ppo")
    """learners to compare (sac, ppo)"""
    budget_steps: int = 40_000
    """env steps per algorithm (summed over workers)"""
    workers: int = 2
    """CPU worker processes (one simulator each)"""
    seed: int = 0
    """seeds start-state collection, learners and evaluation"""
    out_dir: str = "docs/figures"
    """where learn_<task>_<skill>.png and the .json rows are written"""
    horizon: int = 25
    """skill horizon H (policy steps per episode; a scripted Pick from the approach pose
    needs 11-13)"""
    train_states: int = 200
    """start states of the training pool"""
    eval_states: int = 40
    """held-out start states of the evaluation pool"""
    eval_every: int = 2_000
    """env steps between evaluations"""
    eval_episodes: int = 20
    """episodes per evaluation"""
    approach: ApproachMode = ApproachMode.SCRIPTED
    """transition primitive that brings the start states to the approach pose (none: raw)"""
    stop_at: float | None = None
    """stop an algorithm early once its evaluation success reaches this (None: full budget)"""
    threads: int = 1
    """torch threads of this (learner + evaluation) process"""
    progress: bool = True
    """progress bars"""
    sac: SACConfig = field(default_factory=default_sac)
    """SAC hyper-parameters"""
    ppo: PPOConfig = field(default_factory=default_ppo)
    """PPO hyper-parameters"""


@dataclass
class EvalPoint:
    env_steps: int
    train_s: float
    """training wall time so far (evaluations excluded)"""
    success: float
    """deterministic-policy success rate on the held-out states"""
    train_success: float
    """training episodes' success rate since the previous report (stochastic policy)"""


@dataclass
class AlgoResult:
    algo: str
    curve: list[EvalPoint]
    env_steps: int
    train_s: float
    eval_s: float
    updates: int

    def first(self, thr: float) -> EvalPoint | None:
        return next((p for p in self.curve if p.success >= thr), None)

    def row(self) -> dict[str, Any]:
        out: dict[str, Any] = {"algo": self.algo}
        for thr in THRESHOLDS:
            p = self.first(thr)
            key = f"{round(thr * 100)}"
            out[f"steps_to_{key}"] = None if p is None else p.env_steps
            out[f"seconds_to_{key}"] = None if p is None else round(p.train_s, 1)
        best = max((p.success for p in self.curve), default=0.0)
        out |= {
            "final_success": self.curve[-1].success if self.curve else 0.0,
            "best_success": best,
            "env_steps": self.env_steps,
            "train_s": round(self.train_s, 1),
            "eval_s": round(self.eval_s, 1),
            "env_steps_per_s": round(self.env_steps / max(self.train_s, 1e-9), 1),
            "updates_per_s": round(self.updates / max(self.train_s, 1e-9), 1),
        }
        return out


def build_pools(
    cfg: BenchLearnSkillConfig, env: Any
) -> tuple[StartStatePool, StartStatePool, float]:
    """(train pool, eval pool, seconds): scripted collection, then the approach primitive."""
    t0 = time.perf_counter()
    collect = CollectConfig(progress=cfg.progress)
    pools = []
    for n, seed in ((cfg.train_states, cfg.seed), (cfg.eval_states, cfg.seed + EVAL_SEED_OFFSET)):
        pool = collect_start_states(env, cfg.skill, n, seed, collect)
        prim = make_primitive(env, cfg.skill, cfg.approach.value, seed=cfg.seed)
        if prim is not None:
            pool, _ = approach_start_states(env, pool, prim, cfg.approach.value, cfg.progress)
        pools.append(pool)
    return pools[0], pools[1], time.perf_counter() - t0


class _Evaluator:
    """Callback of the training loops: evaluate every `every` steps, time training apart."""

    def __init__(
        self,
        env: SkillEnv,
        policy: Callable[[torch.Tensor], torch.Tensor],
        cfg: BenchLearnSkillConfig,
        algo: str = "",
        log: Callable[[str], None] | None = None,
    ) -> None:
        self.env, self.policy, self.cfg = env, policy, cfg
        self.algo, self.log = algo, log
        self.curve: list[EvalPoint] = []
        self.next_eval = cfg.eval_every
        self.eval_s = 0.0
        self.t0 = time.perf_counter()

    def train_s(self) -> float:
        return time.perf_counter() - self.t0 - self.eval_s

    def __call__(self, p: TrainProgress) -> bool:
        if p.env_steps < self.next_eval:
            return False
        self.next_eval = p.env_steps + self.cfg.eval_every
        train_s = self.train_s()
        t = time.perf_counter()
        # the same seed every time: the same start states, so the curve compares like with like
        res = evaluate_policy(self.env, self.policy, self.cfg.eval_episodes, seed=self.cfg.seed)
        self.eval_s += time.perf_counter() - t
        self.curve.append(EvalPoint(p.env_steps, train_s, res.success_rate, p.success_rate))
        if self.log is not None:
            self.log(
                f"{self.algo} {p.env_steps:>7d} steps {train_s:7.1f} s: eval success "
                f"{res.success_rate:.2f} (train episodes {p.success_rate:.2f}, return "
                f"{res.return_mean:.2f}, length {res.length_mean:.1f})"
            )
        return self.cfg.stop_at is not None and res.success_rate >= self.cfg.stop_at


def _skill_config(cfg: BenchLearnSkillConfig) -> SkillEnvConfig:
    # success = the operator's effects, as when the recorded numbers were taken
    return SkillEnvConfig(operator=cfg.skill, horizon=cfg.horizon, verify="effects")


def run_algo(
    algo: str,
    cfg: BenchLearnSkillConfig,
    train_pool: StartStatePool,
    eval_env: SkillEnv,
    log: Callable[[str], None] | None = print,
) -> AlgoResult:
    """Train one algorithm from scratch on `cfg.workers` processes and evaluate it on the way."""
    spec = SkillEnvSpec(train_pool, _skill_config(cfg), env_id=f"{cfg.task}-v0")
    vec = make_skill_vec_env(spec, cfg.workers)
    try:
        if algo == "sac":
            sac_cfg = SACConfig(**{**asdict(cfg.sac), "seed": cfg.seed})
            agent: SAC | PPO = SAC(
                vec.obs_dim, vec.act_dim, sac_cfg, "cpu", vec.action_low, vec.action_high
            )
            ev = _Evaluator(eval_env, lambda o: agent.act(o, deterministic=True), cfg, algo, log)
            train_sac(
                vec,
                sac_cfg,
                cfg.budget_steps,
                callback=ev,
                progress=cfg.progress,
                agent=agent,
                log_every=min(cfg.eval_every, 1_000),
            )
        elif algo == "ppo":
            ppo_cfg = PPOConfig(**{**asdict(cfg.ppo), "seed": cfg.seed})
            agent = PPO(vec.obs_dim, vec.act_dim, ppo_cfg, "cpu", vec.action_low, vec.action_high)
            ev = _Evaluator(eval_env, lambda o: agent.act(o, deterministic=True), cfg, algo, log)
            train_ppo(
                vec, ppo_cfg, cfg.budget_steps, callback=ev, progress=cfg.progress, agent=agent
            )
        else:
            raise BenchLearnSkillError(f"unknown algorithm {algo!r} (sac, ppo)")
        train_s = ev.train_s()
        if not ev.curve or ev.curve[-1].env_steps < agent.env_steps:  # final evaluation
            ev.next_eval = 0
            ev(_final_progress(agent.env_steps))
        return AlgoResult(algo, ev.curve, agent.env_steps, train_s, ev.eval_s, agent.num_updates)
    finally:
        vec.close()


def _final_progress(env_steps: int) -> TrainProgress:
    nan = float("nan")
    return TrainProgress("", env_steps, 0, 0, nan, nan, 0.0, 0.0, 0.0)


def replot(record_path: str | Path, png_path: str | Path | None = None) -> Path:
    """Redraw the learning-curve PNG from the .json record a run wrote (no training)."""
    record_path = Path(record_path)
    record = json.loads(record_path.read_text())
    results = [
        AlgoResult(algo, [EvalPoint(**p) for p in curve], 0, 0.0, 0.0, 0)
        for algo, curve in record["curves"].items()
    ]
    cfg = record["config"]
    png = Path(png_path) if png_path is not None else record_path.with_suffix(".png")
    return plot_curves(results, png, _title(cfg))


def _title(cfg: dict[str, Any]) -> str:
    return (
        f"bench learn: {cfg['skill']} in {cfg['task']} from the approach pose\n"
        f"{cfg['workers']} CPU workers, budget {cfg['budget_steps']} env steps, seed {cfg['seed']}"
    )


def plot_curves(results: list[AlgoResult], path: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    for r in results:
        xs = [p.env_steps for p in r.curve]
        ax.plot(xs, [p.success for p in r.curve], marker="o", ms=3, label=f"{r.algo.upper()}")
    for thr in THRESHOLDS:
        ax.axhline(thr, color="grey", lw=0.6, ls=":")
    ax.set_xlabel("env steps (both workers)")
    ax.set_ylabel("success rate (held-out starts, deterministic)")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def _cell(v: Any, unit: str = "") -> str:
    if v is None:
        return "not reached within budget"
    if isinstance(v, float):
        return f"{v:.2f}{unit}"
    return f"{v}{unit}"


def main(cfg: BenchLearnSkillConfig) -> list[dict[str, Any]]:
    """Run the benchmark: print the table, write the PNG and JSON rows, return the rows."""
    if cfg.budget_steps <= 0:
        raise BenchLearnSkillError(f"budget_steps must be > 0, got {cfg.budget_steps}")
    unknown = sorted(set(cfg.algos) - {"sac", "ppo"})
    if unknown:
        raise BenchLearnSkillError(f"unknown algorithm(s) {unknown} (sac, ppo)")
    torch.set_num_threads(cfg.threads)
    console = Console()
    console.width = max(console.width, 120)
    env = make_task_env(f"{cfg.task}-v0")
    try:
        train_pool, eval_pool, pool_s = build_pools(cfg, env)
        console.print(
            f"start states: {len(train_pool)} train / {len(eval_pool)} eval "
            f"({cfg.approach.value} approach) in {pool_s:.1f} s"
        )
        eval_env = SkillEnv(env, eval_pool, _skill_config(cfg), seed=cfg.seed)
        log = functools.partial(console.print, highlight=False)
        results = [run_algo(a, cfg, train_pool, eval_env, log) for a in cfg.algos]
    finally:
        env.close()
    rows = [r.row() for r in results]
    config = {k: (v.value if hasattr(v, "value") else v) for k, v in asdict(cfg).items()}
    title = _title(config)
    table = Table(title=title.replace("\n", ", "))
    for header in ("algo", "steps to 50%", "time to 50%", "steps to 80%", "time to 80%"):
        table.add_column(header)
    for header in ("final", "best", "env steps", "train s", "steps/s", "updates/s"):
        table.add_column(header, justify="right")
    for r in rows:
        table.add_row(
            r["algo"],
            _cell(r["steps_to_50"]),
            _cell(r["seconds_to_50"], " s"),
            _cell(r["steps_to_80"]),
            _cell(r["seconds_to_80"], " s"),
            _cell(r["final_success"]),
            _cell(r["best_success"]),
            str(r["env_steps"]),
            _cell(r["train_s"]),
            _cell(r["env_steps_per_s"]),
            _cell(r["updates_per_s"]),
        )
    console.print(table)
    out = Path(cfg.out_dir)
    stem = f"learn_{cfg.task}_{cfg.skill}"
    png = plot_curves(results, out / f"{stem}.png", title)
    record = {
        "config": config,
        "rows": rows,
        "curves": {r.algo: [asdict(p) for p in r.curve] for r in results},
    }
    (out / f"{stem}.json").write_text(json.dumps(record, indent=1, default=str) + "\n")
    console.print(f"learning curves: {png}")
    return rows


if __name__ == "__main__":
    import tyro

    main(tyro.cli(BenchLearnSkillConfig))
