"""PegInHole: resets over 20 seeds, hole geometry, plans, scripted insertion for every goal."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import pytest
import torch

import tasks  # noqa: F401  (registers the envs)
from league_ms.envs.geometry import local_x_axis
from tests.tasks.helpers import run_oracle_plan

INITIAL = {"HandEmpty()", "OnTable(peg1)", "OnTable(peg2)", "IsClear(hole1)", "IsClear(hole2)"}
PLAN_LENGTHS = {"train": 4, "test_swapped": 4, "test_peg1_hole2": 2}
HOLD = torch.tensor([[0.0, 0.0, 0.0, 0.0, 1.0]])


@pytest.fixture(scope="module")
def env():
    e = gym.make("PegInHole-v0", obs_mode="state", render_backend="none")
    yield e
    e.close()


def test_resets_over_20_seeds(env) -> None:
    u = env.unwrapped
    cfg = u.config
    lo, hi = torch.tensor(cfg.peg_xy_low), torch.tensor(cfg.peg_xy_high)
    for seed in range(20):
        env.reset(seed=seed)
        pegs = torch.stack([p.pose.p[0] for p in u.pegs])
        for k in range(2):
            assert torch.all(pegs[k, :2] >= lo) and torch.all(pegs[k, :2] <= hi), f"seed {seed}"
        torch.testing.assert_close(
            pegs[:, 2], torch.full((2,), cfg.peg_half_width), atol=1e-4, rtol=0
        )
        block = u.block.pose.p[0]
        assert torch.all(block[:2] >= torch.tensor(cfg.block_xy_low) - 1e-6)
        assert torch.all(block[:2] <= torch.tensor(cfg.block_xy_high) + 1e-6)
        # no interpenetration: pegs apart, pegs (even their ends) in front of the block face
        assert torch.linalg.norm(pegs[0, :2] - pegs[1, :2]) >= cfg.peg_separation
        feats = u.object_features()
        face_x = min(feats["hole1"][0, 0].item(), feats["hole2"][0, 0].item())
        for name in ("peg1", "peg2"):
            axis = local_x_axis(feats[name][0, 3:7])
            tip_x = feats[name][0, 0] + cfg.peg_half_length * axis[0].abs() + cfg.peg_half_width
            assert tip_x < face_x - 0.02, f"seed {seed}: {name} reaches the block"
        for _ in range(5):
            env.step(HOLD)
        moved = torch.stack([p.pose.p[0] for p in u.pegs]) - pegs
        assert moved.abs().max() < 1e-3, f"seed {seed}: pegs moved by {moved}"
        assert {str(a) for a in u.symbolic_state(0)} == INITIAL
        assert len(u.oracle_plan(0)) == 4


def test_hole_features_describe_the_block(env) -> None:
    u = env.unwrapped
    env.reset(seed=0)
    f = u.object_features()
    cfg = u.config
    layout = u.feature_layout("hole1")
    half = f["hole1"][0, layout.slice("half_size")].item()
    assert half - cfg.peg_half_width == pytest.approx(cfg.hole_clearance)
    assert f["hole1"][0, layout.slice("depth")].item() == pytest.approx(cfg.hole_depth)
    for name in ("hole1", "hole2"):
        assert f[name][0, 2].item() == pytest.approx(cfg.hole_height, abs=1e-5)
    gap = torch.linalg.norm(f["hole1"][0, :3] - f["hole2"][0, :3]).item()
    assert gap == pytest.approx(cfg.hole_spacing, abs=1e-5)
    # hole1 is on the robot's right (-y side of the block)
    block_y = u.block.pose.p[0, 1].item()
    assert f["hole1"][0, 1].item() < block_y < f["hole2"][0, 1].item()


@pytest.mark.parametrize("goal", ["train", "test_swapped", "test_peg1_hole2"])
def test_scripted_plan_reaches_goal(goal: str) -> None:
    e = gym.make("PegInHole-v0", obs_mode="state", render_backend="none", goal=goal)
    try:
        e.reset(seed=0)
        u = e.unwrapped
        assert len(u.oracle_plan(0)) == PLAN_LENGTHS[goal]
        result = run_oracle_plan(e)
        assert bool(result.success.all()) and result.task_progress.item() == 1.0
        state = {str(a) for a in u.symbolic_state(0)}
        assert {str(a) for a in u.goal} <= state
        # the pegs stay in their holes once released
        for _ in range(20):
            *_, info = e.step(torch.tensor([[0.0, 0.0, 0.3, 0.0, 1.0]]))
        assert bool(info["success"].all())
    finally:
        e.close()


@pytest.fixture(scope="module")
def goal_envs():
    envs: dict[str, gym.Env] = {}

    def get(goal: str) -> gym.Env:
        if goal not in envs:
            envs[goal] = gym.make(
                "PegInHole-v0", obs_mode="state", render_backend="none", goal=goal
            )
        return envs[goal]

    yield get
    for e in envs.values():
        e.close()


@pytest.mark.slow
@pytest.mark.parametrize("goal", ["train", "test_swapped", "test_peg1_hole2"])
@pytest.mark.parametrize("seed", range(1, 20))
def test_scripted_plan_every_seed(goal_envs, goal: str, seed: int) -> None:
    e = goal_envs(goal)
    e.reset(seed=seed)
    result = run_oracle_plan(e)
    assert bool(result.success.all()) and result.task_progress.item() == 1.0


@pytest.mark.parametrize("seed", [0, 3])
def test_insert_sees_every_hole_as_hole1(env, seed: int) -> None:
    """Insert's object frame: the hole slot always shows hole1's mouth with the hole axis along
    +x, the rest of the scene turned by the block's yaw about the bound hole's mouth and moved
    with it, so Insert into hole2 looks like Insert into hole1 from 11 cm to the right, and the
    policy's dx is the push along the hole axis."""
    from league_ms.envs.extract import SkillObservation, _frame_point
    from league_ms.envs.geometry import local_x_axis, yaw_of

    u = env.unwrapped
    env.reset(seed=seed)
    extract = SkillObservation(u, "Insert")
    sl = extract.layout.slices()
    label = {str(op): i for i, op in enumerate(u.ground_operators)}
    feats = u.object_features()
    mouth1, mouth2 = feats["hole1"][0, :3], feats["hole2"][0, :3]
    yaw = yaw_of(feats["hole1"][:, 3:7])
    assert float(torch.linalg.norm(mouth1 - mouth2)) > 0.03
    assert abs(float(yaw)) > 1e-3  # the block is turned: the frame has something to undo
    into1 = extract(torch.tensor([label["Insert(peg1, hole1)"]]))[0]
    into2 = extract(torch.tensor([label["Insert(peg1, hole2)"]]))[0]
    for obs in (into1, into2):
        assert torch.allclose(obs[sl["?h.pose"]][:3], mouth1, atol=1e-5)
        axis = local_x_axis(obs[sl["?h.pose"]][None, 3:7])[0]
        assert torch.allclose(axis, torch.tensor([1.0, 0.0, 0.0]), atol=1e-5)
    for name in ("robot.tcp_pos", "?p.pose"):
        world = feats["peg1"][:, :3] if name == "?p.pose" else u.step_state().tcp[:, :3]
        for obs, mouth in ((into1, mouth1), (into2, mouth2)):
            shown = _frame_point(world, -yaw, mouth[None, :2], mouth1[None, :2])[0]
            assert torch.allclose(obs[sl[name]][:3], shown, atol=1e-5)
    a = torch.tensor([[0.2, 0.0, 0.05, 0.3, -1.0]])
    ids = torch.tensor([label["Insert(peg1, hole2)"]])
    along = extract.env_action(a, ids)[0]
    hole_axis = local_x_axis(feats["hole2"][:, 3:7])[0]
    assert torch.allclose(along[:2], 0.2 * hole_axis[:2] / hole_axis[:2].norm(), atol=1e-5)
    assert torch.allclose(along[2:], a[0, 2:])


def _insert_reward(
    u,
    depth: float,
    lead: float,
    centre: float | None = None,
    held: bool | None = None,
    opening: float | None = None,
) -> float:
    """Insert(peg1, hole1)'s reward in the env's current state with peg1/hole1's depth and
    leading-end offset (and, where given, centre offset, grasp and gripper command) replaced:
    scored on a copy, because the env's own StepState is cached for the step and other tests
    read it. In follows `depth >= min_insertion` where the grasp is given."""
    s = u.step_state()
    p, h = torch.tensor([[u.object_index["peg1"]]]), torch.tensor([[u.object_index["hole1"]]])
    slot = (slice(None), u._peg_slot[p[0, 0]], u._hole_slot[h[0, 0]])
    extra = {k: v.clone() for k, v in s.extra.items()}
    extra["depth"][slot] = depth
    extra["lead_lateral"][slot] = lead
    changes: dict = {"extra": extra}
    if centre is not None:
        extra["centre_lateral"][slot] = centre
    if held is not None:
        extra["inserted"][slot] = depth >= u.config.min_insertion
        grasped = s.grasped.clone()
        grasped[:, p[0, 0]] = held
        changes["grasped"] = grasped
    if opening is not None:
        changes["gripper_command"] = torch.full_like(s.gripper_command, opening)
    return u.reward_insert(dataclasses.replace(s, **changes), p, h).item()


def test_insert_reward_pays_for_depth_up_to_the_seat(env) -> None:
    """The Insert reward's depth term rises all the way from where the primitive leaves the peg
    (4 cm out) to `seat_depth`, past `min_insertion` (a peg released at 2-3 cm droops out of In,
    one released from the seat stays): the same lined-up peg scores more 2 cm out than 4 cm
    out, more at 3.5 cm in than at 2.5 cm, and no more past the seat."""
    u = env.unwrapped
    env.reset(seed=0)
    cfg = u.config
    assert cfg.min_insertion < 0.025 < 0.035 <= cfg.seat_depth

    def reward_at(depth: float) -> float:
        return _insert_reward(u, depth, lead=0.0)

    assert reward_at(-0.02) > reward_at(-0.04) + 0.02
    assert reward_at(0.035) > reward_at(0.025) + 0.02
    assert reward_at(cfg.seat_depth) == pytest.approx(reward_at(cfg.seat_depth + 0.01))


def test_insert_reward_punishes_a_drooping_grasp_and_pays_release_near_the_seat(env) -> None:
    """Held 2.4 cm in, a peg whose centre has drooped 9 mm off the hole axis in a loose grasp
    (where a learner stalled) scores well below one held on the axis; opening the gripper pays
    little at 2.4 cm and fully at the seat."""
    u = env.unwrapped
    env.reset(seed=0)
    cfg = u.config

    def reward_at(depth: float, centre_off: float, opening: float) -> float:
        return _insert_reward(u, depth, 0.001, centre_off, held=True, opening=opening)

    assert reward_at(0.024, 0.001, 0.0) > reward_at(0.024, 0.009, 0.0) + 0.15
    shallow_gain = reward_at(0.024, 0.001, 1.0) - reward_at(0.024, 0.001, 0.0)
    seat_gain = reward_at(cfg.seat_depth, 0.001, 1.0) - reward_at(cfg.seat_depth, 0.001, 0.0)
    assert seat_gain == pytest.approx(1 / 3, abs=1e-4)
    assert shallow_gain < seat_gain / 4


def test_scripted_insert_releases_where_the_peg_stays_in(env) -> None:
    """Released by the scripted Insert (at `seat_depth`), peg1 droops onto the hole's walls and
    rests there In hole1 through 40 still steps."""
    from league_ms.envs.scripted import execute_plan

    u = env.unwrapped
    env.reset(seed=1)
    result = execute_plan(env, u.oracle_plan(0)[:2], horizon=150)
    assert result.all_effects_held, [(str(o.operator), o.steps) for o in result.outcomes]
    for _ in range(40):
        env.step(HOLD)
    assert "In(peg1, hole1)" in {str(a) for a in u.symbolic_state(0)}


def test_seat_depth_is_validated() -> None:
    from tasks.peg_in_hole import PegInHoleConfig

    with pytest.raises(ValueError, match=r"seat_depth 0\.01"):
        PegInHoleConfig(seat_depth=0.01)
    with pytest.raises(ValueError, match=r"seat_depth 0\.02 must lie in \(min_insertion"):
        PegInHoleConfig(seat_depth=0.02)
    with pytest.raises(ValueError, match=r"align_scale must be > 0, got 0"):
        PegInHoleConfig(align_scale=0.0)
