"""`league-ms bench retrain-loaded`: does a skill loaded from a library survive more training?

The setting of issue 15's "transfer must not destroy what it loads": a skill from one task's
library (StowHammer's Pick, say) is loaded into another task (MakeCoffee) and trained there, as
`league-ms train --init-skills` does, from a saved start-state pool of that task (its failure and
rehearsal states) and with a fresh replay buffer. For each anchor weight
(`SAC.anchor_to_current`, the curriculum's `anchor_loaded`) the skill is loaded afresh, its
deterministic policy is evaluated on the pool, and then `rounds` times: `train_steps` env steps
of SAC exactly as one curriculum round trains a failing skill (`train_skill`), evaluated again.

Evaluation resets from the pool with a fixed seed, so every evaluation of every weight starts
from the same states: a drop is the training's, not the draw's. The table and the PNG give the
success rate after each round per weight; the JSON keeps every row.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import torch
from rich.console import Console
from rich.table import Table
from tqdm import tqdm

from league_ms.envs.extract import SkillObservation
from league_ms.envs.start_pool import StartStatePool
from league_ms.learning.evaluate import evaluate_policy
from league_ms.learning.library import SkillLibrary
from league_ms.learning.replay_buffer import OperatorBuffers


class BenchRetrainLoadedError(ValueError):
    """A weight, round count or pool that the benchmark cannot use."""


@dataclass(frozen=True)
class BenchRetrainLoadedConfig:
    """Retrain a loaded skill from a saved pool with and without the anchor; success per round."""

    library: str = "skills/stow_hammer"
    """skill library the skill is loaded from (a folder of <operator>/manifest.json)"""
    skill: str = "Pick"
    """lifted operator whose skill is loaded and retrained"""
    task: str = "MakeCoffee"
    """task the skill is retrained in (its configs/<task>.yaml gives horizon, primitive, K)"""
    pool: str = "docs/training/transfer_without_collapse/make_coffee_pick_pool.pt"
    """start-state pool of `skill` in `task` (`StartStatePool.save`; a run's failures)"""
    anchors: tuple[float, ...] = (0.0, 1.0)
    """anchor weights to compare (0: the skill trains freely, as before the anchor existed)"""
    rounds: int = 3
    """training rounds per weight, `train_steps` env steps each"""
    train_steps: int | None = None
    """env steps per round (None: the task config's curriculum.train_steps)"""
    eval_episodes: int = 24
    """deterministic episodes per evaluation, drawn from the pool"""
    eval_seed: int = 123
    """seed of every evaluation's pool draws (the same states every time)"""
    seed: int = 0
    """seed of the replay buffer and the training env's resets"""
    out_dir: str = "docs/figures/retrain_loaded"
    """where retrain_loaded_<task>_<skill>.json / .png are written"""
    progress: bool = True

    def __post_init__(self) -> None:
        if not self.anchors:
            raise BenchRetrainLoadedError("anchors is empty: give at least one weight")
        bad = [w for w in self.anchors if not w >= 0]
        if bad:
            raise BenchRetrainLoadedError(f"anchors: {bad[0]} is not a weight >= 0")
        if self.rounds < 1:
            raise BenchRetrainLoadedError(f"rounds must be >= 1, got {self.rounds}")
        if self.eval_episodes < 1:
            raise BenchRetrainLoadedError(f"eval_episodes must be >= 1, got {self.eval_episodes}")


def run(cfg: BenchRetrainLoadedConfig) -> list[dict]:
    """One row per (weight, evaluation): round 0 is the skill as loaded."""
    from league_ms.league import curriculum
    from league_ms.league.commands import load_league_config, resolve_task

    task = resolve_task(cfg.task)
    league = load_league_config(task, None)
    if cfg.train_steps is not None:
        league = replace(league, curriculum=replace(league.curriculum, train_steps=cfg.train_steps))
    pool = StartStatePool.load(cfg.pool)
    if pool.operator != cfg.skill:
        raise BenchRetrainLoadedError(
            f"{cfg.pool}: a pool of {pool.operator} start states, not of {cfg.skill}"
        )
    env = curriculum.make_execution_env(league)
    try:
        pool.check_env(env)
        op = next((o for o in env.operators if o.name == cfg.skill), None)
        if op is None:
            raise BenchRetrainLoadedError(f"{cfg.task} has no operator {cfg.skill}")
        layout = SkillObservation(env, cfg.skill, False).layout
        device = env.device
    finally:
        env.close()
    library = SkillLibrary(cfg.library)
    envs = curriculum.SkillEnvs(league)
    rows: list[dict] = []
    bar = tqdm(total=len(cfg.anchors) * cfg.rounds, desc="retrain-loaded", disable=not cfg.progress)
    try:
        for weight in cfg.anchors:
            learner = library.load(op, layout, device).learner
            learner.anchor_to_current(weight)
            buffers = OperatorBuffers(learner.cfg.buffer_size, device, seed=cfg.seed)
            steps, wall = 0, 0.0
            for r in range(cfg.rounds + 1):
                if r > 0:
                    t0 = time.perf_counter()
                    policy, _ = curriculum.train_skill(
                        league, cfg.skill, pool, learner, buffers, False, envs
                    )
                    steps, wall = steps + policy, wall + time.perf_counter() - t0
                    bar.update(1)
                env_ = envs.get(cfg.skill, pool)
                try:
                    ev = evaluate_policy(
                        env_,
                        lambda o, lr=learner: lr.act(o, deterministic=True),
                        cfg.eval_episodes,
                        seed=cfg.eval_seed,
                    )
                finally:
                    envs.done(cfg.skill, env_)
                rows.append(
                    {
                        "anchor": weight,
                        "round": r,
                        "env_steps": steps,
                        "train_wall_s": round(wall, 1),
                        "success": ev.success_rate,
                        "episodes": ev.episodes,
                        "alpha": float(learner.alpha),
                    }
                )
                bar.set_postfix(anchor=weight, round=r, success=f"{ev.success_rate:.2f}")
    finally:
        bar.close()
        envs.close()
    return rows


def _plot(rows: list[dict], cfg: BenchRetrainLoadedConfig, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 3.5))
    for weight in cfg.anchors:
        mine = [r for r in rows if r["anchor"] == weight]
        label = "free (anchor 0)" if weight == 0 else f"anchor {weight:g}"
        ax.plot([r["env_steps"] for r in mine], [r["success"] for r in mine], "o-", label=label)
    ax.set_xlabel("env steps of retraining")
    ax.set_ylabel(f"success on the pool ({cfg.eval_episodes} episodes)")
    ax.set_ylim(-0.03, 1.03)
    ax.set_title(f"{cfg.library} {cfg.skill} retrained in {cfg.task}", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(cfg: BenchRetrainLoadedConfig) -> int:
    torch.set_num_threads(1)
    rows = run(cfg)
    out = Path(cfg.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stem = f"retrain_loaded_{cfg.task}_{cfg.skill}"
    (out / f"{stem}.json").write_text(
        json.dumps({"config": asdict(cfg), "rows": rows}, indent=2) + "\n"
    )
    _plot(rows, cfg, out / f"{stem}.png")
    table = Table(title=f"{cfg.skill} from {cfg.library}, retrained in {cfg.task}")
    table.add_column("anchor")
    for r in range(cfg.rounds + 1):
        table.add_column("loaded" if r == 0 else f"after round {r}")
    for weight in cfg.anchors:
        mine = sorted((r for r in rows if r["anchor"] == weight), key=lambda r: r["round"])
        table.add_row(f"{weight:g}", *(f"{r['success']:.2f}" for r in mine))
    Console().print(table)
    print(f"wrote {out / stem}.json and .png")
    return 0
