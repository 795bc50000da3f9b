"""`league-ms bench plan`: the task planner on scaled StowHammer, or on a folder of IPC tasks.

The paper's StowHammer has 2 hammers and 2 cabinets; the generated problems keep its operators
(the bundled `examples/pddl/stow_hammer/domain.pddl`) and grow to n hammers and n cabinets, with
each hammer assigned to its own cabinet by a seeded permutation. Every optimal plan has 4n steps
(Pull, Pick, Place, Push per cabinet, one drawer open at a time). Each planner is timed
end to end (grounding + search) and a planner that exceeds the time limit is reported as
'timeout' and not retried at larger sizes.

With `--ipc DIR` it runs every domain folder of DIR instead (`domain.pddl` or `domainNN.pddl`
next to `taskNN.pddl`, the layout of the IPC benchmark collections): each task is planned by
`league-ms plan` in a fresh process, so the time is the whole process (start-up, parsing,
grounding, search), and optionally by a peer command given on the command line, e.g.
`--peer "pyperplan -s astar -H hmax {domain} {problem}"`, run the same way in a scratch folder
holding copies of the two files (where a peer writes its plan file). Every plan either writes
is replayed by the independent validator (`league_ms.symbolic.validate`). The table gives per
domain the coverage (valid plans), the median wall time of each planner and the median of the
per-task time ratios on the tasks both solve, plus league_ms's grounding time and the summed
plan lengths of both on the tasks both solve (of league_ms on those it solves, without a peer).
A planner stopped by its time limit counts as 'timeout'.
"""

from __future__ import annotations

import random
import re
import shlex
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from rich.progress import Progress

from league_ms.bench.tables import report_table
from league_ms.symbolic.pddl import Domain, PDDLError, Problem, read_domain, read_problem
from league_ms.symbolic.search import PlanningTimeout, plan_task
from league_ms.symbolic.structs import GroundAtom, Object
from league_ms.symbolic.validate import PlanFormatError, read_plan, validate_plan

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
    ipc: str | None = None
    """folder of IPC domain folders (domain.pddl or domainNN.pddl + taskNN.pddl): run those"""
    ipc_domains: tuple[str, ...] = ()
    """with --ipc: only these domain folders (default: all)"""
    ipc_tasks: int = 5
    """with --ipc: the first this many tasks of each domain"""
    ipc_time_limit: float = 60.0
    """with --ipc: seconds one planner process may take on one task"""
    search: str = "astar"
    """with --ipc: league-ms plan's search"""
    heuristic: str = "hmax"
    """with --ipc: league-ms plan's heuristic"""
    peer: str | None = None
    """with --ipc: a peer planner's command; {domain} and {problem} stand for the two files
    (appended when absent); it runs in a scratch folder with copies of both, and a plan file
    it writes there is validated"""
    ipc_out: str | None = None
    """with --ipc: also write the per-task rows as markdown to this path"""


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
    if cfg.ipc is not None:
        return ipc_main(cfg)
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


# --------------------------------------------------------------------------------------------
# IPC tasks

IPC_COLUMNS: dict[str, str] = {
    "domain": "domain",
    "tasks": "tasks",
    "solved": "solved",
    "peer_solved": "peer solved",
    "median_s": "median s",
    "peer_median_s": "peer median s",
    "ratio": "time ratio",
    "grounding_ms": "ground ms",
    "length": "len",
    "peer_length": "peer len",
}
"""Per-domain row keys and their table headers (ratio: median of per-task ours / peer)."""

TASK_COLUMNS: dict[str, str] = {
    "domain": "domain",
    "task": "task",
    "status": "status",
    "length": "len",
    "wall_s": "wall s",
    "grounding_ms": "ground ms",
    "ground_ops": "ground ops",
    "peer_status": "peer status",
    "peer_length": "peer len",
    "peer_wall_s": "peer wall s",
}
"""Per-task row keys and their table headers."""

_STATS = re.compile(r"ground operators (\d+), grounding ([0-9.]+) ms")
_LIMIT = re.compile(r"no plan: (time|memory) limit of")


def ipc_tasks(folder: str | Path, domains: tuple[str, ...] = (), n: int = 5):
    """[(domain name, task name, domain file, task file)] for the first n tasks of each domain
    folder (or of the named ones), in name order."""
    root = Path(folder)
    if not root.is_dir():
        raise ValueError(f"--ipc {folder}: not a folder")
    names = list(domains) or sorted(p.name for p in root.iterdir() if p.is_dir())
    out = []
    for name in names:
        d = root / name
        if not d.is_dir():
            raise ValueError(f"--ipc {folder}: no domain folder {name!r}")
        tasks = sorted(d.glob("task*.pddl"))[:n]
        if not tasks:
            raise ValueError(f"{d}: no taskNN.pddl files")
        for t in tasks:
            number = t.stem.removeprefix("task")
            dfile = d / f"domain{number}.pddl"
            if not dfile.exists():
                dfile = d / "domain.pddl"
            if not dfile.exists():
                raise ValueError(f"{t}: neither domain{number}.pddl nor domain.pddl next to it")
            out.append((name, t.stem, dfile, t))
    return out


def _validate(dfile: Path, tfile: Path, plan_text: str, where: str) -> tuple[bool, int | None]:
    """(valid, length) of a plan text for a task; (False, None) when it cannot be read."""
    try:
        domain = read_domain(dfile)
        problem = read_problem(tfile, domain)
        steps = read_plan(plan_text, where)
    except (PDDLError, PlanFormatError, OSError):
        return False, None
    check = validate_plan(domain, problem, steps)
    return check.valid, len(steps)


def _run(cmd: list[str], cwd: str | None, timeout: float) -> tuple[str, float, str, str]:
    """(status, wall seconds, stdout, stderr): status 'done', 'failed' or 'timeout'."""
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return "timeout", time.perf_counter() - t0, "", ""
    except OSError as e:
        return "failed", time.perf_counter() - t0, "", str(e)
    wall = time.perf_counter() - t0
    return ("done" if proc.returncode == 0 else "failed"), wall, proc.stdout, proc.stderr


def _ours(cfg: BenchPlanConfig, dfile: Path, tfile: Path, scratch: Path) -> dict:
    plan_file = scratch / "league_ms.plan"
    cmd = [sys.executable, "-m", "league_ms.cli", "plan", str(dfile), str(tfile)]
    cmd += ["--search", cfg.search, "--heuristic", cfg.heuristic, "--no-validate"]
    cmd += ["--time-limit", str(cfg.ipc_time_limit), "--plan-out", str(plan_file)]
    status, wall, out, err = _run(cmd, None, cfg.ipc_time_limit + 10)
    if status == "failed" and _LIMIT.search(err):
        status = "timeout"  # its own --time-limit (or memory limit) stopped it
    row: dict = {"status": status, "wall_s": wall, "length": None}
    row |= {"grounding_ms": None, "ground_ops": None}
    m = _STATS.search(out)
    if m:
        row["ground_ops"], row["grounding_ms"] = int(m.group(1)), float(m.group(2))
    if status == "done" and plan_file.exists():
        valid, length = _validate(dfile, tfile, plan_file.read_text(), str(plan_file))
        row["status"], row["length"] = ("ok" if valid else "invalid"), length
    elif status == "done":
        row["status"] = "failed"
    return row


def _peer(cfg: BenchPlanConfig, dfile: Path, tfile: Path, scratch: Path) -> dict:
    assert cfg.peer is not None
    d, t = scratch / dfile.name, scratch / tfile.name
    if dfile.name == tfile.name:  # never: domain*.pddl vs task*.pddl, but keep both
        d = scratch / f"domain_{dfile.name}"
    shutil.copyfile(dfile, d)
    shutil.copyfile(tfile, t)
    words = shlex.split(cfg.peer)
    if not any("{domain}" in w or "{problem}" in w for w in words):
        words += ["{domain}", "{problem}"]
    cmd = [w.replace("{domain}", str(d)).replace("{problem}", str(t)) for w in words]
    status, wall, _, _ = _run(cmd, str(scratch), cfg.ipc_time_limit)
    row: dict = {"peer_status": status, "peer_wall_s": wall, "peer_length": None}
    if status != "done":
        return row
    plans = sorted(p for p in scratch.iterdir() if p.is_file() and p not in (d, t))
    for p in plans:
        try:
            text = p.read_text()
        except (OSError, UnicodeDecodeError):
            continue
        valid, length = _validate(dfile, tfile, text, str(p))
        if length is not None:
            row["peer_status"], row["peer_length"] = ("ok" if valid else "invalid"), length
            return row
    row["peer_status"] = "no plan file"
    return row


def _median(values: list[float]) -> float | None:
    return statistics.median(values) if values else None


def _sum(values: list[int]) -> int | None:
    return sum(values) if values else None


def _domain_row(name: str, rows: list[dict], with_peer: bool) -> dict:
    ok = [r for r in rows if r["status"] == "ok"]
    both = [r for r in ok if r.get("peer_status") == "ok"]
    out = {
        "domain": name,
        "tasks": len(rows),
        "solved": len(ok),
        "peer_solved": sum(r.get("peer_status") == "ok" for r in rows) if with_peer else None,
        "median_s": _median([r["wall_s"] for r in ok]),
        "peer_median_s": (
            _median([r["peer_wall_s"] for r in rows if r.get("peer_status") == "ok"])
            if with_peer
            else None
        ),
        "ratio": _median([r["wall_s"] / r["peer_wall_s"] for r in both]) if with_peer else None,
        "grounding_ms": _median([r["grounding_ms"] for r in ok if r["grounding_ms"] is not None]),
        "length": _sum([r["length"] for r in (both if with_peer else ok)]),
        "peer_length": _sum([r["peer_length"] for r in both]) if with_peer else None,
    }
    return out


def ipc_main(cfg: BenchPlanConfig) -> list[dict]:
    """Plan every IPC task of cfg.ipc (and with cfg.peer, the peer too); print the per-domain
    table (plus an 'all' row), optionally write it (cfg.out) and the per-task rows
    (cfg.ipc_out) as markdown; return the per-task rows."""
    if cfg.ipc_tasks < 1:
        raise ValueError(f"ipc_tasks must be >= 1, got {cfg.ipc_tasks}")
    if cfg.ipc_time_limit <= 0:
        raise ValueError(f"ipc_time_limit must be > 0, got {cfg.ipc_time_limit}")
    assert cfg.ipc is not None
    jobs = ipc_tasks(cfg.ipc, cfg.ipc_domains, cfg.ipc_tasks)
    rows: list[dict] = []
    with Progress(transient=True) as progress, tempfile.TemporaryDirectory() as tmp:
        bar = progress.add_task("bench plan --ipc", total=len(jobs))
        for i, (name, task, dfile, tfile) in enumerate(jobs):
            progress.update(bar, description=f"{name} {task}")
            scratch = Path(tmp) / f"{i}"
            scratch.mkdir()
            row: dict = {"domain": name, "task": task} | _ours(cfg, dfile, tfile, scratch)
            if cfg.peer is not None:
                peer_dir = scratch / "peer"
                peer_dir.mkdir()
                row |= _peer(cfg, dfile, tfile, peer_dir)
            else:
                row |= {"peer_status": None, "peer_length": None, "peer_wall_s": None}
            rows.append(row)
            progress.advance(bar)
    with_peer = cfg.peer is not None
    names = list(dict.fromkeys(r["domain"] for r in rows))
    table = [_domain_row(n, [r for r in rows if r["domain"] == n], with_peer) for n in names]
    table.append(_domain_row("all", rows, with_peer))
    peer = f"; peer: {cfg.peer}" if with_peer else ""
    report_table(
        table,
        IPC_COLUMNS,
        f"bench plan --ipc: league-ms plan --search {cfg.search} --heuristic {cfg.heuristic}, "
        f"whole process, first {cfg.ipc_tasks} tasks per domain, "
        f"{cfg.ipc_time_limit:g} s each{peer}",
        left=("domain",),
        min_width=120,
        digits=2,
        out=cfg.out,
    )
    if cfg.ipc_out is not None:
        path = Path(cfg.ipc_out)
        path.parent.mkdir(parents=True, exist_ok=True)
        from league_ms.bench.tables import markdown_table

        path.write_text(markdown_table(rows, TASK_COLUMNS, digits=3))
    return rows


if __name__ == "__main__":
    import tyro

    main(tyro.cli(BenchPlanConfig))
