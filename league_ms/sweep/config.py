"""A sweep: tasks x methods x seeds (plus the Fig. 7 transfer runs), from a strict YAML file.

    name: stack_at_target_small
    tasks: [StackAtTarget]
    methods: [league, sac, crl, hrl, symb-mp, symb-rl]
    seeds: [0, 1, 2]
    overrides: [curriculum.budget_steps=20000, curriculum.workers=1]   # every run
    task_overrides: {StowHammer: "execution.horizon=80"}               # KEY=VALUE ...
    method_overrides: {sac: "sac.learning_starts=2000"}
    baselines: {crl: {ladder_episodes: 8}}                             # BaselinesConfig
    transfer: {source: StowHammer, target: MakeCoffee}                 # optional, Fig. 7
    report: {episodes: 10}
    workers: 2

Each run is the `league-ms train TASK --method METHOD --seed SEED --set ...` run with the task's
config (configs/<task>.yaml) and the overrides in this order: `overrides`, `task_overrides`,
`method_overrides`. It lives at <sweep dir>/<task id>/<label>/seed<seed>/ where the label is the
method (or the transfer label), so a resumed sweep finds every run where it left it.

The transfer runs train `transfer.target` with `transfer.method`, starting from the skills of the
same seed's `transfer.source` run (`init_skills`); they run after every other run. The source
and the from-scratch target runs are added to the grid if it does not hold them already.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from league_ms.baselines.config import BaselinesConfig
from league_ms.config import ConfigError, load_config


class SweepError(RuntimeError):
    """A sweep cannot run as specified (bad spec, a run directory that disagrees, ...)."""


@dataclass(frozen=True)
class TransferSpec:
    """Paper Fig. 7: learn `target` from scratch vs from the skills learned in `source`."""

    source: str = "StowHammer"
    """Task whose run's skills/ library seeds the transfer runs."""
    target: str = "MakeCoffee"
    """Task trained with those skills as its starting point."""
    method: str = "league"
    """Method of the source, from-scratch and transfer runs."""
    label: str = "league-transfer"
    """Directory (and legend) name of the transfer runs."""


@dataclass(frozen=True)
class ReportSpec:
    """Defaults of `league-ms report` for this sweep (the command line overrides them)."""

    episodes: int = 10
    """Table I: evaluation episodes per run and goal."""
    seed: int = 20_000
    """Table I: evaluation episode e uses seed + e (apart from training and eval.seed)."""

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {self.episodes}")


@dataclass(frozen=True)
class SweepSpec:
    """A sweep file (see the module docstring)."""

    name: str = "sweep"
    tasks: tuple[str, ...] = ("StackAtTarget",)
    """Task names as `league-ms train` takes them (StackAtTarget, stack_at_target, ...)."""
    methods: tuple[str, ...] = ("league",)
    """Keys of league_ms.methods.METHODS."""
    seeds: tuple[int, ...] = (0,)
    overrides: tuple[str, ...] = ()
    """KEY=VALUE overrides of every run's LeagueConfig (as `league-ms train --set`)."""
    task_overrides: dict[str, str] = field(default_factory=dict)
    """Task name -> whitespace-separated KEY=VALUE overrides for that task's runs."""
    method_overrides: dict[str, str] = field(default_factory=dict)
    """Method -> whitespace-separated KEY=VALUE overrides for that method's runs."""
    baselines: BaselinesConfig = field(default_factory=BaselinesConfig)
    """The baselines' own hyper-parameters (written as baselines.yaml into every run)."""
    transfer: TransferSpec | None = None
    report: ReportSpec = field(default_factory=ReportSpec)
    out: str = ""
    """Sweep directory (default: sweeps/<name>); the command line's --out overrides it."""
    workers: int = 0
    """Runs at a time on the local backend (0: one per two CPU cores)."""
    cpus_per_run: float = 0.0
    """Ray: CPUs a run asks for (0: 1, or curriculum.workers for LEAGUE-loop runs)."""
    gpus_per_run: float = 1.0
    """Ray: GPUs a GPU-backend run asks for (fractions share a GPU between runs)."""

    def __post_init__(self) -> None:
        for name in ("tasks", "methods", "seeds"):
            if not getattr(self, name):
                raise ValueError(f"{name} must not be empty")
        for name in ("tasks", "methods", "seeds"):
            values = getattr(self, name)
            if len(set(values)) != len(values):
                raise ValueError(f"{name} has duplicates: {list(values)}")
        for name in ("workers", "cpus_per_run", "gpus_per_run"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")

    @property
    def directory(self) -> Path:
        return Path(self.out or f"sweeps/{self.name}")


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep."""

    task: str
    """Registered task id (StackAtTarget-v0)."""
    method: str
    label: str
    """Directory and legend name: the method, or the transfer label."""
    seed: int
    sets: tuple[str, ...]
    """KEY=VALUE overrides, in the order they apply."""
    init_from: str | None = None
    """Relative path (in the sweep directory) of the run whose skills/ this run starts from."""

    @property
    def rel(self) -> Path:
        return Path(self.task) / self.label / f"seed{self.seed}"

    @property
    def name(self) -> str:
        return str(self.rel)


def load_sweep(path: str | Path) -> SweepSpec:
    """Read a sweep file (unknown keys and bad values are refused with file:line)."""
    try:
        return load_config(path, SweepSpec)
    except ConfigError as e:
        raise SweepError(str(e)) from None


def _split_sets(text: str, where: str) -> tuple[str, ...]:
    items = tuple(text.split())
    bad = [i for i in items if "=" not in i]
    if bad:
        raise SweepError(f"{where}: expected KEY=VALUE items, got {bad}")
    return items


def expand(spec: SweepSpec, resolve_task=None) -> list[RunSpec]:
    """Every run of the sweep: the grid (task-major, then method, then seed), then transfers."""
    from league_ms.methods import METHODS

    if resolve_task is None:
        from league_ms.league.commands import resolve_task
    unknown = [m for m in spec.methods if m not in METHODS]
    if unknown:
        raise SweepError(f"unknown method(s) {unknown}; methods: {', '.join(METHODS)}")
    by_name: dict[str, str] = {}

    def task_id(name: str) -> str:
        if name not in by_name:
            try:
                by_name[name] = resolve_task(name)
            except (SystemExit, ConfigError) as e:  # resolve_task: UnknownTaskError
                raise SweepError(str(e)) from None
        return by_name[name]

    task_sets = {
        task_id(t): _split_sets(v, f"task_overrides.{t}") for t, v in spec.task_overrides.items()
    }
    method_sets = {
        m: _split_sets(v, f"method_overrides.{m}") for m, v in spec.method_overrides.items()
    }
    base = _split_sets(" ".join(spec.overrides), "overrides")

    def make(task: str, method: str, seed: int, label: str | None = None, init_from=None):
        sets = base + task_sets.get(task, ()) + method_sets.get(method, ())
        return RunSpec(task, method, label or method, seed, sets, init_from)

    grid = [make(task_id(t), m, s) for t in spec.tasks for m in spec.methods for s in spec.seeds]
    out = list(grid)
    if spec.transfer is not None:
        tr = spec.transfer
        if tr.method not in METHODS:
            raise SweepError(f"transfer.method {tr.method!r} is not a method")
        if tr.label in METHODS:
            raise SweepError(f"transfer.label {tr.label!r} must differ from every method name")
        source, target = task_id(tr.source), task_id(tr.target)
        have = {r.name for r in out}
        for s in spec.seeds:
            for task in (source, target):
                r = make(task, tr.method, s)
                if r.name not in have:
                    out.append(r)
                    have.add(r.name)
        for s in spec.seeds:
            src = make(source, tr.method, s)
            out.append(make(target, tr.method, s, tr.label, str(src.rel)))
    return out
