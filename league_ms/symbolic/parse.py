"""The ground atoms of a task in column order (`AtomIndex`), and a per-atom reference PARSE.

    x_Psi = { psi(o_1..o_m) : c_psi(x, o_1..o_m) = True }      (paper Eq. 1)

PARSE itself is `SymbolicTaskMixin.current_atoms()` (league_ms.envs.symbolic_env): once per step,
one classifier call per predicate for all its ground atoms and all envs, a bool tensor
[num_envs, n_atoms] in `AtomIndex` column order; `AtomIndex.row_to_atoms` turns one env's row
into a frozenset. `parse_per_atom` evaluates the same atoms one by one through
`Predicate.holds`: the slow, obviously correct oracle the tests hold the batched PARSE to.
"""

from __future__ import annotations

from collections.abc import Collection, Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from league_ms.symbolic.grounding import bindings
from league_ms.symbolic.structs import GroundAtom, Object, Predicate

if TYPE_CHECKING:  # torch is imported where a tensor is made, so the planner never loads it
    import torch


@dataclass(frozen=True)
class AtomIndex:
    """The column order of a parsed atom tensor: ground atoms in (predicate, objects) order."""

    atoms: tuple[GroundAtom, ...]
    position: dict[GroundAtom, int] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", {a: i for i, a in enumerate(self.atoms)})

    @classmethod
    def build(cls, objects: Collection[Object], predicates: Iterable[Predicate]) -> AtomIndex:
        atoms = [GroundAtom(p, objs) for p in predicates for objs in bindings(p.types, objects)]
        return cls(tuple(atoms))

    def __len__(self) -> int:
        return len(self.atoms)

    def column(self, atom: GroundAtom) -> int:
        try:
            return self.position[atom]
        except KeyError:
            raise KeyError(f"atom {atom} is not in this atom index") from None

    def row_to_atoms(self, row: torch.Tensor) -> frozenset[GroundAtom]:
        """One env's row of the parse tensor as the set of true ground atoms."""
        import torch

        if row.ndim != 1 or row.shape[0] != len(self.atoms):
            raise ValueError(
                f"expected a row of {len(self.atoms)} atoms, got shape {tuple(row.shape)}"
            )
        idx = torch.nonzero(row, as_tuple=False).flatten().tolist()
        return frozenset(self.atoms[i] for i in idx)

    def atoms_to_row(self, atoms: Iterable[GroundAtom]) -> torch.Tensor:
        import torch

        row = torch.zeros(len(self.atoms), dtype=torch.bool)
        for a in atoms:
            row[self.column(a)] = True
        return row

    def mask(self, atoms: Iterable[GroundAtom]) -> torch.Tensor:
        """Boolean column mask for a set of atoms (e.g. a goal), for batched subset tests."""
        return self.atoms_to_row(atoms)


def parse_per_atom(
    state: Any,
    objects: Collection[Object],
    predicates: Sequence[Predicate],
    index: AtomIndex | None = None,
) -> tuple[torch.Tensor, AtomIndex]:
    """Evaluate every ground atom on a batched state, one at a time through its predicate's
    classifier: (bool [num_envs, n_atoms], AtomIndex). The reference for the batched PARSE."""
    import torch

    index = index or AtomIndex.build(objects, predicates)
    if not index.atoms:
        raise ValueError("parse: no ground atoms (no predicates, or no objects of their types)")
    by_name = {p.name: p for p in predicates}
    columns = []
    for atom in index.atoms:
        pred = by_name.get(atom.predicate.name, atom.predicate)
        columns.append(pred.holds(state, atom.objects))
    n = {c.shape[0] for c in columns}
    if len(n) != 1:
        raise ValueError(f"parse: classifiers disagree on num_envs: {sorted(n)}")
    return torch.stack(columns, dim=1), index
