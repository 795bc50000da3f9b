"""The shared rendered test scene: three tagged cubes, a tagged cabinet with a drawer, a tag
board, a calibration tag, an unconfigured tag and an occluder, seen by one 640x480 camera.

Building it costs SAPIEN's shader start-up once per test session (conftest.py scopes it), so
tests move bodies around instead of building scenes.
"""

from __future__ import annotations

import numpy as np

from league_ms.perception import (
    CameraModel,
    DrawerSpec,
    ObjectSpec,
    PerceptionConfig,
    RestingSpec,
    TagBoard,
    TagMount,
)
from league_ms.perception.detector import DetectorConfig
from league_ms.perception.filtering import FilterConfig
from league_ms.perception.geometry import look_at, make_transform, rot_x, rot_z
from league_ms.perception.render import TagScene

CUBE_HALF = 0.025
TAG = 0.04
EPS = 2e-4  # tag quads float just above the faces they are glued to
CAM = "cam"
WIDTH, HEIGHT, FOVY = 640, 480, 45.0
T_WORLD_CAM = look_at([0.34, -0.24, 0.36], [0.0, 0.01, 0.02])
# the robot base sits 0.5 m behind the table centre, rotated: world != base on purpose
T_WORLD_BASE = make_transform(rot_z(0.3), [-0.5, 0.05, 0.0])

CUBE_COLORS = {"cube_a": (0.8, 0.2, 0.2), "cube_b": (0.2, 0.7, 0.2), "cube_c": (0.2, 0.3, 0.8)}


def cube_tags(first_id: int) -> tuple[TagMount, ...]:
    """Tags on the top, +x and -y faces of a cube (the faces the camera sees)."""
    h = CUBE_HALF + EPS
    top = make_transform(np.eye(3), [0, 0, h])
    px = make_transform(rot_z(np.pi / 2) @ rot_x(np.pi / 2), [h, 0, 0])
    my = make_transform(rot_x(np.pi / 2), [0, -h, 0])
    return (
        TagMount(first_id, TAG, top),
        TagMount(first_id + 1, TAG, px),
        TagMount(first_id + 2, TAG, my),
    )


CUBES = {name: cube_tags(3 * i) for i, name in enumerate(CUBE_COLORS)}  # ids 0..8

CABINET_HALF = (0.08, 0.12, 0.08)
CABINET_TAG = TagMount(20, 0.05, make_transform(np.eye(3), [0, 0, CABINET_HALF[2] + EPS]))
DRAWER_FRONT_HALF = (0.01, 0.08, 0.035)
DRAWER_TAG_ID = 21
# drawer front sits against the cabinet's +x face at joint 0; its tag on the front's +x face
DRAWER_AXIS = np.array([1.0, 0.0, 0.0])
T_CAB_FRONT0 = make_transform(np.eye(3), [CABINET_HALF[0] + DRAWER_FRONT_HALF[0], 0.0, -0.02])
T_FRONT_TAG = make_transform(
    rot_z(np.pi / 2) @ rot_x(np.pi / 2), [DRAWER_FRONT_HALF[0] + EPS, 0, 0]
)
DRAWER_LIMITS = (0.0, 0.2)

BOARD = TagBoard.grid(3, 3, tag_size=0.04, spacing=0.06, first_id=30)
CALIB_TAG = TagMount(40, 0.08, np.eye(4))
UNKNOWN_TAG = TagMount(99, TAG, np.eye(4))


def build_scene() -> TagScene:
    scene = TagScene()
    for name, tags in CUBES.items():
        scene.add_box(name, [CUBE_HALF] * 3, CUBE_COLORS[name], tags)
    scene.add_box("cabinet", CABINET_HALF, (0.6, 0.55, 0.4), [CABINET_TAG])
    scene.add_box(
        "drawer_front",
        DRAWER_FRONT_HALF,
        (0.5, 0.45, 0.3),
        [TagMount(DRAWER_TAG_ID, TAG, T_FRONT_TAG)],
    )
    scene.add_tags("board", BOARD.tags)
    scene.add_tags("calib_tag", [CALIB_TAG])
    scene.add_tags("unknown_tag", [UNKNOWN_TAG])
    scene.add_box("occluder", (0.04, 0.04, 0.005), (0.3, 0.3, 0.3))
    scene.add_camera(CAM, WIDTH, HEIGHT, FOVY, T_WORLD_CAM)
    return scene


def hide_all(scene: TagScene) -> None:
    for name in [
        *CUBES,
        "cabinet",
        "drawer_front",
        "board",
        "calib_tag",
        "unknown_tag",
        "occluder",
    ]:
        scene.hide(name)


def cube_pose(x: float, y: float, yaw: float, level: int = 0) -> np.ndarray:
    """World pose of a cube resting on the table (level 1: on top of another cube)."""
    return make_transform(rot_z(yaw), [x, y, CUBE_HALF * (2 * level + 1)])


def place_cabinet(scene: TagScene, T_world_cab: np.ndarray, q: float) -> None:
    scene.set_pose("cabinet", T_world_cab)
    T = T_world_cab @ T_CAB_FRONT0
    T[:3, 3] += T_world_cab[:3, :3] @ (q * DRAWER_AXIS)
    scene.set_pose("drawer_front", T)


def perception_config(
    scene: TagScene, window: int = 3, min_observations: int = 2, decimate: float = 1.0
) -> PerceptionConfig:
    """The config a user would write for this scene (camera from the renderer, base != world;
    the table top is z = 0 of both, so the cubes and the cabinet rest on it)."""
    camera: CameraModel = scene.camera_model(CAM, T_WORLD_BASE)
    cube_rest = RestingSpec(-CUBE_HALF, CUBE_HALF, (CUBE_HALF, CUBE_HALF))
    objects = [ObjectSpec(name, tags, cube_rest) for name, tags in CUBES.items()]
    h = CABINET_HALF
    objects.append(ObjectSpec("cabinet", (CABINET_TAG,), RestingSpec(-h[2], h[2], h[:2])))
    drawer = DrawerSpec(
        "drawer",
        TagMount(DRAWER_TAG_ID, TAG, T_CAB_FRONT0 @ T_FRONT_TAG),
        DRAWER_AXIS,
        DRAWER_LIMITS,
        parent="cabinet",
    )
    return PerceptionConfig(
        camera=camera,
        objects=tuple(objects),
        drawers=(drawer,),
        detector=DetectorConfig(quad_decimate=decimate),
        filter=FilterConfig(window=window, min_observations=min_observations),
    )
