"""`league-ms` command line: a thin dispatcher; each subcommand is a typed config + a function.

Subcommands are imported lazily, so `league-ms plan` does not pay for importing the simulator.
tyro parses the arguments of the chosen subcommand only (tyro at the edge, nowhere else).
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Annotated

import tyro

# name -> (module, config class, entry function, one-line help)
COMMANDS: dict[str, tuple[str, str, str, str]] = {
    "plan": ("league_ms.cli", "PlanConfig", "plan_main", "plan a PDDL problem and print the plan"),
    "tasks": ("league_ms.league.commands", "TasksConfig", "tasks_main", "registered tasks"),
    "train": (
        "league_ms.league.commands",
        "TrainConfig",
        "train_main",
        "train skills (LEAGUE or a baseline)",
    ),
    "eval": ("league_ms.league.commands", "EvalCLIConfig", "eval_main", "evaluate skills per goal"),
    "solve": ("league_ms.league.commands", "SolveConfig", "solve_main", "plan + execute once"),
    "demo": ("league_ms.league.commands", "DemoConfig", "demo_main", "the shipped-skills demo"),
    "real": ("league_ms.real.cli", "RealConfig", "real_main", "real-robot loop (or --dry-run)"),
    "sweep": ("league_ms.sweep.cli", "SweepConfig", "sweep_main", "tasks x methods x seeds"),
    "report": ("league_ms.sweep.cli", "ReportConfig", "report_main", "paper figures from a sweep"),
    "tensorboard": (
        "league_ms.league.tensorboard",
        "TensorBoardConfig",
        "tensorboard_main",
        "export runs' metrics to TensorBoard",
    ),
}
BENCH: dict[str, tuple[str, str, str, str]] = {
    "plan": (
        "league_ms.bench.plan",
        "BenchPlanConfig",
        "main",
        "grounding + search on scaled tasks",
    ),
    "sim": ("league_ms.bench.sim", "BenchSimConfig", "main", "env steps/s vs ManiSkill peers"),
    "motion": ("league_ms.bench.motion", "BenchMotionConfig", "main", "OMPL approach motions"),
    "learn": ("league_ms.bench.learn", "BenchLearnConfig", "main", "learner throughput"),
    "learn-skill": (
        "league_ms.bench.learn_skill",
        "BenchLearnSkillConfig",
        "main",
        "SAC/PPO time to 50/80 % success on a skill in the simulator",
    ),
    "perception": (
        "league_ms.bench.perception",
        "BenchPerceptionConfig",
        "main",
        "AprilTag detection time and pose error",
    ),
}


@dataclass(frozen=True)
class PlanConfig:
    """Plan a PDDL problem with the league_ms planner."""

    domain: Annotated[str, tyro.conf.Positional]
    """path of the PDDL domain file"""
    problem: Annotated[str, tyro.conf.Positional]
    """path of the PDDL problem file"""
    search: str = "astar"
    """search algorithm: astar, gbfs or bfs"""
    heuristic: str = "hmax"
    """heuristic: hmax (admissible), hadd or hff"""
    node_limit: int | None = None
    """stop with PlanningTimeout after this many expanded nodes"""
    time_limit: float | None = None
    """stop with PlanningTimeout after this many seconds"""


def plan_main(cfg: PlanConfig) -> int:
    from league_ms.symbolic.pddl import PDDLError, read_domain, read_problem
    from league_ms.symbolic.search import PlanningFailure, PlanningTimeout, plan_task

    try:
        domain = read_domain(cfg.domain)
        problem = read_problem(cfg.problem, domain)
        result = plan_task(
            problem.task,
            list(domain.operators.values()),
            search=cfg.search,
            heuristic=cfg.heuristic,
            node_limit=cfg.node_limit,
            time_limit=cfg.time_limit,
        )
    except (OSError, PDDLError, ValueError) as e:
        print(f"league-ms plan: error: {e}", file=sys.stderr)
        return 2
    except (PlanningFailure, PlanningTimeout) as e:
        print(f"league-ms plan: no plan: {e}", file=sys.stderr)
        return 1
    print(f"plan ({len(result.plan)} steps) for {problem.name} [{cfg.search} + {cfg.heuristic}]:")
    for i, op in enumerate(result.plan, 1):
        print(f"  {i:2d}. {op}")
    print(
        f"length {len(result.plan)}, expanded {result.expanded}, generated {result.generated}, "
        f"ground operators {result.num_ground_operators}, grounding "
        f"{result.grounding_time_s * 1e3:.2f} ms, search {result.search_time_s * 1e3:.2f} ms"
    )
    return 0


def _usage(table: dict[str, tuple[str, str, str, str]], prog: str) -> str:
    width = max(len(n) for n in table)
    lines = [f"usage: {prog} COMMAND [ARGS...]  (COMMAND --help for its options)", "", "commands:"]
    lines += [f"  {name:<{width}}  {row[3]}" for name, row in table.items()]
    if table is COMMANDS:
        lines.append(f"  {'bench':<{width}}  benchmarks: {', '.join(BENCH)}")
    return "\n".join(lines)


def _dispatch(table: dict[str, tuple[str, str, str, str]], argv: Sequence[str], prog: str) -> int:
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage(table, prog))
        return 0
    name, rest = argv[0], list(argv[1:])
    if table is COMMANDS and name == "bench":
        return _dispatch(BENCH, rest, f"{prog} bench")
    if (
        table is BENCH
        and name == "learn"
        and any(a.startswith(("--skill", "--task")) for a in rest)
    ):
        name = "learn-skill"  # `bench learn --skill Pick --task StackAtTarget`: in the simulator
    if name not in table:
        print(f"{prog}: unknown command {name!r}\n\n{_usage(table, prog)}", file=sys.stderr)
        return 2
    module_name, config_name, entry_name, _ = table[name]
    module = importlib.import_module(module_name)
    cfg = tyro.cli(getattr(module, config_name), args=rest, prog=f"{prog} {name}")
    result = getattr(module, entry_name)(cfg)
    return result if isinstance(result, int) else 0


def main(argv: Sequence[str] | None = None) -> int:
    return _dispatch(COMMANDS, sys.argv[1:] if argv is None else argv, "league-ms")


if __name__ == "__main__":
    sys.exit(main())
