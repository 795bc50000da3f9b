"""StowHammer: resets over 20 seeds, plans, the tight workspace, scripted goals, save/restore."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import gymnasium as gym
import pytest
import torch

import tasks  # noqa: F401  (registers the envs)
from league_ms.envs.articulated import HANDLE_GRIP
from league_ms.envs.geometry import quat_apply
from league_ms.envs.primitives import make_primitive
from league_ms.envs.scripted import execute_plan
from league_ms.symbolic.structs import GroundOperator
from tests.tasks.helpers import assert_rises_to_one

INITIAL = {
    "HandEmpty()",
    "AllClosed()",
    "Closed(cabinet0)",
    "Closed(cabinet1)",
    "Resting(hammer0)",
    "Resting(hammer1)",
}
HOLD = torch.tensor([[0.0, 0.0, 0.0, 0.0, 1.0]])


def make(goal: str = "train") -> gym.Env:
    return gym.make("StowHammer-v0", obs_mode="state", render_backend="none", goal=goal)


@pytest.fixture(scope="module")
def env():
    e = make()
    yield e
    e.close()


def ground(u, text: str) -> GroundOperator:
    return next(op for op in u.ground_operators if str(op) == text)


def run_plan_checking_model(env) -> list:
    """Execute the oracle plan one operator at a time; after each, the parsed state must be
    exactly the STRIPS successor of the state before it (the domain models the env)."""
    u = env.unwrapped
    outcomes = []
    for op in u.oracle_plan(0):
        before = u.symbolic_state(0)
        assert op.applicable(before), f"{op}: PRE does not hold in {sorted(map(str, before))}"
        result = execute_plan(env, [op], horizon=250)
        outcome = result.outcomes[0]
        assert bool(outcome.effects_held.all()), f"{op}: effects not reached in {outcome.steps}"
        assert_rises_to_one(outcome.rewards[:, 0], str(op))
        after = u.symbolic_state(0)
        predicted = op.apply(before)
        assert after == predicted, (
            f"{op}: parsed {sorted(map(str, after - predicted))} extra, "
            f"{sorted(map(str, predicted - after))} missing"
        )
        outcomes.append(outcome)
    return outcomes


def closes_before_opening(plan: list[str]) -> bool:
    """Every Pull after the first comes after a Push of the previously opened cabinet."""
    opened = None
    for step in plan:
        if step.startswith("Pull("):
            if opened is not None:
                return False
            opened = step[5:-1]
        elif step == f"Push({opened})":
            opened = None
    return True


def test_resets_over_20_seeds(env) -> None:
    u = env.unwrapped
    cfg = u.config
    lo = torch.tensor(cfg.hammer_xy_low) - 1e-4
    hi = torch.tensor(cfg.hammer_xy_high) + 1e-4
    for seed in range(20):
        env.reset(seed=seed)
        assert {str(a) for a in u.symbolic_state(0)} == INITIAL, f"seed {seed}"
        xy = torch.stack([h.pose.p[0, :2] for h in u.graspables])
        assert torch.all(xy >= lo) and torch.all(xy <= hi), f"seed {seed}: hammers at {xy}"
        assert torch.linalg.norm(xy[0] - xy[1]) >= cfg.hammer_separation - 1e-4
        torch.testing.assert_close(u.extensions(), torch.zeros(1, 2), atol=1e-4, rtol=0)
        poses = torch.stack([h.pose.raw_pose[0] for h in u.graspables])
        for _ in range(5):
            env.step(HOLD)
        moved = torch.stack([h.pose.raw_pose[0] for h in u.graspables]) - poses
        assert moved.abs().max() < 2e-3, f"seed {seed}: hammers moved by {moved}"
        assert u.extensions().abs().max() < 1e-3


def test_features_follow_the_contract_layouts(env) -> None:
    u = env.unwrapped
    env.reset(seed=0)
    x = u.object_features()
    assert x["hammer0"].shape == (1, 10) and x["cabinet0"].shape == (1, 9)
    torch.testing.assert_close(x["hammer0"][0, 7:], torch.tensor(u.config.hammer.handle_half))
    # cabinet: handle pose, extension 0, travel; the handle moves with the drawer
    assert x["cabinet0"][0, 7].item() == pytest.approx(0.0, abs=1e-4)
    assert x["cabinet0"][0, 8].item() == pytest.approx(u.config.cabinet.travel)
    state = u.get_state_dict()
    state["articulations"]["cabinet0"][0, -2] = 0.05  # qpos of the drawer joint
    u.set_state_dict(state)
    moved = u.object_features()["cabinet0"]
    assert moved[0, 7].item() == pytest.approx(0.05, abs=1e-5)
    shift = moved[0, :3] - x["cabinet0"][0, :3]
    pull_dir = torch.tensor([-1.0, 0.0, 0.0])  # cabinet0 opens toward the robot (-x)
    torch.testing.assert_close(shift, 0.05 * pull_dir, atol=1e-5, rtol=0)


@pytest.mark.parametrize(
    ("goal", "length", "last"),
    [
        ("train", 8, "Push"),
        ("test_swapped", 8, "Push"),
        ("test_hammer1_cabinet0_open", 5, "Pull(cabinet1)"),
    ],
)
def test_plans_close_one_drawer_before_opening_the_other(goal: str, length: int, last: str):
    e = make(goal)
    try:
        for seed in range(3):
            e.reset(seed=seed)
            plan = [str(op) for op in e.unwrapped.oracle_plan(0)]
            assert len(plan) == length, plan
            assert plan[0].startswith("Pull(") and plan[-1].startswith(last), plan
            assert closes_before_opening(plan), plan
    finally:
        e.close()


def test_pull_needs_every_drawer_closed(env) -> None:
    u = env.unwrapped
    env.reset(seed=0)
    state = u.symbolic_state(0)
    opened = ground(u, "Pull(cabinet0)").apply(state)
    assert not ground(u, "Pull(cabinet1)").applicable(opened)
    assert ground(u, "Pull(cabinet1)").applicable(ground(u, "Push(cabinet0)").apply(opened))


@pytest.mark.parametrize(("first", "second"), [(0, 1), (1, 0)])
def test_an_open_drawer_blocks_the_other_physically(env, first: int, second: int) -> None:
    u = env.unwrapped
    env.reset(seed=0)
    result = execute_plan(env, [ground(u, f"Pull(cabinet{first})")], horizon=150)
    assert bool(result.outcomes[0].effects_held.all())
    # the symbolic precondition forbids it; try anyway with the scripted Pull on the other one
    pull = u.waypoint_controllers()["Pull"]
    pull.reset()
    args = u.op_tables.args[u.ground_operator_ids(ground(u, f"Pull(cabinet{second})"))]
    longest = 0.0
    for _ in range(150):
        env.step(pull.act(args))
        longest = max(longest, float(u.extensions()[0, second]))
    atoms = {str(a) for a in u.symbolic_state(0)}
    assert f"Open(cabinet{second})" not in atoms, sorted(atoms)
    assert f"Open(cabinet{first})" in atoms, "the open drawer was pushed shut"
    assert longest < u.config.open_extension - 0.02, f"opened to {longest:.3f} m"
    assert longest > 0.03, "the scripted Pull did not even try"


def test_scripted_plan_reaches_the_training_goal(env) -> None:
    u = env.unwrapped
    env.reset(seed=0)
    outcomes = run_plan_checking_model(env)
    assert len(outcomes) == 8
    assert bool(u.evaluate()["success"].all())
    assert outcomes[-1].progress[-1, 0].item() == 1.0
    progress = torch.cat([o.progress[:, 0] for o in outcomes])
    assert torch.all(progress[1:] >= progress[:-1] - 0.34 / 8), "task progress fell back"
    atoms = {str(a) for a in u.symbolic_state(0)}
    assert {"InCabinet(hammer0, cabinet0)", "InCabinet(hammer1, cabinet1)", "AllClosed()"} <= atoms


@pytest.mark.parametrize(("goal", "seed"), [("test_swapped", 1), ("test_hammer1_cabinet0_open", 2)])
def test_scripted_plan_reaches_the_test_goals(goal: str, seed: int) -> None:
    e = make(goal)
    try:
        e.reset(seed=seed)
        outcomes = run_plan_checking_model(e)
        info = e.unwrapped.evaluate()
        assert bool(info["success"].all()) and info["task_progress"].item() == 1.0
        assert outcomes[-1].progress[-1, 0].item() == 1.0
    finally:
        e.close()


def test_rewards_stay_in_unit_interval_and_are_one_exactly_at_the_effects(env) -> None:
    u = env.unwrapped
    env.reset(seed=4)
    gen = torch.Generator().manual_seed(0)
    ids = torch.arange(len(u.ground_operators))
    for _ in range(25):
        env.step(torch.rand((1, 5), generator=gen) * 2 - 1)
        atoms = u.current_atoms()
        for i in ids.tolist():
            r = u.operator_reward(torch.tensor([i]), atoms=atoms)
            assert 0.0 <= r.item() <= 1.0
            assert (r.item() == 1.0) == bool(u.effects_hold(torch.tensor([i]), atoms))


def test_save_restore_carries_joint_states(env) -> None:
    u = env.unwrapped
    env.reset(seed=3)
    pull = u.waypoint_controllers()["Pull"]
    pull.reset()
    args = u.op_tables.args[u.ground_operator_ids(ground(u, "Pull(cabinet1)"))]
    for _ in range(35):  # mid-pull: hand on the handle, drawer moving
        env.step(pull.act(args))
    ext = u.extensions().clone()
    assert 0.01 < float(ext[0, 1]) < u.config.open_extension, ext
    state = u.get_state_dict()
    feats = {k: v.clone() for k, v in u.object_features().items()}
    atoms = u.current_atoms().clone()
    grasped = u.step_state().extra["handle_grasped"].clone()
    a = pull.act(args)
    for _ in range(15):
        env.step(pull.act(args))
    assert float(u.extensions()[0, 1]) > float(ext[0, 1]) + 0.02
    u.set_state_dict(state)
    torch.testing.assert_close(u.extensions(), ext, atol=1e-5, rtol=0)
    for name, x in u.object_features().items():
        torch.testing.assert_close(x, feats[name], atol=1e-4, rtol=0)
    assert torch.equal(u.current_atoms(), atoms)
    assert torch.equal(u.step_state().extra["handle_grasped"], grasped) and bool(grasped[0, 1])
    # identical actions from the restored state give the same drawer motion
    env.step(a)
    first = u.extensions().clone()
    u.set_state_dict(state)
    env.step(a)
    torch.testing.assert_close(u.extensions(), first, atol=1e-6, rtol=0)


def test_same_seed_same_episode(env) -> None:
    u = env.unwrapped
    runs = []
    for _ in range(2):
        env.reset(seed=11)
        pull = u.waypoint_controllers()["Pull"]
        args = u.op_tables.args[u.ground_operator_ids(ground(u, "Pull(cabinet0)"))]
        for _ in range(30):
            env.step(pull.act(args))
        runs.append(torch.cat([x for x in u.object_features().values()], -1))
    torch.testing.assert_close(runs[0], runs[1], atol=0, rtol=0)
    env.reset(seed=12)
    other = torch.stack([h.pose.raw_pose[0] for h in u.graspables])
    env.reset(seed=11)
    assert not torch.allclose(other, torch.stack([h.pose.raw_pose[0] for h in u.graspables]))


@pytest.mark.slow
@pytest.mark.parametrize("goal", ["train", "test_swapped", "test_hammer1_cabinet0_open"])
@pytest.mark.parametrize("seed", range(10))
def test_scripted_plan_every_seed(goal: str, seed: int) -> None:
    e = make(goal)
    try:
        e.reset(seed=seed)
        run_plan_checking_model(e)
        assert bool(e.unwrapped.evaluate()["success"].all())
    finally:
        e.close()


@pytest.mark.gpu
def test_batched_gpu_envs_solve_the_training_goal() -> None:
    e = gym.make(
        "StowHammer-v0",
        num_envs=4,
        sim_backend="physx_cuda",
        render_backend="none",
        obs_mode="state",
    )
    try:
        u = e.unwrapped
        _, info = e.reset(seed=[0, 1, 2, 3])
        assert u.device.type == "cuda" and info["atoms"].shape == (4, len(u.atom_index))
        for i in range(4):
            assert {str(a) for a in u.symbolic_state(i)} == INITIAL
        plan = u.oracle_plan(0)
        assert all(u.oracle_plan(i) == plan for i in range(4))
        result = execute_plan(e, plan, horizon=250)
        assert result.all_effects_held, [
            (str(o.operator), o.effects_held.tolist()) for o in result.outcomes
        ]
        assert bool(result.success.all()) and torch.all(result.task_progress == 1.0)
        state = u.get_state_dict(env_idx=torch.tensor([1, 3], device=u.device))
        ext = u.extensions()[[1, 3]].clone()
        u.set_state_dict(state, env_idx=torch.tensor([1, 3], device=u.device))
        torch.testing.assert_close(u.extensions()[[1, 3]], ext, atol=1e-5, rtol=0)
    finally:
        e.close()


def test_graspables_are_built_clear_of_both_cabinets() -> None:
    """Build poses (before the first reset places the objects) must not overlap other bodies:
    on the GPU the solver would push them apart in every env at the first step."""
    import math

    from tasks.stow_hammer import StowHammerConfig, build_xy, cabinet_poses

    cfg = StowHammerConfig()
    g = cfg.cabinet
    half_len = cfg.hammer.handle_half[0] + 2 * cfg.hammer.head_half[0]
    for k in (0, 1):
        x, y = build_xy(cfg, k)
        assert cfg.hammer_xy_low[0] <= x <= cfg.hammer_xy_high[0]
        assert cfg.hammer_xy_low[1] <= y <= cfg.hammer_xy_high[1]
        for name, pose in cabinet_poses(cfg).items():
            yaw = 2 * math.atan2(pose.q[3], pose.q[0])
            # the carcass footprint plus a fully open drawer, in world axes
            ex = abs(math.cos(yaw)) * (g.half_depth + g.travel) + abs(math.sin(yaw)) * g.half_width
            ey = abs(math.sin(yaw)) * (g.half_depth + g.travel) + abs(math.cos(yaw)) * g.half_width
            gap_x = abs(x - pose.p[0]) - ex - half_len
            gap_y = abs(y - pose.p[1]) - ey - cfg.hammer.head_half[1]
            assert max(gap_x, gap_y) > 0.0, (k, name, gap_x, gap_y)


def _under_the_bar_after_a_pull(env) -> float:
    """A scripted Pull of cabinet0, then the open gripper lowered to 1 cm over the table at the
    handle (where a learned Pull ends, its fingers under the bar); the drawer's extension."""
    u = env.unwrapped
    env.reset(seed=3)
    result = execute_plan(env, [ground(u, "Pull(cabinet0)")], horizon=150)
    assert bool(result.outcomes[0].effects_held.all())
    for _ in range(12):
        s = u.step_state()
        down = torch.zeros(1, 5)
        down[:, 2] = ((0.01 - s.tcp[:, 2]) / 0.1).clamp(-0.25, 0.25)
        down[:, 4] = 1.0
        env.step(down)
    return float(u.extensions()[0, 0])


def test_release_grip_is_half_open_at_a_handle_bar_only(env) -> None:
    u = env.unwrapped
    _under_the_bar_after_a_pull(env)
    assert torch.equal(u.release_grip(u.step_state()), torch.tensor([HANDLE_GRIP]))
    env.reset(seed=3)  # the TCP far from both handles
    assert torch.equal(u.release_grip(u.step_state()), torch.ones(1))


@pytest.mark.parametrize("mode", ["scripted", "motion"])
def test_the_next_primitive_does_not_push_an_opened_drawer_back(env, mode: str) -> None:
    """Rising from under the bar dragged the drawer 1-2 cm closed (a learned Pull's end: the
    next skill lost Open(cabinet0) before it acted); the primitive now opens the gripper in
    place, half open, before it rises."""
    u = env.unwrapped
    before = _under_the_bar_after_a_pull(env)
    pick = u.ground_operator_ids(ground(u, "Pick(hammer0)"))
    reached = make_primitive(u, "Pick", mode)(u, pick, torch.ones(1, dtype=torch.bool))
    assert bool(reached.all())
    assert float(u.extensions()[0, 0]) >= before - 0.002


AFTER_LEARNED_PULL = Path(__file__).parent / "data" / "stow_hammer_after_learned_pull.pt"
"""Two simulator states at the start of Pick(hammer0), right after a learned Pull(cabinet0)
of a training run (its fingers 2 cm under the bar, the drawer just past open_extension)."""


AFTER_LEARNED_PUSH = Path(__file__).parent / "data" / "stow_hammer_after_learned_push.pt"
"""Two simulator states at the start of Pull(cabinet1), right after a learned Push(cabinet0)
of a training run: the drawer at Closed's threshold (9.6-10 mm), the controller's target 6 cm
out from and 9 cm under the TCP, the fingers hooked on the bar."""


AFTER_INWARD_PUSH = Path(__file__).parent / "data" / "stow_hammer_after_learned_push_inward.pt"
"""Two simulator states at the start of Pull(cabinet1), right after a learned Push(cabinet0) of
the fine-tuning run in the drawer frame: the drawer at 2-7 mm, the TCP 3.5 cm *inward* of the
bar (between bar and drawer front) and 2 cm above it, the fingers 2.5 cm apart."""


SAVED_STARTS = {
    # saved states, the primitive's operator, the atom the previous skill made, the regression
    "after a learned Pull": (AFTER_LEARNED_PULL, "Pick(hammer0)", "Open(cabinet0)"),
    "after a learned Push": (AFTER_LEARNED_PUSH, "Pull(cabinet1)", "Closed(cabinet0)"),
    "after a Push that ends inward of the bar": (
        AFTER_INWARD_PUSH,
        "Pull(cabinet1)",
        "Closed(cabinet0)",
    ),
}
"""Rising straight up from under the bar (the learned Pull's end) dragged the drawer 1-2 cm
closed; lifting from the learned Push's lagging controller target dragged cabinet0 65-120 mm
open again, and with the target snapped onto the TCP still 2-3 mm (past Closed). The primitive
now releases in place, snaps the target onto the TCP, and nudges a just-closed drawer in. From
inward of the bar, opening the fingers there pushed the bar out: 7 -> 20 mm (Closed lost); the
primitive now keeps the fingers as they are until it has risen."""


@pytest.mark.parametrize("mode", ["scripted", "motion"])
@pytest.mark.parametrize("row", [0, 1])
@pytest.mark.parametrize("case", sorted(SAVED_STARTS))
def test_next_primitive_keeps_what_the_learned_skill_made(env, case, mode, row) -> None:
    path, text, made = SAVED_STARTS[case]
    u = env.unwrapped
    env.reset(seed=0)
    u.set_state_dict(torch.load(path, weights_only=False)[row])
    assert made in {str(a) for a in u.symbolic_state(0)}
    op = ground(u, text)
    ids = u.ground_operator_ids(op)
    reached = make_primitive(u, op.name, mode)(u, ids, torch.ones(1, dtype=torch.bool))
    assert bool(reached.all())
    atoms = {str(a) for a in u.symbolic_state(0)}
    assert made in atoms, (u.extensions()[0].tolist(), sorted(atoms))


def test_closing_nudge_points_into_a_just_closed_drawer_only(env) -> None:
    u = env.unwrapped
    env.reset(seed=0)
    u.set_state_dict(torch.load(AFTER_LEARNED_PUSH, weights_only=False)[0])
    s = u.step_state()
    pull_axis = quat_apply(s.pose[:, u.object_index["cabinet0"], 3:], torch.tensor([[1.0, 0, 0]]))
    inward = -pull_axis[:, :2] / pull_axis[:, :2].norm()
    assert torch.allclose(u.closing_nudge(s)[:, :2], inward, atol=1e-5)
    opened = s.extra["ext"].clone()
    opened[:, 0] = 0.05  # the same pose at a drawer 5 cm open: left alone
    at_open = dataclasses.replace(s, extra={**s.extra, "ext": opened})
    assert torch.equal(u.closing_nudge(at_open), torch.zeros(1, 3))
    env.reset(seed=3)  # the TCP far from both handles
    assert torch.equal(u.closing_nudge(u.step_state()), torch.zeros(1, 3))


# ------------------------------------------------------------------------------------------
# Pull and Push in the drawer's own frame (league_ms.envs.extract, `drawer_frame`)


@pytest.fixture(scope="module")
def still_env():
    """StowHammer without the cabinets' reset jitter: cabinet0 at its nominal pose."""
    from tasks.stow_hammer import StowHammerConfig

    e = gym.make(
        "StowHammer-v0",
        obs_mode="state",
        render_backend="none",
        config=StowHammerConfig(cabinet_jitter=0.0),
    )
    yield e
    e.close()


def _at_handle(env, operator: str, cabinet: str, seed: int):
    """Reset, run `operator`'s scripted primitive to `cabinet`'s handle; the op ids."""
    u = env.unwrapped
    env.reset(seed=seed)
    ids = torch.tensor([u.ground_operator_index[ground(u, f"{operator}({cabinet})")]])
    reached = make_primitive(u, operator, "scripted")(u, ids, torch.ones(1, dtype=torch.bool))
    assert bool(reached.all()), f"{operator}({cabinet}): primitive did not reach the handle"
    return ids


@pytest.mark.parametrize("seed", [0, 5])
def test_both_drawers_look_alike_to_pull(still_env, seed: int) -> None:
    """At their handles, Pull(cabinet1) (left, opening along -y) observes what Pull(cabinet0)
    (in front, opening along -x) observes: positions within 1.5 cm (where the primitive ended),
    the TCP's axes within 0.1 (the gripper's tilt), the drawer's own features exactly."""
    from league_ms.envs.extract import SkillObservation

    u = still_env.unwrapped
    extract = SkillObservation(u, "Pull")
    sl = extract.layout.slices()
    obs = {}
    for cabinet in ("cabinet0", "cabinet1"):
        obs[cabinet] = extract(_at_handle(still_env, "Pull", cabinet, seed))[0]
    a, b = obs["cabinet0"], obs["cabinet1"]
    for name in ("robot.tcp_pos", "?c.rel_tcp"):
        assert torch.allclose(a[sl[name]], b[sl[name]], atol=0.015), (
            name,
            a[sl[name]],
            b[sl[name]],
        )
    assert torch.allclose(a[sl["robot.tcp_rot6d"]], b[sl["robot.tcp_rot6d"]], atol=0.12)
    assert torch.allclose(a[sl["?c.pose"]], b[sl["?c.pose"]], atol=1e-3)
    for name in ("?c.extension", "?c.travel"):
        assert torch.allclose(a[sl[name]], b[sl[name]], atol=1e-6)
    # the base frame shows two different scenes: cabinet1's handle 15 cm away, turned 90 deg
    seen_plain = still_env.unwrapped.object_features()["cabinet1"][0, :2]
    assert float(torch.linalg.norm(seen_plain - b[sl["?c.pose"]][:2])) > 0.1


@pytest.mark.parametrize("seed", [2, 7])
def test_cabinet0_is_seen_as_it_is_jitter_and_opening_included(env, seed: int) -> None:
    """The frame is cabinet0's own: its observation is the plain base-frame one wherever the
    reset put it, also with its drawer pulled open (the handle moves in the frame)."""
    from league_ms.envs.extract import SkillObservation

    u = env.unwrapped
    extract = SkillObservation(u, "Push")
    plain = SkillObservation(u, "Push")
    plain.frame_param = None
    ids = _at_handle(env, "Push", "cabinet0", seed)
    assert torch.allclose(extract(ids), plain(ids), atol=1e-5)
    assert float(extract.object_frame(ids).turn.abs()) < 1e-5
    sl = extract.layout.slices()
    before = extract(ids)[0, sl["?c.pose"]][:2].clone()
    state = u.get_state_dict()
    u.cabinets[0].set_extension(torch.tensor([0.06]))
    try:
        env.step(HOLD)
        ext = float(u.extensions()[0, 0])
        assert ext > 0.03, ext
        moved = extract(ids)[0, sl["?c.pose"]][:2] - before
        assert abs(float(moved[0]) + ext) < 2e-3 and abs(float(moved[1])) < 2e-3, (moved, ext)
    finally:
        u.set_state_dict(state)


@pytest.mark.parametrize("cabinet, inward", [("cabinet0", (1.0, 0.0)), ("cabinet1", (0.0, 1.0))])
def test_the_skills_dx_points_into_the_drawer(still_env, cabinet: str, inward) -> None:
    """+dx of Pull's policy moves the TCP into the drawer's cabinet, whichever way it opens:
    +x of the base for cabinet0, +y for cabinet1 (whose drawer slides out along -y)."""
    from league_ms.envs.extract import SkillObservation

    u = still_env.unwrapped
    extract = SkillObservation(u, "Pull")
    ids = _at_handle(still_env, "Pull", cabinet, 1)
    start = u.step_state().tcp[0, :2].clone()
    for _ in range(4):
        a = torch.tensor([[0.25, 0.0, 0.0, 0.0, 0.0]])
        still_env.step(extract.env_action(a, ids))
    moved = u.step_state().tcp[0, :2] - start
    along = float(moved @ torch.tensor(inward))
    assert along > 0.03, (cabinet, moved)
    assert abs(float(moved @ torch.tensor(inward[::-1]))) < 0.3 * along, (cabinet, moved)


def test_inward_of_the_bar_the_primitive_neither_opens_nor_nudges(env) -> None:
    """A TCP between the bar and the drawer front keeps its fingers and gets no nudge; the same
    arm at the bar (the learned Push of the earlier saved states) gets both as before."""
    u = env.unwrapped
    env.reset(seed=0)
    u.set_state_dict(torch.load(AFTER_INWARD_PUSH, weights_only=False)[0])
    s = u.step_state()
    assert torch.allclose(u.release_grip(s), u.gripper_hold_action())
    assert float(u.release_grip(s)[0]) < HANDLE_GRIP  # more closed than the half-open release
    assert float(u.closing_nudge(s).norm()) == 0.0
    u.set_state_dict(torch.load(AFTER_LEARNED_PUSH, weights_only=False)[0])
    s = u.step_state()
    assert float(u.release_grip(s)[0]) == HANDLE_GRIP
    assert float(u.closing_nudge(s).norm()) > 0.99
