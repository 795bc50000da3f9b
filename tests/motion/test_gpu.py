"""Batched GPU simulation: one plan per env from worker processes, executed in one batch."""

from __future__ import annotations

import gymnasium as gym
import mani_skill.envs  # noqa: F401 (registers StackCube-v1)
import numpy as np
import pytest

from league_ms.motion.collision import CollisionChecker
from league_ms.motion.primitive import ApproachPrimitive
from league_ms.motion.result import MotionStatus
from league_ms.motion.robot_model import load_panda_model
from league_ms.motion.scene_model import snapshot_scene


@pytest.mark.gpu
def test_gpu_batch_of_approaches_with_a_worker_pool():
    env = gym.make(
        "StackCube-v1",
        num_envs=4,
        sim_backend="physx_cuda",
        obs_mode="state",
        render_backend="none",
        robot_uids="panda",
        control_mode="pd_ee_target_delta_pose",
    )
    prim = ApproachPrimitive(workers=2)
    try:
        env.reset(seed=0)
        base = env.unwrapped
        snaps = [snapshot_scene(env, i) for i in range(4)]
        before = base.cubeB.pose.raw_pose.cpu().numpy().copy()
        plans, reports = prim(env, "cubeA")
        assert [p.status for p in plans] == [MotionStatus.SUCCESS] * 4, [p.message for p in plans]
        assert all(r.reached for r in reports), reports
        robot = load_panda_model(snaps[0].urdf_path)
        for snap, rep in zip(snaps, reports, strict=True):
            assert CollisionChecker(robot, snap).first_invalid_state(rep.qpos_trace) is None
        after = base.cubeB.pose.raw_pose.cpu().numpy()
        assert np.linalg.norm(after[:, :3] - before[:, :3], axis=1).max() < 1e-3
        assert base.agent.control_mode == "pd_ee_target_delta_pose"
    finally:
        prim.close()
        env.close()
