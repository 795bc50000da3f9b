"""The symbolic interface of league_ms: pure Python + torch, no simulator imports."""

from league_ms.symbolic.grounding import bindings, ground
from league_ms.symbolic.parse import AtomIndex, parse
from league_ms.symbolic.structs import (
    GroundAtom,
    GroundOperator,
    LiftedAtom,
    LiftedOperator,
    Object,
    Predicate,
    SymbolicError,
    Task,
    Type,
    Variable,
)

__all__ = [
    "AtomIndex",
    "GroundAtom",
    "GroundOperator",
    "LiftedAtom",
    "LiftedOperator",
    "Object",
    "Predicate",
    "SymbolicError",
    "Task",
    "Type",
    "Variable",
    "bindings",
    "ground",
    "parse",
]
