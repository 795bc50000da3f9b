"""The stacking domain's classifiers, shared by StackAtTarget and its pure-torch stand-in.

They read what the task's `_step_state` computed: `s.grasped` [N, n_objects] and the
`s.extra["on"]` [N, n, n] / `s.extra["clear"]` [N, n] relations of the objects."""

from __future__ import annotations

import torch

from league_ms.envs.declarations import StepState, classifier


class StackingClassifiers:
    """c_psi of HandEmpty, Holding(?c), On(?c, ?s) and Clear(?s), as a task-env mixin."""

    @classifier("HandEmpty")
    def classify_hand_empty(self, s: StepState) -> torch.Tensor:
        return ~s.grasped.any(-1)

    @classifier("Holding")
    def classify_holding(self, s: StepState, c: torch.Tensor) -> torch.Tensor:
        return s.take(s.grasped, c)

    @classifier("On")
    def classify_on(self, s: StepState, c: torch.Tensor, sup: torch.Tensor) -> torch.Tensor:
        return s.extra["on"][s.env_arange, c, sup]

    @classifier("Clear")
    def classify_clear(self, s: StepState, sup: torch.Tensor) -> torch.Tensor:
        return s.take(s.extra["clear"], sup)
