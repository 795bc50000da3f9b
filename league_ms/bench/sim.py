"""`league-ms bench sim`: env steps/s of the LEAGUE tasks beside ManiSkill's closest tasks.

All envs run in one process with state observations, `render_backend="none"` and random actions
of the same distribution: the LEAGUE tasks get uniform 5-DoF actions [dx, dy, dz, dyaw, grip] in
[-1, 1]; the ManiSkill peers (StackCube-v1, PegInsertionSide-v1) run the same controller
(`pd_ee_target_delta_pose`) with those actions mapped by `five_dof_to_ee_delta_pose`, so the
ratio isolates what our tasks add per step (atom tensor, operator reward, task progress, features
in the observation). Each env resets every `episode_steps` steps; step time and reset time are
measured apart (PegInsertionSide rebuilds its scene on every CPU reset). The envs take turns in
chunks of `chunk` steps and the table reports medians over rounds, which keeps the ratios fair
on a shared, loaded machine.
"""

from __future__ import annotations

import statistics
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import gymnasium as gym
import torch
from rich.console import Console
from rich.progress import Progress
from rich.table import Table

from league_ms.envs import control

PEERS: dict[str, dict] = {
    "StackCube-v1": {"robot_uids": "panda"},
    "PegInsertionSide-v1": {"robot_uids": "panda_wristcam"},
}
"""ManiSkill tasks measured beside ours, with the robot each supports."""

REFERENCE = "StackCube-v1"
"""Ratios are steps/s relative to this task."""


@dataclass
class BenchSimConfig:
    """Measure env steps/s of LEAGUE tasks and ManiSkill peers in one process."""

    tasks: tuple[str, ...] = (
        "StackAtTarget-v0",
        "PegInHole-v0",
        "StowHammer-v0",
        "MakeCoffee-v0",
        "StackThreeAtTarget-v0",
        "StowObject-v0",
        "StackCube-v1",
        "PegInsertionSide-v1",
    )
    """env ids to measure (LEAGUE tasks and/or ManiSkill tasks)"""
    steps: int = 200
    """timed env steps per env and round"""
    rounds: int = 3
    """interleaved measurement rounds; the table reports medians"""
    episode_steps: int = 100
    """steps between resets (resets are timed separately)"""
    chunk: int = 10
    """steps one env runs before the next env takes over (interleaving against load drift)"""
    backend: Literal["cpu", "gpu"] = "cpu"
    """physx_cpu (num_envs must be 1) or physx_cuda"""
    num_envs: int = 1
    """parallel envs per task (GPU backend)"""
    seed: int = 0
    """seeds resets and the random actions"""
    out: str | None = None
    """if set, also write the table as markdown to this path"""


def _make(env_id: str, cfg: BenchSimConfig) -> gym.Env:
    import mani_skill.envs  # noqa: F401  (registers the peers)

    import tasks  # noqa: F401  (registers the LEAGUE tasks)

    kwargs: dict = {
        "obs_mode": "state",
        "render_backend": "none",
        "num_envs": cfg.num_envs,
        "sim_backend": "physx_cuda" if cfg.backend == "gpu" else "physx_cpu",
    }
    if env_id in PEERS:
        kwargs |= PEERS[env_id] | {"control_mode": control.BASE_CONTROL_MODE}
    return gym.make(env_id, **kwargs)


def _is_league(env: gym.Env) -> bool:
    return getattr(env.unwrapped, "control_mode", None) == control.FIVE_DOF_CONTROL_MODE


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


class _Timer:
    """Steps one env in chunks and accumulates its step and reset time."""

    def __init__(self, env: gym.Env, cfg: BenchSimConfig, seed: int) -> None:
        self.env, self.cfg, self.seed = env, cfg, seed
        self.league = _is_league(env)
        self.gen = torch.Generator().manual_seed(seed)
        self.i = 0
        self.step_s = self.reset_s = 0.0
        self.resets = 0

    def run(self, n: int) -> None:
        base = self.env.unwrapped
        dev = base.device
        for _ in range(n):
            if self.i % self.cfg.episode_steps == 0:
                _sync(dev)
                t0 = time.perf_counter()
                self.env.reset(seed=self.seed + self.i)
                _sync(dev)
                self.reset_s += time.perf_counter() - t0
                self.resets += 1
            a5 = torch.rand((base.num_envs, control.ACTION_DIM), generator=self.gen) * 2 - 1
            action = (a5 if self.league else control.five_dof_to_ee_delta_pose(a5)).to(dev)
            _sync(dev)
            t0 = time.perf_counter()
            self.env.step(action)
            _sync(dev)
            self.step_s += time.perf_counter() - t0
            self.i += 1


def main(cfg: BenchSimConfig) -> list[dict]:
    """Run the benchmark; print a table, optionally write it as markdown, return the rows."""
    if cfg.backend == "cpu" and cfg.num_envs != 1:
        raise ValueError(
            "the CPU backend runs one env per process (num_envs=1); use --backend gpu for more"
        )
    if cfg.steps < 1 or cfg.rounds < 1 or cfg.episode_steps < 1:
        raise ValueError("steps, rounds and episode_steps must be >= 1")
    envs = {}
    with Progress(transient=True) as progress:
        bar = progress.add_task("building envs", total=len(cfg.tasks))
        for env_id in cfg.tasks:
            envs[env_id] = _make(env_id, cfg)
            progress.advance(bar)
    times: dict[str, list[tuple[float, float]]] = {k: [] for k in envs}
    chunk = max(1, min(cfg.chunk, cfg.steps))
    with Progress(transient=True) as progress:
        bar = progress.add_task("bench sim", total=cfg.rounds * cfg.steps * len(envs))
        for r in range(cfg.rounds):
            timers = {k: _Timer(e, cfg, cfg.seed + 1000 * r) for k, e in envs.items()}
            done = 0
            while done < cfg.steps:  # interleave chunks so load changes hit every env alike
                n = min(chunk, cfg.steps - done)
                for env_id, timer in timers.items():
                    progress.update(bar, description=f"round {r + 1}: {env_id}")
                    timer.run(n)
                    progress.advance(bar, n)
                done += n
            for env_id, t in timers.items():
                times[env_id].append((t.step_s, t.reset_s / max(t.resets, 1)))
    rows = []
    n = cfg.num_envs
    for env_id, env in envs.items():
        step_s = statistics.median(t for t, _ in times[env_id])
        reset_s = statistics.median(t for _, t in times[env_id])
        resets = -(-cfg.steps // cfg.episode_steps)
        rows.append(
            {
                "task": env_id,
                "control": "pd_ee_5dof" if _is_league(env) else control.BASE_CONTROL_MODE,
                "steps_per_s": n * cfg.steps / step_s,
                "reset_ms": reset_s * 1e3,
                "with_resets": n * cfg.steps / (step_s + resets * reset_s),
            }
        )
        env.close()
    ref = next((r for r in rows if r["task"] == REFERENCE), None)
    for r in rows:
        r["ratio"] = r["steps_per_s"] / ref["steps_per_s"] if ref else None
        r["ratio_with_resets"] = r["with_resets"] / ref["with_resets"] if ref else None
    _print(rows, cfg)
    if cfg.out is not None:
        out = Path(cfg.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(markdown_table(rows, cfg))
    return rows


COLUMNS = {
    "task": "task",
    "control": "control",
    "steps_per_s": "steps/s",
    "ratio": f"x {REFERENCE}",
    "reset_ms": "reset ms",
    "with_resets": "steps/s incl. resets",
    "ratio_with_resets": "x (incl. resets)",
}


def _cell(v: object) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.2f}" if v < 10 else f"{v:.0f}"
    return str(v)


def _title(cfg: BenchSimConfig) -> str:
    return (
        f"bench sim: {cfg.backend} backend, num_envs={cfg.num_envs}, state obs, render none, "
        f"random actions, median of {cfg.rounds} rounds x {cfg.steps} steps, reset every "
        f"{cfg.episode_steps} steps"
    )


def markdown_table(rows: list[dict], cfg: BenchSimConfig) -> str:
    lines = [_title(cfg), "", "| " + " | ".join(COLUMNS.values()) + " |"]
    lines.append("|" + "---|" * len(COLUMNS))
    lines += ["| " + " | ".join(_cell(r[c]) for c in COLUMNS) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def _print(rows: list[dict], cfg: BenchSimConfig) -> None:
    table = Table(title=_title(cfg))
    for key, header in COLUMNS.items():
        table.add_column(header, justify="left" if key in ("task", "control") else "right")
    for r in rows:
        table.add_row(*(_cell(r[c]) for c in COLUMNS))
    console = Console()
    console.width = max(console.width, 120)
    console.print(table)


if __name__ == "__main__":
    import tyro

    main(tyro.cli(BenchSimConfig))
