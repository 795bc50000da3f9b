"""Which simulator entity each perceived object and drawer is synchronised into.

Perception names objects as the task's YAML does (`configs/real/<task>.yaml`); the sync needs
to know where each one lives in the ManiSkill env. By convention an object frame in the YAML is
the frame of the simulator entity of the same name, so the binding is found by name:

- an actor (`scene.actors[name]`, e.g. cubes, items): its pose, velocities zeroed;
- an articulation (`scene.articulations[name]`, e.g. a drawer cabinet): its root pose;
- a task-state position `<name>_pos` in the env's state dict (e.g. StackAtTarget's target
  region, which is not a physical body): its position (the region is axis-aligned in the sim);
- a drawer: the single joint of its `parent` articulation, or an articulation joint with the
  drawer's own name; its position is the joint position.

Anything that matches nothing raises `BindingError` listing what the env has, so a typo in a
config is found before the robot moves.
"""

from __future__ import annotations

import enum
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from league_ms.perception.config import PerceptionConfig
from league_ms.real.errors import BindingError


class BindingKind(enum.Enum):
    """How a perceived quantity is written into the simulator state."""

    ACTOR = "actor pose"
    ARTICULATION_ROOT = "articulation root pose"
    TASK_POSITION = "task-state position"
    JOINT = "articulation joint position"


@dataclass(frozen=True)
class ObjectBinding:
    """One perceived object (or drawer) and the simulator entity it is synced into."""

    name: str
    """Name in the perception config."""
    kind: BindingKind
    entity: str
    """Actor or articulation name, or the task-state key."""
    joint_index: int = -1
    """Index into the articulation's qpos (JOINT only)."""

    def describe(self) -> str:
        if self.kind is BindingKind.JOINT:
            return f"{self.name} -> joint {self.joint_index} of articulation {self.entity!r}"
        return f"{self.name} -> {self.kind.value} {self.entity!r}"


@dataclass(frozen=True)
class SyncBindings:
    """Bindings of every configured object and drawer (all must be estimated before a sync)."""

    objects: tuple[ObjectBinding, ...]
    drawers: tuple[ObjectBinding, ...] = ()

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(b.name for b in (*self.objects, *self.drawers))

    def describe(self) -> list[str]:
        return [b.describe() for b in (*self.objects, *self.drawers)]


def _task_positions(env: Any) -> dict[str, Any]:
    task = env.get_state_dict().get("task", {})
    return {
        k: v
        for k, v in task.items()
        if k.endswith("_pos") and getattr(v, "ndim", 0) == 2 and v.shape[-1] == 3
    }


def _joint_names(articulation: Any) -> list[str]:
    return [j.name for j in articulation.get_active_joints()]


def resolve_bindings(env: Any, perception: PerceptionConfig) -> SyncBindings:
    """Bind every object and drawer of `perception` to an entity of `env` (by name)."""
    base = env.unwrapped
    scene = base.scene
    robot = base.agent.robot.name
    actors = {n for n in scene.actors}
    articulations = {n: a for n, a in scene.articulations.items() if n != robot}
    positions = _task_positions(base)
    where = f"{perception.source} -> {type(base).__name__}"
    objects = []
    for spec in perception.objects:
        n = spec.name
        if n in actors:
            objects.append(ObjectBinding(n, BindingKind.ACTOR, n))
        elif n in articulations:
            objects.append(ObjectBinding(n, BindingKind.ARTICULATION_ROOT, n))
        elif f"{n}_pos" in positions:
            objects.append(ObjectBinding(n, BindingKind.TASK_POSITION, f"{n}_pos"))
        else:
            raise BindingError(
                f"{where}: object {n!r} matches no actor {sorted(actors)}, articulation "
                f"{sorted(articulations)} or task-state position {sorted(positions)}"
            )
    drawers = []
    for d in perception.drawers:
        if d.parent is not None and d.parent in articulations:
            joints = _joint_names(articulations[d.parent])
            if len(joints) != 1:
                raise BindingError(
                    f"{where}: drawer {d.name!r}: parent articulation {d.parent!r} has "
                    f"{len(joints)} joints {joints}; name the drawer after one of them"
                )
            drawers.append(ObjectBinding(d.name, BindingKind.JOINT, d.parent, 0))
            continue
        owner = [
            (a, _joint_names(art).index(d.name))
            for a, art in articulations.items()
            if d.name in _joint_names(art)
        ]
        if len(owner) != 1:
            known = {a: _joint_names(art) for a, art in articulations.items()}
            raise BindingError(
                f"{where}: drawer {d.name!r} (parent {d.parent!r}) is neither a single-joint "
                f"articulation's drawer nor a joint name; articulations and joints: {known}"
            )
        drawers.append(ObjectBinding(d.name, BindingKind.JOINT, owner[0][0], owner[0][1]))
    return SyncBindings(tuple(objects), tuple(drawers))


def bound_entities(bindings: SyncBindings, kinds: Iterable[BindingKind]) -> set[str]:
    kinds = set(kinds)
    return {b.entity for b in (*bindings.objects, *bindings.drawers) if b.kind in kinds}


def required_objects(env: Any) -> list[str]:
    """Task objects the perception config must cover: every symbolic object of the env that a
    binding could write (an actor, articulation or `<name>_pos` task-state position). Objects
    without one (StackAtTarget's `table`, a free parking spot) are the env's own business."""
    base = env.unwrapped
    scene = base.scene
    positions = _task_positions(base)
    return [
        o.name
        for o in base.objects
        if o.name in scene.actors or o.name in scene.articulations or f"{o.name}_pos" in positions
    ]
