"""`league-ms bench plan`: grounding and search time of the task planner on scaled StowHammer.

The paper's StowHammer has 2 hammers and 2 cabinets; the generated problems keep its operators
(the bundled `examples/pddl/stow_hammer/domain.pddl`) and grow to n hammers and n cabinets, with
each hammer assigned to its own cabinet by a seeded permutation. Every optimal plan has 4n steps
(Pull, Pick, Place, Push per cabinet, one drawer open at a time). Each planner is timed
end to end (grounding + search) and a planner that exceeds the time limit is reported as
'timeout' and not retried at larger sizes.
"""

from __future__ import annotations

import random
import statistics
import time
from dataclasses import dataclass
from pathlib import Path

from rich.progress import Progress

from league_ms.bench.tables import report_table
from league_ms.symbolic.pddl import Domain, Problem, read_domain
from league_ms.symbolic.search import PlanningTimeout, plan_task
from league_ms.symbolic.structs import GroundAtom, Object

DEFAULT_DOMAIN = Path(__file__).resolve().parents[2] / "examples/pddl/stow_hammer/domain.pddl"

PLANNERS: tuple[tuple[str, str], ...] = (("astar", "hmax"), ("astar", "hadd"), ("gbfs", "hff"))
"""(search, heuristic) combinations that are measured."""

COLUMNS: dict[str, str] = {
    "n": "n",
    "planner": "planner",
    "status": "status",
    "plan_length": "len",
    "expanded": "expanded",
    "generated": "generated",
    "ground_ops": "ground ops",
    "grounding_ms": "ground ms",
    "search_ms": "search ms",
    "total_ms": "total ms",
}
"""Row keys and their table headers."""


@dataclass
class BenchPlanConfig:
    """Time the planner on StowHammer-like problems with n hammers and n cabinets."""

    sizes: tuple[int, ...] = (2, 4, 8, 12)
    """numbers of hammers (= numbers of cabinets) of the generated problems"""
    repeats: int = 5
    """timed runs per size and planner; the table reports medians"""
    seed: int = 0
    """seeds the hammer -> cabinet goal assignment"""
    time_limit: float = 5.0
    """seconds one search may take before it counts as 'timeout'"""
    out: str | None = None
    """if set, also write the table as markdown to this path"""
    domain: str = str(DEFAULT_DOMAIN)
    """PDDL domain with the StowHammer predicates and operators"""


def stow_hammer_problem(domain: Domain, n: int, seed: int = 0) -> Problem:
    """n hammers on the table, n closed cabinets; goal: hammer i in cabinet perm(i), all closed."""
    if n < 1:
        raise ValueError(f"stow_hammer_problem: need at least one hammer, got n={n}")
    for name in ("hammer", "cabinet"):
        if name not in domain.types:
            raise ValueError(f"domain {domain.name} has no type {name!r}")
    needed = ("HandEmpty", "AllClosed", "OnTable", "Closed", "InCabinet")
    for name in needed:
        if name not in domain.predicates:
            raise ValueError(f"domain {domain.name} has no predicate {name!r}")
    p = domain.predicates
    hammers = [Object(f"hammer{i}", domain.types["hammer"]) for i in range(n)]
    cabinets = [Object(f"cabinet{i}", domain.types["cabinet"]) for i in range(n)]
    perm = list(range(n))
    random.Random(seed * 1_000_003 + n).shuffle(perm)
    init = {GroundAtom(p["HandEmpty"], ()), GroundAtom(p["AllClosed"], ())}
    init |= {GroundAtom(p["OnTable"], (h,)) for h in hammers}
    init |= {GroundAtom(p["Closed"], (c,)) for c in cabinets}
    goal = {GroundAtom(p["InCabinet"], (h, cabinets[perm[i]])) for i, h in enumerate(hammers)}
    goal |= {GroundAtom(p["Closed"], (c,)) for c in cabinets}
    return Problem(
        name=f"stow_{n}_hammers",
        domain_name=domain.name,
        objects={o.name: o for o in hammers + cabinets},
        init=frozenset(init),
        goal=frozenset(goal),
        constants=dict(domain.constants),
    )


def _measure(problem: Problem, domain: Domain, search: str, heuristic: str, cfg: BenchPlanConfig):
    """Median timings over cfg.repeats runs, or None when a run times out."""
    operators = list(domain.operators.values())
    runs = []
    for _ in range(cfg.repeats):
        t0 = time.perf_counter()
        try:
            result = plan_task(
                problem.task, operators, search, heuristic, time_limit=cfg.time_limit
            )
        except PlanningTimeout:
            return None
        runs.append((result, time.perf_counter() - t0))
    result = runs[0][0]
    return {
        "plan_length": len(result.plan),
        "expanded": result.expanded,
        "generated": result.generated,
        "ground_ops": result.num_ground_operators,
        "grounding_ms": statistics.median(r.grounding_time_s for r, _ in runs) * 1e3,
        "search_ms": statistics.median(r.search_time_s for r, _ in runs) * 1e3,
        "total_ms": statistics.median(t for _, t in runs) * 1e3,
    }


def main(cfg: BenchPlanConfig) -> list[dict]:
    """Run the benchmark; print a table, optionally write it as markdown, return the rows."""
    if cfg.repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {cfg.repeats}")
    domain = read_domain(cfg.domain)
    rows: list[dict] = []
    timed_out: set[tuple[str, str]] = set()
    jobs = [(n, combo) for n in cfg.sizes for combo in PLANNERS]
    with Progress(transient=True) as progress:
        bar = progress.add_task("bench plan", total=len(jobs))
        for n, (search, heuristic) in jobs:
            planner = f"{search}+{heuristic}"
            progress.update(bar, description=f"n={n} {planner}")
            row: dict = {c: None for c in COLUMNS} | {"n": n, "planner": planner}
            if (search, heuristic) in timed_out:
                row["status"] = "skipped"
            else:
                problem = stow_hammer_problem(domain, n, cfg.seed)
                stats = _measure(problem, domain, search, heuristic, cfg)
                if stats is None:
                    timed_out.add((search, heuristic))
                    row["status"] = "timeout"
                else:
                    row |= stats
                    row["status"] = "ok"
            rows.append(row)
            progress.advance(bar)

    report_table(
        rows,
        COLUMNS,
        f"bench plan: StowHammer, n hammers + n cabinets (seed {cfg.seed}, "
        f"median of {cfg.repeats}, time limit {cfg.time_limit:g} s)",
        left=("planner", "status"),
        min_width=112,
        digits=2,
        out=cfg.out,
    )
    return rows


if __name__ == "__main__":
    import tyro

    main(tyro.cli(BenchPlanConfig))
