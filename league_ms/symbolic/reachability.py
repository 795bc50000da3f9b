"""The delete-relaxed fixpoint of grounding: which facts and operator bindings are reachable.

`Reachability` processes reached facts one at a time; each new fact triggers the joins of the
preconditions it can match (the `Schema.plan` orders of `league_ms.symbolic.join`) against the
facts processed so far, it included, through per-position fact indexes built on first use. Every
binding found adds its effects as reached facts, until nothing new appears; time and memory
limits are checked every `CHECK_EVERY` facts and bindings.
"""

from __future__ import annotations

from league_ms.symbolic.join import Fact, JoinStep, Schema, holds
from league_ms.symbolic.limits import Limits


class Reachability:
    """The relaxed fixpoint: process facts one at a time; each new fact triggers the joins of the
    preconditions it can match, against the facts processed so far (it included)."""

    CHECK_EVERY = 256

    def __init__(
        self,
        schemas: list[Schema],
        static: set[int],
        static_init: set[Fact],
        limits: Limits | None,
    ) -> None:
        self.schemas = schemas
        self.limits = limits
        self.count = 0
        self.static = static
        self.static_init = static_init
        self.processed: set[Fact] = set()
        self.by_pid: dict[int, list[Fact]] = {}
        self.indexes: dict[int, list[tuple[tuple[int, ...], dict]]] = {}
        self.index_of: dict[tuple[int, tuple[int, ...]], dict] = {}
        self.reached: set[Fact] = set()
        self.queue: list[Fact] = []
        self.found: list[set[tuple[int, ...]]] = [set() for _ in schemas]
        self.triggers: dict[int, list[tuple[Schema, int, int]]] = {}
        for si, s in enumerate(schemas):
            for k, (pid, _) in enumerate(s.pre):
                self.triggers.setdefault(pid, []).append((s, si, k))

    def index(self, pid: int, positions: tuple[int, ...]) -> dict:
        d = self.index_of.get((pid, positions))
        if d is None:
            d = {}
            for f in self.by_pid.get(pid, ()):
                d.setdefault(_key(f, positions), []).append(f)
            self.index_of[(pid, positions)] = d
            self.indexes.setdefault(pid, []).append((positions, d))
        return d

    def push(self, fact: Fact) -> None:
        if fact not in self.reached:
            self.reached.add(fact)
            self.queue.append(fact)

    def process(self, fact: Fact) -> None:
        self.processed.add(fact)
        pid = fact[0]
        self.by_pid.setdefault(pid, []).append(fact)
        for positions, d in self.indexes.get(pid, ()):
            d.setdefault(_key(fact, positions), []).append(fact)
        for s, si, k in self.triggers.get(pid, ()):
            b: list[int | None] = [None] * s.n
            ok = True
            for pos, t in enumerate(s.pre[k][1], start=1):
                v = fact[pos]
                if t < 0:
                    if v != ~t:
                        ok = False
                        break
                elif b[t] is None:
                    if v not in s.domains[t]:
                        ok = False
                        break
                    b[t] = v
                elif b[t] != v:
                    ok = False
                    break
            if ok and holds(s.trigger_constraints(k), b):
                self.join(s, si, s.plan(k, self.static), 0, b)

    def start(self, schema: Schema, si: int) -> None:
        """Operators without positive preconditions: bind every parameter freely."""
        self.join(schema, si, [], 0, [None] * schema.n)

    def join(self, s: Schema, si: int, steps: list[JoinStep], i: int, b: list) -> None:
        if i == len(steps):
            self.bind_free(s, si, 0, b)
            return
        step = steps[i]
        if step.full:
            if step.key(b) in self.processed and holds(step.constraints, b):
                self.join(s, si, steps, i + 1, b)
            return
        candidates = self.index(step.pid, step.positions).get(step.key(b))
        if not candidates:
            return
        binds, checks, constraints = step.binds, step.checks, step.constraints
        domains = s.domains
        for f in candidates:
            for pos, t in binds:
                v = f[pos]
                if v not in domains[t]:
                    break
                b[t] = v
            else:
                if all(f[pos] == b[t] for pos, t in checks) and holds(constraints, b):
                    self.join(s, si, steps, i + 1, b)
        for _, t in binds:
            b[t] = None

    def bind_free(self, s: Schema, si: int, j: int, b: list) -> None:
        if j == len(s.free):
            self.found_binding(s, si, b)
            return
        t = s.free[j]
        for v in sorted(s.domains[t]):
            b[t] = v
            self.bind_free(s, si, j + 1, b)
        b[t] = None

    def found_binding(self, s: Schema, si: int, b: list) -> None:
        if s.constraints and not holds(s.constraints, b):
            return
        for make in s.static_neg:
            if make(b) in self.static_init:
                return
        key = tuple(b)
        found = self.found[si]
        if key in found:
            return
        found.add(key)
        for make in s.make_add:
            self.push(make(key))
        self.count += 1
        if self.limits is not None and self.count % self.CHECK_EVERY == 0:
            self.limits.check(0, self.count, "grounding")

    def run(self) -> None:
        n = 0
        queue, limits = self.queue, self.limits
        while queue:
            fact = queue.pop()
            self.process(fact)
            n += 1
            if limits is not None and n % self.CHECK_EVERY == 0:
                limits.check(0, self.count, "grounding")


def _key(fact: Fact, positions: tuple[int, ...]) -> object:
    if len(positions) == 1:
        return fact[positions[0]]
    return (-1, *[fact[p] for p in positions])
