"""SkillEnv: rewards, success, truncation, resets from the pool, transition primitives."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from league_ms.envs.extract import SkillEnvError, SkillObservation
from league_ms.envs.motion_primitive import MotionPrimitive
from league_ms.envs.scripted import GRASP_PERIOD_CUBE, TopDownPick
from league_ms.envs.skill_env import RewardMode, SkillEnv, SkillEnvConfig
from league_ms.envs.start_pool import StartStatePool
from tests.skill_env.conftest import row_of


def _random_actions(n: int, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.rand(n, 1, 5, generator=g) * 2 - 1


def test_rewards_are_r_psi_in_unit_interval(task_env, approached_pool):
    psi = SkillEnv(task_env, approached_pool, SkillEnvConfig(reward_mode="psi"), seed=1)
    absorbing = SkillEnv(task_env, approached_pool, SkillEnvConfig(), seed=1)
    for se in (psi, absorbing):
        se.reset(seed=3)
        seen = []
        for a in _random_actions(40, 0):
            r = se.step(a)
            r_psi = r.info["r_psi"]
            assert bool(((r_psi >= 0) & (r_psi <= 1)).all())
            expect = r_psi if se.cfg.reward_mode is RewardMode.PSI else r_psi - 1.0
            assert torch.equal(r.reward, expect)
            seen.append(float(r_psi))
        assert max(seen) > min(seen), "R_psi never changed under random actions"


def test_scripted_pick_through_skill_env_succeeds_exactly_when_effects_hold(
    task_env, approached_pool
):
    se = SkillEnv(task_env, approached_pool, SkillEnvConfig(horizon=60, autoreset=False))
    skill = TopDownPick(task_env, GRASP_PERIOD_CUBE)
    for label in ("Pick(cube1, table)", "Pick(cube2, target)"):
        se.reset_to([row_of(approached_pool, label)])
        skill.reset()
        op = task_env.ground_operators[int(se.op_ids[0])]
        assert str(op) == label
        for t in range(1, 61):  # noqa: B007 (t is checked after the loop)
            r = se.step(skill.act(task_env.op_tables.args[se.op_ids]))
            holds = op.effects_hold(task_env.symbolic_state(0))  # the pure symbolic check
            assert bool(r.info["success"][0]) == holds
            assert bool(r.terminated[0]) == holds
            if holds:
                break
        assert holds, f"scripted {label} did not reach its effects within 60 steps"
        assert float(r.info["r_psi"][0]) == 1.0 and float(r.reward[0]) == 0.0
        assert not bool(r.truncated[0]) and int(se.t[0]) == t


def test_episode_is_truncated_at_the_horizon_and_auto_resets(task_env, pick_pool):
    se = SkillEnv(task_env, pick_pool, SkillEnvConfig(horizon=5))
    se.reset(seed=0)
    hold = torch.tensor([[0.0, 0.0, 0.0, 0.0, 1.0]])
    for t in range(1, 6):
        r = se.step(hold)
        assert not bool(r.terminated[0])
        assert bool(r.truncated[0]) == (t == 5)
    assert int(se.t[0]) == 0  # reset in the same step
    assert r.obs.shape == r.info["final_obs"].shape == (1, se.obs_dim)
    assert not torch.allclose(r.obs, r.info["final_obs"], atol=1e-3)
    # the returned observation is the start of the newly drawn pool row
    obs = se.reset_to([int(se.entry[0])])
    assert torch.allclose(r.obs, obs, rtol=0, atol=1e-6)


def test_reset_from_pool_restores_the_recorded_state(task_env):
    task_env.reset(seed=11)
    for a in _random_actions(5, 1):  # moving robot: velocities and targets are part of the state
        task_env.step(a)
    op = task_env.oracle_plan(0)[0]
    ids = task_env.ground_operator_ids(op)
    pool = StartStatePool.for_env(task_env, "Pick")
    pool.add_from_env(task_env, [0], [op])
    extract = SkillObservation(task_env, "Pick")
    obs_then = extract(ids)
    action = _random_actions(1, 2)[0]
    task_env.step(action)
    next_then = extract(ids)
    for a in _random_actions(5, 3):  # wander off
        task_env.step(a)

    se = SkillEnv(task_env, pool, SkillEnvConfig(horizon=50))
    for seed in (0, 1):
        obs = se.reset(seed=seed)
        assert torch.allclose(obs, obs_then, rtol=0, atol=1e-6)
        r = se.step(action)
        assert torch.allclose(r.info["final_obs"], next_then, rtol=0, atol=1e-5)


def test_pool_must_match_operator_and_control_mode(task_env, pick_pool):
    with pytest.raises(SkillEnvError, match="pool of Pick"):
        SkillEnv(task_env, pick_pool, SkillEnvConfig(operator="Place"))
    with pytest.raises(SkillEnvError, match="no lifted operator"):
        SkillObservation(task_env, "Fly")
    with pytest.raises(SkillEnvError, match="absorbing"):
        SkillEnvConfig(terminate_on_success=False)


def test_approached_pool_starts_at_the_approach_pose(task_env, approached_pool):
    se = SkillEnv(task_env, approached_pool, SkillEnvConfig(approach="scripted"))
    sl = se.layout.slices()
    for row in range(len(approached_pool)):
        obs = se.reset_to([row])
        tcp, cube = obs[0, sl["robot.tcp_pos"]], obs[0, sl["?c.pose"]][:3]
        assert torch.allclose(tcp - cube, torch.tensor([0.0, 0.0, 0.04]), atol=0.008), (tcp, cube)
        assert bool(se.approach_reached[0])


def test_scripted_approach_runs_at_reset_for_raw_states(task_env, pick_pool):
    se = SkillEnv(task_env, pick_pool, SkillEnvConfig(approach="scripted"))
    sl = se.layout.slices()
    obs = se.reset(seed=4)
    assert bool(se.approach_reached[0])
    tcp, cube = obs[0, sl["robot.tcp_pos"]], obs[0, sl["?c.pose"]][:3]
    assert torch.allclose(tcp - cube, torch.tensor([0.0, 0.0, 0.04]), atol=0.008)
    assert int(se.t[0]) == 0  # the approach does not count towards the skill horizon


def test_motion_approach_at_reset(task_env, pick_pool):
    primitive = MotionPrimitive("Pick", height=0.04)
    try:
        se = SkillEnv(task_env, pick_pool, SkillEnvConfig(approach="motion"), approach=primitive)
        sl = se.layout.slices()
        obs = se.reset_to([row_of(pick_pool, "Pick(cube2, target)")])
        assert bool(se.approach_reached[0])
        tcp, cube = obs[0, sl["robot.tcp_pos"]], obs[0, sl["?c.pose"]][:3]
        assert torch.allclose(tcp - cube, torch.tensor([0.0, 0.0, 0.04]), atol=0.006)
        # back in 5-DoF control: +z actions (2 cm per step) lift the TCP
        for _ in range(4):
            r = se.step(torch.tensor([[0.0, 0.0, 0.2, 0.0, 1.0]]))
        assert float(r.info["final_obs"][0, sl["robot.tcp_pos"]][2]) > float(tcp[2]) + 0.04
    finally:
        primitive.close()


@pytest.fixture(scope="module")
def place_pool(task_env) -> StartStatePool:
    """Place start states; seed 3 of StackAtTarget starts with cube2 blocking the target."""
    from league_ms.envs.start_pool import CollectConfig, collect_start_states

    pool = collect_start_states(task_env, "Place", 16, seed=0, config=CollectConfig(progress=False))
    assert "Place(cube2, table)" in pool.labels(), pool.labels()
    return pool


def test_full_verify_fails_a_place_that_drops_its_cube_on_the_target(task_env, place_pool):
    """Place(cube2, table) right after Pick(cube2, target): shifting the cube 3 cm and letting go
    puts it on the table (the effects hold) but inside the target region, which loses
    Clear(target), a frame atom that Place must keep (what a learned Place did in evaluation)."""
    row = row_of(place_pool, "Place(cube2, table)")
    cfg = SkillEnvConfig("Place", horizon=30, autoreset=False)
    shift = [torch.tensor([[0.15, 0.0, 0.0, 0.0, -1.0]])] * 2
    drop = [torch.tensor([[0.0, 0.0, 0.0, 0.0, 1.0]])] * 20
    results = {}
    for verify in ("effects", "full"):
        se = SkillEnv(task_env, place_pool, dataclasses.replace(cfg, verify=verify))
        se.reset_to([row])
        assert "Clear(target)" in {str(a) for a in task_env.symbolic_state(0)}
        for a in shift + drop:
            r = se.step(a)
            if bool(r.terminated[0]):
                break
        atoms = {str(a) for a in task_env.symbolic_state(0)}
        assert {"On(cube2, table)", "HandEmpty()"} <= atoms and "Clear(target)" not in atoms
        results[verify] = r
    e, f = results["effects"], results["full"]
    assert bool(e.info["success"][0]) and float(e.reward[0]) == 0.0  # effects alone: success
    assert not bool(f.info["frame_kept"][0]) and not bool(f.info["success"][0])
    assert not bool(f.terminated[0]) and float(f.info["r_psi"][0]) == 1.0
    assert float(f.reward[0]) == -1.0  # R_psi counts as 0 while the frame is broken


def test_full_verify_passes_the_scripted_place(task_env, place_pool):
    from league_ms.envs.scripted import PlaceOnSupport

    se = SkillEnv(
        task_env, place_pool, SkillEnvConfig("Place", horizon=80, autoreset=False, verify="full")
    )
    skill = PlaceOnSupport(task_env)
    for label in ("Place(cube2, table)", "Place(cube1, target)"):
        se.reset_to([row_of(place_pool, label)])
        skill.reset()
        for _ in range(80):
            r = se.step(skill.act(task_env.op_tables.args[se.op_ids]))
            assert bool(r.info["frame_kept"][0]), f"{label} lost a frame atom"
            if bool(r.terminated[0]):
                break
        assert bool(r.info["success"][0]) and float(r.reward[0]) == 0.0, label


def test_verify_must_be_known():
    with pytest.raises(SkillEnvError, match="verify='partial'"):
        SkillEnvConfig(verify="partial")


def test_balanced_sampling_draws_every_ground_operator_alike(task_env, place_pool):
    """Balanced draws give every ground operator of a lopsided pool the same share of resets;
    uniform draws follow the row counts (the scripted collection rarely records Place(cube2,
    table), so this pool is lopsided)."""
    labels = place_pool.labels()
    counts = {label: labels.count(label) for label in set(labels)}
    assert max(counts.values()) >= 2 * min(counts.values()), counts  # a lopsided pool
    shares = {}
    for sampling in ("uniform", "balanced"):
        se = SkillEnv(task_env, place_pool, SkillEnvConfig("Place", sampling=sampling))
        se.generator.manual_seed(0)
        drawn = []
        for _ in range(300):
            se._reset_envs(torch.ones(1, dtype=torch.bool))
            drawn.append(labels[int(se.entry[0])])
        shares[sampling] = {label: drawn.count(label) / len(drawn) for label in counts}
    for label, n in counts.items():
        assert shares["uniform"][label] == pytest.approx(n / len(labels), abs=0.08), shares
        assert shares["balanced"][label] == pytest.approx(1 / len(counts), abs=0.08), shares


def test_sampling_must_be_known():
    with pytest.raises(SkillEnvError, match="sampling='weighted'"):
        SkillEnvConfig(sampling="weighted")
