"""Checks shared by the task tests: scripted plan execution and reward shape along it."""

from __future__ import annotations

import torch

from league_ms.envs.scripted import PlanExecution, execute_plan


def run_oracle_plan(env, horizon: int = 150) -> PlanExecution:
    """Execute the env's oracle plan with its scripted skills and check every operator."""
    u = env.unwrapped
    plan = u.oracle_plan(0)
    before = u.symbolic_state(0)
    result = execute_plan(env, plan, horizon=horizon)
    for outcome in result.outcomes:
        op = outcome.operator
        assert bool(outcome.preconditions_held.all()), f"{op}: PRE did not hold at its start"
        assert bool(outcome.effects_held.all()), (
            f"{op}: effects not reached in {outcome.steps} steps"
        )
        assert_rises_to_one(outcome.rewards[:, 0], str(op))
    after = u.symbolic_state(0)
    # after every operator EFF+ held and EFF- did not (checked above); overall the plan's
    # predicted final state is what the env parses (STRIPS progression of the initial state)
    predicted = before
    for op in plan:
        predicted = op.apply(predicted)
    assert predicted <= after, f"predicted atoms missing: {sorted(map(str, predicted - after))}"
    return result


def assert_rises_to_one(r: torch.Tensor, what: str) -> None:
    """R_psi along a scripted execution: below 1 until the last step, 1 there, and rising."""
    assert r[-1].item() == 1.0, f"{what}: R_psi ends at {r[-1].item():.3f}, not 1"
    assert torch.all(r[:-1] < 1.0), f"{what}: R_psi hit 1 before the effects held"
    half = max(len(r) // 2, 1)
    assert r[half:].mean() > r[:half].mean(), f"{what}: R_psi does not rise: {r.tolist()}"
    assert r[:-1].max() > r[0] + 0.2, f"{what}: R_psi stays flat before completion"
