"""Batched Panda grasp test over several objects (ManiSkill's `Panda.is_grasping`, vectorised).

`is_grasping` recomputes the finger frames for every object; here they are computed once and all
objects' contact forces are tested together, which matters in the per-step atom computation.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from mani_skill.agents.robots import Panda
from mani_skill.utils.structs import Actor


def grasped_flags(
    agent: Panda, actors: Sequence[Actor], min_force: float = 0.5, max_angle_deg: float = 85.0
) -> torch.Tensor:
    """bool [N, len(actors)]: both fingers push on the object, along their closing direction."""
    scene = agent.scene
    left = agent.finger1_link.pose.to_transformation_matrix()[..., :3, 1]  # [N, 3]
    right = -agent.finger2_link.pose.to_transformation_matrix()[..., :3, 1]
    lf = torch.stack([scene.get_pairwise_contact_forces(agent.finger1_link, a) for a in actors], 1)
    rf = torch.stack([scene.get_pairwise_contact_forces(agent.finger2_link, a) for a in actors], 1)
    cos_max = torch.cos(torch.deg2rad(torch.tensor(max_angle_deg)))

    def ok(forces: torch.Tensor, direction: torch.Tensor) -> torch.Tensor:
        norm = torch.linalg.norm(forces, dim=-1)
        cos = (forces * direction[:, None, :]).sum(-1) / norm.clamp(min=1e-9)
        return (norm >= min_force) & (cos >= cos_max)

    return ok(lf, left) & ok(rf, right)
