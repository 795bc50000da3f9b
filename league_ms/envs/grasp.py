"""Batched contact forces and the Panda grasp test over several objects.

ManiSkill's `Panda.is_grasping(obj)` makes two pairwise contact queries per object, and on the CPU
each query fetches and scans every contact of the scene. `GraspDetector` answers all
(finger, object) pairs from one contact fetch on the CPU, or one prebuilt pair query on the GPU,
and tests all objects' forces together; the test itself is ManiSkill's (both fingers push with at
least `min_force` within `max_angle` of their closing direction).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch
from mani_skill.agents.robots import Panda
from mani_skill.envs.scene import ManiSkillScene
from mani_skill.utils.structs import Actor, Link


class PairwiseContactForces:
    """Net contact force on the first of each (a, b) pair, for every env: [N, n_pairs, 3]."""

    def __init__(self, scene: ManiSkillScene, pairs: Sequence[tuple[Actor | Link, Actor | Link]]):
        self.scene = scene
        self.pairs = list(pairs)
        self._query = None
        if not scene.gpu_sim_enabled:
            entities = [(a._bodies[0].entity, b._bodies[0].entity) for a, b in self.pairs]
            self._cpu_index: dict[tuple[object, object], tuple[int, float]] = {}
            for i, (ea, eb) in enumerate(entities):
                self._cpu_index[(ea, eb)] = (i, 1.0)
                self._cpu_index[(eb, ea)] = (i, -1.0)

    def forces(self) -> torch.Tensor:
        scene = self.scene
        if scene.gpu_sim_enabled:
            if self._query is None:  # built lazily: GPU buffers exist only after reconfiguration
                body_pairs = [
                    bp for a, b in self.pairs for bp in zip(a._bodies, b._bodies, strict=True)
                ]
                self._query = scene.px.gpu_create_contact_pair_impulse_query(body_pairs)
            scene.px.gpu_query_contact_pair_impulses(self._query)
            imp = self._query.cuda_impulses.torch().clone()  # [n_pairs * N, 3], pair-major
            n = scene.num_envs
            return imp.reshape(len(self.pairs), n, 3).transpose(0, 1) / scene.px.timestep
        out = np.zeros((len(self.pairs), 3))
        for contact in scene.px.get_contacts():
            hit = self._cpu_index.get((contact.bodies[0].entity, contact.bodies[1].entity))
            if hit is not None:
                i, sign = hit
                for point in contact.points:
                    out[i] += sign * np.asarray(point.impulse)
        forces = torch.as_tensor(out / scene.px.timestep, dtype=torch.float32, device=scene.device)
        return forces[None]


def _local_y_axis(q: torch.Tensor) -> torch.Tensor:
    w, x, y, z = q.unbind(-1)
    return torch.stack(
        (2.0 * (x * y - w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z + w * x)), dim=-1
    )


class GraspDetector:
    """bool [N, n_objects]: which objects the Panda grasps (ManiSkill's `is_grasping` test)."""

    def __init__(
        self,
        agent: Panda,
        objects: Sequence[Actor],
        min_force: float = 0.5,
        max_angle_deg: float = 85.0,
    ) -> None:
        self.agent = agent
        self.n = len(objects)
        pairs = [(agent.finger1_link, o) for o in objects] + [
            (agent.finger2_link, o) for o in objects
        ]
        self.contacts = PairwiseContactForces(agent.scene, pairs)
        self.min_force = min_force
        self.cos_max = math.cos(math.radians(max_angle_deg))

    def __call__(self) -> torch.Tensor:
        f = self.contacts.forces()
        left_dir = _local_y_axis(self.agent.finger1_link.pose.q)[:, None]  # opening directions
        right_dir = -_local_y_axis(self.agent.finger2_link.pose.q)[:, None]
        return self._ok(f[:, : self.n], left_dir) & self._ok(f[:, self.n :], right_dir)

    def _ok(self, forces: torch.Tensor, direction: torch.Tensor) -> torch.Tensor:
        norm = torch.linalg.norm(forces, dim=-1)
        cos = (forces * direction).sum(-1) / norm.clamp(min=1e-9)
        return (norm >= self.min_force) & (cos >= self.cos_max)
