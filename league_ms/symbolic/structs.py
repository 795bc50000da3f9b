"""Frozen, self-validating symbolic structs: the vocabulary of the task planner (paper Sec. III-A).

Types (and `either` unions of types), objects, predicates (with batched classifiers), lifted and
ground atoms, lifted and ground operators <PAR, PRE, EFF+, EFF-> (plus negative preconditions and
(in)equality constraints), and planning tasks. Every struct is an immutable value: it checks itself
once at construction and hashes by value, so atoms and operators can live in frozensets and be
compared across planner calls. Nothing here imports SAPIEN or ManiSkill, and torch only when a
classifier is evaluated.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # torch only where a classifier runs (Predicate.holds), not on the planner path
    import torch

_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_\-]*$")
_VARIABLE = re.compile(r"^\?[A-Za-z][A-Za-z0-9_\-]*$")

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

    def is_subtype_of(self, other: Type | EitherType) -> bool:
        """`other` is this type or an ancestor; every type is a subtype of the root `object`.

        The parentless `Type("object")` is PDDL's implicit root, so top-level types need no
        parent: a hand-built `Type("peg")` equals the `peg` the PDDL reader makes, and still
        fits an untyped (`object`) argument. A type fits `(either a b)` when it fits a or b.
        """
        if isinstance(other, EitherType):
            return any(self.is_subtype_of(m) for m in other.members)
        return other in self.ancestors or (other.parent is None and other.name == ROOT_TYPE_NAME)

    def __str__(self) -> str:
        return self.name


@dataclass(frozen=True)
class EitherType:
    """PDDL `(either a b ...)`: a parameter or predicate argument that takes an a or a b.

    Only arguments have union types; an object always has one plain `Type`. `name` is the PDDL
    spelling, so writers print it as it is read.
    """

    members: tuple[Type, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "members", tuple(self.members))
        if len(self.members) < 1:
            raise SymbolicError("(either ...) needs at least one type")
        for m in self.members:
            if not isinstance(m, Type):
                raise SymbolicError(f"(either ...) member {m!r} is not a Type")
        names = [m.name for m in self.members]
        if len(set(names)) != len(names):
            raise SymbolicError(f"(either {' '.join(names)}) names a type twice")

    @property
    def name(self) -> str:
        return f"(either {' '.join(m.name for m in self.members)})"

    def is_subtype_of(self, other: Type | EitherType) -> bool:
        """Every member fits `other` (so any object of this union does)."""
        return all(m.is_subtype_of(other) for m in self.members)

    def __str__(self) -> str:
        return self.name


ArgType = Type | EitherType
"""The type of a parameter or predicate argument: a plain type or an `(either ...)` union."""


@dataclass(frozen=True, order=True)
class Object:
    """A typed object entity o in O, e.g. `peg1 - peg`."""

    name: str
    type: Type

    def __post_init__(self) -> None:
        _check_name("object", self.name)
        if not isinstance(self.type, Type):
            raise SymbolicError(f"object {self.name}: type {self.type!r} is not a plain Type")

    def is_instance(self, t: ArgType) -> bool:
        return self.type.is_subtype_of(t)

    def __str__(self) -> str:
        return self.name


@dataclass(frozen=True, order=True)
class Variable:
    """A typed operator parameter, e.g. `?object - peg`. The name includes the leading '?'."""

    name: str
    type: ArgType

    def __post_init__(self) -> None:
        if not isinstance(self.type, (Type, EitherType)):
            raise SymbolicError(f"variable {self.name}: type {self.type!r} is not a Type")
        _check_name("variable", self.name, _VARIABLE)

    def __str__(self) -> str:
        return self.name


# (state, objects) -> bool tensor [num_envs]. `state` is whatever the environment hands over
# (a LeagueTaskEnv, or a dict of feature tensors in tests); objects come in argument order.
Classifier = Callable[[Any, Sequence[Object]], "torch.Tensor"]


@dataclass(frozen=True)
class Predicate:
    """A named relation over typed arguments with a batched binary classifier c_psi.

    The classifier takes part in neither equality nor hashing: a predicate is identified by its name
    and argument types, so the PDDL reader's predicates (no classifier) equal the environment's.
    """

    name: str
    types: tuple[ArgType, ...]
    classifier: Classifier | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        _check_name("predicate", self.name)
        object.__setattr__(self, "types", tuple(self.types))
        for t in self.types:
            if not isinstance(t, (Type, EitherType)):
                raise SymbolicError(f"predicate {self.name}: argument type {t!r} is not a Type")

    @property
    def arity(self) -> int:
        return len(self.types)

    def with_classifier(self, classifier: Classifier) -> Predicate:
        return Predicate(self.name, self.types, classifier)

    def holds(self, state: Any, objects: Sequence[Object]) -> torch.Tensor:
        """Evaluate c_psi(state, objects) -> bool tensor [num_envs]."""
        import torch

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

    def _check_args(self, kind: str, args: Sequence[Any], arg_types: Sequence[ArgType]) -> None:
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
        """`On(a, b)` with objects gives a GroundAtom; with any variable a LiftedAtom (whose
        other arguments are constants)."""
        if any(isinstance(a, Variable) for a in args):
            return LiftedAtom(self, tuple(args))
        return GroundAtom(self, tuple(args))  # type: ignore[arg-type]

    def __str__(self) -> str:
        return self.name


Term = Variable | Object
"""An argument of a lifted atom: a parameter, or a constant object (PDDL `:constants`)."""


@dataclass(frozen=True)
class LiftedAtom:
    """A predicate over terms: variables (operator parameters) and constants (objects)."""

    predicate: Predicate
    terms: tuple[Term, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "terms", tuple(self.terms))
        if not all(isinstance(t, (Variable, Object)) for t in self.terms):
            raise SymbolicError(
                f"lifted atom {self.predicate.name}: arguments must be variables or constants"
            )
        self.predicate._check_args("argument", self.terms, [t.type for t in self.terms])

    @property
    def variables(self) -> tuple[Variable, ...]:
        """The variables among the terms, in argument order (constants left out)."""
        return tuple(t for t in self.terms if isinstance(t, Variable))

    def ground(self, binding: Mapping[Variable, Object]) -> GroundAtom:
        return GroundAtom(self.predicate, _bind(self.terms, binding))

    def __str__(self) -> str:
        return f"{self.predicate.name}({', '.join(t.name for t in self.terms)})"


def _bind(terms: Sequence[Term], binding: Mapping[Variable, Object]) -> tuple[Object, ...]:
    return tuple(binding[t] if isinstance(t, Variable) else t for t in terms)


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
    """Operators hold lifted atoms; a nullary `HandEmpty()` is built as a GroundAtom, so lift it.

    A ground atom with objects is refused (most likely a binding leaked into an operator); an
    atom over constants only is written `LiftedAtom(pred, (obj, ...))` on purpose.
    """
    if isinstance(atom, LiftedAtom):
        return atom
    if isinstance(atom, GroundAtom) and not atom.objects:
        return LiftedAtom(atom.predicate, ())
    raise SymbolicError(
        f"operator atoms must be lifted (over variables or constants), got {atom}; write an "
        "atom over constants as LiftedAtom(predicate, (object, ...))"
    )


Equation = tuple[Term, Term]
"""`(= a b)` as a pair of terms; `LiftedOperator.equalities` / `.inequalities` hold these."""


@dataclass(frozen=True)
class LiftedOperator:
    """A lifted skill operator <PAR, PRE, EFF+, EFF->; every variable used must be in PAR.

    PDDL semantics: a binding may give two parameters the same object unless `inequalities`
    (PDDL `(not (= ?a ?b))`) says otherwise. `negative_preconditions` must be false for the
    operator to apply (`:negative-preconditions`); `equalities` and `inequalities` constrain the
    binding itself (`:equality`). Effects are applied delete-first, so an atom both deleted and
    added holds afterwards.
    """

    name: str
    parameters: tuple[Variable, ...]
    preconditions: frozenset[LiftedAtom]
    add_effects: frozenset[LiftedAtom]
    delete_effects: frozenset[LiftedAtom]
    negative_preconditions: frozenset[LiftedAtom] = frozenset()
    equalities: frozenset[Equation] = frozenset()
    inequalities: frozenset[Equation] = frozenset()

    def __post_init__(self) -> None:
        _check_name("operator", self.name)
        object.__setattr__(self, "parameters", tuple(self.parameters))
        for attr in ("preconditions", "add_effects", "delete_effects", "negative_preconditions"):
            object.__setattr__(self, attr, frozenset(map(_as_lifted, getattr(self, attr))))
        names = [v.name for v in self.parameters]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise SymbolicError(f"operator {self.name}: duplicate parameter(s) {duplicates}")
        params = set(self.parameters)

        def check_term(t: Any, label: str, where: object) -> None:
            if isinstance(t, Variable) and t not in params:
                raise SymbolicError(
                    f"operator {self.name}: variable {t} in {label} {where} is not a parameter "
                    f"(PAR = [{', '.join(map(str, self.parameters))}])"
                )
            if not isinstance(t, (Variable, Object)):
                raise SymbolicError(
                    f"operator {self.name}: {label} {where} has {t!r}, not a variable or object"
                )

        for attr, label in (
            ("preconditions", "PRE atom"),
            ("add_effects", "EFF+ atom"),
            ("delete_effects", "EFF- atom"),
            ("negative_preconditions", "negative PRE atom"),
        ):
            for atom in getattr(self, attr):
                for t in atom.terms:
                    check_term(t, label, atom)
        for attr, sign in (("equalities", "="), ("inequalities", "!=")):
            pairs = frozenset(tuple(p) for p in getattr(self, attr))
            object.__setattr__(self, attr, pairs)
            for pair in pairs:
                if len(pair) != 2:
                    raise SymbolicError(f"operator {self.name}: {attr} entry {pair!r} is no pair")
                for t in pair:
                    check_term(t, "constraint", f"({pair[0]} {sign} {pair[1]})")

    @property
    def types(self) -> tuple[ArgType, ...]:
        return tuple(v.type for v in self.parameters)

    def admits(self, objects: Sequence[Object]) -> bool:
        """The binding `parameters -> objects` satisfies the (in)equality constraints."""
        if not (self.equalities or self.inequalities):
            return True
        b = dict(zip(self.parameters, objects, strict=True))
        same = [b.get(x, x) == b.get(y, y) for x, y in self.equalities]  # type: ignore[call-overload]
        differ = [b.get(x, x) != b.get(y, y) for x, y in self.inequalities]  # type: ignore[call-overload]
        return all(same) and all(differ)

    def ground(self, objects: Sequence[Object]) -> GroundOperator:
        return GroundOperator(self, tuple(objects))

    def __str__(self) -> str:
        return f"{self.name}({', '.join(f'{v} - {v.type}' for v in self.parameters)})"


@dataclass(frozen=True)
class GroundOperator:
    """A lifted operator with its parameters bound to objects: <PRE, EFF+, EFF->.

    The binding must respect the parameter types and the operator's (in)equality constraints.
    """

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
        if not self.operator.admits(self.objects):
            names = ", ".join(o.name for o in self.objects)
            raise SymbolicError(
                f"operator {self.operator.name}: binding ({names}) violates its (in)equality "
                "constraints"
            )

    @classmethod
    def trusted(cls, operator: LiftedOperator, objects: tuple[Object, ...]) -> GroundOperator:
        """Build without the checks, for a grounder whose bindings come from the operator's own
        parameter domains and constraints (`ground_reachable`); everyone else uses the
        constructor."""
        op = object.__new__(cls)
        object.__setattr__(op, "operator", operator)
        object.__setattr__(op, "objects", objects)
        return op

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
    def negative_preconditions(self) -> frozenset[GroundAtom]:
        return frozenset(a.ground(self.binding) for a in self.operator.negative_preconditions)

    @cached_property
    def add_effects(self) -> frozenset[GroundAtom]:
        return frozenset(a.ground(self.binding) for a in self.operator.add_effects)

    @cached_property
    def delete_effects(self) -> frozenset[GroundAtom]:
        return frozenset(a.ground(self.binding) for a in self.operator.delete_effects)

    def applicable(self, atoms: Collection[GroundAtom]) -> bool:
        """PRE is a subset of the symbolic state and no negative precondition holds in it."""
        return self.preconditions <= atoms and not any(  # type: ignore[operator]
            a in atoms for a in self.negative_preconditions
        )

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
    """A planning problem: objects, initial atoms and goal atoms, all consistent with each other.

    `goal` atoms must hold at the end and `negative_goal` atoms must not (PDDL `(not ...)` in a
    goal, with `:negative-preconditions`).
    """

    objects: frozenset[Object]
    init: frozenset[GroundAtom]
    goal: frozenset[GroundAtom]
    negative_goal: frozenset[GroundAtom] = frozenset()

    def __post_init__(self) -> None:
        for attr in ("objects", "init", "goal", "negative_goal"):
            object.__setattr__(self, attr, frozenset(getattr(self, attr)))
        names: dict[str, Object] = {}
        for o in self.objects:
            if o.name in names and names[o.name] != o:
                raise SymbolicError(f"task: object name {o.name!r} is used with two types")
            names[o.name] = o
        for label, atoms in (
            ("init", self.init),
            ("goal", self.goal),
            ("negative goal", self.negative_goal),
        ):
            for atom in atoms:
                for o in atom.objects:
                    if o not in self.objects:
                        raise SymbolicError(f"task: {label} atom {atom} uses unknown object {o}")

    def goal_reached(self, atoms: Collection[GroundAtom]) -> bool:
        return self.goal <= atoms and not any(  # type: ignore[operator]
            a in atoms for a in self.negative_goal
        )
