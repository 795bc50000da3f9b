"""Start states of one lifted operator's skill: recorded simulator states plus their bindings.

A SkillEnv (league_ms.envs.skill_env) resets each env from such a pool (paper Alg. 1): the states
where a skill failed during task execution (the curriculum's buffer D) or states reached by other
skills. Every entry is a full `LeagueTaskEnv.get_state_dict` row (simulator + controller + task
state) and the ground operator to run from it, e.g. Pick(cube1, table) and Pick(cube2, target) in
one pool for the lifted Pick.

The rows are kept stacked ([P, ...] tensors per state leaf, on the CPU), so resetting many GPU envs
is one gather and one `set_state_dict(rows, env_idx)`, no Python loop over envs. A pool is plain
tensors, strings and bools: it pickles (CPU worker processes get a copy) and `save`/`load` write a
checked checkpoint file (league_ms.learning.checkpoint) the curriculum can keep across rounds.

`collect_start_states` fills a pool by running the task's privileged scripted skills along each
env's oracle plan up to the operator (league_ms.envs.scripted); `approach_start_states` turns a pool
into one whose states already stand at the transition primitive's end pose (0.04 m above the
object), so training resets skip the approach.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import torch

from league_ms.envs.base import LeagueTaskEnv
from league_ms.symbolic.structs import GroundOperator

POOL_KIND = "start-state-pool"
"""Checkpoint kind of a saved pool (refused where another kind is expected, and vice versa)."""

POOL_FORMAT = 1


class StartStateError(RuntimeError):
    """A pool does not fit the env or operator it is used with, or could not be filled."""


@dataclass(frozen=True)
class StartEntry:
    """What one pool row is besides its simulator state: the binding and where it came from."""

    operator: str
    """Lifted operator name (the pool's operator)."""
    objects: tuple[str, ...]
    """Object names of the ground operator, in parameter order."""
    approached: bool = False
    """The state already stands at the transition primitive's end pose; resets skip it."""
    source: str = ""
    """Free-form origin: "scripted", "failure", "approach:scripted", ..."""

    @property
    def label(self) -> str:
        """`Pick(cube1, table)`: the ground instance this entry trains."""
        return f"{self.operator}({', '.join(self.objects)})"


def _tree_map(tree: Any, fn: Callable[[torch.Tensor], torch.Tensor]) -> Any:
    if isinstance(tree, dict):
        return {k: _tree_map(v, fn) for k, v in tree.items()}
    if isinstance(tree, torch.Tensor):
        return fn(tree)
    raise StartStateError(f"state dict leaf of type {type(tree).__name__} is not a tensor")


def _tree_cat(trees: Sequence[Any], where: str = "state") -> Any:
    first = trees[0]
    if isinstance(first, dict):
        keys = set(first)
        for t in trees[1:]:
            if not isinstance(t, dict) or set(t) != keys:
                got = sorted(t) if isinstance(t, dict) else type(t).__name__
                raise StartStateError(
                    f"{where}: rows have different keys ({sorted(keys)} vs {got})"
                )
        return {k: _tree_cat([t[k] for t in trees], f"{where}.{k}") for k in first}
    try:
        return torch.cat(list(trees), dim=0)
    except (RuntimeError, TypeError) as e:
        raise StartStateError(f"{where}: rows cannot be stacked ({e})") from e


def _tree_rows(tree: Any) -> int:
    if isinstance(tree, dict):
        return _tree_rows(next(iter(tree.values())))
    return int(tree.shape[0])


@dataclass
class StartStatePool:
    """Recorded start states of one lifted operator in one task; see the module docstring."""

    operator: str
    """Lifted operator name, e.g. "Pick"."""
    task: str
    """The LeagueTaskEnv class the states come from (their state-dict keys are that task's)."""
    max_size: int | None = None
    """Keep at most this many rows (oldest dropped first); None = unbounded."""
    entries: list[StartEntry] = field(default_factory=list)
    _rows: list[Any] = field(default_factory=list, repr=False)
    _stacked: Any = field(default=None, repr=False)

    def __len__(self) -> int:
        return len(self.entries)

    @classmethod
    def for_env(
        cls, env: LeagueTaskEnv, operator: str, max_size: int | None = None
    ) -> StartStatePool:
        """An empty pool for `operator` of `env`'s task (checks the operator exists there)."""
        names = [op.name for op in env.operators]
        if operator not in names:
            raise StartStateError(
                f"{type(env).__name__} has no lifted operator {operator!r} (has {names})"
            )
        return cls(operator, type(env).__name__, max_size)

    # ------------------------------------------------------------------------------ adding rows

    def add(
        self,
        state: dict,
        operators: Sequence[GroundOperator | tuple[str, ...]],
        approached: bool | Sequence[bool] = False,
        source: str = "",
    ) -> None:
        """Append B rows: `state` is a [B, ...] state dict, `operators` their B bindings.

        A binding is a GroundOperator or a tuple of object names in parameter order.
        """
        rows = _tree_rows(state)
        if rows != len(operators):
            raise StartStateError(
                f"pool {self.operator}: state has {rows} rows but {len(operators)} operators given"
            )
        flags = [approached] * rows if isinstance(approached, bool) else list(approached)
        if len(flags) != rows:
            raise StartStateError(f"pool {self.operator}: {len(flags)} approached flags for {rows}")
        for op, flag in zip(operators, flags, strict=True):
            if isinstance(op, GroundOperator):
                if op.name != self.operator:
                    raise StartStateError(
                        f"pool of {self.operator} cannot hold a state for {op} (operator {op.name})"
                    )
                objects = tuple(o.name for o in op.objects)
            else:
                objects = tuple(str(o) for o in op)
            self.entries.append(StartEntry(self.operator, objects, bool(flag), source))
        self._rows.append(_tree_map(state, lambda t: t.detach().to("cpu").clone()))
        self._stacked = None
        if self.max_size is not None and len(self.entries) > self.max_size:
            self._keep(range(len(self.entries) - self.max_size, len(self.entries)))

    def add_from_env(
        self,
        env: LeagueTaskEnv,
        env_idx: torch.Tensor | Sequence[int],
        operators: Sequence[GroundOperator],
        approached: bool = False,
        source: str = "",
    ) -> None:
        """Record the current states of envs `env_idx` with their ground operators."""
        self.check_env(env)
        idx = torch.as_tensor(env_idx, dtype=torch.long, device=env.device).reshape(-1)
        self.add(env.get_state_dict(idx), operators, approached, source)

    def extend(self, other: StartStatePool) -> None:
        """Append another pool of the same operator and task (e.g. this round's failures)."""
        if (other.operator, other.task) != (self.operator, self.task):
            raise StartStateError(
                f"cannot merge a pool of {other.operator} in {other.task} into one of "
                f"{self.operator} in {self.task}"
            )
        if not len(other):
            return
        other._stack()
        if len(self):
            self._stack()
            self._rows = [self._stacked, other._stacked]
        else:
            self._rows = [other._stacked]
        self.entries += other.entries
        self._stacked = None
        if self.max_size is not None and len(self.entries) > self.max_size:
            self._keep(range(len(self.entries) - self.max_size, len(self.entries)))

    def _keep(self, keep: Iterable[int]) -> None:
        idx = torch.as_tensor(list(keep), dtype=torch.long)
        states = _tree_map(self.states(), lambda t: t[idx])
        self.entries = [self.entries[i] for i in idx.tolist()]
        self._rows, self._stacked = [states], states

    # ------------------------------------------------------------------------------ reading

    def _stack(self) -> None:
        if self._stacked is None:
            if not self._rows:
                raise StartStateError(f"start-state pool of {self.operator} ({self.task}) is empty")
            self._stacked = self._rows[0] if len(self._rows) == 1 else _tree_cat(self._rows)
            self._rows = [self._stacked]

    def states(self) -> dict:
        """All rows as one [P, ...] state dict (CPU tensors)."""
        self._stack()
        return self._stacked

    def rows(self, idx: torch.Tensor | Sequence[int], device: str | torch.device = "cpu") -> dict:
        """Rows `idx` as a [len(idx), ...] state dict on `device` (for set_state_dict)."""
        i = torch.as_tensor(idx, dtype=torch.long).reshape(-1).cpu()
        return _tree_map(self.states(), lambda t: t[i].to(device))

    def ground_operators(self, env: LeagueTaskEnv) -> list[GroundOperator]:
        """Each entry's binding as a ground operator of `env` (raises when one does not exist)."""
        self.check_env(env)
        by_key = {(op.name, tuple(o.name for o in op.objects)): op for op in env.ground_operators}
        out = []
        for e in self.entries:
            op = by_key.get((e.operator, e.objects))
            if op is None:
                raise StartStateError(
                    f"pool entry {e.label} is not a ground operator of {type(env).__name__}"
                )
            out.append(op)
        return out

    def labels(self) -> list[str]:
        return [e.label for e in self.entries]

    def approached_mask(self) -> torch.Tensor:
        """bool [P]: rows that already stand at the approach pose."""
        return torch.tensor([e.approached for e in self.entries], dtype=torch.bool)

    def check_env(self, env: LeagueTaskEnv) -> None:
        if type(env).__name__ != self.task:
            raise StartStateError(
                f"pool of {self.operator} holds {self.task} states; env is {type(env).__name__}"
            )

    # ------------------------------------------------------------------------------ files

    def state_dict(self) -> dict[str, Any]:
        """Plain tensors/strings/bools (loadable with torch.load(weights_only=True))."""
        return {
            "format": POOL_FORMAT,
            "operator": self.operator,
            "task": self.task,
            "max_size": -1 if self.max_size is None else int(self.max_size),
            "objects": [list(e.objects) for e in self.entries],
            "approached": [e.approached for e in self.entries],
            "sources": [e.source for e in self.entries],
            "states": self.states() if len(self) else {},
        }

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> StartStatePool:
        try:
            if int(state["format"]) != POOL_FORMAT:
                raise StartStateError(
                    f"start-state pool format {state['format']}, this league_ms reads {POOL_FORMAT}"
                )
            max_size = int(state["max_size"])
            pool = cls(
                str(state["operator"]), str(state["task"]), None if max_size < 0 else max_size
            )
            pool.entries = [
                StartEntry(pool.operator, tuple(map(str, objs)), bool(a), str(s))
                for objs, a, s in zip(
                    state["objects"], state["approached"], state["sources"], strict=True
                )
            ]
        except (KeyError, TypeError, ValueError) as e:
            raise StartStateError(f"malformed start-state pool ({e!r})") from e
        if pool.entries:
            rows = _tree_rows(state["states"])
            if rows != len(pool.entries):
                raise StartStateError(
                    f"start-state pool of {pool.operator}: {rows} state rows for "
                    f"{len(pool.entries)} entries"
                )
            pool._rows, pool._stacked = [state["states"]], state["states"]
        return pool

    def save(self, path: str | os.PathLike[str]) -> None:
        """Atomic, checksummed file (league_ms.learning.checkpoint) of kind `start-state-pool`."""
        from league_ms.learning.checkpoint import save_checkpoint

        save_checkpoint(path, self.state_dict(), POOL_KIND)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> StartStatePool:
        from league_ms.learning.checkpoint import load_checkpoint

        return cls.from_state_dict(load_checkpoint(path, kind=POOL_KIND))


# ------------------------------------------------------------------------------------------
# Filling a pool with the scripted skills of the plan prefix


class TransitionPrimitive(Protocol):
    """Brings envs `mask` to the start pose of ground operators `op_ids` ([N] ids); bool [N]."""

    def __call__(
        self, env: LeagueTaskEnv, op_ids: torch.Tensor, mask: torch.Tensor
    ) -> torch.Tensor: ...


@dataclass
class CollectConfig:
    """How `collect_start_states` walks the oracle plans."""

    horizon: int = 150
    """Scripted-skill steps allowed per plan operator before the env's episode is abandoned."""
    per_episode: int = 1
    """Record at most this many states per episode (occurrences of the operator along the
    plan); 1 stops at its first occurrence, the cheapest way to get many different states."""
    max_episodes: int | None = None
    """Give up (StartStateError) after this many batched episodes; None = 10 * n / num_envs + 10."""
    progress: bool = True
    """Show a tqdm bar over the collected states."""


def collect_start_states(
    env: LeagueTaskEnv,
    operator: str,
    n: int,
    seed: int = 0,
    config: CollectConfig | None = None,
    skills: dict[str, Any] | None = None,
    pool: StartStatePool | None = None,
) -> StartStatePool:
    """Record `n` states where a ground instance of `operator` is next in the oracle plan.

    Every env resets (seed `seed + episode`), takes its oracle plan, and runs the task's scripted
    skills (`env.waypoint_controllers()` unless given) along it, batched over envs with different
    plans. Whenever the current plan step is a ground instance of `operator` whose preconditions
    hold, the state is recorded with that binding (source "scripted"). Envs whose scripted skill
    fails (no effects within `horizon`) end their episode early.
    """
    from tqdm.auto import tqdm

    from league_ms.envs.plan_runner import PlanRunner
    from league_ms.envs.scripted import ScriptedSkill

    cfg = config or CollectConfig()
    pool = pool if pool is not None else StartStatePool.for_env(env, operator)
    if pool.operator != operator:
        raise StartStateError(f"collect_start_states({operator!r}) got a pool of {pool.operator}")
    waypoints = skills if skills is not None else env.waypoint_controllers()
    lifted = [op.name for op in env.operators]
    if operator not in lifted:
        raise StartStateError(f"{type(env).__name__} has no lifted operator {operator!r}")
    num = env.num_envs
    max_eps = cfg.max_episodes if cfg.max_episodes is not None else 10 * n // num + 10
    bar = tqdm(total=n, disable=not cfg.progress, desc=f"start states {operator}", unit="state")
    start_len = len(pool)
    recorded = [0] * num

    def record(idx: torch.Tensor, ops: list[GroundOperator]) -> None:
        atoms = env.current_atoms()
        want = [
            (i, op)
            for i, op in zip(idx.tolist(), ops, strict=True)
            if op.name == operator and op.applicable(env.atom_index.row_to_atoms(atoms[i].cpu()))
        ][: n - (len(pool) - start_len)]
        if want:
            rows = torch.tensor([i for i, _ in want], device=env.device)
            pool.add_from_env(env, rows, [op for _, op in want], source="scripted")
            bar.update(len(want))
        for i, _ in want:
            recorded[i] += 1
            if recorded[i] >= cfg.per_episode:
                runner.stop(i)
        if len(pool) - start_len >= n:
            for i in range(num):
                runner.stop(i)
        _check_scripted(env, runner, idx, ops, waypoints, operator)

    def on_end(end) -> None:
        (runner.advance if end.effects else runner.stop)(end.env)

    policies = {name: ScriptedSkill(name, skill=w) for name, w in waypoints.items()}
    runner = PlanRunner(env, policies, None, cfg.horizon, record)
    for episode in range(max_eps):
        if len(pool) - start_len >= n:
            break
        env.reset(seed=seed + episode)
        recorded[:] = [0] * num
        runner.load([env.oracle_plan(i) for i in range(num)])
        runner.run(on_end)
    bar.close()
    got = len(pool) - start_len
    if got < n:
        raise StartStateError(
            f"collected only {got} of {n} {operator} start states in {max_eps} episodes of "
            f"{type(env).__name__} (scripted skills failing, or {operator} rarely in the plan)"
        )
    return pool


def _check_scripted(
    env: Any, runner: Any, idx: torch.Tensor, ops: list[GroundOperator], have: Any, operator: str
) -> None:
    """Refuse a plan step that no scripted skill can run on the way to `operator`."""
    from league_ms.envs.plan_runner import START

    pairs = zip(idx.tolist(), ops, strict=True)
    lacking = sorted({op.name for i, op in pairs if int(runner.phase[i]) == START} - set(have))
    if lacking:
        raise StartStateError(
            f"no scripted skill for {lacking} on the way to {operator} in {type(env).__name__}"
        )


def approach_start_states(
    env: LeagueTaskEnv,
    pool: StartStatePool,
    primitive: TransitionPrimitive,
    name: str = "approach",
    progress: bool = True,
    require_reached: bool = True,
) -> tuple[StartStatePool, int]:
    """(new pool, rows dropped): every row of `pool` after running the transition primitive.

    Rows go through the env in batches of num_envs (set_state_dict -> primitive -> record). Rows
    the primitive does not bring to its pose are dropped when `require_reached` (and counted);
    rows already approached are copied.
    """
    from tqdm.auto import tqdm

    out = StartStatePool(pool.operator, pool.task, pool.max_size)
    ops = pool.ground_operators(env)
    ids_all = torch.tensor([env.ground_operator_index[o] for o in ops], device=env.device)
    flags = pool.approached_mask()
    num = env.num_envs
    dropped = 0
    todo = (~flags).nonzero()[:, 0].tolist()
    done_rows = flags.nonzero()[:, 0].tolist()
    if done_rows:
        out.add(pool.rows(done_rows), [ops[i] for i in done_rows], True, "copied")
    bar = tqdm(total=len(todo), disable=not progress, desc=f"{name} {pool.operator}", unit="state")
    for start in range(0, len(todo), num):
        chunk = todo[start : start + num]
        k = len(chunk)
        rows = chunk + [chunk[-1]] * (num - k)  # pad the batch; padded envs are not recorded
        env.set_state_dict(pool.rows(rows, env.device), torch.arange(num, device=env.device))
        mask = torch.arange(num, device=env.device) < k
        reached = primitive(env, ids_all[rows], mask)
        keep = (reached | (not require_reached)) & mask
        idx = keep.nonzero()[:, 0]
        dropped += k - len(idx)
        if len(idx):
            out.add_from_env(env, idx, [ops[rows[i]] for i in idx.tolist()], True, name)
        bar.update(k)
    bar.close()
    return out, dropped
