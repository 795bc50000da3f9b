"""The ground operators of a task as tensors: what batched execution, rewards and EXTRACT read.

One row per ground operator (in `env.ground_operators` order), on the env's device:

    tables = env.op_tables
    tables.lifted[ids]            # [N] lifted-operator index of each env's ground operator
    tables.args[ids]              # [N, max_arity] object indices (0-padded past the arity)
    tables.pre / add / delete     # [G, n_atoms] bool masks (delete: EFF- minus EFF+)
    for li, name, group in tables.groups(ids, mask):   # envs of mask by lifted operator
        ...

Envs running different ground operators of one lifted operator share one policy call, so
`groups` is the loop every batched executor writes.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import torch

from league_ms.symbolic.parse import AtomIndex
from league_ms.symbolic.structs import GroundOperator, LiftedOperator, Object


@dataclass(frozen=True)
class OperatorTables:
    """Ground-operator tensors of one task env (see the module docstring)."""

    names: tuple[str, ...]
    """Lifted operator names, in domain order (the values of `lifted`)."""
    lifted: torch.Tensor
    """[G] long: lifted-operator index of every ground operator."""
    args: torch.Tensor
    """[G, max_arity] long: object indices of its parameters, 0 past its arity."""
    pre: torch.Tensor
    """[G, n_atoms] bool: PRE."""
    add: torch.Tensor
    """[G, n_atoms] bool: EFF+."""
    delete: torch.Tensor
    """[G, n_atoms] bool: EFF- without the atoms EFF+ re-adds."""

    def __post_init__(self) -> None:
        g = self.lifted.shape[0]
        for name in ("args", "pre", "add", "delete"):
            if getattr(self, name).shape[0] != g:
                raise ValueError(
                    f"OperatorTables.{name} has {getattr(self, name).shape[0]} rows, lifted has {g}"
                )

    @classmethod
    def build(
        cls,
        ground_operators: Sequence[GroundOperator],
        operators: Sequence[LiftedOperator],
        objects: Sequence[Object],
        atom_index: AtomIndex,
        device: torch.device | str,
    ) -> OperatorTables:
        names = tuple(op.name for op in operators)
        index = {o.name: i for i, o in enumerate(objects)}
        n_ops, n_atoms = len(ground_operators), len(atom_index)
        arity = max((len(op.objects) for op in ground_operators), default=0)
        args = torch.zeros((n_ops, max(arity, 1)), dtype=torch.long)
        pre = torch.zeros((n_ops, n_atoms), dtype=torch.bool)
        add = torch.zeros((n_ops, n_atoms), dtype=torch.bool)
        delete = torch.zeros((n_ops, n_atoms), dtype=torch.bool)
        for g, op in enumerate(ground_operators):
            for i, o in enumerate(op.objects):
                args[g, i] = index[o.name]
            pre[g] = atom_index.mask(op.preconditions)
            add[g] = atom_index.mask(op.add_effects)
            delete[g] = atom_index.mask(op.delete_effects - op.add_effects)
        lifted = torch.tensor([names.index(op.name) for op in ground_operators], dtype=torch.long)
        return cls(
            names,
            lifted.to(device),
            args.to(device),
            pre.to(device),
            add.to(device),
            delete.to(device),
        )

    def __len__(self) -> int:
        return int(self.lifted.shape[0])

    def groups(
        self, op_ids: torch.Tensor, mask: torch.Tensor
    ) -> Iterator[tuple[int, str, torch.Tensor]]:
        """(lifted index, name, bool [N] group) for every lifted operator that some env of
        `mask` runs; `op_ids` [N] are ground-operator ids."""
        lifted = self.lifted[op_ids]
        present = lifted[mask].unique().tolist() if bool(mask.any()) else []
        for li in present:
            yield li, self.names[li], mask & (lifted == li)

    def effects_hold(self, op_ids: torch.Tensor, atoms: torch.Tensor) -> torch.Tensor:
        """bool [N]: EFF+ of each env's ground operator hold in `atoms` [N, n_atoms], EFF- not."""
        add, delete = self.add[op_ids], self.delete[op_ids]
        return (atoms | ~add).all(-1) & ~(atoms & delete).any(-1)

    def preconditions_hold(self, op_ids: torch.Tensor, atoms: torch.Tensor) -> torch.Tensor:
        """bool [N]: PRE of each env's ground operator holds in `atoms`."""
        return (atoms | ~self.pre[op_ids]).all(-1)

    def frame(self, op_ids: torch.Tensor, atoms: torch.Tensor) -> torch.Tensor:
        """bool [N, n_atoms]: the atoms of `atoms` that each env's operator neither adds nor
        deletes (what full verification requires to survive the skill)."""
        return atoms & ~self.add[op_ids] & ~self.delete[op_ids]
