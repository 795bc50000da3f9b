"""The drawer-task skill contract (docs/skill_contract.md): Pick, Pull and Push mean the same in
StowHammer, StowObject and MakeCoffee, so a skill trained in StowHammer loads and runs in
MakeCoffee (the paper's Fig. 7 transfer)."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import pytest
import torch

import tasks  # noqa: F401  (registers the envs)
from league_ms.envs.articulated import (
    CABINET_LAYOUT,
    CABINET_TYPE,
    GRASPABLE_LAYOUT,
    GRASPABLE_TYPE,
    ArticulatedTaskConfig,
    ArticulatedTaskEnv,
)
from league_ms.envs.base import TaskEnvConfig, load_task_symbols
from league_ms.envs.extract import SkillObservation
from league_ms.learning.library import ObservationLayoutMismatchError, SkillLibrary
from league_ms.learning.sac import SAC, SACConfig
from tasks.make_coffee import PDDL_DIR as MAKE_COFFEE_DIR
from tasks.stow_hammer import PDDL_DIR as STOW_HAMMER_DIR
from tasks.stow_object import PDDL_DIR as STOW_OBJECT_DIR

CONTRACT = ("Pick", "Pull", "Push")
DOMAINS = {
    "StowHammer": STOW_HAMMER_DIR,
    "StowObject": STOW_OBJECT_DIR,
    "MakeCoffee": MAKE_COFFEE_DIR,
}


def make(env_id: str) -> gym.Env:
    return gym.make(env_id, obs_mode="state", render_backend="none")


@pytest.fixture(scope="module")
def pair():
    """StowHammer and MakeCoffee, reset once (closed per test module)."""
    sh, mc = make("StowHammer-v0"), make("MakeCoffee-v0")
    sh.reset(seed=0)
    mc.reset(seed=0)
    yield sh, mc
    sh.close()
    mc.close()


def op_of(u, text: str):
    return next(op for op in u.ground_operators if str(op) == text)


def signature(op) -> tuple:
    return op.name, tuple((v.name, v.type.name) for v in op.parameters)


# --------------------------------------------------------------------------------------------
# Definition: operators, predicates, layouts, constants


@pytest.mark.parametrize("name", CONTRACT)
def test_contract_operators_are_identical_in_every_drawer_domain(name: str) -> None:
    ops = {task: load_task_symbols(d).domain.operators[name] for task, d in DOMAINS.items()}
    first = ops["StowHammer"]
    for task, op in ops.items():
        assert op == first, f"{name} in {task} differs from StowHammer's"
        assert signature(op) == signature(first)
    used = {a.predicate for a in first.preconditions | first.add_effects | first.delete_effects}
    for task, d in DOMAINS.items():
        preds = load_task_symbols(d).domain.predicates
        for p in used:
            assert preds[p.name] == p, f"{p.name} is declared differently in {task}"


def test_feature_layouts_are_the_contract_layouts(pair) -> None:
    for env in pair:
        u = env.unwrapped
        assert isinstance(u, ArticulatedTaskEnv)
        for o in u.objects:
            if o.is_instance(u.types[GRASPABLE_TYPE]):
                assert u.feature_layout(o) == GRASPABLE_LAYOUT, o
            if o.is_instance(u.types[CABINET_TYPE]):
                assert u.feature_layout(o) == CABINET_LAYOUT, o


@pytest.mark.parametrize("name", CONTRACT)
def test_extract_layouts_agree(pair, name: str) -> None:
    sh, mc = (e.unwrapped for e in pair)
    so = make("StowObject-v0")
    try:
        layouts = [SkillObservation(u, name).layout for u in (sh, mc, so.unwrapped)]
    finally:
        so.close()
    assert layouts[0] == layouts[1] == layouts[2], [str(lay) for lay in layouts]


def test_classifiers_rewards_and_constants_are_shared(pair) -> None:
    contract_fields = {f.name for f in dataclasses.fields(ArticulatedTaskConfig)} - {
        f.name for f in dataclasses.fields(TaskEnvConfig)
    }
    configs = [e.unwrapped.config for e in pair]
    for field in sorted(contract_fields):
        values = [getattr(c, field) for c in configs]
        assert values[0] == values[1], f"{field}: {values}"
    for env in pair:
        cls = type(env.unwrapped)
        for pred in ("HandEmpty", "Holding", "Resting", "Open", "Closed", "AllClosed"):
            method = cls._classifier_methods[pred]
            assert getattr(cls, method) is getattr(ArticulatedTaskEnv, method), (cls, pred)
        for name in CONTRACT:
            method = cls._reward_methods[name]
            assert getattr(cls, method) is getattr(ArticulatedTaskEnv, method), (cls, name)


# --------------------------------------------------------------------------------------------
# Behaviour on matched states


def match(src, dst, pairs: dict[str, str]) -> None:
    """Copy the robot, the controller and the named actors/articulations of `src` into `dst`."""
    s, d = src.unwrapped.get_state_dict(), dst.unwrapped.get_state_dict()
    d["articulations"]["panda"] = s["articulations"]["panda"].clone()
    d["controller"] = {k: dict(v) for k, v in s["controller"].items()}
    for a, b in pairs.items():
        kind = "actors" if a in s["actors"] else "articulations"
        d[kind][b] = s[kind][a].clone()
    dst.unwrapped.set_state_dict(d)


@pytest.mark.parametrize("extension", [0.0, 0.06, 0.125])
def test_features_and_rewards_agree_on_matched_states(pair, extension: float) -> None:
    sh, mc = pair
    sh.reset(seed=1)
    mc.reset(seed=2)
    state = sh.unwrapped.get_state_dict()
    state["articulations"]["cabinet0"][0, -2] = extension  # [root 7, vel 6, qpos, qvel]
    state["actors"]["hammer0"][0, :3] = torch.tensor([-0.05, -0.3, 0.012])  # on the table
    sh.unwrapped.set_state_dict(state)
    match(sh, mc, {"hammer0": "pod", "cabinet0": "cabinet"})
    a, b = sh.unwrapped, mc.unwrapped
    xa, xb = a.object_features(), b.object_features()
    torch.testing.assert_close(xa["cabinet0"], xb["cabinet"], atol=1e-5, rtol=0)
    torch.testing.assert_close(xa["hammer0"][:, :7], xb["pod"][:, :7], atol=1e-5, rtol=0)
    for sa_op, mc_op in (
        ("Pull(cabinet0)", "Pull(cabinet)"),
        ("Push(cabinet0)", "Push(cabinet)"),
        ("Pick(hammer0)", "Pick(pod)"),
    ):
        ra = a.operator_reward(op_of(a, sa_op))
        rb = b.operator_reward(op_of(b, mc_op))
        torch.testing.assert_close(ra, rb, atol=1e-5, rtol=0, msg=f"{sa_op} vs {mc_op}")
        assert 0.0 < ra.item() <= 1.0
    opened = extension >= a.config.open_extension
    assert a.effects_hold(op_of(a, "Pull(cabinet0)")).item() == opened
    assert b.effects_hold(op_of(b, "Pull(cabinet)")).item() == opened


def test_one_scripted_pull_earns_the_same_rewards_in_both_tasks(pair) -> None:
    sh, mc = pair
    sh.reset(seed=3)
    mc.reset(seed=4)
    match(sh, mc, {"cabinet0": "cabinet"})
    traces = []
    for env, text in ((sh, "Pull(cabinet0)"), (mc, "Pull(cabinet)")):
        u = env.unwrapped
        skill = u.waypoint_controllers()["Pull"]
        ids = u.ground_operator_ids(op_of(u, text))
        args = u.op_tables.args[ids]
        rewards = []
        for _ in range(70):
            env.step(skill.act(args))
            rewards.append(u.operator_reward(ids).item())
        traces.append(torch.tensor(rewards))
    torch.testing.assert_close(traces[0], traces[1], atol=2e-3, rtol=0)
    assert traces[0][-1].item() == 1.0, "the Pull did not open the drawer"


def test_a_skill_saved_in_stow_hammer_loads_and_runs_in_make_coffee(pair, tmp_path) -> None:
    sh, mc = (e.unwrapped for e in pair)
    lib = SkillLibrary(tmp_path)
    source = SkillObservation(sh, "Pick")
    lifted = {op.name: op for op in sh.operators}["Pick"]
    learner = SAC(source.dim, 5, SACConfig(hidden=(32, 32), seed=0))
    lib.save(lifted, learner, source.layout, task="StowHammer-v0")

    target = SkillObservation(mc, "Pick")
    target_op = {op.name: op for op in mc.operators}["Pick"]
    skill = lib.load(target_op, target.layout, act_dim=5)
    assert skill.manifest.task == "StowHammer-v0"
    pair[1].reset(seed=0)
    ids = mc.ground_operator_ids(op_of(mc, "Pick(pod)"))
    for _ in range(5):
        obs = target(ids)
        assert obs.shape == (1, source.dim) and torch.isfinite(obs).all()
        action = skill.act(obs)
        assert action.shape == (1, 5) and bool((action.abs() <= 1.0).all())
        pair[1].step(action)
        assert 0.0 <= mc.operator_reward(ids).item() <= 1.0
    # the same weights in a task whose Pick means something else are refused, with the reason
    other = make("StackAtTarget-v0")
    try:
        with pytest.raises(ObservationLayoutMismatchError, match="segment"):
            lib.load("Pick", SkillObservation(other.unwrapped, "Pick").layout)
    finally:
        other.close()
