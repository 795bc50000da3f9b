"""SKILLCURRICULUM (Alg. 1) end to end on a tiny budget, resumption, and config errors.

Place runs as the scripted skill (a stand-in for a learned one); Pick is a fresh SAC learner, so
it fails, its failure state is recorded, it is scheduled for training from that state, and the
round is evaluated: every stage of the loop runs in about a minute on two cores.
"""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

from league_ms.config import ConfigError, dump_config, load_config
from league_ms.league.commands import load_league_config
from league_ms.league.config import CurriculumConfig, EvalConfig, LeagueConfig
from league_ms.league.curriculum import run_curriculum
from league_ms.league.execution import ExecutionConfig
from league_ms.league.runs import RunDir
from league_ms.league.train_command import TrainConfig, train_main
from league_ms.learning.checkpoint import CheckpointError
from league_ms.learning.library import SkillLibrary
from league_ms.learning.sac import SACConfig

TINY = LeagueConfig(
    task="StackAtTarget-v0",
    execution=ExecutionConfig(horizon=15, approach="none"),
    curriculum=CurriculumConfig(
        episodes_per_round=1,
        train_steps=60,
        max_rounds=1,
        workers=1,
        asynchronous=False,
        scripted=("Place",),
    ),
    sac=SACConfig(hidden=(16, 16), learning_starts=20, buffer_size=500, batch_size=16),
    eval=EvalConfig(episodes=1, every_rounds=1),
)


@pytest.fixture(scope="module")
def first_round(tmp_path_factory):
    run = RunDir.create(tmp_path_factory.mktemp("runs"), TINY.task, "league", 0, dump_config(TINY))
    state = run_curriculum(TINY, run, progress=False)
    return run, state


def test_one_round_plans_executes_records_trains_and_evaluates(first_round) -> None:
    run, state = first_round
    records = run.metrics()
    kinds = [r["kind"] for r in records]
    assert kinds == ["round", "eval"]
    rnd, ev = records
    assert rnd["failures"] == {"Pick": 1} and rnd["trained"] == ["Pick"]
    assert rnd["skills"]["Pick"]["attempts"] == 1 and rnd["skills"]["Pick"]["successes"] == 0
    assert 0.0 <= rnd["skills"]["Pick"]["proficiency"] < 1.0
    # the failure state went into Pick's pool, and K training steps were spent on it
    assert len(state.pools["Pick"]) == 1
    assert state.learners["Pick"].env_steps == TINY.curriculum.train_steps
    assert state.env_steps == rnd["step"] > TINY.curriculum.train_steps
    assert ev["goal"] == "train" and 0.0 <= ev["progress_mean"] < 1.0
    # the trained skill is in the run's library, the run checkpointed
    assert SkillLibrary(run.path / "skills").names() == ["Pick"]
    assert run.latest_checkpoint.is_file()
    meta = json.loads((run.path / "meta.json").read_text())
    assert meta["packages"]["torch"] and meta["git_revision"]


def test_resume_continues_without_gap_or_repeat(first_round) -> None:
    run, state = first_round
    # a run killed after logging past its last checkpoint: the stray record must not survive
    run.log({"kind": "round", "round": 99, "step": 10**9})
    more = replace(TINY, curriculum=replace(TINY.curriculum, max_rounds=2))
    resumed = run_curriculum(more, run, resume=True, progress=False)
    rounds = [r for r in run.metrics() if r["kind"] == "round"]
    assert [r["round"] for r in rounds] == [1, 2]
    assert rounds[1]["step"] > rounds[0]["step"] == state.env_steps
    assert rounds[1]["episodes"] == 2 and resumed.round == 2
    assert resumed.learners["Pick"].env_steps == 2 * TINY.curriculum.train_steps


def test_frozen_skills_run_but_are_never_trained(first_round, tmp_path) -> None:
    run, _ = first_round
    frozen = replace(
        TINY,
        init_skills=str(run.path / "skills"),
        curriculum=replace(TINY.curriculum, frozen=("Pick",)),
        eval=EvalConfig(every_rounds=0),
    )
    loaded = SkillLibrary(run.path / "skills").load("Pick", None).learner.actor.state_dict()
    run2 = RunDir.create(tmp_path, TINY.task, "league", 0, dump_config(frozen))
    state = run_curriculum(frozen, run2, progress=False)
    (rnd,) = run2.metrics()
    assert rnd["failures"] == {"Pick": 1} and rnd["trained"] == []
    assert "Pick" not in state.pools  # its failure is counted, not kept for training
    after = SkillLibrary(run2.path / "skills").load("Pick", None).learner.actor.state_dict()
    assert loaded.keys() == after.keys()
    assert all(bool((loaded[k] == after[k]).all()) for k in loaded)


def test_frozen_needs_a_loaded_skill_and_is_not_scripted(tmp_path) -> None:
    cfg = replace(TINY, curriculum=replace(TINY.curriculum, scripted=(), frozen=("Pick",)))
    run = RunDir.create(tmp_path, TINY.task, "league", 0, dump_config(cfg))
    with pytest.raises(ValueError, match=r"frozen lists Pick.*no init_skills"):
        run_curriculum(cfg, run, progress=False)
    with pytest.raises(ValueError, match="frozen and scripted both list"):
        CurriculumConfig(scripted=("Place",), frozen=("Place",))


def test_corrupt_checkpoint_is_refused(tmp_path) -> None:
    run = RunDir.create(tmp_path, TINY.task, "league", 0, dump_config(TINY))
    run.checkpoint_dir.mkdir()
    run.latest_checkpoint.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match=r"latest\.ckpt"):
        run_curriculum(TINY, run, resume=True, progress=False)


def test_bad_config_key_is_rejected_with_its_name(tmp_path, capsys) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("curriculum:\n  episodes_per_round: 2\n  train_step: 10\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml:3: unknown key 'curriculum\.train_step'"):
        load_config(bad, LeagueConfig)
    with pytest.raises(ConfigError, match=r"unknown key 'execution\.horizn'"):
        load_league_config("StackAtTarget-v0", None, ("execution.horizn=5",))
    assert train_main(TrainConfig(task="StackAtTarget", config=str(bad), progress=False)) == 2
    assert "curriculum.train_step" in capsys.readouterr().err


def test_shipped_task_configs_load() -> None:
    cfg = load_league_config("StackAtTarget-v0", None)
    assert cfg.task == "StackAtTarget-v0" and cfg.curriculum.episodes_per_round >= 1


def test_skill_envs_get_the_execution_verify_and_the_pool_sampling() -> None:
    from league_ms.league.curriculum import _skill_env_config

    cfg = load_league_config("StackAtTarget-v0", None, ("curriculum.pool_sampling=balanced",))
    skill = _skill_env_config(cfg, "Place")
    assert (skill.sampling, skill.verify) == ("balanced", cfg.execution.verify)
    assert skill.horizon == cfg.execution.horizon
    # every operator runs its primitive the way the execution does
    assert skill.approach.value == cfg.execution.approach
    assert skill.approach_height == cfg.execution.approach_height
    ablated = load_league_config("StackAtTarget-v0", None, ("execution.no_primitive=[Place]",))
    assert _skill_env_config(ablated, "Place").approach.value == "none"
    assert _skill_env_config(ablated, "Pick").approach.value == ablated.execution.approach
    with pytest.raises(ConfigError, match="pool_sampling"):
        load_league_config("StackAtTarget-v0", None, ("curriculum.pool_sampling=rare",))


def test_a_loaded_skill_rehearses_the_starts_where_it_succeeds(tmp_path) -> None:
    """With --init-skills the replay buffers start empty: a loaded skill that fails once must
    not be trained on that one state alone, so its successful starts are pooled as well."""
    cfg = replace(
        TINY,
        init_skills="skills/stack_at_target",
        execution=ExecutionConfig(horizon=60, approach="scripted"),
        curriculum=replace(TINY.curriculum, episodes_per_round=2, train_steps=20),
        eval=EvalConfig(every_rounds=0),
    )
    run = RunDir.create(tmp_path, TINY.task, "league", 0, dump_config(cfg))
    state = run_curriculum(cfg, run, progress=False)
    (rnd,) = run.metrics()
    wins = rnd["skills"]["Pick"]["successes"]
    assert wins >= 2  # the shipped Pick picks both cubes of an episode
    sources = [e.source for e in state.pools["Pick"].entries]
    assert sources.count("rehearse") == wins
    assert sources.count("round1") == rnd["failures"].get("Pick", 0)
    off = replace(cfg, curriculum=replace(cfg.curriculum, rehearse_loaded=False))
    run_off = RunDir.create(tmp_path / "off", TINY.task, "league", 0, dump_config(off))
    state_off = run_curriculum(off, run_off, progress=False)
    assert all(e.source != "rehearse" for p in state_off.pools.values() for e in p.entries)


def test_loaded_skills_train_anchored_to_what_they_loaded_frozen_and_fresh_ones_not() -> None:
    """`curriculum.anchor_loaded`: a skill from init_skills is held near its loaded policy
    (SAC.anchor_to_current); a frozen one never trains and a fresh one has nothing to keep."""
    import torch

    from league_ms.league.curriculum import CurriculumState, init_learners, make_execution_env

    cfg = replace(
        TINY,
        init_skills="skills/stack_at_target",
        curriculum=replace(TINY.curriculum, scripted=(), frozen=("Place",), anchor_loaded=0.5),
    )
    env = make_execution_env(cfg)
    try:
        state = CurriculumState()
        extracts = init_learners(env, cfg, state)
        pick, place = state.learners["Pick"], state.learners["Place"]
        assert pick.anchor is not None and pick.anchor_weight == 0.5
        assert place.anchor is None  # frozen
        obs = torch.randn(4, extracts["Pick"].dim)
        torch.testing.assert_close(pick.anchor(obs)[0], pick.actor(obs)[0])
        fresh = CurriculumState()
        init_learners(env, replace(cfg, init_skills=None, curriculum=TINY.curriculum), fresh)
        assert fresh.learners["Pick"].anchor is None
        off = CurriculumState()
        init_learners(env, replace(cfg, curriculum=replace(cfg.curriculum, anchor_loaded=0.0)), off)
        assert off.learners["Pick"].anchor is None
    finally:
        env.close()
    with pytest.raises(ValueError, match="anchor_loaded"):
        CurriculumConfig(anchor_loaded=-0.1)


def test_the_anchor_decays_after_each_round_that_trains_the_skill(tmp_path) -> None:
    """`curriculum.anchor_decay`: the loaded Pick cannot grasp within a 3-step horizon without
    its primitive, so it fails, is trained, and leaves the round with its anchor weight halved."""
    cfg = replace(
        TINY,
        init_skills="skills/stack_at_target",
        execution=ExecutionConfig(horizon=3, approach="none"),
        curriculum=replace(TINY.curriculum, train_steps=20, anchor_loaded=0.8, anchor_decay=0.5),
        eval=EvalConfig(every_rounds=0),
    )
    run = RunDir.create(tmp_path, TINY.task, "league", 0, dump_config(cfg))
    state = run_curriculum(cfg, run, progress=False)
    assert run.metrics()[0]["trained"] == ["Pick"]
    assert state.learners["Pick"].anchor_weight == pytest.approx(0.4)
    with pytest.raises(ValueError, match="anchor_decay"):
        CurriculumConfig(anchor_decay=0.0)


def test_training_envs_can_be_kept_across_rounds(tmp_path, monkeypatch) -> None:
    """reuse_skill_envs="always": one training env per operator for the whole run, its pool
    swapped each round (the GPU default); the steps are reported by kind either way."""
    from league_ms.league import curriculum

    builds: list[str] = []
    real_build = curriculum.SkillEnvs._build

    def counting_build(self, operator, pool):
        builds.append(operator)
        return real_build(self, operator, pool)

    monkeypatch.setattr(curriculum.SkillEnvs, "_build", counting_build)
    cfg = replace(
        TINY,
        curriculum=replace(TINY.curriculum, max_rounds=2, reuse_skill_envs="always"),
        eval=EvalConfig(every_rounds=0),
    )
    run = RunDir.create(tmp_path, TINY.task, "league", 0, dump_config(cfg))
    state = run_curriculum(cfg, run, progress=False)
    rounds = run.metrics()
    assert [r["trained"] for r in rounds] == [["Pick"], ["Pick"]]
    assert builds == ["Pick"]  # built once, reused in round 2 with the grown pool
    steps = rounds[-1]["steps_by_kind"]
    assert steps["training_policy"] == 2 * TINY.curriculum.train_steps
    assert (
        steps["execution_policy"] + steps["execution_primitive"] + steps["training_policy"]
        == state.env_steps
    )
    assert len(state.pools["Pick"]) == 2


def test_the_gpu_config_loads_with_scaled_settings() -> None:
    cfg = load_config("configs/gpu/stack_at_target.yaml", LeagueConfig)
    assert (cfg.sim_backend, cfg.num_envs, cfg.execution.approach) == ("gpu", 256, "scripted")
    assert cfg.curriculum.episodes_per_round == cfg.num_envs
    assert cfg.curriculum.train_steps % cfg.num_envs == 0
    assert cfg.sac.max_updates_per_step > 0
