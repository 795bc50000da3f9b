"""Render tag-textured boxes with SAPIEN from configured cameras (tests and benchmarks).

A render-only SAPIEN scene: a table, boxes with tag quads on their faces, loose tags (boards)
and pinhole cameras placed in OpenCV's optical convention. `camera_model` returns the matching
`CameraModel` in OpenCV's pixel convention (SAPIEN's K has cx = W/2, i.e. pixel centres at +0.5;
we subtract 0.5), so rendered images go through exactly the pipeline real images take.

CPU (lavapipe) rendering costs a one-off shader start-up of several seconds per process; build
one `TagScene` and reuse it (move bodies with `set_pose`, park unused ones with `hide`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from league_ms.perception.camera import CameraModel
from league_ms.perception.geometry import F64, invert, make_transform
from league_ms.perception.objects import TagMount
from league_ms.perception.tags import BLACK_CELLS, TAG36H11_CELLS, TagSource, tag_bitmap

# SAPIEN camera entities look along +x with y left and z up; OpenCV optical frames look along +z
# with x right and y down. Columns: SAPIEN's axes written in the optical frame.
_OPTICAL_FROM_SAPIEN = make_transform(
    np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]]), np.zeros(3)
)

HIDDEN = make_transform(np.eye(3), [100.0, 100.0, -100.0])
"""Where `hide` parks a body (far outside every camera's view)."""


@dataclass(frozen=True)
class SceneStyle:
    """Lighting and table appearance of a `TagScene`."""

    ambient: float = 0.55
    """Ambient light intensity (grey)."""
    light_direction: tuple[float, float, float] = (0.3, 0.2, -1.0)
    """Direction of the one directional light."""
    light_intensity: float = 0.6
    """Directional light intensity (grey)."""
    table_half_size: tuple[float, float, float] = (0.8, 0.8, 0.01)
    """Half extents of the table top (its top face is z = 0); all zeros for no table."""
    table_color: tuple[float, float, float] = (0.55, 0.5, 0.45)
    texture_cell_px: int = 16
    """Texture pixels per tag cell."""


class TagScene:
    """A SAPIEN scene of tagged boxes and cameras; poses are 4x4 world transforms."""

    def __init__(self, style: SceneStyle | None = None, tag_source: TagSource = TagSource.OFFICIAL):
        import sapien

        self._sapien = sapien
        self.style = style or SceneStyle()
        self.tag_source = tag_source
        self.scene = sapien.Scene()
        s = self.style
        self._light = None
        self.set_lighting(s.ambient, s.light_direction, s.light_intensity)
        self._bodies: dict[str, object] = {}
        self._cameras: dict[str, tuple[object, object]] = {}
        self._textures: dict[int, object] = {}
        if any(h > 0 for h in s.table_half_size):
            self.add_box(
                "table",
                s.table_half_size,
                s.table_color,
                (),
                make_transform(np.eye(3), [0.0, 0.0, -s.table_half_size[2]]),
            )

    def set_lighting(
        self,
        ambient: float,
        direction: Sequence[float],
        intensity: float,
        shadow: bool = False,
    ) -> None:
        """Replace the ambient and the one directional light (benchmarks vary them per scene)."""
        self.scene.set_ambient_light([float(ambient)] * 3)
        if self._light is not None:
            self.scene.remove_light(self._light)
        self._light = self.scene.add_directional_light(
            [float(v) for v in direction], [float(intensity)] * 3, shadow=shadow
        )

    # ------------------------------------------------------------------ bodies
    def _texture(self, tag_id: int):
        if tag_id not in self._textures:
            img = tag_bitmap(tag_id, self.tag_source, self.style.texture_cell_px)
            rgba = np.dstack([img, img, img, np.full_like(img, 255)])
            # nearest, not linear: the renderer's output is not linear in the texture value, so
            # a bilinearly interpolated black/white edge lands its 50 % level about a third of a
            # texel inside the black square; tags then look smaller and poses come out 0.3 %
            # of the distance too far (measured: 2.0 -> 0.5 mm at 0.7 m). Cell edges are texel
            # edges, so nearest sampling keeps them exact; `supersample` does the anti-aliasing.
            self._textures[tag_id] = self._sapien.render.RenderTexture2D(
                rgba, "R8G8B8A8Unorm", filter_mode="nearest"
            )
        return self._textures[tag_id]

    def _tag_shape(self, mount: TagMount):
        """A textured quad (black square + white ring) at the mount pose, facing +z of the tag."""
        render = self._sapien.render
        h = mount.size * TAG36H11_CELLS / BLACK_CELLS / 2.0
        local = np.array([[-h, -h, 0.0], [h, -h, 0.0], [h, h, 0.0], [-h, h, 0.0]])
        T = mount.T_obj_tag
        verts = (local @ T[:3, :3].T + T[:3, 3]).astype(np.float32)
        normals = np.tile(T[:3, 2], (4, 1)).astype(np.float32)
        # image row 0 is the top of the tag (tag +y), column 0 its left (tag -x)
        uvs = np.array([[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]], dtype=np.float32)
        tris = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.uint32)
        material = render.RenderMaterial(base_color=[1.0, 1.0, 1.0, 1.0], roughness=0.9)
        material.base_color_texture = self._texture(mount.tag_id)
        return render.RenderShapeTriangleMesh(verts, tris, normals, uvs, material)

    def add_box(
        self,
        name: str,
        half_size: Sequence[float],
        color: Sequence[float] = (0.7, 0.7, 0.7),
        tags: Sequence[TagMount] = (),
        T_world: ArrayLike | None = None,
    ) -> None:
        """A box (any half size; all zeros for tags only) carrying `tags` at their mount poses."""
        if name in self._bodies:
            raise ValueError(f"TagScene: a body named {name!r} exists already")
        render = self._sapien.render
        body = render.RenderBodyComponent()
        if any(h > 0 for h in half_size):
            mat = render.RenderMaterial(base_color=[*color, 1.0], roughness=0.8)
            body.attach(render.RenderShapeBox(np.asarray(half_size, dtype=np.float32), mat))
        for mount in tags:
            body.attach(self._tag_shape(mount))
        entity = self._sapien.Entity()
        entity.set_name(name)
        entity.add_component(body)
        self.scene.add_entity(entity)
        self._bodies[name] = entity
        self.set_pose(name, HIDDEN if T_world is None else T_world)

    def add_tags(
        self, name: str, tags: Sequence[TagMount], T_world: ArrayLike | None = None
    ) -> None:
        """Loose tags (a printed board, a calibration tag) as one rigid body."""
        self.add_box(name, (0.0, 0.0, 0.0), (1.0, 1.0, 1.0), tags, T_world)

    def set_pose(self, name: str, T_world: ArrayLike) -> None:
        self._body(name).set_pose(self._sapien.Pose(np.asarray(T_world, dtype=np.float64)))

    def hide(self, name: str) -> None:
        self.set_pose(name, HIDDEN)

    def pose(self, name: str) -> F64:
        return np.asarray(self._body(name).get_pose().to_transformation_matrix(), dtype=np.float64)

    def _body(self, name: str):
        try:
            return self._bodies[name]
        except KeyError:
            raise KeyError(f"TagScene: no body {name!r}; bodies: {sorted(self._bodies)}") from None

    # ------------------------------------------------------------------ cameras
    def add_camera(
        self,
        name: str,
        width: int,
        height: int,
        fovy_deg: float,
        T_world_cam: ArrayLike | None = None,
        supersample: int = 2,
    ) -> None:
        """A pinhole camera; `T_world_cam` is the pose of its OpenCV optical frame.

        `supersample` renders s times larger and area-averages down: rasterised texture edges
        then blur over a pixel the way a real lens and sensor blur them, which halves the corner
        error of small tags (measured: 0.18 -> 0.10 px at 640x480).
        """
        if name in self._cameras:
            raise ValueError(f"TagScene: a camera named {name!r} exists already")
        if supersample < 1:
            raise ValueError(f"TagScene.add_camera: supersample must be >= 1, got {supersample}")
        entity = self._sapien.Entity()
        s = int(supersample)
        cam = self._sapien.render.RenderCameraComponent(int(width) * s, int(height) * s)
        cam.set_fovy(float(np.radians(fovy_deg)), compute_x=True)
        cam.near, cam.far = 0.01, 10.0
        entity.add_component(cam)
        entity.set_name(name)
        self.scene.add_entity(entity)
        self._cameras[name] = (entity, cam, (int(width), int(height)), s)
        self.set_camera_pose(name, np.eye(4) if T_world_cam is None else T_world_cam)

    def set_camera_pose(self, name: str, T_world_cam: ArrayLike) -> None:
        entity = self._camera(name)[0]
        T = np.asarray(T_world_cam, dtype=np.float64) @ _OPTICAL_FROM_SAPIEN
        entity.set_pose(self._sapien.Pose(T))

    def camera_pose(self, name: str) -> F64:
        """Pose of the camera's OpenCV optical frame in the world."""
        entity = self._camera(name)[0]
        T = np.asarray(entity.get_pose().to_transformation_matrix(), dtype=np.float64)
        return T @ invert(_OPTICAL_FROM_SAPIEN)

    def camera_model(self, name: str, T_world_base: ArrayLike | None = None) -> CameraModel:
        """The exact `CameraModel` of a rendered camera (OpenCV pixel convention)."""
        _, cam, (width, height), s = self._camera(name)
        K = np.asarray(cam.get_intrinsic_matrix(), dtype=np.float64).copy()
        K[:2] /= s  # +0.5 convention: pixel edges of the large and small image coincide
        K[0, 2] -= 0.5
        K[1, 2] -= 0.5
        K[1, 0] = K[2, 0] = K[2, 1] = 0.0
        K[2, 2] = 1.0
        T_wb = np.eye(4) if T_world_base is None else np.asarray(T_world_base, dtype=np.float64)
        return CameraModel(
            width, height, K, np.zeros(0), invert(T_wb) @ self.camera_pose(name), name
        )

    def render(self, name: str) -> NDArray[np.uint8]:
        """An RGB uint8 HxWx3 image from camera `name`."""
        _, cam, size, s = self._camera(name)
        self.scene.update_render()
        cam.take_picture()
        rgb = np.clip(cam.get_picture("Color")[..., :3], 0.0, 1.0)
        if s > 1:
            rgb = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)
        return (rgb * 255.0 + 0.5).astype(np.uint8)

    def _camera(self, name: str):
        try:
            return self._cameras[name]
        except KeyError:
            raise KeyError(
                f"TagScene: no camera {name!r}; cameras: {sorted(self._cameras)}"
            ) from None
