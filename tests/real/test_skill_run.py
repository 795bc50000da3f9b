"""SimSkillRunner: one ground operator in the synced simulator, recorded for the robot; its
follow-through keeps a skill acting past the step its effects first hold."""

from __future__ import annotations

import pytest
import torch

from league_ms.envs.factory import make_task_env
from league_ms.envs.scripted import execute_plan
from league_ms.league.execution import ExecutionConfig
from league_ms.league.skills import scripted_skills
from league_ms.real.skill_run import SimSkillRunner


@pytest.fixture(scope="module")
def pulled():
    """StowHammer with cabinet0 pulled open by the scripted skill, and that state."""
    env = make_task_env("StowHammer-v0")
    env.reset(seed=3)
    pull = next(o for o in env.ground_operators if str(o) == "Pull(cabinet0)")
    assert bool(execute_plan(env, [pull], horizon=150).outcomes[0].effects_held.all())
    yield env, env.get_state_dict()
    env.close()


def _push(env, state, follow_through: int):
    env.set_state_dict(state)
    runner = SimSkillRunner(
        env, scripted_skills(env), ExecutionConfig(horizon=150), follow_through=follow_through
    )
    push = next(o for o in env.ground_operators if str(o) == "Push(cabinet0)")
    run = runner.run(push)
    return run, float(env.extensions()[0, 0])


def test_follow_through_pushes_past_the_closed_threshold(pulled) -> None:
    env, state = pulled
    closed = env.config.closed_extension
    stopped, at_threshold = _push(env, state, 0)
    followed, deeper = _push(env, state, 5)
    assert stopped.success and followed.success
    assert followed.policy_steps > stopped.policy_steps
    assert deeper < at_threshold <= closed
    assert followed.steps == stopped.steps + (followed.policy_steps - stopped.policy_steps)
    # the recorded trajectory is what the robot replays: one sample per step, plus the start
    assert len(followed.trajectory.t) == followed.steps + 1
    assert "Closed(cabinet0)" in {str(a) for a in followed.reached}


def test_follow_through_stops_where_the_effects_stop_holding(pulled) -> None:
    """A skill that undoes its effect after reaching it: the trajectory ends at the last step
    the effects held, and the run still counts as reached."""
    env, state = pulled
    skills = scripted_skills(env)
    push = skills["Push"]

    class Overshoot:
        """Push until Closed holds, then pull back out."""

        def reset(self, env, mask):
            self.held_once = False
            push.reset(env, mask)

        def act(self, env, ids, mask):
            self.held_once |= bool(env.effects_hold(ids)[0])
            if not self.held_once:
                return push.act(env, ids, mask)
            out = torch.zeros(env.num_envs, 5)
            out[:, 0] = -1.0  # back along the pull axis of a drawer facing the robot
            out[:, 4] = -1.0
            return out

    env.set_state_dict(state)
    runner = SimSkillRunner(env, {"Push": Overshoot()}, ExecutionConfig(horizon=150), 30)
    op = next(o for o in env.ground_operators if str(o) == "Push(cabinet0)")
    run = runner.run(op)
    assert run.success
    assert len(run.trajectory.t) == run.steps + 1
    assert run.policy_steps < 150
    assert not bool(env.effects_hold(env.ground_operator_ids(op))[0])  # it did pull back out
