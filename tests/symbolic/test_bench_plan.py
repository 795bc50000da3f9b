"""`bench plan`: generated StowHammer problems and the benchmark rows."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

import pytest

from league_ms.bench.plan import BenchPlanConfig, ipc_tasks, main, stow_hammer_problem
from league_ms.symbolic.pddl import parse_problem, read_domain, write_problem
from league_ms.symbolic.search import plan_task

DOMAIN = Path(__file__).resolve().parents[2] / "examples/pddl/stow_hammer/domain.pddl"


@pytest.mark.parametrize("n", [1, 3])
def test_generated_problem_is_valid_pddl_with_a_4n_step_optimal_plan(n: int):
    domain = read_domain(DOMAIN)
    problem = stow_hammer_problem(domain, n, seed=7)
    assert parse_problem(write_problem(problem), domain) == problem
    assert len(problem.objects) == 2 * n and len(problem.goal) == 2 * n
    stowed = {a.objects[1].name for a in problem.goal if a.predicate.name == "InCabinet"}
    assert len(stowed) == n  # every hammer has its own cabinet
    result = plan_task(problem.task, list(domain.operators.values()), "astar", "hmax")
    assert len(result.plan) == 4 * n


def test_bench_rows_and_markdown(tmp_path: Path):
    out = tmp_path / "plan.md"
    rows = main(BenchPlanConfig(sizes=(2, 3), repeats=1, out=str(out)))
    assert [(r["n"], r["planner"]) for r in rows] == [
        (n, p) for n in (2, 3) for p in ("astar+hmax", "astar+hadd", "gbfs+hff")
    ]
    for r in rows:
        assert r["status"] == "ok"
        assert r["plan_length"] == 4 * r["n"]
        assert r["total_ms"] >= r["search_ms"] > 0 and r["grounding_ms"] > 0
    text = out.read_text().splitlines()
    assert text[0].startswith("| n | planner | status |") and len(text) == 2 + len(rows)


def test_a_planner_over_the_time_limit_is_reported_and_skipped_afterwards():
    rows = main(BenchPlanConfig(sizes=(6, 7), repeats=1, time_limit=0.0))
    assert {r["status"] for r in rows if r["n"] == 6} == {"timeout"}
    assert {r["status"] for r in rows if r["n"] == 7} == {"skipped"}
    assert all(r["plan_length"] is None for r in rows)


def test_bad_config_is_rejected():
    with pytest.raises(ValueError, match="repeats must be >= 1"):
        main(BenchPlanConfig(sizes=(2,), repeats=0))
    with pytest.raises(ValueError, match="at least one hammer"):
        stow_hammer_problem(read_domain(DOMAIN), 0)


@pytest.mark.slow
def test_speed_targets_of_the_issue():
    """n=2 under 5 ms end to end; n=8 A*+h_add under 1 s; n=12 GBFS+h_ff under 0.2 s."""
    rows = main(BenchPlanConfig(sizes=(2, 8, 12), repeats=3, time_limit=2.0))
    by = {(r["n"], r["planner"]): r for r in rows}
    assert all(by[2, p]["total_ms"] < 5 for p in ("astar+hmax", "astar+hadd", "gbfs+hff"))
    assert by[8, "astar+hadd"]["total_ms"] < 1000
    assert by[12, "gbfs+hff"]["total_ms"] < 200


# ------------------------------------------------------------------------------------------
# --ipc: a folder of IPC tasks, whole-process runs, a peer command

SUITE = Path(__file__).resolve().parent / "ipc"
PY = shlex.quote(sys.executable)


def test_ipc_tasks_pair_each_task_with_its_domain_file(tmp_path: Path):
    jobs = ipc_tasks(SUITE, ("pairs", "zeno"), n=2)
    assert [(d, t, f.name) for d, t, f, _ in jobs] == [
        ("pairs", "task01", "domain.pddl"),
        ("pairs", "task02", "domain.pddl"),
        ("zeno", "task01", "domain.pddl"),
        ("zeno", "task02", "domain.pddl"),
    ]
    numbered = tmp_path / "dom"
    numbered.mkdir()
    for n in ("01", "02"):
        (numbered / f"domain{n}.pddl").write_text("")
        (numbered / f"task{n}.pddl").write_text("")
    assert [f.name for *_, f, _ in ipc_tasks(tmp_path, n=5)] == ["domain01.pddl", "domain02.pddl"]
    with pytest.raises(ValueError, match="no domain folder 'nope'"):
        ipc_tasks(SUITE, ("nope",))


def test_ipc_coverage_times_and_a_peer_that_agrees(tmp_path: Path):
    peer = f"{PY} -m league_ms.cli plan {{domain}} {{problem}} --plan-out sas_plan"
    out, per_task = tmp_path / "ipc.md", tmp_path / "tasks.md"
    cfg = BenchPlanConfig(
        ipc=str(SUITE),
        ipc_domains=("links", "pairs"),
        ipc_tasks=2,
        ipc_time_limit=30,
        peer=peer,
        out=str(out),
        ipc_out=str(per_task),
    )
    rows = main(cfg)
    by = {(r["domain"], r["task"]): r for r in rows}
    assert by["links", "task01"]["status"] == "ok" and by["links", "task01"]["length"] == 1
    assert by["links", "task02"]["length"] == by["links", "task02"]["peer_length"] == 5
    assert by["pairs", "task02"]["status"] == "failed"  # unsolvable: exit code 1
    assert by["pairs", "task02"]["peer_status"] == "failed"
    assert all(r["wall_s"] > 0 and r["peer_wall_s"] > 0 for r in rows)
    assert by["links", "task01"]["ground_ops"] == 1
    table = out.read_text().splitlines()
    assert table[0].startswith("| domain | tasks | solved | peer solved |")
    assert [line.split(" | ")[:4] for line in table[2:]] == [
        ["| links", "2", "2", "2"],
        ["| pairs", "2", "1", "1"],
        ["| all", "4", "3", "3"],
    ]
    assert len(per_task.read_text().splitlines()) == 2 + 4


def test_ipc_peer_plans_are_validated_and_failures_counted(tmp_path: Path):
    bad = f"{PY} -c \"open('plan.txt', 'w').write('(link t2 t2)')\""
    rows = main(BenchPlanConfig(ipc=str(SUITE), ipc_domains=("links",), ipc_tasks=1, peer=bad))
    assert rows[0]["status"] == "ok" and rows[0]["peer_status"] == "invalid"
    silent = f"{PY} -c pass"
    rows = main(BenchPlanConfig(ipc=str(SUITE), ipc_domains=("links",), ipc_tasks=1, peer=silent))
    assert rows[0]["peer_status"] == "no plan file"
    rows = main(BenchPlanConfig(ipc=str(SUITE), ipc_domains=("links",), ipc_tasks=1))
    assert rows[0]["status"] == "ok" and rows[0]["peer_status"] is None
    rows = main(BenchPlanConfig(ipc=str(SUITE), ipc_domains=("blowup",), ipc_time_limit=0.5))
    assert rows[0]["status"] == "timeout" and rows[0]["length"] is None
    with pytest.raises(ValueError, match="ipc_tasks must be >= 1"):
        main(BenchPlanConfig(ipc=str(SUITE), ipc_tasks=0))
