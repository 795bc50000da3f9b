"""LeagueTaskEnv machinery, exercised through StackAtTarget (the smallest concrete task)."""

from __future__ import annotations

import gymnasium as gym
import pytest
import torch

import tasks  # noqa: F401  (registers the envs)
from league_ms.envs.base import (
    SHAPED_REWARD_CAP,
    FeatureLayout,
    LeagueTaskEnv,
    TaskDefinitionError,
    classifier,
    load_task_symbols,
    operator_reward,
    task_progress,
)
from league_ms.envs.grasp import GraspDetector
from league_ms.symbolic.parse import parse_per_atom
from tasks.stack_at_target import PDDL_DIR, StackAtTargetEnv


@pytest.fixture(scope="module")
def env():
    e = gym.make("StackAtTarget-v0", obs_mode="state", render_backend="none")
    yield e
    e.close()


def _scripted_steps(env, op, n: int) -> dict:
    """Run op's scripted skill for n steps; returns the last info."""
    u = env.unwrapped
    skill = u.waypoint_controllers()[op.name]
    skill.reset()
    args = u.operator_args(op)
    info = {}
    for _ in range(n):
        *_, info = env.step(skill.act(args))
    return info


def test_evaluate_atoms_equal_symbolic_parse(env) -> None:
    u = env.unwrapped
    for seed in range(3):
        _, info = env.reset(seed=seed)
        atoms, index = parse_per_atom(u, u.objects, u.predicates, u.atom_index)
        assert index is u.atom_index
        assert torch.equal(info["atoms"], atoms)
        assert info["atoms"].shape == (1, len(u.atom_index))
        assert u.symbolic_state(0) == index.row_to_atoms(atoms[0])


def test_atoms_track_a_grasp(env) -> None:
    u = env.unwrapped
    env.reset(seed=0, options={"blocking": False})
    pick = u.oracle_plan(0)[0]
    assert str(pick) == "Pick(cube1, table)"
    info = _scripted_steps(env, pick, 40)
    atoms, _ = parse_per_atom(u, u.objects, u.predicates, u.atom_index)
    assert torch.equal(info["atoms"], atoms)
    state = {str(a) for a in u.symbolic_state(0)}
    assert "Holding(cube1)" in state and "HandEmpty()" not in state
    assert "On(cube1, table)" not in state


def test_grasp_detector_matches_maniskill(env) -> None:
    u = env.unwrapped
    env.reset(seed=0, options={"blocking": False})
    detector = GraspDetector(u.agent, u.cubes)
    env.step(torch.tensor([[0.0, 0.0, 0.0, 0.0, 1.0]]))  # contacts refresh on a physics step
    assert not detector().any()
    _scripted_steps(env, u.oracle_plan(0)[0], 40)
    ours = detector()
    theirs = torch.stack([u.agent.is_grasping(c) for c in u.cubes], dim=1)
    assert torch.equal(ours, theirs)
    assert ours.tolist() == [[True, False]]


def test_object_features_follow_layouts(env) -> None:
    u = env.unwrapped
    env.reset(seed=4)
    feats = u.object_features()
    assert set(feats) == {o.name for o in u.objects}
    for o in u.objects:
        layout = u.feature_layout(o)
        assert feats[o.name].shape == (1, layout.dim)
    cube = feats["cube1"]
    assert cube[0, u.feature_layout("cube1").slice("half_size")].item() == pytest.approx(0.02)
    # the pose is in the robot base frame: base at x = -0.615 in the world
    world = u.cubes[0].pose.p
    torch.testing.assert_close(cube[:, :3], world + torch.tensor([0.615, 0.0, 0.0]))
    with pytest.raises(KeyError, match="not in layout"):
        FeatureLayout().slice("colour")


def test_operator_reward_batches_ground_operators(env) -> None:
    u = env.unwrapped
    env.reset(seed=0, options={"blocking": False})
    atoms = u.current_atoms()
    per_op = torch.stack([u.operator_reward(op, atoms=atoms) for op in u.ground_operators], 0)
    ids = torch.arange(len(u.ground_operators))
    for i in ids.tolist():  # ids route each env's reward to its own ground operator
        assert u.operator_reward(torch.tensor([i]), atoms=atoms).item() == per_op[i, 0].item()
    done = torch.stack([u.effects_hold(op, atoms) for op in u.ground_operators], 0)
    # e.g. Place(cube1, table): its effects already hold at reset, so its reward is 1
    assert done.any() and not done.all()
    assert torch.all(per_op[done] == 1.0)
    assert torch.all((per_op[~done] >= 0) & (per_op[~done] <= SHAPED_REWARD_CAP))
    with pytest.raises(ValueError, match="one ground operator per env"):
        u.operator_reward(torch.tensor([0, 1]))


def test_reward_is_one_exactly_when_effects_hold(env) -> None:
    u = env.unwrapped
    env.reset(seed=0, options={"blocking": False})
    pick = u.oracle_plan(0)[0]
    skill = u.waypoint_controllers()[pick.name]
    skill.reset()
    args = u.operator_args(pick)
    seen_done = False
    for _ in range(60):
        *_, info = env.step(skill.act(args))
        done = u.effects_hold(pick, info["atoms"])
        r = u.operator_reward(pick, atoms=info["atoms"])
        assert bool(r == 1.0) == bool(done)
        seen_done |= bool(done)
    assert seen_done


def test_task_progress_counts_stages(env) -> None:
    u = env.unwrapped
    _, info = env.reset(seed=0, options={"blocking": False})
    plan = u.oracle_plan(0)
    assert info["plan_stage"].item() == 0
    assert 0.0 <= info["task_progress"].item() < 1.0 / len(plan)
    info = _scripted_steps(env, plan[0], 60)
    assert info["plan_stage"].item() == 1
    assert 1.0 / len(plan) <= info["task_progress"].item() < 2.0 / len(plan)
    # reward modes read the same number
    assert (
        u.compute_normalized_dense_reward(None, None, info).item() == info["task_progress"].item()
    )


def test_goals_come_from_problem_files() -> None:
    symbols = load_task_symbols(PDDL_DIR)
    assert set(symbols.problems) == {"train", "test_swapped"}
    assert [o.name for o in symbols.objects] == ["cube1", "cube2", "table", "target"]
    with pytest.raises(TaskDefinitionError, match="unknown goal"):
        StackAtTargetEnv(goal="nope", render_backend="none")


def test_missing_bindings_are_reported() -> None:
    class Incomplete(LeagueTaskEnv):
        PDDL_DIR = PDDL_DIR
        FEATURE_LAYOUTS = {"support": FeatureLayout()}  # noqa: RUF012

        @classifier("HandEmpty")
        def c_hand_empty(self, s):
            return ~s.grasped.any(-1)

        @operator_reward("Pick")
        def r_pick(self, s, c, sup):
            return torch.zeros(s.num_envs)

    with pytest.raises(TaskDefinitionError, match=r"no @classifier for predicate\(s\) \['Clear'"):
        Incomplete(render_backend="none")


def test_atoms_right_after_reset_ignore_stale_contacts(env) -> None:
    u = env.unwrapped
    env.reset(seed=0, options={"blocking": False})
    _scripted_steps(env, u.oracle_plan(0)[0], 40)
    assert "Holding(cube1)" in {str(a) for a in u.symbolic_state(0)}
    env.reset(seed=0, options={"blocking": False})  # contacts still say "grasped"
    state = {str(a) for a in u.symbolic_state(0)}
    assert "HandEmpty()" in state and "Holding(cube1)" not in state


def test_state_dict_round_trip_gives_same_next_observation(env) -> None:
    u = env.unwrapped
    env.reset(seed=3, options={"blocking": True})
    pick = u.oracle_plan(0)[0]
    assert str(pick) == "Pick(cube2, target)"
    _scripted_steps(env, pick, 25)  # mid-Pick, cube in the gripper
    saved_obs = u.get_obs()
    state_atoms = u.current_atoms().clone()
    assert state_atoms[0, u.atom_index.column(_atom(u, "Holding", "cube2"))]
    state = u.get_state_dict()
    assert set(state["task"]) >= {"plan_ops", "plan_len", "plan_stage", "target_pos", "spot_pos"}
    action = torch.tensor([[0.3, -0.2, 0.4, 0.5, -1.0]])
    obs1, r1, *_, info1 = env.step(action)
    for _ in range(5):  # wander off, then come back
        env.step(torch.tensor([[-0.5, 0.5, 0.0, -1.0, 1.0]]))
    u.target_pos += 0.05  # clobber non-sim task state too
    u.plan_stage += 1
    u.set_state_dict(state)
    torch.testing.assert_close(u.get_obs(), saved_obs)
    assert u.symbolic_state(0) == u.atom_index.row_to_atoms(state_atoms[0])
    obs2, r2, *_, info2 = env.step(action)
    assert torch.equal(info1["atoms"], info2["atoms"])
    assert info1["plan_stage"].item() == info2["plan_stage"].item()
    # PhysX keeps contact caches outside the state: a grasped cube may differ by ~1e-3 in its
    # quaternion after the restored step, everything else matches to ~1e-5
    torch.testing.assert_close(obs2, obs1, atol=3e-3, rtol=0)
    assert r2.item() == pytest.approx(r1.item(), abs=1e-3)


def test_state_dict_env_idx_selects_rows(env) -> None:
    u = env.unwrapped
    env.reset(seed=2)
    full = u.get_state_dict()
    rows = u.get_state_dict(env_idx=torch.tensor([0]))
    assert torch.equal(rows["task"]["target_pos"], full["task"]["target_pos"][[0]])
    u.set_state_dict(rows, env_idx=torch.tensor([0]))
    torch.testing.assert_close(u.get_state_dict()["actors"]["cube1"], full["actors"]["cube1"])


def test_same_seed_same_actions_same_trajectory(env) -> None:
    trajectories = []
    for _ in range(2):
        env.reset(seed=11)
        gen = torch.Generator().manual_seed(0)
        obs = [env.step(torch.rand((1, 5), generator=gen) * 2 - 1)[0] for _ in range(25)]
        trajectories.append(torch.cat(obs))
    assert torch.equal(trajectories[0], trajectories[1])
    env.reset(seed=12)
    other = env.step(torch.zeros(1, 5))[0]
    assert not torch.equal(other, trajectories[0][:1])


def _atom(u, predicate: str, *objects: str):
    pred = next(p for p in u.predicates if p.name == predicate)
    return pred(*(u.objects[u.object_index[o]] for o in objects))


def test_task_progress_definition() -> None:
    stage = torch.tensor([0, 2, 4, 0, 1])
    reward = torch.tensor([0.5, 1.0, 0.3, 0.7, 0.0])
    length = torch.tensor([4, 4, 4, 0, 2])
    torch.testing.assert_close(
        task_progress(stage, reward, length), torch.tensor([0.125, 0.75, 1.0, 1.0, 0.5])
    )


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ["StackAtTarget-v0", "PegInHole-v0"])
def test_cameras_render_when_a_render_device_exists(env_id: str) -> None:
    e = gym.make(env_id, obs_mode="rgb", render_mode="rgb_array", render_backend="cpu")
    try:
        obs, _ = e.reset(seed=0)
        rgb = obs["sensor_data"]["base_camera"]["rgb"]
        assert rgb.shape == (1, 128, 128, 3) and rgb.float().std() > 1.0
        frame = e.render()
        assert frame.shape == (1, 512, 512, 3) and frame.float().std() > 1.0
    finally:
        e.close()
