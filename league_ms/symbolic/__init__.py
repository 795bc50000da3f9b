"""The symbolic interface of league_ms: pure Python, no simulator imports.

torch is imported only inside the batched PARSE and the classifiers, so the planner
(`league-ms plan`) starts without it.
"""

from league_ms.symbolic.grounding import bindings, ground
from league_ms.symbolic.parse import AtomIndex, parse_per_atom
from league_ms.symbolic.structs import (
    EitherType,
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
    "EitherType",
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
    "parse_per_atom",
]

# Planner entry points (appended): PDDL I/O and search, pure Python like the rest.
from league_ms.symbolic.limits import PlanningFailure, PlanningTimeout
from league_ms.symbolic.pddl import (
    Domain,
    PDDLError,
    Problem,
    parse_domain,
    parse_problem,
    read_domain,
    read_problem,
    write_domain,
    write_problem,
)
from league_ms.symbolic.search import SearchResult, plan_task
from league_ms.symbolic.search_task import SearchTask
from league_ms.symbolic.validate import Validation, read_plan, validate_plan

__all__ += [
    "Domain",
    "PDDLError",
    "PlanningFailure",
    "PlanningTimeout",
    "Problem",
    "SearchResult",
    "SearchTask",
    "Validation",
    "parse_domain",
    "parse_problem",
    "plan_task",
    "read_domain",
    "read_plan",
    "read_problem",
    "validate_plan",
    "write_domain",
    "write_problem",
]
