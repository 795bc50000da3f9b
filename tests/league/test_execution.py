"""TRYSOLVETASK (Alg. 2): plans, executes, verifies and records failures with their start states."""

from __future__ import annotations

import pytest
import torch

from league_ms.envs.factory import make_task_env
from league_ms.league.execution import ExecutionConfig, try_solve_task
from league_ms.league.skills import scripted_skills


@pytest.fixture(scope="module")
def env():
    e = make_task_env("StackAtTarget-v0")
    yield e
    e.close()


def test_scripted_skills_solve_the_blocking_case(env) -> None:
    env.reset(seed=1)  # the top cube starts on the target: the plan first moves it away
    result = try_solve_task(env, scripted_skills(env), ExecutionConfig(horizon=150))
    plan = [str(op) for op in result.plans[0]]
    assert plan[:2] == ["Pick(cube2, target)", "Place(cube2, table)"] and len(plan) == 6
    assert bool(result.success[0]) and float(result.progress[0]) == pytest.approx(1.0)
    assert [a.success for a in result.attempts] == [True] * 6
    assert all(a.reward == pytest.approx(1.0) for a in result.attempts)
    assert not result.failures and result.env_steps > sum(a.steps for a in result.attempts)


def test_failure_records_the_state_before_the_skill(env) -> None:
    env.reset(seed=0)
    before_atoms = env.symbolic_state(0)
    result = try_solve_task(env, scripted_skills(env), ExecutionConfig(horizon=3))
    assert not bool(result.success[0])
    assert len(result.failures) == 1 and len(result.attempts) == 1
    failure = result.failures[0]
    assert failure.operator == "Pick" and failure.reason == "horizon"
    assert failure.ground_op == result.plans[0][0]
    # the recorded state is where the skill started: restoring it gives the initial atoms back
    # and the skill's preconditions hold there
    env.set_state_dict(failure.state, torch.tensor([0]))
    restored = env.symbolic_state(0)
    assert restored == before_atoms
    assert failure.ground_op.applicable(restored)


def test_retry_policy_retries_then_gives_up(env) -> None:
    env.reset(seed=0)
    cfg = ExecutionConfig(horizon=2, on_failure="retry", max_retries=2, approach="none")
    result = try_solve_task(env, scripted_skills(env), cfg)
    assert len(result.failures) == 3  # the first try and two retries
    assert {f.operator for f in result.failures} == {"Pick"}


def test_missing_skill_is_named(env) -> None:
    env.reset(seed=0)
    skills = scripted_skills(env)
    del skills["Place"]
    with pytest.raises(KeyError, match="Place"):
        try_solve_task(env, skills)


def test_bad_execution_config_is_refused() -> None:
    with pytest.raises(ValueError, match="on_failure"):
        ExecutionConfig(on_failure="panic")
    with pytest.raises(ValueError, match="horizon"):
        ExecutionConfig(horizon=0)


def test_motion_planned_approach_then_skills_reach_the_goal(env) -> None:
    env.reset(seed=0)
    cfg = ExecutionConfig(horizon=150, approach="motion")
    result = try_solve_task(env, scripted_skills(env), cfg)
    assert bool(result.success[0]) and float(result.progress[0]) == pytest.approx(1.0)
    assert [a.operator for a in result.attempts] == ["Pick", "Place", "Pick", "Place"]


class _StartProbe:
    """Wraps a skill and records, whenever it starts, the scene the transition primitive left."""

    def __init__(self, inner) -> None:
        self.inner, self.starts = inner, []

    def reset(self, env, mask) -> None:
        s = env.step_state()
        self.starts.append((s.pose[0].clone(), s.tcp[0].clone(), s.grasped[0].clone()))
        self.inner.reset(env, mask)

    def act(self, env, op_ids, mask):
        return self.inner.act(env, op_ids, mask)


def _place_starts(env, cfg: ExecutionConfig):
    env.reset(seed=0)  # plan: Pick(cube1, table), Place(cube1, target), Pick(cube2, ...), Place
    skills = scripted_skills(env)
    probe = skills["Place"] = _StartProbe(skills["Place"])
    result = try_solve_task(env, skills, cfg)
    assert bool(result.success[0]), [str(a.ground_op) for a in result.attempts]
    places = [a.ground_op for a in result.attempts if a.operator == "Place"]
    return list(zip(places, probe.starts, strict=True))


def test_place_approach_carries_the_held_cube_above_its_resting_point(env) -> None:
    """Paper: the primitive goes 0.04 m above the *placement position*; for Place that is where
    the held cube would rest on ?s (target centre, cube top), its bottom 0.04 m above it."""
    h, height = env.config.cube_half_size, 0.04
    cfg = ExecutionConfig(horizon=150, approach="scripted")
    starts = _place_starts(env, cfg)
    assert [str(op) for op, _ in starts] == ["Place(cube1, target)", "Place(cube2, cube1)"]
    for op, (pose, _tcp, grasped) in starts:
        cube, sup = (env.object_index[o.name] for o in op.objects)
        assert bool(grasped[cube]), f"{op}: the cube is still in the hand"
        rest_z = h if op.objects[1].name == "target" else pose[sup, 2] + 2 * h
        assert float((pose[cube, :2] - pose[sup, :2]).norm()) < 0.01, op
        assert float(pose[cube, 2] - rest_z) == pytest.approx(height, abs=0.006), op


def test_without_a_place_approach_place_starts_where_pick_ended(env) -> None:
    cfg = ExecutionConfig(horizon=150, approach="scripted", no_primitive=("Place",))
    for op, (pose, _tcp, _grasped) in _place_starts(env, cfg):
        cube, sup = (env.object_index[o.name] for o in op.objects)
        assert float((pose[cube, :2] - pose[sup, :2]).norm()) > 0.05, op


def test_the_task_table_decides_which_primitive_runs(env) -> None:
    from league_ms.envs.motion_primitive import MotionPrimitive
    from league_ms.envs.primitives import ScriptedPrimitive
    from league_ms.league.execution import make_primitives

    motion = make_primitives(ExecutionConfig(approach="motion"))
    try:
        carry = motion.get(env, "Place")
        assert isinstance(carry, MotionPrimitive)
        assert isinstance(carry.fallback, ScriptedPrimitive)  # where OMPL finds no path
        assert env.transitions["Place"].held == 0 and env.transitions["Place"].target == 1
    finally:
        motion.close()
    skipped = make_primitives(ExecutionConfig(approach="scripted", no_primitive=("Place",)))
    assert skipped.get(env, "Place") is None
    assert isinstance(skipped.get(env, "Pick"), ScriptedPrimitive)
    assert make_primitives(ExecutionConfig(approach="none")).get(env, "Pick") is None
