"""Frozen, self-validating symbolic structs: the vocabulary of the task planner (paper Sec. III-A).

Types, objects, predicates (with batched classifiers), lifted and ground atoms, lifted and ground
operators <PAR, PRE, EFF+, EFF->, and planning tasks. Every struct is an immutable value: it checks
itself once at construction and hashes by value, so atoms and operators can live in frozensets and
be compared across planner calls. Nothing here imports SAPIEN or ManiSkill.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Collection, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import torch

_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_\-]*$")

ROOT_TYPE_NAME = "object"
"""PDDL's implicit root type: every type is a subtype of `Type(ROOT_TYPE_NAME)`."""


class SymbolicError(ValueError):
    """A symbolic struct was built from inconsistent parts (wrong arity, unknown variable, ...)."""


def _check_name(kind: str, name: str, pattern: re.Pattern[str] = _NAME) -> None:
    if not isinstance(name, str) or not pattern.match(name):
        raise SymbolicError(f"{kind} name {name!r} is not a valid identifier")


@dataclass(frozen=True, order=True)
class Type:
    """An object type, optionally a subtype of `parent` (PDDL `:typing`)."""

    name: str
    parent: Type | None = None

    def __post_init__(self) -> None:
        _check_name("type", self.name)
        seen = {self.name}
        t = self.parent
        while t is not None:
            if t.name in seen:
                raise SymbolicError(f"type {self.name!r} has a cyclic parent chain")
            seen.add(t.name)
            t = t.parent

    @cached_property
    def ancestors(self) -> tuple[Type, ...]:
        """This type followed by its parent, grandparent, ... up to the root."""
        chain: list[Type] = []
        t: Type | None = self
        while t is not None:
            chain.append(t)
            t = t.parent
        return tuple(chain)

    def is_subtype_of(self, other: Type) -> bool:
        """`other` is this type or an ancestor; every type is a subtype of the root `object`.

        The parentless `Type("object")` is PDDL's implicit root, so top-level types need no
        parent: a hand-built `Type("peg")` equals the `peg` the PDDL reader makes, and still
        fits an untyped (`object`) argument.
        """
        return other in self.ancestors or (other.parent is None and other.name == ROOT_TYPE_NAME)

    def __str__(self) -> str:
        return self.name


@dataclass(frozen=True, order=True)
class Object:
    """A typed object entity o in O, e.g. `peg1 - peg`."""

    name: str
    type: Type

    def __post_init__(self) -> None:
        _check_name("object", self.name)

    def is_instance(self, t: Type) -> bool:
        return self.type.is_subtype_of(t)

    def __str__(self) -> str:
        return self.name


@dataclass(frozen=True, order=True)
class Variable:
    """A typed operator parameter, e.g. `?object - peg`. The name includes the leading '?'."""

    name: str
    type: Type

    def __post_init__(self) -> None:
        _check_name("variable", self.name, re.compile(r"^\?[A-Za-z][A-Za-z0-9_\-]*$"))

    def __str__(self) -> str:
        return self.name


# (state, objects) -> bool tensor [num_envs]. `state` is whatever the environment hands over
# (a LeagueTaskEnv, or a dict of feature tensors in tests); objects come in argument order.
Classifier = Callable[[Any, Sequence[Object]], torch.Tensor]


@dataclass(frozen=True)
class Predicate:
    """A named relation over typed arguments with a batched binary classifier c_psi.

    The classifier takes part in neither equality nor hashing: a predicate is identified by its name
    and argument types, so the PDDL reader's predicates (no classifier) equal the environment's.
    """

    name: str
    types: tuple[Type, ...]
    classifier: Classifier | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        _check_name("predicate", self.name)
        object.__setattr__(self, "types", tuple(self.types))
        for t in self.types:
            if not isinstance(t, Type):
                raise SymbolicError(f"predicate {self.name}: argument type {t!r} is not a Type")

    @property
    def arity(self) -> int:
        return len(self.types)

    def with_classifier(self, classifier: Classifier) -> Predicate:
        return Predicate(self.name, self.types, classifier)

    def holds(self, state: Any, objects: Sequence[Object]) -> torch.Tensor:
        """Evaluate c_psi(state, objects) -> bool tensor [num_envs]."""
        if self.classifier is None:
            raise SymbolicError(f"predicate {self.name} has no classifier bound")
        self._check_args("object", objects, [o.type for o in objects])
        out = self.classifier(state, objects)
        if not isinstance(out, torch.Tensor) or out.dtype != torch.bool or out.ndim != 1:
            raise SymbolicError(
                f"classifier of {self.name} must return a 1-D bool tensor [num_envs], got "
                f"{getattr(out, 'dtype', type(out))} with shape {tuple(getattr(out, 'shape', ()))}"
            )
        return out

    def _check_args(self, kind: str, args: Sequence[Any], arg_types: Sequence[Type]) -> None:
        if len(args) != self.arity:
            raise SymbolicError(
                f"predicate {self.name} takes {self.arity} argument(s), got {len(args)}: "
                f"{', '.join(map(str, args))}"
            )
        for arg, t, want in zip(args, arg_types, self.types, strict=True):
            if not t.is_subtype_of(want):
                raise SymbolicError(
                    f"predicate {self.name}: {kind} {arg} has type {t}, expected {want}"
                )

    def __call__(self, *args: Object | Variable) -> GroundAtom | LiftedAtom:
        """`On(a, b)` with objects gives a GroundAtom, with variables a LiftedAtom."""
        if args and all(isinstance(a, Variable) for a in args):
            return LiftedAtom(self, tuple(args))  # type: ignore[arg-type]
        return GroundAtom(self, tuple(args))  # type: ignore[arg-type]

    def __str__(self) -> str:
        return self.name


@dataclass(frozen=True)
class LiftedAtom:
    predicate: Predicate
    variables: tuple[Variable, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "variables", tuple(self.variables))
        if not all(isinstance(v, Variable) for v in self.variables):
            raise SymbolicError(f"lifted atom {self.predicate.name}: arguments must be variables")
        self.predicate._check_args("variable", self.variables, [v.type for v in self.variables])

    def ground(self, binding: Mapping[Variable, Object]) -> GroundAtom:
        return GroundAtom(self.predicate, tuple(binding[v] for v in self.variables))

    def __str__(self) -> str:
        return f"{self.predicate.name}({', '.join(v.name for v in self.variables)})"


@dataclass(frozen=True)
class GroundAtom:
    predicate: Predicate
    objects: tuple[Object, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "objects", tuple(self.objects))
        if not all(isinstance(o, Object) for o in self.objects):
            raise SymbolicError(f"ground atom {self.predicate.name}: arguments must be objects")
        self.predicate._check_args("object", self.objects, [o.type for o in self.objects])

    def __str__(self) -> str:
        return f"{self.predicate.name}({', '.join(o.name for o in self.objects)})"

    def __lt__(self, other: GroundAtom) -> bool:
        return (self.predicate.name, self.objects) < (other.predicate.name, other.objects)


def _as_lifted(atom: LiftedAtom | GroundAtom) -> LiftedAtom:
    """Operators hold lifted atoms; a nullary `HandEmpty()` is built as a GroundAtom, so lift it."""
    if isinstance(atom, LiftedAtom):
        return atom
    if isinstance(atom, GroundAtom) and not atom.objects:
        return LiftedAtom(atom.predicate, ())
    raise SymbolicError(f"operator atoms must be lifted (over variables), got {atom}")


@dataclass(frozen=True)
class LiftedOperator:
    """A lifted skill operator <PAR, PRE, EFF+, EFF->; every variable used must be in PAR."""

    name: str
    parameters: tuple[Variable, ...]
    preconditions: frozenset[LiftedAtom]
    add_effects: frozenset[LiftedAtom]
    delete_effects: frozenset[LiftedAtom]

    def __post_init__(self) -> None:
        _check_name("operator", self.name)
        object.__setattr__(self, "parameters", tuple(self.parameters))
        for attr in ("preconditions", "add_effects", "delete_effects"):
            object.__setattr__(self, attr, frozenset(map(_as_lifted, getattr(self, attr))))
        names = [v.name for v in self.parameters]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise SymbolicError(f"operator {self.name}: duplicate parameter(s) {duplicates}")
        params = set(self.parameters)
        for attr, label in (
            ("preconditions", "PRE"),
            ("add_effects", "EFF+"),
            ("delete_effects", "EFF-"),
        ):
            for atom in getattr(self, attr):
                for v in atom.variables:
                    if v not in params:
                        raise SymbolicError(
                            f"operator {self.name}: variable {v} in {label} atom {atom} is not "
                            f"a parameter (PAR = [{', '.join(map(str, self.parameters))}])"
                        )

    @property
    def types(self) -> tuple[Type, ...]:
        return tuple(v.type for v in self.parameters)

    def ground(self, objects: Sequence[Object]) -> GroundOperator:
        return GroundOperator(self, tuple(objects))

    def __str__(self) -> str:
        return f"{self.name}({', '.join(f'{v} - {v.type}' for v in self.parameters)})"


@dataclass(frozen=True)
class GroundOperator:
    """A lifted operator with its parameters bound to objects: <PRE, EFF+, EFF->."""

    operator: LiftedOperator
    objects: tuple[Object, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "objects", tuple(self.objects))
        params = self.operator.parameters
        if len(self.objects) != len(params):
            raise SymbolicError(
                f"operator {self.operator.name} takes {len(params)} object(s), got "
                f"{len(self.objects)}"
            )
        for o, v in zip(self.objects, params, strict=True):
            if not isinstance(o, Object) or not o.is_instance(v.type):
                raise SymbolicError(
                    f"operator {self.operator.name}: {o} cannot bind {v} - {v.type}"
                )

    @property
    def name(self) -> str:
        return self.operator.name

    @cached_property
    def binding(self) -> dict[Variable, Object]:
        return dict(zip(self.operator.parameters, self.objects, strict=True))

    @cached_property
    def preconditions(self) -> frozenset[GroundAtom]:
        return frozenset(a.ground(self.binding) for a in self.operator.preconditions)

    @cached_property
    def add_effects(self) -> frozenset[GroundAtom]:
        return frozenset(a.ground(self.binding) for a in self.operator.add_effects)

    @cached_property
    def delete_effects(self) -> frozenset[GroundAtom]:
        return frozenset(a.ground(self.binding) for a in self.operator.delete_effects)

    def applicable(self, atoms: Collection[GroundAtom]) -> bool:
        """PRE is a subset of the symbolic state."""
        return self.preconditions <= atoms  # type: ignore[operator]

    def apply(self, atoms: frozenset[GroundAtom]) -> frozenset[GroundAtom]:
        """F(x, op) = (x minus EFF-) union EFF+ (paper Eq. 4); does not check applicability."""
        return (frozenset(atoms) - self.delete_effects) | self.add_effects

    def effects_hold(self, atoms: Collection[GroundAtom]) -> bool:
        """The expected effects are visible in a parsed state: EFF+ present, EFF- absent."""
        return self.add_effects <= atoms and not any(  # type: ignore[operator]
            a in atoms for a in self.delete_effects - self.add_effects
        )

    def __str__(self) -> str:
        return f"{self.operator.name}({', '.join(o.name for o in self.objects)})"


@dataclass(frozen=True)
class Task:
    """A planning problem: objects, initial atoms and goal atoms, all consistent with each other."""

    objects: frozenset[Object]
    init: frozenset[GroundAtom]
    goal: frozenset[GroundAtom]

    def __post_init__(self) -> None:
        for attr in ("objects", "init", "goal"):
            object.__setattr__(self, attr, frozenset(getattr(self, attr)))
        names: dict[str, Object] = {}
        for o in self.objects:
            if o.name in names and names[o.name] != o:
                raise SymbolicError(f"task: object name {o.name!r} is used with two types")
            names[o.name] = o
        for label, atoms in (("init", self.init), ("goal", self.goal)):
            for atom in atoms:
                for o in atom.objects:
                    if o not in self.objects:
                        raise SymbolicError(f"task: {label} atom {atom} uses unknown object {o}")

    def goal_reached(self, atoms: Collection[GroundAtom]) -> bool:
        return self.goal <= atoms  # type: ignore[operator]

    def sorted_objects(self) -> Iterator[Object]:
        return iter(sorted(self.objects))
