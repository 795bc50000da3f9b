"""`league-ms` command line: a thin dispatcher; each subcommand is a typed config + a function.

Subcommands are imported lazily, so `league-ms plan` does not pay for importing the simulator.
tyro parses the arguments of the chosen subcommand only (tyro at the edge, nowhere else), and is
itself imported lazily: `league-ms plan` with plain arguments is parsed from `PlanConfig`'s
fields without it (`_plan_config`), so planning a small task takes about as long as starting
Python; `--help` and anything unusual go to tyro as before.
"""

from __future__ import annotations

import dataclasses
import importlib
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Annotated, Any

# name -> (module, config class, entry function, one-line help)
COMMANDS: dict[str, tuple[str, str, str, str]] = {
    "plan": ("league_ms.cli", "PlanConfig", "plan_main", "plan a PDDL problem and print the plan"),
    "tasks": ("league_ms.league.commands", "TasksConfig", "tasks_main", "registered tasks"),
    "train": (
        "league_ms.league.train_command",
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
    "compare": (
        "league_ms.league.compare",
        "CompareConfig",
        "compare_main",
        "runs' evaluated progress vs env steps in one plot",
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
    "retrain-loaded": (
        "league_ms.bench.retrain_loaded",
        "BenchRetrainLoadedConfig",
        "main",
        "a loaded skill retrained in another task, with and without its anchor",
    ),
    "perception": (
        "league_ms.bench.perception",
        "BenchPerceptionConfig",
        "main",
        "AprilTag detection time and pose error",
    ),
    "primitives": (
        "league_ms.bench.primitives",
        "BenchPrimitivesConfig",
        "main",
        "every operator's transition primitive: reach, end error, OMPL share, time",
    ),
}


def _positional() -> Any:
    """tyro's Positional marker; PlanConfig's annotations are evaluated only when tyro parses."""
    import tyro

    return tyro.conf.Positional


@dataclass(frozen=True)
class PlanConfig:
    """Plan a PDDL problem with the league_ms planner."""

    domain: Annotated[str, _positional()]
    """path of the PDDL domain file"""
    problem: Annotated[str, _positional()]
    """path of the PDDL problem file"""
    search: str = "astar"
    """search algorithm: astar, gbfs or bfs"""
    heuristic: str = "hmax"
    """heuristic: hmax (admissible), hadd or hff"""
    node_limit: int | None = None
    """stop with PlanningTimeout after this many expanded nodes"""
    time_limit: float | None = None
    """stop with PlanningTimeout after this many seconds (grounding and search together)"""
    memory_limit: float | None = None
    """stop with PlanningTimeout once the process's resident memory exceeds this many MB"""
    plan_out: str | None = None
    """also write the plan to this file in the IPC format, one (action obj ...) per line"""
    validate: bool = True
    """replay the plan with the independent validator before printing it (exit 3 if invalid)"""


_POSITIONAL = ("domain", "problem")


def _plan_config(argv: Sequence[str]) -> PlanConfig | None:
    """PlanConfig from plain `plan` arguments without importing tyro; None for anything else
    (`--help`, an unknown or malformed option), which then goes to tyro.

    Accepts what tyro accepts for these fields: `--name VALUE`, `--name=VALUE`, `None` for the
    optional ones, `--validate` / `--no-validate`; `_` and `-` alike in names.
    """
    fields = {f.name: f for f in dataclasses.fields(PlanConfig)}
    values: dict[str, Any] = {}
    positional: list[str] = []
    args = list(argv)
    i = 0
    while i < len(args):
        arg = args[i]
        i += 1
        if not arg.startswith("--"):
            if arg.startswith("-") and arg != "-":
                return None
            positional.append(arg)
            continue
        name, eq, value = arg[2:].partition("=")
        name = name.replace("-", "_")
        if name.startswith("no_") and name[3:] in fields and not eq:
            if fields[name[3:]].type != "bool":
                return None
            values[name[3:]] = False
            continue
        field = fields.get(name)
        if field is None or name in _POSITIONAL or name in values:
            return None
        if field.type == "bool":
            if eq:
                return None
            values[name] = True
            continue
        if not eq:
            if i >= len(args):
                return None
            value = args[i]
            i += 1
        parsed = _parse_value(field.type, value)
        if parsed is _INVALID:
            return None
        values[name] = parsed
    if len(positional) != len(_POSITIONAL):
        return None
    return PlanConfig(*positional, **values)


_INVALID = object()


def _parse_value(annotation: str, value: str) -> Any:
    optional = annotation.endswith(" | None")
    base = annotation.removesuffix(" | None")
    if optional and value == "None":
        return None
    try:
        if base == "int":
            return int(value)
        if base == "float":
            return float(value)
    except ValueError:
        return _INVALID
    return value if base == "str" else _INVALID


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
            memory_limit=cfg.memory_limit,
        )
    except (OSError, PDDLError, ValueError) as e:
        print(f"league-ms plan: error: {e}", file=sys.stderr)
        return 2
    except (PlanningFailure, PlanningTimeout) as e:
        print(f"league-ms plan: no plan: {e}", file=sys.stderr)
        return 1
    from league_ms.symbolic.validate import steps_of, validate_plan, write_plan

    if cfg.validate:
        check = validate_plan(domain, problem, steps_of(result.plan))
        if not check.valid:
            print(f"league-ms plan: error: invalid plan: {check.error}", file=sys.stderr)
            return 3
    if cfg.plan_out is not None:
        try:
            with open(cfg.plan_out, "w") as f:
                f.write(write_plan(result.plan))
        except OSError as e:
            print(f"league-ms plan: error: {e}", file=sys.stderr)
            return 2
    print(f"plan ({len(result.plan)} steps) for {problem.name} [{cfg.search} + {cfg.heuristic}]:")
    for i, op in enumerate(result.plan, 1):
        print(f"  {i:2d}. {op}")
    print(
        f"length {len(result.plan)}, expanded {result.expanded}, generated {result.generated}, "
        f"ground operators {result.num_ground_operators}, grounding "
        f"{result.grounding_time_s * 1e3:.2f} ms, search {result.search_time_s * 1e3:.2f} ms"
        + (", valid" if cfg.validate else "")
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
    import tyro

    cfg = tyro.cli(getattr(module, config_name), args=rest, prog=f"{prog} {name}")
    result = getattr(module, entry_name)(cfg)
    return result if isinstance(result, int) else 0


DEBUG_FLAG = "--debug"
"""Anywhere on the command line: errors show their traceback instead of one or two lines."""

EXIT_ERROR = 2
"""Exit status of a refused input or a project error (a named, one/two-line message)."""
EXIT_INTERRUPTED = 130
"""Exit status after Ctrl-C (128 + SIGINT, as a shell reports it)."""


_debug = False


def debugging() -> bool:
    """True inside `main` with --debug: commands that report their own errors re-raise them."""
    return _debug


def _is_project_error(e: BaseException) -> bool:
    """An error the user can act on from its message: one of league_ms' (or its task modules')
    own classes, a file the OS refused, or malformed YAML. Anything else is a bug and keeps its
    traceback. Decided by the class's module so that `plan`'s fast path imports nothing more."""
    if isinstance(e, OSError):
        return True
    for cls in type(e).__mro__:
        root = cls.__module__.split(".")[0]
        if root in ("league_ms", "tasks", "yaml"):
            return True
    return False


def _message(prog: str, e: BaseException) -> str:
    """One line, or two where the error says more: `<prog>: error: <first line>`; a long list
    (every limit violation, say) is cut after its first item with how many more it has."""
    if isinstance(e, OSError) and e.filename is not None and str(e.filename) not in str(e):
        text = f"{e.filename}: {e.strerror or e}"
    else:
        text = str(e).strip() or type(e).__name__
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    first = f"{prog}: error: {lines[0]}"
    if len(lines) == 1:
        return first
    more = len(lines) - 2
    second = "  " + lines[1] + (f" (+{more} more; {DEBUG_FLAG} shows all)" if more else "")
    return first + "\n" + second


def main(argv: Sequence[str] | None = None) -> int:
    """The error boundary of every command: project errors become one or two lines naming the
    file / key / value at fault and exit status 2, Ctrl-C exits 130 (a command that was training
    has said what its last checkpoint is); `--debug` lets either propagate with its traceback."""
    global _debug
    args = sys.argv[1:] if argv is None else list(argv)
    debug = DEBUG_FLAG in args
    args = [a for a in args if a != DEBUG_FLAG]
    previous, _debug = _debug, debug
    words = [a for a in args[:2] if not a.startswith("-")]
    prog = " ".join(["league-ms", *words[: 2 if words[:1] == ["bench"] else 1]])
    try:
        if args and args[0] == "plan":
            cfg = _plan_config(args[1:])
            if cfg is not None:
                return plan_main(cfg)
        return _dispatch(COMMANDS, args, "league-ms")
    except KeyboardInterrupt:
        if debug:
            raise
        print(f"{prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as e:
        if debug or not _is_project_error(e):
            raise
        print(_message(prog, e), file=sys.stderr)
        return EXIT_ERROR
    finally:
        _debug = previous


if __name__ == "__main__":
    sys.exit(main())
