"""A procedural cabinet (prismatic drawer, revolute lid) and a cube on the table, for motion tests.

It gives the motion primitive an articulation whose links move with their joints, next to a free
actor, without asset downloads.
Registered as `MotionDrawerCube-v0` so it cannot clash with task envs of the same shape.
"""

from __future__ import annotations

import numpy as np
import sapien
import torch
from mani_skill.agents.robots import Panda
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.utils.registration import register_env
from mani_skill.utils.scene_builder.table import TableSceneBuilder
from mani_skill.utils.structs import Pose
from mani_skill.utils.structs.types import SimConfig

ENV_ID = "MotionDrawerCube-v0"
CABINET_POS = (0.15, 0.2, 0.1)
"""Cabinet root position (env frame); its open front faces the robot (-x)."""
HALF = (0.12, 0.12, 0.08, 0.01)
"""Carcass half depth D, half width W, half height H, wall thickness t (m)."""


def _add_box(builder, half_size, pose=None, render=True):
    pose = pose or sapien.Pose()
    builder.add_box_collision(pose=pose, half_size=half_size)
    if render:  # RenderMaterial needs a render device
        mat = sapien.render.RenderMaterial(base_color=[0.6, 0.6, 0.6, 1])
        builder.add_box_visual(pose=pose, half_size=half_size, material=mat)


def build_cabinet(scene, name: str, render: bool):
    ab = scene.create_articulation_builder()
    ab.initial_pose = sapien.Pose(p=list(CABINET_POS))
    d, w, h, t = HALF
    body = ab.create_link_builder()
    body.set_name("carcass")
    _add_box(body, [d, w, t], sapien.Pose([0, 0, -h]), render)
    _add_box(body, [d, t, h], sapien.Pose([0, w, 0]), render)
    _add_box(body, [d, t, h], sapien.Pose([0, -w, 0]), render)
    _add_box(body, [t, w, h], sapien.Pose([d, 0, 0]), render)
    drawer = ab.create_link_builder(body)
    drawer.set_name("drawer")
    _add_box(drawer, [d * 0.9, w * 0.85, 0.005], sapien.Pose([0, 0, -0.02]), render)
    _add_box(drawer, [0.005, w * 0.85, 0.02], sapien.Pose([-d * 0.9, 0, 0]), render)
    _add_box(drawer, [0.01, 0.03, 0.005], sapien.Pose([-d * 0.9 - 0.015, 0, 0]), render)
    drawer.set_joint_name("drawer_joint")
    drawer.set_joint_properties(
        "prismatic",
        limits=[[-0.15, 0.0]],
        pose_in_parent=sapien.Pose([0, 0, -h + 0.04]),
        pose_in_child=sapien.Pose(),
        friction=0.1,
        damping=5.0,
    )
    lid = ab.create_link_builder(body)
    lid.set_name("lid")
    _add_box(lid, [d, w, t], sapien.Pose([-d, 0, 0]), render)
    lid.set_joint_name("lid_joint")
    q = [0.7071068, 0, 0, 0.7071068]  # joint x axis along world y
    lid.set_joint_properties(
        "revolute",
        limits=[[0.0, np.pi / 2]],
        pose_in_parent=sapien.Pose([d, 0, h + t], q),
        pose_in_child=sapien.Pose([0, 0, 0], q),
        friction=0.05,
        damping=1.0,
    )
    return ab.build(name=name, fix_root_link=True)


@register_env(ENV_ID, max_episode_steps=100)
class MotionDrawerCubeEnv(BaseEnv):
    """Panda, table, a 4 cm cube and a cabinet with a drawer and a lid."""

    SUPPORTED_ROBOTS = ["panda"]  # noqa: RUF012 (ManiSkill class attribute)
    agent: Panda

    def __init__(self, *args, robot_uids="panda", **kwargs):
        super().__init__(*args, robot_uids=robot_uids, **kwargs)

    @property
    def _default_sim_config(self):
        return SimConfig(sim_freq=100, control_freq=20)

    @property
    def _default_sensor_configs(self):
        return []

    def _load_agent(self, options: dict):
        super()._load_agent(options, sapien.Pose(p=[-0.615, 0, 0]))

    def _load_scene(self, options: dict):
        render = self.scene.can_render()
        self.table_scene = TableSceneBuilder(self, robot_init_qpos_noise=0.02)
        self.table_scene.build()
        b = self.scene.create_actor_builder()
        _add_box(b, [0.02] * 3, render=render)
        b.initial_pose = sapien.Pose(p=[0, -0.2, 0.02])
        self.cube = b.build(name="cube")
        self.cabinet = build_cabinet(self.scene, "cabinet", render)
        self.drawer_joint = self.cabinet.joints_map["drawer_joint"]

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        with torch.device(self.device):
            b = len(env_idx)
            self.table_scene.initialize(env_idx)
            xyz = torch.zeros((b, 3))
            xyz[:, :2] = torch.rand((b, 2)) * 0.1 - 0.05 + torch.tensor([0.0, -0.2])
            xyz[:, 2] = 0.02
            self.cube.set_pose(Pose.create_from_pq(p=xyz, q=[1, 0, 0, 0]))
            self.cabinet.set_pose(Pose.create_from_pq(p=torch.tensor(CABINET_POS).repeat(b, 1)))
            self.cabinet.set_qpos(torch.zeros((b, self.cabinet.max_dof)))
            self.cabinet.set_qvel(torch.zeros((b, self.cabinet.max_dof)))

    def evaluate(self):
        return {"drawer_qpos": self.drawer_joint.qpos}

    def _get_obs_extra(self, info: dict):
        return {"tcp_pose": self.agent.tcp.pose.raw_pose}

    def compute_dense_reward(self, obs, action, info):
        return torch.zeros(self.num_envs, device=self.device)

    def compute_normalized_dense_reward(self, obs, action, info):
        return self.compute_dense_reward(obs, action, info)
