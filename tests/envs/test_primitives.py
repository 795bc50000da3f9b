"""Every operator's transition primitive ends at its goal: the TCP (approach) or the held object
(carry) within 1 cm / 5 deg of the pose the task declares, for each task, from several start
states reached by the scripted skills along the oracle plan; OMPL and the scripted waypoints."""

from __future__ import annotations

import math

import pytest
import torch

from league_ms.constants import APPROACH_HEIGHT
from league_ms.envs.factory import make_task_env
from league_ms.envs.motion_primitive import MotionPrimitive
from league_ms.envs.primitives import ScriptedPrimitive, make_primitive
from league_ms.envs.start_pool import CollectConfig, StartStatePool, collect_start_states
from league_ms.envs.transitions import TransitionSpec, goal_error, transition

STATES = 2
"""Start states per operator (different seeds, so different scenes and bindings)."""

EXPECTED = {
    "StackAtTarget-v0": {"Pick": (0, None), "Place": (1, 0)},
    "PegInHole-v0": {"Pick": (0, None), "Insert": (1, 0)},
    "StowHammer-v0": {"Pick": (0, None), "Place": (1, 0), "Pull": (0, None), "Push": (0, None)},
    "MakeCoffee-v0": {
        "Pick": (0, None),
        "Pull": (0, None),
        "Push": (0, None),
        "InsertHolder": (1, 0),
        "CloseLid": (0, None),
    },
}


@pytest.fixture(scope="module", params=sorted(EXPECTED))
def task(request):
    env = make_task_env(request.param)
    pools = {
        op: collect_start_states(env, op, STATES, seed=40, config=CollectConfig(progress=False))
        for op in env.transitions
    }
    yield request.param, env, pools
    env.close()


def test_every_task_declares_its_operators_primitives(task) -> None:
    name, env, _ = task
    got = {op: (spec.target, spec.held) for op, spec in env.transitions.items()}
    assert got == EXPECTED[name]


@pytest.mark.parametrize("mode", ["scripted", "motion"])
def test_primitive_ends_within_1cm_5deg_of_its_goal(task, mode) -> None:
    name, env, pools = task
    planned = runs = 0
    for op, spec in env.transitions.items():
        pool: StartStatePool = pools[op]
        prim = make_primitive(env, op, mode)
        assert isinstance(prim, MotionPrimitive if mode == "motion" else ScriptedPrimitive)
        try:
            for row, ground in enumerate(pool.ground_operators(env)):
                env.set_state_dict(pool.rows([row], env.device), torch.arange(1))
                ids = torch.tensor([env.ground_operator_index[ground]])
                args = env.operator_args(env.ground_operator_ids(ids))
                goal = env.transition_goal(op, args, APPROACH_HEIGHT)
                start = env.step_state()
                if spec.held is not None:
                    assert bool(start.grasped[0, int(args[0, spec.held])]), ground
                reached = prim(env, ids, torch.ones(1, dtype=torch.bool))
                dp, da = goal_error(env, spec, goal, args)
                assert bool(reached[0]), f"{name} {ground} ({mode}): not reached {prim.stats}"
                assert dp <= 0.01 and da <= 5.0, (
                    f"{name} {ground} ({mode}): {dp:.4f} m, {da:.1f} deg"
                )
                if spec.held is not None:  # carried, not dropped
                    assert bool(env.step_state().grasped[0, int(args[0, spec.held])]), ground
        finally:
            prim.close()
        stats = prim.stats
        assert stats.runs == stats.reached == len(pool), (name, op, stats.record())
        if mode == "motion":  # every env is either served by OMPL or handed to the fallback
            assert stats.planned + stats.fallbacks == len(pool), (name, op, stats.record())
            assert sum(stats.fallback_reasons.values()) == stats.fallbacks
            planned, runs = planned + stats.planned, runs + len(pool)
    if mode == "motion":  # OMPL, not the fallback, serves most of them
        assert planned >= runs / 2, (name, planned, runs)


def test_a_carry_goal_is_the_held_object_goal_plus_the_turned_grasp_offset() -> None:
    from league_ms.envs.transitions import carry_goal

    tcp = torch.tensor([[0.1, 0.0, 0.2, 1.0, 0.0, 0.0, 0.0]])  # yaw 0
    held = torch.tensor([[0.1, 0.02, 0.15, 1.0, 0.0, 0.0, 0.0]])  # 2 cm to the TCP's left
    rest = torch.tensor([[0.4, 0.0, 0.1]])
    g = carry_goal(tcp, held, rest, 0.04, turn=torch.tensor([math.pi / 2]))
    torch.testing.assert_close(g.held_pos, torch.tensor([[0.4, 0.0, 0.14]]))
    # the offset TCP - object (0, -0.02, 0.05) turned a quarter: (0.02, 0, 0.05)
    torch.testing.assert_close(g.tcp_pos, torch.tensor([[0.42, 0.0, 0.19]]), atol=1e-6, rtol=0)
    assert float(g.tcp_yaw[0]) == pytest.approx(math.pi / 2)
    side = carry_goal(tcp, held, rest, 0.04, along=torch.tensor([[-1.0, 0.0, 0.0]]))
    torch.testing.assert_close(side.held_pos, torch.tensor([[0.36, 0.0, 0.1]]))


def test_a_transition_must_name_parameters_the_operator_has() -> None:
    from league_ms.envs.base import TaskDefinitionError
    from tasks.stack_at_target import StackAtTargetEnv

    class BadTable(StackAtTargetEnv):
        @transition("Place", target=2, held=0)
        def transition_place(self, s, args, height):
            raise AssertionError("never called")

    with pytest.raises(TaskDefinitionError, match="Place names parameter 2"):
        BadTable(num_envs=1, obs_mode="none", render_backend="none")
    with pytest.raises(ValueError, match="cannot also be the placement target"):
        TransitionSpec("Place", target=0, held=0)
