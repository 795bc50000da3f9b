"""`league-ms bench learn`: learner throughput against plain torch, and time-to-success.

Throughput: SAC gradient updates/s (batch 256, 3x256 MLPs, twin critics, actor, temperature)
and PPO minibatch updates/s, each against a plain-torch reference loop of the same network
sizes written the way a CleanRL-style script writes it (two separate critic MLPs, one optimiser
per network, sequential critic-then-actor backward passes, a Python loop for the Polyak update),
measured in the same process, interleaved round by round so that background load on a shared
machine hits both alike. The ratio ours/reference is what the table is about; the single
3x256 MLP step is the floor one network costs.

Time-to-success: env steps and wall time until the training episodes' success rate first
reaches each threshold, for any env factory (`time_to_success`); `main` runs it on the toy
PointReach problem. The simulator skill (`--skill Pick --task StackAtTarget`) plugs in by
passing a SkillEnv factory to `time_to_success`.
"""

from __future__ import annotations

import json
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import torch
from rich.console import Console
from rich.table import Table

from league_ms.bench.learn_peer import ReferencePPO, ReferenceSAC
from league_ms.learning.ppo import PPO, PPOBatch, PPOConfig, train_ppo
from league_ms.learning.replay_buffer import ReplayBuffer
from league_ms.learning.sac import SAC, SACConfig, train_sac
from league_ms.learning.toy_envs import PointReach, PointReachConfig
from league_ms.learning.training import TrainProgress
from league_ms.learning.vec_env import BatchedEnv


@dataclass
class BenchLearnConfig:
    """Learner throughput (SAC / PPO updates/s vs plain torch) and toy time-to-success."""

    device: str = "cpu"
    """torch device of the learners"""
    threads: int | None = 1
    """torch intra-op threads (None keeps torch's default). 1 by default: on this 2-core machine
    the learner shares the cores with env workers, and 2-thread rates collapse once the cores
    are oversubscribed, while 1-thread rates degrade gracefully"""
    obs_dim: int = 42
    """observation size of the throughput networks (PickCube's state obs is 42)"""
    act_dim: int = 5
    """action size (the 5-DoF [dx, dy, dz, dyaw, grip] control)"""
    hidden: tuple[int, ...] = (256, 256, 256)
    """hidden layers of every network"""
    batch_size: int = 256
    """SAC minibatch"""
    ppo_minibatch: int = 800
    """PPO minibatch rows (ManiSkill's default: 512 envs x 50 steps / 32 minibatches)"""
    seconds: float = 1.0
    """timed seconds per measurement and round"""
    rounds: int = 7
    """interleaved rounds; the table reports medians of rates and of per-round ratios"""
    toy: bool = True
    """also measure time-to-success of SAC and PPO on the toy PointReach problem"""
    toy_sac_steps: int = 30_000
    """env-step budget of the toy SAC run"""
    toy_ppo_steps: int = 400_000
    """env-step budget of the toy PPO run"""
    thresholds: tuple[float, ...] = (0.5, 0.8)
    """success rates whose first crossing is reported"""
    seed: int = 0
    out: str | None = None
    """if set, write all results as JSON to this path"""
    plot: str | None = None
    """if set, write the toy learning curves as PNG to this path"""


def _rate(step: Callable[[], Any], seconds: float, device: torch.device) -> float:
    """Calls of `step` per second over about `seconds` (after a short warm-up)."""
    for _ in range(10):
        step()
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    n, t0 = 0, time.perf_counter()
    while True:
        for _ in range(10):
            step()
        n += 10
        if device.type == "cuda":
            torch.cuda.synchronize(device)
        dt = time.perf_counter() - t0
        if dt >= seconds:
            return n / dt


def _interleaved(
    fns: dict[str, Callable[[], Any]], cfg: BenchLearnConfig
) -> dict[str, list[float]]:
    """Rates of every function, measured round-robin `cfg.rounds` times (paired per round)."""
    device = torch.device(cfg.device)
    samples: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(cfg.rounds):
        for name, fn in fns.items():
            samples[name].append(_rate(fn, cfg.seconds, device))
    return samples


def learner_throughput(cfg: BenchLearnConfig) -> dict[str, Any]:
    """Updates/s of our SAC and PPO and of their plain-torch references (same sizes).

    Medians over rounds, per-round ratios' medians (`*_ratio`) and the raw `samples`.
    """
    dev = torch.device(cfg.device)
    g = torch.Generator().manual_seed(cfg.seed)
    d, a = cfg.obs_dim, cfg.act_dim
    buf = ReplayBuffer(100_000, d, a, dev, seed=cfg.seed)
    n = 20_000
    buf.add(
        torch.randn(n, d, generator=g).to(dev),
        (torch.rand(n, a, generator=g) * 2 - 1).to(dev),
        torch.rand(n, generator=g).to(dev),
        torch.randn(n, d, generator=g).to(dev),
        (torch.rand(n, generator=g) < 0.05).float().to(dev),
    )
    sac = SAC(d, a, SACConfig(hidden=cfg.hidden, batch_size=cfg.batch_size, seed=cfg.seed), dev)
    ref_sac = ReferenceSAC(d, a, cfg.hidden, cfg.device)

    def ours_sac() -> None:
        sac.update(buf.sample(cfg.batch_size))

    def ref_sac_step() -> None:
        b = buf.sample(cfg.batch_size)
        ref_sac.update(b.obs, b.action, b.reward, b.next_obs, b.terminated)

    mlp_net = ReferenceSAC(d, a, cfg.hidden, cfg.device).q1
    mlp_opt = torch.optim.Adam(mlp_net.parameters(), lr=3e-4)

    def one_mlp() -> None:
        b = buf.sample(cfg.batch_size)
        loss = (mlp_net(torch.cat([b.obs, b.action], -1)).view(-1) - b.reward).square().mean()
        mlp_opt.zero_grad()
        loss.backward()
        mlp_opt.step()

    m = cfg.ppo_minibatch
    ppo = PPO(d, a, PPOConfig(hidden=cfg.hidden, seed=cfg.seed), dev)
    ref_ppo = ReferencePPO(d, a, cfg.hidden, cfg.device)
    rows = 32 * m
    obs = torch.randn(rows, d, generator=g).to(dev)
    act = torch.randn(rows, a, generator=g).to(dev)
    logp = (torch.randn(rows, generator=g) - 3).to(dev)
    adv, ret, val = (torch.randn(rows, generator=g).to(dev) for _ in range(3))
    cursor = [0]

    def _mb() -> slice:
        cursor[0] = (cursor[0] + m) % rows
        return slice(cursor[0], cursor[0] + m) if cursor[0] + m <= rows else slice(0, m)

    def ours_ppo() -> None:
        s = _mb()
        ppo.update(PPOBatch(obs[s], act[s], logp[s], adv[s], ret[s], val[s]))

    def ref_ppo_step() -> None:
        s = _mb()
        ref_ppo.update(obs[s], act[s], logp[s], adv[s], ret[s])

    samples = _interleaved(
        {
            "sac_updates_per_s": ours_sac,
            "sac_reference_updates_per_s": ref_sac_step,
            "single_mlp_steps_per_s": one_mlp,
            "ppo_updates_per_s": ours_ppo,
            "ppo_reference_updates_per_s": ref_ppo_step,
        },
        cfg,
    )
    rates: dict[str, Any] = {k: statistics.median(v) for k, v in samples.items()}
    rates["samples"] = samples
    # ratios per round (ours and reference measured back to back), then the median
    for algo in ("sac", "ppo"):
        ours, ref = samples[f"{algo}_updates_per_s"], samples[f"{algo}_reference_updates_per_s"]
        rates[f"{algo}_ratio"] = statistics.median(o / r for o, r in zip(ours, ref, strict=True))
    return rates


# --------------------------------------------------------------------------- time to success


@dataclass
class TimeToSuccess:
    """When a training run first reached each success threshold (None: not within budget)."""

    algorithm: str
    thresholds: tuple[float, ...]
    env_steps_to: dict[str, int | None]
    seconds_to: dict[str, float | None]
    total_env_steps: int
    total_seconds: float
    final_success_rate: float
    curve: list[dict[str, float]] = field(default_factory=list)


def time_to_success(
    make_env: Callable[[], BatchedEnv],
    algorithm: str,
    algo_cfg: SACConfig | PPOConfig,
    max_env_steps: int,
    thresholds: Sequence[float] = (0.5, 0.8),
    log_every: int = 2_000,
    progress: bool = False,
) -> TimeToSuccess:
    """Train `algorithm` ("sac" | "ppo") on `make_env()` until the top threshold or the budget.

    Success is the training episodes' success rate per report (episodes finished since the
    previous report: every `log_every` env steps for SAC, every rollout for PPO). Wall time is
    training time from the first env step, so env construction is not counted.
    """
    thresholds = tuple(sorted(thresholds))
    reached: dict[str, tuple[int, float]] = {}
    curve: list[dict[str, float]] = []

    def callback(p: TrainProgress) -> bool:
        curve.append(
            {
                "env_steps": p.env_steps,
                "seconds": p.elapsed_s,
                "success_rate": p.success_rate,
                "return_mean": p.return_mean,
            }
        )
        for thr in thresholds:
            if f"{thr:g}" not in reached and p.success_rate >= thr:
                reached[f"{thr:g}"] = (p.env_steps, p.elapsed_s)
        return len(reached) == len(thresholds)

    env = make_env()
    try:
        if algorithm == "sac":
            if not isinstance(algo_cfg, SACConfig):
                raise TypeError(f"time_to_success: sac needs a SACConfig, got {type(algo_cfg)}")
            result = train_sac(
                env,
                algo_cfg,
                max_env_steps,
                callback=callback,
                progress=progress,
                log_every=log_every,
            )
        elif algorithm == "ppo":
            if not isinstance(algo_cfg, PPOConfig):
                raise TypeError(f"time_to_success: ppo needs a PPOConfig, got {type(algo_cfg)}")
            result = train_ppo(env, algo_cfg, max_env_steps, callback=callback, progress=progress)
        else:
            raise ValueError(f"time_to_success: unknown algorithm {algorithm!r} (sac or ppo)")
    finally:
        env.close()
    keys = [f"{t:g}" for t in thresholds]
    return TimeToSuccess(
        algorithm=algorithm,
        thresholds=thresholds,
        env_steps_to={k: reached[k][0] if k in reached else None for k in keys},
        seconds_to={k: reached[k][1] if k in reached else None for k in keys},
        total_env_steps=result.final.env_steps,
        total_seconds=result.final.elapsed_s,
        final_success_rate=result.final.success_rate,
        curve=curve,
    )


TOY_SAC = SACConfig(
    hidden=(64, 64),
    gamma=0.8,
    actor_lr=1e-3,
    critic_lr=1e-3,
    alpha_lr=1e-3,
    init_alpha=0.05,
    learning_starts=1_000,
    updates_per_step=0.25,
    buffer_size=100_000,
)
"""The toy setting of tests/learning/test_sac.py."""
TOY_PPO = PPOConfig(
    hidden=(64, 64), num_steps=30, num_minibatches=4, update_epochs=4, gamma=0.9, lr=1e-3
)
"""The toy setting of tests/learning/test_ppo.py."""


def plot_curves(results: Sequence[TimeToSuccess], path: str | Path, title: str) -> Path:
    """Success rate over env steps, one line per run, threshold lines dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=120)
    for r in results:
        xs = [c["env_steps"] for c in r.curve]
        ax.plot(xs, [c["success_rate"] for c in r.curve], label=r.algorithm.upper())
    for thr in results[0].thresholds if results else ():
        ax.axhline(thr, color="grey", lw=0.8, ls="--")
    ax.set(xlabel="env steps", ylabel="training success rate", title=title, ylim=(-0.02, 1.02))
    if results:
        ax.legend()
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def _fmt(x: float | None, unit: str = "") -> str:
    if x is None:
        return "-"
    return f"{x:,.0f}{unit}" if abs(x) >= 100 else f"{x:.1f}{unit}"


def _throughput_table(cfg: BenchLearnConfig, rates: dict[str, Any]) -> Table:
    hid = "x".join(map(str, cfg.hidden))
    table = Table(
        title=f"bench learn: updates/s on {cfg.device} ({torch.get_num_threads()} threads), "
        f"MLPs {hid}, obs {cfg.obs_dim}, act {cfg.act_dim}, "
        f"median of {cfg.rounds} x {cfg.seconds:g} s"
    )
    for col in ("learner", "batch", "league_ms /s", "plain torch /s", "ratio"):
        table.add_column(col, justify="left" if col == "learner" else "right")
    table.add_row(
        "SAC update (2 critics + actor + alpha)",
        str(cfg.batch_size),
        _fmt(rates["sac_updates_per_s"]),
        _fmt(rates["sac_reference_updates_per_s"]),
        f"{rates['sac_ratio']:.2f}x",
    )
    table.add_row(
        "PPO minibatch update",
        str(cfg.ppo_minibatch),
        _fmt(rates["ppo_updates_per_s"]),
        _fmt(rates["ppo_reference_updates_per_s"]),
        f"{rates['ppo_ratio']:.2f}x",
    )
    table.add_row(
        "one MLP fwd/bwd/Adam (floor)",
        str(cfg.batch_size),
        "",
        _fmt(rates["single_mlp_steps_per_s"]),
        "",
    )
    return table


def _toy_runs(cfg: BenchLearnConfig, console: Console) -> list[Any]:
    toy_cfg = PointReachConfig(num_envs=16, horizon=30)
    runs = []
    with console.status("bench learn: toy SAC"):
        runs.append(
            time_to_success(
                lambda: PointReach(toy_cfg, seed=cfg.seed),
                "sac",
                SACConfig(**{**TOY_SAC.__dict__, "seed": cfg.seed}),
                cfg.toy_sac_steps,
                cfg.thresholds,
                log_every=1_000,
            )
        )
    ppo_env = PointReachConfig(num_envs=64, horizon=30)
    with console.status("bench learn: toy PPO"):
        runs.append(
            time_to_success(
                lambda: PointReach(ppo_env, seed=cfg.seed),
                "ppo",
                PPOConfig(**{**TOY_PPO.__dict__, "seed": cfg.seed}),
                cfg.toy_ppo_steps,
                cfg.thresholds,
            )
        )
    return runs


def _toy_table(cfg: BenchLearnConfig, runs: list[Any]) -> Table:
    toy = Table(title="bench learn: time to success on PointReach-2D (training episodes)")
    toy.add_column("algo")
    toy.add_column("envs", justify="right")
    for thr in cfg.thresholds:
        toy.add_column(f"steps to {thr:.0%}", justify="right")
        toy.add_column(f"s to {thr:.0%}", justify="right")
    toy.add_column("final success", justify="right")
    for r, envs in zip(runs, (16, 64), strict=True):
        cells = []
        for k in r.env_steps_to:
            cells += [_fmt(r.env_steps_to[k]), _fmt(r.seconds_to[k], " s")]
        toy.add_row(r.algorithm.upper(), str(envs), *cells, f"{r.final_success_rate:.2f}")
    return toy


def main(cfg: BenchLearnConfig) -> dict[str, Any]:
    """Run the benchmark; print the tables, optionally write JSON and the curve PNG."""
    if cfg.threads is not None:
        torch.set_num_threads(cfg.threads)
    console = Console()
    results: dict[str, Any] = {
        "config": {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(cfg).items()},
        "torch_threads": torch.get_num_threads(),
        "torch_version": torch.__version__,
    }
    with console.status("bench learn: learner throughput"):
        rates = learner_throughput(cfg)
    results["throughput"] = rates
    console.print(_throughput_table(cfg, rates))

    if cfg.toy:
        runs = _toy_runs(cfg, console)
        results["toy"] = [asdict(r) for r in runs]
        console.print(_toy_table(cfg, runs))
        if cfg.plot:
            console.print(f"learning curves -> {plot_curves(runs, cfg.plot, 'PointReach-2D')}")
    if cfg.out:
        Path(cfg.out).parent.mkdir(parents=True, exist_ok=True)
        Path(cfg.out).write_text(json.dumps(results, indent=2) + "\n")
        console.print(f"results -> {cfg.out}")
    return results
