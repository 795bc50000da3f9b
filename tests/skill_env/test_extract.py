"""EXTRACT(x, op): robot state + the features of op's parameter objects, nothing else."""

from __future__ import annotations

import torch

from league_ms.envs.extract import ROBOT_SEGMENTS, SkillObservation
from league_ms.envs.skill_env import SkillEnv, SkillEnvConfig
from league_ms.learning.layout import ObservationLayout
from tests.skill_env.conftest import row_of


def _moved(env, actor: str, dx: float) -> None:
    """Shift one cube along x in the simulator state (no physics step)."""
    state = env.get_state_dict()
    state["actors"][actor][:, 0] += dx
    env.set_state_dict(state)


def test_extract_ignores_irrelevant_objects_and_follows_the_bound_one(task_env, pick_pool):
    se = SkillEnv(task_env, pick_pool)
    se.reset_to([row_of(pick_pool, "Pick(cube1, table)")])
    sl = se.layout.slices()
    before = se.observe()

    # a state round trip moves the TCP by float32 noise (~6e-8 m): compare at 1e-6
    _moved(task_env, "cube2", 0.05)
    assert torch.allclose(se.observe(), before, rtol=0, atol=1e-6), "cube2 changed EXTRACT"

    _moved(task_env, "cube1", 0.05)
    after = se.observe()
    changed = ((after - before).abs() > 1e-4)[0]
    touched = {name for name, s in sl.items() if bool(changed[s].any())}
    assert touched == {"?c.pose", "?c.rel_tcp"}, touched
    dx = after[0, sl["?c.pose"]][0] - before[0, sl["?c.pose"]][0]
    assert abs(float(dx) - 0.05) < 1e-5


def test_instances_share_one_layout_and_fill_it_with_their_own_objects(task_env, pick_pool):
    se = SkillEnv(task_env, pick_pool)
    sl = se.layout.slices()
    feats = {}
    obs = {}
    for label in ("Pick(cube1, table)", "Pick(cube2, target)"):
        obs[label] = se.reset_to([row_of(pick_pool, label)])
        feats[label] = {k: v.clone() for k, v in task_env.object_features().items()}
    a, b = obs.values()
    assert a.shape == b.shape == (1, se.obs_dim)
    assert se.layout.names == (
        *(n for n, _ in ROBOT_SEGMENTS),
        "?c.pose",
        "?c.half_size",
        "?c.rel_tcp",
        "?s.pose",
        "?s.half_size",
        "?s.rel_tcp",
    )
    f1, f2 = feats["Pick(cube1, table)"], feats["Pick(cube2, target)"]
    assert torch.equal(a[:, sl["?c.pose"]], f1["cube1"][:, :7])
    assert torch.equal(b[:, sl["?c.pose"]], f2["cube2"][:, :7])
    assert torch.equal(a[:, sl["?s.pose"]], f1["table"][:, :7])
    assert torch.equal(b[:, sl["?s.pose"]], f2["target"][:, :7])
    # the table has no half_size block: zero padding; the target's is its half size
    assert float(a[0, sl["?s.half_size"]][0]) == 0.0
    assert abs(float(b[0, sl["?s.half_size"]][0]) - task_env.config.target_half_size) < 1e-7
    # robot state: TCP position and finger joints in the robot base frame
    s = task_env.step_state()
    assert torch.allclose(b[:, sl["robot.tcp_pos"]], s.tcp[:, :3])
    assert torch.allclose(b[:, sl["robot.gripper_opening"]], s.gripper_opening[:, None])
    assert torch.allclose(b[:, sl["?c.rel_tcp"]], f2["cube2"][:, :3] - s.tcp[:, :3], atol=1e-7)


def test_layout_is_what_the_library_compares(task_env, pick_pool, approached_pool):
    a = SkillEnv(task_env, pick_pool).layout
    b = SkillEnv(task_env, approached_pool).layout
    assert isinstance(a, ObservationLayout)
    assert a.mismatch(b) is None
    assert ObservationLayout.from_json(a.to_json()) == a
    full = SkillEnv(task_env, pick_pool, SkillEnvConfig(full_state=True)).layout
    assert a.mismatch(full) is not None


def test_full_state_holds_every_object_and_the_binding(task_env, pick_pool):
    se = SkillEnv(task_env, pick_pool, SkillEnvConfig(full_state=True))
    small = SkillObservation(task_env, "Pick")
    obs = se.reset_to([row_of(pick_pool, "Pick(cube2, target)")])
    assert se.obs_dim > small.dim
    sl = se.layout.slices()
    feats = task_env.object_features()
    for o in task_env.objects:
        assert torch.equal(obs[:, sl[f"{o.name}.pose"]], feats[o.name][:, :7]), o.name
    names = [o.name for o in task_env.objects]
    c_hot, s_hot = obs[0, sl["?c.onehot"]], obs[0, sl["?s.onehot"]]
    assert c_hot.sum() == 1 and names[int(c_hot.argmax())] == "cube2"
    assert s_hot.sum() == 1 and names[int(s_hot.argmax())] == "target"
