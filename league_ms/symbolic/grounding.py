"""Grounding: lifted operators bound to objects.

Two grounders, both deterministic (objects in sorted-name order, operators in the order given):

- `ground(objects, operators)`: every type-consistent binding that satisfies each operator's
  (in)equality constraints. Objects may repeat within a binding (PDDL semantics); a domain that
  means two different objects says `(not (= ?a ?b))`. The environments use it to index every
  ground operator of a task, and the tests as the reference for the planner's grounder.
- `ground_reachable(task, operators)`: what a planner needs, as mature grounders do it: a
  delete-relaxed reachability analysis over the lifted operators. Starting from the initial
  facts, an operator is instantiated only for bindings whose positive preconditions are all
  reachable facts (static facts, which no operator changes, included), found by joining the
  preconditions against indexed facts; its add effects become reachable in turn, until nothing
  new appears. Static negative preconditions and (in)equalities are checked on the binding. The
  result keeps the operators in `ground`'s order, so both give the same plans. Facts are
  encoded as tuples `(predicate index, object index, ...)` until the planner turns the few it
  keeps into `GroundAtom`s.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Collection, Iterable, Iterator, Sequence
from dataclasses import dataclass
from operator import itemgetter

from league_ms.symbolic.limits import Limits
from league_ms.symbolic.structs import (
    ArgType,
    GroundAtom,
    GroundOperator,
    LiftedAtom,
    LiftedOperator,
    Object,
    Predicate,
    SymbolicError,
    Task,
    Variable,
)

Fact = tuple[int, ...]
"""An encoded ground atom: (predicate index, object index, ...)."""


def bindings(types: Sequence[ArgType], objects: Collection[Object]) -> Iterator[tuple[Object, ...]]:
    """Every tuple of objects whose i-th object is an instance of types[i] (subtypes respected).

    Objects may repeat within a tuple (PDDL semantics).
    """
    ordered = sorted(objects)
    candidates = [[o for o in ordered if o.is_instance(t)] for t in types]
    return itertools.product(*candidates)


def ground(
    objects: Collection[Object], operators: Iterable[LiftedOperator]
) -> list[GroundOperator]:
    """All ground operators <op, delta> with type-consistent bindings that satisfy the
    operator's (in)equality constraints (objects may repeat unless an inequality forbids it)."""
    out: list[GroundOperator] = []
    for op in operators:
        for objs in bindings(op.types, objects):
            if op.admits(objs):
                out.append(GroundOperator(op, objs))
    return out


# --------------------------------------------------------------------------------------------
# Relaxed-reachability grounding


@dataclass(frozen=True, eq=False)
class Grounding:
    """The reachable part of a task: encoded facts and ground operators (see the module doc).

    `instances[i] = (operator index, object indices)`; `pre[i]`, `neg[i]`, `add[i]`, `dele[i]`
    are its encoded positive and negative preconditions, add and delete effects.
    """

    objects: tuple[Object, ...]
    predicates: tuple[Predicate, ...]
    operators: tuple[LiftedOperator, ...]
    init: frozenset[Fact]
    goal: frozenset[Fact]
    negative_goal: frozenset[Fact]
    reached: frozenset[Fact]
    """Every fact that holds in some state when delete effects are ignored."""
    instances: tuple[tuple[int, tuple[int, ...]], ...]
    pre: tuple[tuple[Fact, ...], ...]
    neg: tuple[tuple[Fact, ...], ...]
    add: tuple[tuple[Fact, ...], ...]
    dele: tuple[tuple[Fact, ...], ...]

    def atom(self, fact: Fact) -> GroundAtom:
        return GroundAtom(self.predicates[fact[0]], tuple(self.objects[i] for i in fact[1:]))

    def ground_operator(self, i: int) -> GroundOperator:
        op, args = self.instances[i]
        objects = self.objects
        return GroundOperator.trusted(self.operators[op], tuple([objects[j] for j in args]))

    def sort_key(self) -> Callable[[Fact], tuple]:
        """Orders facts as their GroundAtoms sort: predicate name, then objects."""
        rank = {
            pid: r
            for r, pid in enumerate(
                sorted(range(len(self.predicates)), key=lambda p: self.predicates[p].name)
            )
        }
        return lambda f: (rank[f[0]], f[1:])

    def achievable(self, fact: Fact) -> bool:
        """Some operator has an add effect that can be bound to `fact` (reachable or not)."""
        pred = self.predicates[fact[0]]
        for op in self.operators:
            for atom in op.add_effects:
                if atom.predicate == pred and _unifies(atom, fact, self.objects):
                    return True
        return False


def _unifies(atom: LiftedAtom, fact: Fact, objects: Sequence[Object]) -> bool:
    bound: dict[Variable, Object] = {}
    for term, i in zip(atom.terms, fact[1:], strict=True):
        obj = objects[i]
        if isinstance(term, Object):
            if term != obj:
                return False
        elif bound.setdefault(term, obj) != obj or not obj.is_instance(term.type):
            return False
    return True


def _instantiator(pid: int, terms: tuple[int, ...]) -> Callable[[Sequence[int]], Fact]:
    """A fast `binding -> fact` for an atom whose terms are parameter indices (>= 0) or
    encoded constants (~object index < 0)."""
    if any(t < 0 for t in terms):
        return lambda b: (pid, *[b[t] if t >= 0 else ~t for t in terms])
    if not terms:
        const = (pid,)
        return lambda b: const
    if len(terms) == 1:
        (i,) = terms
        return lambda b: (pid, b[i])
    if len(terms) == 2:
        i, j = terms
        return lambda b: (pid, b[i], b[j])
    get = itemgetter(*terms)
    return lambda b: (pid, *get(b))


class _Step:
    """Join one precondition atom: look up matching facts by the positions already bound."""

    __slots__ = ("binds", "checks", "constraints", "full", "key", "pid", "positions")

    def __init__(
        self,
        pid: int,
        terms: tuple[int, ...],
        bound: set[int],
        constraints: list[tuple[int, int, bool]],
    ) -> None:
        self.pid = pid
        positions: list[int] = []
        key_terms: list[int] = []
        self.binds: list[tuple[int, int]] = []  # (fact position, parameter) first bound here
        self.checks: list[tuple[int, int]] = []  # (fact position, parameter) repeated in the atom
        new: dict[int, int] = {}
        for pos, t in enumerate(terms, start=1):
            if t < 0 or t in bound:
                positions.append(pos)
                key_terms.append(t)
            elif t in new:
                self.checks.append((pos, t))
            else:
                new[t] = pos
                self.binds.append((pos, t))
        self.positions = tuple(positions)
        self.full = not self.binds
        if self.full:
            self.key = _instantiator(pid, terms)
        elif len(key_terms) == 1:
            k = key_terms[0]
            self.key = (lambda b, c=~k: c) if k < 0 else itemgetter(k)
        else:
            self.key = _instantiator(-1, tuple(key_terms))
        bound.update(new)
        # of the (in)equalities still open before this step, those it decides
        self.constraints = [c for c in constraints if _both_bound(c, bound)]


class _Schema:
    """One lifted operator, encoded for the join."""

    def __init__(
        self,
        op: LiftedOperator,
        obj_id: dict[Object, int],
        pred_id: dict[Predicate, int],
        domains: dict[ArgType, frozenset[int]],
    ) -> None:
        self.op = op
        params = op.parameters
        self.n = len(params)
        var = {v: i for i, v in enumerate(params)}

        def enc(t: Variable | Object) -> int:
            if isinstance(t, Variable):
                return var[t]
            if t not in obj_id:
                raise SymbolicError(
                    f"operator {op.name} uses the constant {t.name}, which is not an object of "
                    "the task (Problem.task includes the domain's constants)"
                )
            return ~obj_id[t]

        def atoms(group: Iterable[LiftedAtom]) -> list[tuple[int, tuple[int, ...]]]:
            return sorted((pred_id[a.predicate], tuple(enc(t) for t in a.terms)) for a in group)

        self.domains = [domains[v.type] for v in params]
        self.pre = atoms(op.preconditions)
        self.neg = atoms(op.negative_preconditions)
        self.add = atoms(op.add_effects)
        self.dele = atoms(op.delete_effects)
        self.constraints = sorted(
            [(enc(x), enc(y), True) for x, y in op.equalities]
            + [(enc(x), enc(y), False) for x, y in op.inequalities]
        )
        self.make_pre = [_instantiator(p, t) for p, t in self.pre]
        self.make_neg = [_instantiator(p, t) for p, t in self.neg]
        self.make_add = [_instantiator(p, t) for p, t in self.add]
        self.make_del = [_instantiator(p, t) for p, t in self.dele]
        covered = {t for _, terms in self.pre for t in terms if t >= 0}
        self.free = [i for i in range(self.n) if i not in covered]
        self.static_neg: list[Callable[[Sequence[int]], Fact]] = []
        self.plans: dict[int | None, list[_Step]] = {}
        self.decided: dict[int, list[tuple[int, int, bool]]] = {}

    def plan(self, trigger: int | None, static: set[int]) -> list[_Step]:
        """Join order after binding precondition `trigger` (None: no trigger): greedily the
        atom with most bound terms next, static atoms first among equals."""
        if trigger in self.plans:
            return self.plans[trigger]
        bound: set[int] = set()
        if trigger is not None:
            bound |= {t for t in self.pre[trigger][1] if t >= 0}
        todo = [i for i in range(len(self.pre)) if i != trigger]
        steps: list[_Step] = []
        pending = [c for c in self.constraints if not _both_bound(c, bound)]
        while todo:

            def score(i: int) -> tuple[int, int, int]:
                pid, terms = self.pre[i]
                known = sum(1 for t in terms if t < 0 or t in bound)
                return (known == len(terms), known, pid in static)

            best = max(todo, key=score)
            todo.remove(best)
            pid, terms = self.pre[best]
            step = _Step(pid, terms, bound, pending)
            pending = [c for c in pending if not _both_bound(c, bound)]
            steps.append(step)
        self.plans[trigger] = steps
        return steps

    def trigger_constraints(self, trigger: int) -> list[tuple[int, int, bool]]:
        """The (in)equalities decided by binding precondition `trigger` alone."""
        cached = self.decided.get(trigger)
        if cached is None:
            bound = {t for t in self.pre[trigger][1] if t >= 0}
            cached = [c for c in self.constraints if _both_bound(c, bound)]
            self.decided[trigger] = cached
        return cached


def _both_bound(c: tuple[int, int, bool], bound: set[int]) -> bool:
    x, y, _ = c
    return (x < 0 or x in bound) and (y < 0 or y in bound)


def _holds(constraints: Sequence[tuple[int, int, bool]], b: Sequence[int | None]) -> bool:
    for x, y, eq in constraints:
        vx = b[x] if x >= 0 else ~x
        vy = b[y] if y >= 0 else ~y
        if (vx == vy) != eq:
            return False
    return True


class _Reachability:
    """The relaxed fixpoint: process facts one at a time; each new fact triggers the joins of the
    preconditions it can match, against the facts processed so far (it included)."""

    CHECK_EVERY = 256

    def __init__(
        self,
        schemas: list[_Schema],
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
        self.triggers: dict[int, list[tuple[_Schema, int, int]]] = {}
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
            if ok and _holds(s.trigger_constraints(k), b):
                self.join(s, si, s.plan(k, self.static), 0, b)

    def start(self, schema: _Schema, si: int) -> None:
        """Operators without positive preconditions: bind every parameter freely."""
        self.join(schema, si, [], 0, [None] * schema.n)

    def join(self, s: _Schema, si: int, steps: list[_Step], i: int, b: list) -> None:
        if i == len(steps):
            self.bind_free(s, si, 0, b)
            return
        step = steps[i]
        if step.full:
            if step.key(b) in self.processed and _holds(step.constraints, b):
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
                if all(f[pos] == b[t] for pos, t in checks) and _holds(constraints, b):
                    self.join(s, si, steps, i + 1, b)
        for _, t in binds:
            b[t] = None

    def bind_free(self, s: _Schema, si: int, j: int, b: list) -> None:
        if j == len(s.free):
            self.found_binding(s, si, b)
            return
        t = s.free[j]
        for v in sorted(s.domains[t]):
            b[t] = v
            self.bind_free(s, si, j + 1, b)
        b[t] = None

    def found_binding(self, s: _Schema, si: int, b: list) -> None:
        if s.constraints and not _holds(s.constraints, b):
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


def ground_reachable(
    task: Task, operators: Sequence[LiftedOperator], limits: Limits | None = None
) -> Grounding:
    """Relaxed-reachability grounding of `operators` on `task` (see the module docstring).

    `limits` (time and memory) are checked while grounding; PlanningTimeout when one is hit.
    """
    objects = tuple(sorted(task.objects))
    obj_id = {o: i for i, o in enumerate(objects)}
    predicates: dict[Predicate, int] = {}

    def pid_of(p: Predicate) -> int:
        return predicates.setdefault(p, len(predicates))

    for op in operators:
        for group in (
            op.preconditions,
            op.negative_preconditions,
            op.add_effects,
            op.delete_effects,
        ):
            for a in group:
                pid_of(a.predicate)
    for a in itertools.chain(task.init, task.goal, task.negative_goal):
        pid_of(a.predicate)

    def encode(atoms: Iterable[GroundAtom]) -> frozenset[Fact]:
        return frozenset((predicates[a.predicate], *[obj_id[o] for o in a.objects]) for a in atoms)

    init = encode(task.init)
    domains: dict[ArgType, frozenset[int]] = {}
    for op in operators:
        for v in op.parameters:
            if v.type not in domains:
                domains[v.type] = frozenset(
                    i for i, o in enumerate(objects) if o.is_instance(v.type)
                )
    schemas = [_Schema(op, obj_id, predicates, domains) for op in operators]
    changed = {pid for s in schemas for pid, _ in (*s.add, *s.dele)}
    static = set(predicates.values()) - changed
    for s in schemas:
        s.static_neg = [s.make_neg[i] for i, (pid, _) in enumerate(s.neg) if pid in static]
    static_init = {f for f in init if f[0] in static}

    reach = _Reachability(schemas, static, static_init, limits)
    for f in sorted(init):
        reach.push(f)
    for si, s in enumerate(schemas):
        if not s.pre:
            reach.start(s, si)
    reach.run()

    instances = sorted((si, b) for si, found in enumerate(reach.found) for b in found)
    pre, neg, add, dele = [], [], [], []
    for si, b in instances:
        s = schemas[si]
        pre.append(tuple(m(b) for m in s.make_pre))
        neg.append(tuple(m(b) for m in s.make_neg))
        add.append(tuple(m(b) for m in s.make_add))
        dele.append(tuple(m(b) for m in s.make_del))
    if limits is not None:
        limits.check(0, len(instances), "grounding")
    return Grounding(
        objects=objects,
        predicates=tuple(sorted(predicates, key=predicates.__getitem__)),
        operators=tuple(operators),
        init=init,
        goal=encode(task.goal),
        negative_goal=encode(task.negative_goal),
        reached=frozenset(reach.reached),
        instances=tuple(instances),
        pre=tuple(pre),
        neg=tuple(neg),
        add=tuple(add),
        dele=tuple(dele),
    )
