"""StartStatePool: collected rows satisfy the operator's preconditions; files and pickles."""

from __future__ import annotations

import pickle

import pytest
import torch

from league_ms.envs.extract import SkillEnvError
from league_ms.envs.factory import SkillEnvSpec, make_skill_env
from league_ms.envs.skill_env import SkillEnv, SkillEnvConfig
from league_ms.envs.start_pool import (
    CollectConfig,
    StartStateError,
    StartStatePool,
    collect_start_states,
)
from league_ms.learning.checkpoint import CheckpointError, save_checkpoint


def test_collected_states_satisfy_the_preconditions_of_their_binding(task_env, pick_pool):
    se = SkillEnv(task_env, pick_pool)
    ops = pick_pool.ground_operators(task_env)
    for row, op in enumerate(ops):
        se.reset_to([row])
        assert op.applicable(task_env.symbolic_state(0)), f"row {row}: {op} not applicable"
        assert str(task_env.ground_operators[int(se.op_ids[0])]) == str(op)


def test_collection_follows_the_plan_past_other_operators(task_env):
    """Place's start states need a scripted Pick first: the plan prefix is executed."""
    pool = collect_start_states(task_env, "Place", 2, seed=5, config=CollectConfig(progress=False))
    assert len(pool) == 2
    se = SkillEnv(task_env, pool, SkillEnvConfig(operator="Place"))
    for row, op in enumerate(pool.ground_operators(task_env)):
        se.reset_to([row])
        atoms = task_env.symbolic_state(0)
        assert op.applicable(atoms)
        assert any(a.predicate.name == "Holding" for a in atoms)


def test_pool_round_trips_through_pickle_and_files(task_env, pick_pool, tmp_path):
    path = tmp_path / "pick.pool"
    pick_pool.save(path)
    for copy in (pickle.loads(pickle.dumps(pick_pool)), StartStatePool.load(path)):
        assert copy.labels() == pick_pool.labels()
        assert copy.task == pick_pool.task and copy.operator == "Pick"
        a, b = copy.states(), pick_pool.states()
        assert torch.equal(a["actors"]["cube1"], b["actors"]["cube1"])
        assert torch.equal(a["articulations"]["panda"], b["articulations"]["panda"])
    other = tmp_path / "other.ckpt"
    save_checkpoint(other, {"x": torch.zeros(1)}, "skill-weights")
    with pytest.raises(CheckpointError, match="start-state-pool"):
        StartStatePool.load(other)


def test_pool_refuses_foreign_tasks_operators_and_mismatched_rows(task_env, pick_pool):
    foreign = StartStatePool("Pick", "PegInHoleEnv")
    with pytest.raises(StartStateError, match="PegInHoleEnv"):
        foreign.check_env(task_env)
    with pytest.raises(StartStateError, match="no lifted operator"):
        StartStatePool.for_env(task_env, "Insert")
    op = pick_pool.ground_operators(task_env)[0]
    with pytest.raises(StartStateError, match="2 operators"):
        pick_pool.add(pick_pool.rows([0]), [op, op])
    with pytest.raises(SkillEnvError, match="empty"):
        SkillEnv(task_env, StartStatePool.for_env(task_env, "Pick"))
    with pytest.raises(StartStateError, match="collected only 0"):
        collect_start_states(
            task_env, "Pick", 1, config=CollectConfig(max_episodes=0, progress=False)
        )


def test_max_size_keeps_the_newest_rows_and_extend_merges(task_env, pick_pool):
    small = StartStatePool("Pick", pick_pool.task, max_size=3)
    small.extend(pick_pool)
    assert small.labels() == pick_pool.labels()[-3:]
    assert torch.equal(
        small.states()["actors"]["cube2"], pick_pool.states()["actors"]["cube2"][-3:]
    )
    with pytest.raises(StartStateError, match="cannot merge"):
        small.extend(StartStatePool("Place", pick_pool.task))


def test_make_skill_env_checks_the_pool_task(pick_pool):
    wrong = StartStatePool("Pick", "PegInHoleEnv")
    with pytest.raises(SkillEnvError, match="PegInHoleEnv"):
        make_skill_env(SkillEnvSpec(wrong))
