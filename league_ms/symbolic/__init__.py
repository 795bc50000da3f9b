"""The symbolic interface of league_ms: pure Python, no simulator imports.

torch is imported only inside the batched PARSE and the classifiers, so the planner
(`league-ms plan`) starts without it.
"""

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

# Planner entry points (appended): PDDL I/O and search, pure Python like the rest.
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
from league_ms.symbolic.search import (
    PlanningFailure,
    PlanningTimeout,
    SearchResult,
    SearchTask,
    plan_task,
)

__all__ += [
    "Domain",
    "PDDLError",
    "PlanningFailure",
    "PlanningTimeout",
    "Problem",
    "SearchResult",
    "SearchTask",
    "parse_domain",
    "parse_problem",
    "plan_task",
    "read_domain",
    "read_problem",
    "write_domain",
    "write_problem",
]
