"""`--source sim`: camera images of a simulator env with AprilTags on its objects.

The "real" scene of a dry run is a ManiSkill env (a `SimRobot`). Its physics has no tag
textures, so a render-only `league_ms.perception.render.TagScene` mirrors it: every box
collision shape of its actors and articulation links (the robot excepted) becomes a box, every
configured tag is placed at its mount on the entity it is bound to (drawer tags at the drawer's
current joint position), and the scene is rendered from the perception config's camera. The
images then go through exactly the pipeline a real camera's images take.

Rendering is the expensive part on a CPU, and a static scene renders to the same image, so a
frame is re-rendered only when a mirrored pose changed since the last one.

Not mirrored: the robot arm (it cannot occlude tags here, unlike on the real table) and
non-box collision shapes.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from league_ms.perception.camera import CameraModel
from league_ms.perception.config import PerceptionConfig
from league_ms.perception.errors import SourceError
from league_ms.perception.geometry import F64, make_transform
from league_ms.perception.objects import DrawerSpec
from league_ms.perception.render import SceneStyle, TagScene
from league_ms.perception.sources import Frame
from league_ms.real.bindings import BindingKind, SyncBindings
from league_ms.real.sync import matrix_of, world_from_base

CAMERA = "camera"

_PALETTE = (
    (0.8, 0.25, 0.2),
    (0.2, 0.35, 0.85),
    (0.9, 0.75, 0.15),
    (0.25, 0.65, 0.3),
    (0.6, 0.4, 0.7),
    (0.75, 0.6, 0.45),
)


@dataclass(frozen=True)
class _Box:
    """One mirrored collision box: TagScene body `body` follows `source` at `local`."""

    body: str
    source: tuple[str, str]
    """("actor", name) or ("link", "articulation/link")."""
    local: F64


def _box_shapes(component: Any) -> list[tuple[F64, F64]]:
    """(half size, local 4x4) of every box collision shape of a physx component."""
    out = []
    for shape in component.get_collision_shapes():
        half = getattr(shape, "half_size", None)
        if half is not None:
            out.append(
                (np.asarray(half, dtype=np.float64), shape.local_pose.to_transformation_matrix())
            )
    return out


def _physx_component(entity: Any) -> Any:
    """The physx body of an actor's entity (links are physx components themselves)."""
    if hasattr(entity, "get_collision_shapes"):
        return entity
    for c in entity.components:
        if hasattr(c, "get_collision_shapes"):
            return c
    return None


class SimTagSource:
    """A `FrameSource` rendering env `env_idx` of a ManiSkill env with the configured tags."""

    def __init__(
        self,
        env: Any,
        perception: PerceptionConfig,
        bindings: SyncBindings,
        supersample: int = 2,
        env_idx: int = 0,
        style: SceneStyle | None = None,
    ) -> None:
        self.env = env.unwrapped
        self.perception = perception
        self.bindings = bindings
        self.env_idx = env_idx
        self.scene = TagScene(style, perception.detector.tag_source)
        self._boxes: list[_Box] = []
        self._count = 0
        self._last_key: bytes | None = None
        self._last_image: np.ndarray | None = None
        self._build_geometry()
        self._build_tags()
        self._build_camera(supersample)

    # ---------------------------------------------------------------------------- building
    def _add_boxes(self, kind: str, name: str, entity: Any, color: tuple[float, ...]) -> None:
        comp = _physx_component(entity)
        if comp is None:
            return
        for k, (half, local) in enumerate(_box_shapes(comp)):
            body = f"{name}#{k}"
            self.scene.add_box(body, half, color)
            self._boxes.append(_Box(body, (kind, name), local))

    def _build_geometry(self) -> None:
        scene = self.env.scene
        robot = self.env.agent.robot.name
        skip = {"ground", "table-workspace"}
        for i, (name, actor) in enumerate(sorted(scene.actors.items())):
            if name in skip:
                continue
            self._add_boxes("actor", name, actor._objs[self.env_idx], _PALETTE[i % len(_PALETTE)])
        for name, art in sorted(scene.articulations.items()):
            if name == robot:
                continue
            for link in art.links:
                self._add_boxes(
                    "link", f"{name}/{link.name}", link._objs[self.env_idx], (0.7, 0.62, 0.5)
                )

    def _build_tags(self) -> None:
        objects = {o.name: o for o in self.perception.objects}
        self._tag_bodies = []
        for b in self.bindings.objects:
            body = f"tags:{b.name}"
            self.scene.add_tags(body, objects[b.name].tags)
            self._tag_bodies.append((body, b))
        drawers = {d.name: d for d in self.perception.drawers}
        self._drawer_bodies: list[tuple[str, DrawerSpec, Any]] = []
        for b in self.bindings.drawers:
            spec = drawers[b.name]
            body = f"tags:{b.name}"
            self.scene.add_tags(body, [spec.tag])  # mount pose is applied per frame
            self._drawer_bodies.append((body, spec, b))

    def _build_camera(self, supersample: int) -> None:
        cam = self.perception.camera
        K = cam.K
        w, h = cam.width, cam.height
        if abs(K[0, 0] - K[1, 1]) > 1e-6 * K[0, 0] or cam.has_distortion:
            raise SourceError(
                f"sim source: camera {cam.name!r} needs square pixels and no distortion to be "
                f"rendered (fx={K[0, 0]}, fy={K[1, 1]}, distortion={cam.dist.tolist()})"
            )
        if abs(K[0, 2] - (w - 1) / 2) > 1e-6 or abs(K[1, 2] - (h - 1) / 2) > 1e-6:
            raise SourceError(
                f"sim source: camera {cam.name!r} principal point ({K[0, 2]}, {K[1, 2]}) must be "
                f"the image centre ({(w - 1) / 2}, {(h - 1) / 2}) to be rendered"
            )
        fovy = float(np.degrees(2.0 * np.arctan((h / 2.0) / K[1, 1])))
        T_wb = world_from_base(self.env, self.env_idx)
        self.scene.add_camera(CAMERA, w, h, fovy, T_wb @ cam.T_base_cam, supersample)
        rendered = self.scene.camera_model(CAMERA, T_wb)
        if not np.allclose(rendered.K, K, atol=1e-3):
            raise SourceError(
                f"sim source: rendered intrinsics {rendered.K.tolist()} differ from the "
                f"configured {K.tolist()}"
            )

    # ---------------------------------------------------------------------------- frames
    def _world(self, kind: str, name: str) -> F64:
        scene = self.env.scene
        if kind == "actor":
            return matrix_of(scene.actors[name].pose.raw_pose[self.env_idx])
        art, _, link = name.partition("/")
        links = {lk.name: lk for lk in scene.articulations[art].links}
        return matrix_of(links[link].pose.raw_pose[self.env_idx])

    def _entity_world(self, kind: BindingKind, entity: str) -> F64:
        if kind is BindingKind.ACTOR:
            return self._world("actor", entity)
        if kind is BindingKind.ARTICULATION_ROOT:
            return matrix_of(self.env.scene.articulations[entity].pose.raw_pose[self.env_idx])
        p = self.env.get_state_dict()["task"][entity][self.env_idx].detach().cpu().numpy()
        return make_transform(np.eye(3), p)

    def _pose_all(self) -> bytes:
        poses = []
        for box in self._boxes:
            T = self._world(*box.source) @ box.local
            self.scene.set_pose(box.body, T)
            poses.append(T)
        for body, b in self._tag_bodies:
            T = self._entity_world(b.kind, b.entity)
            self.scene.set_pose(body, T)
            poses.append(T)
        objects = {b.name: b for b in self.bindings.objects}
        for body, spec, b in self._drawer_bodies:
            q = float(
                self.env.scene.articulations[b.entity].get_qpos()[self.env_idx, b.joint_index]
            )
            if spec.parent is None:
                T_parent = world_from_base(self.env, self.env_idx)
            else:
                pb = objects[spec.parent]
                T_parent = self._entity_world(pb.kind, pb.entity)
            # the tag quad is built at its mount pose; shift its body along the axis by q
            T = T_parent @ make_transform(np.eye(3), q * spec.axis)
            self.scene.set_pose(body, T)
            poses.append(T)
        return np.round(np.stack(poses), 6).tobytes()

    def render(self) -> np.ndarray:
        """The current view (re-rendered only if a mirrored pose changed)."""
        key = self._pose_all()
        if key != self._last_key or self._last_image is None:
            self._last_image = self.scene.render(CAMERA)
            self._last_key = key
        return self._last_image.copy()

    def read(self) -> Frame:
        img = self.render()
        self._count += 1
        return Frame(img, self._count - 1, time.monotonic(), f"sim:{type(self.env).__name__}")

    def camera_model(self) -> CameraModel:
        return self.perception.camera

    def close(self) -> None:
        pass
