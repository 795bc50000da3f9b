"""Scene snapshots: PhysX shapes become the same solids in coal; poses come from the live env."""

from __future__ import annotations

import pickle

import coal
import gymnasium as gym
import mani_skill.envs  # noqa: F401 (registers StackCube-v1)
import numpy as np
import pytest
import sapien
import torch

from league_ms.motion.collision import _coal_geometry
from league_ms.motion.scene_model import (
    ShapeKind,
    _shape_record,
    pose_to_matrix,
    snapshot_scene,
)
from tests.motion import drawer_scene

MAT = sapien.physx.PhysxMaterial(0.5, 0.5, 0.0)


def _inside(geom: coal.CollisionGeometry, pose: np.ndarray, point: np.ndarray) -> bool:
    """Whether a 0.1 mm sphere at `point` (base frame) touches `geom` placed at `pose`."""
    probe = coal.Sphere(1e-4)
    req, res = coal.CollisionRequest(), coal.CollisionResult()
    tf = coal.Transform3s(pose[:3, :3], pose[:3, 3])
    at = coal.Transform3s(np.eye(3), np.asarray(point, dtype=float))
    return coal.collide(geom, tf, probe, at, req, res) > 0


def _body_pose() -> np.ndarray:
    """A rotated, translated body so that frame conventions matter."""
    m = pose_to_matrix([0.3, -0.1, 0.2, np.cos(0.4), 0.0, np.sin(0.4) / np.sqrt(2), 0.0])
    m = m @ pose_to_matrix([0.0, 0, 0, np.cos(0.3), np.sin(0.3), 0, 0])
    return m


@pytest.mark.parametrize(
    ("shape", "inside", "outside"),
    [
        (
            sapien.physx.PhysxCollisionShapeBox(np.array([0.1, 0.02, 0.05], np.float32), MAT),
            [[0.095, 0.015, -0.045], [0, 0, 0]],
            [[0.105, 0, 0], [0, 0.025, 0], [0, 0, 0.055]],
        ),
        (
            sapien.physx.PhysxCollisionShapeCapsule(0.02, 0.1, MAT),  # axis = local x
            [[0.115, 0, 0], [-0.1, 0.019, 0], [0.0, 0, 0.019]],
            [[0.125, 0, 0], [0.0, 0.021, 0], [0, 0, 0.021]],
        ),
        (
            sapien.physx.PhysxCollisionShapeCylinder(0.03, 0.05, MAT),  # axis = local x
            [[0.049, 0, 0], [0.0, 0.029, 0]],
            [[0.051, 0, 0], [0.0, 0, 0.031], [0.049, 0.022, 0.022]],
        ),
        (
            sapien.physx.PhysxCollisionShapePlane(MAT),  # solid on the local -x side
            [[-0.01, 5.0, -3.0]],
            [[0.01, -2.0, 4.0]],
        ),
        (
            sapien.physx.PhysxCollisionShapeConvexMesh(
                np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]], np.float32),
                np.array([1.0, 2.0, 1.0], np.float32),
                MAT,
            ),
            [[0.02, 0.05, 0.02]],
            [[0.02, 0.17, 0.02], [-0.01, 0.01, 0.01]],
        ),
    ],
    ids=["box", "capsule", "cylinder", "plane", "convex"],
)
def test_physx_shape_converts_to_the_same_solid(shape, inside, outside):
    shape.set_local_pose(sapien.Pose([0.01, 0.02, -0.03], [np.cos(0.2), 0, 0, np.sin(0.2)]))
    body = _body_pose()
    record = _shape_record("thing", shape, body)
    geom = _coal_geometry(record)
    local = body @ pose_to_matrix(shape.get_local_pose())  # PhysX shape frame in the base frame
    for p in inside:
        assert _inside(geom, record.pose, local[:3, :3] @ p + local[:3, 3]), p
    for p in outside:
        assert not _inside(geom, record.pose, local[:3, :3] @ p + local[:3, 3]), p


@pytest.fixture(scope="module")
def stack_env():
    env = gym.make("StackCube-v1", obs_mode="state", render_backend="none", robot_uids="panda")
    yield env
    env.close()


def test_stackcube_snapshot_reads_cubes_table_and_robot_state(stack_env):
    stack_env.reset(seed=3)
    base = stack_env.unwrapped
    snap = snapshot_scene(stack_env)
    assert snap.owners() == ["cubeA", "cubeB", "ground", "table-workspace"]
    kinds = {s.owner: s.kind for s in snap.shapes}
    assert kinds["ground"] is ShapeKind.HALFSPACE and kinds["cubeA"] is ShapeKind.BOX
    cube = next(s for s in snap.shapes if s.owner == "cubeA")
    np.testing.assert_allclose(cube.size, [0.02] * 3, atol=1e-6)
    world = snap.base_pose @ cube.pose
    expected = pose_to_matrix(base.cubeA.pose.raw_pose[0].numpy())
    np.testing.assert_allclose(world, expected, atol=1e-6)
    qpos = base.agent.robot.get_qpos()[0].numpy()
    np.testing.assert_allclose(snap.arm_qpos, qpos[:7], atol=1e-6)
    np.testing.assert_allclose(snap.finger_qpos, qpos[7:], atol=1e-6)
    # snapshots cross process boundaries for the worker pool
    again = pickle.loads(pickle.dumps(snap))
    np.testing.assert_array_equal(again.shapes[0].pose, snap.shapes[0].pose)
    assert snapshot_scene(stack_env, ignore=["cubeB"]).owners() == [
        "cubeA",
        "ground",
        "table-workspace",
    ]


def test_drawer_links_are_read_at_their_current_joint_positions():
    env = gym.make(drawer_scene.ENV_ID, obs_mode="state", render_backend="none")
    try:
        env.reset(seed=0)
        closed = snapshot_scene(env)
        env.unwrapped.cabinet.set_qpos(torch.tensor([[-0.12, 0.6]]))
        opened = snapshot_scene(env)
    finally:
        env.close()

    def poses(snap, owner):
        return np.stack([s.pose for s in snap.shapes if s.owner == owner])

    assert {"cabinet/carcass", "cabinet/drawer", "cabinet/lid", "cube"} <= set(closed.owners())
    np.testing.assert_allclose(poses(opened, "cabinet/carcass"), poses(closed, "cabinet/carcass"))
    shift = poses(opened, "cabinet/drawer")[:, :3, 3] - poses(closed, "cabinet/drawer")[:, :3, 3]
    np.testing.assert_allclose(shift, np.tile([-0.12, 0.0, 0.0], (len(shift), 1)), atol=1e-5)
    lid_c, lid_o = poses(closed, "cabinet/lid")[0], poses(opened, "cabinet/lid")[0]
    cos = (np.trace(lid_c[:3, :3].T @ lid_o[:3, :3]) - 1) / 2
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))) == pytest.approx(np.degrees(0.6), abs=0.1)
