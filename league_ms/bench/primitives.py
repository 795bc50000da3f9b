"""`league-ms bench primitives`: every operator's transition primitive, OMPL and scripted.

For each task and each operator the task declares a primitive for (`@transition`), start states
are collected along the oracle plan with the scripted skills (as the curriculum's would be, but
reproducible), and the primitive runs from each, once per mode. Reported per (task, operator,
mode): how often it reached its goal, the end error of the TCP (approach) or the held object
(carry) against the goal pose declared at the start (mean and max, mm and degrees), the control
steps it took, for OMPL how many envs it planned itself and why the rest fell back, and the wall
time per run (planning included).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import torch

from league_ms.bench.tables import report_table

COLUMNS: dict[str, str] = {
    "task": "task",
    "operator": "operator",
    "kind": "kind",
    "mode": "mode",
    "runs": "runs",
    "reached": "reached",
    "err_mm": "err mean mm",
    "err_mm_max": "max mm",
    "err_deg": "err mean deg",
    "err_deg_max": "max deg",
    "steps": "steps mean",
    "planned": "OMPL planned",
    "fallbacks": "fallback reasons",
    "ms": "ms per run",
}


@dataclass
class BenchPrimitivesConfig:
    """Run every declared transition primitive from scripted start states."""

    tasks: tuple[str, ...] = ("StackAtTarget-v0", "PegInHole-v0", "StowHammer-v0", "MakeCoffee-v0")
    states: int = 5
    """Start states per operator (one per episode seed)."""
    seed: int = 500
    """Episode seeds seed, seed + 1, ... (apart from training and evaluation seeds)."""
    modes: tuple[str, ...] = ("motion", "scripted")
    out: str | None = None
    """Also write the table as Markdown here."""
    progress: bool = True


def bench_task(task: str, cfg: BenchPrimitivesConfig) -> list[dict[str, Any]]:
    import tasks as _  # noqa: F401  (registers the envs)
    from league_ms.constants import APPROACH_HEIGHT
    from league_ms.envs.factory import make_task_env
    from league_ms.envs.primitives import make_primitive
    from league_ms.envs.start_pool import CollectConfig, collect_start_states
    from league_ms.envs.transitions import goal_error

    env = make_task_env(task)
    rows = []
    try:
        for op, spec in env.transitions.items():
            pool = collect_start_states(
                env, op, cfg.states, cfg.seed, CollectConfig(progress=cfg.progress)
            )
            for mode in cfg.modes:
                prim = make_primitive(env, op, mode)
                errs, t0 = [], time.perf_counter()
                for row, ground in enumerate(pool.ground_operators(env)):
                    env.set_state_dict(pool.rows([row], env.device), torch.arange(1))
                    ids = torch.tensor([env.ground_operator_index[ground]])
                    args = env.operator_args(env.ground_operator_ids(ids))
                    goal = env.transition_goal(op, args, APPROACH_HEIGHT)
                    prim(env, ids, torch.ones(1, dtype=torch.bool))
                    dp, da = goal_error(env, spec, goal, args)
                    errs.append((1000.0 * dp, da))
                seconds = time.perf_counter() - t0
                st = prim.stats
                prim.close()
                rows.append(
                    {
                        "task": task.split("-v")[0],
                        "operator": op,
                        "kind": spec.kind,
                        "mode": mode,
                        "runs": st.runs,
                        "reached": st.reached,
                        "err_mm": sum(e[0] for e in errs) / len(errs),
                        "err_mm_max": max(e[0] for e in errs),
                        "err_deg": sum(e[1] for e in errs) / len(errs),
                        "err_deg_max": max(e[1] for e in errs),
                        "steps": st.steps / max(st.runs, 1),
                        "planned": st.planned if mode == "motion" else None,
                        "fallbacks": ", ".join(f"{k} {v}" for k, v in st.fallback_reasons.items())
                        or "-",
                        "ms": 1000.0 * seconds / max(st.runs, 1),
                    }
                )
    finally:
        env.close()
    return rows


def main(cfg: BenchPrimitivesConfig) -> list[dict[str, Any]]:
    rows = [r for task in cfg.tasks for r in bench_task(task, cfg)]
    report_table(
        rows,
        COLUMNS,
        "transition primitives (league-ms bench primitives)",
        left=("task", "operator", "kind", "mode", "fallbacks"),
        digits=1,
        out=cfg.out,
    )
    return rows


if __name__ == "__main__":
    import tyro

    main(tyro.cli(BenchPrimitivesConfig))
