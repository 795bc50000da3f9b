"""Collision checker for one scene snapshot: Panda (+ held object) against itself and the scene.

All geometry lives in one pinocchio `GeometryModel`: the robot's convex links, scene shapes fixed
to the universe, and a held object fixed to the hand joint. One `computeCollisions` call (C++,
stop at the first hit) answers a query in ~30 us. Per-pair security margins implement three views
of the same scene:

* `padded`: robot/held vs scene pairs inflated by `padding` (~1 cm). The planner searches in
  this view because OMPL checks edges only every ~0.13 rad and would otherwise clip thin
  obstacles between checks.
* `exact`: no inflation. Goals, starts and the final dense re-check use it.
* `relaxed`: a small *negative* margin (`contact_tolerance`), accepted only near the start, so
  that an arm that a skill left touching an object (a held cube resting on the table, fingers
  against a drawer handle) may still move away from it.

Self-collision pairs never get padding: the SRDF already removed pairs that touch by design.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from league_ms.motion.robot_model import HAND_LINKS, PandaModel
from league_ms.motion.scene_model import ObstacleShape, SceneSnapshot, ShapeKind


@dataclass(frozen=True)
class CollisionConfig:
    """Margins of the three collision views (see module docstring)."""

    padding: float = 0.01
    """Security margin (m) of robot/held vs scene pairs while planning."""
    contact_tolerance: float = 0.003
    """Penetration (m) tolerated near the start configuration only."""
    start_relax_radius: float = 0.03
    """Within this Cartesian displacement (m) of the start, `relaxed` replaces `padded`."""
    goal_relax_radius: float = 0.03
    """Within this Cartesian displacement (m) of a goal, `exact` replaces `padded`."""
    dense_resolution: float = 0.01
    """Max displacement (m) of any robot point between two states of the dense re-check."""
    broadphase: bool = True
    """Prune pairs with a dynamic AABB tree (same answers, per-pair margins included; much
    faster than checking every pair in a scene with two cabinets)."""


def _coal_geometry(shape: ObstacleShape) -> coal.CollisionGeometry:
    if shape.kind is ShapeKind.BOX:
        return coal.Box(*(2.0 * shape.size))
    if shape.kind is ShapeKind.SPHERE:
        return coal.Sphere(float(shape.size[0]))
    if shape.kind is ShapeKind.CAPSULE:
        return coal.Capsule(float(shape.size[0]), 2.0 * float(shape.size[1]))
    if shape.kind is ShapeKind.CYLINDER:
        return coal.Cylinder(float(shape.size[0]), 2.0 * float(shape.size[1]))
    if shape.kind is ShapeKind.HALFSPACE:
        return coal.Halfspace(np.array([1.0, 0.0, 0.0]), 0.0)
    assert shape.vertices is not None and shape.triangles is not None
    bvh = coal.BVHModelOBBRSS()
    bvh.beginModel(len(shape.triangles), len(shape.vertices))
    bvh.addVertices(np.ascontiguousarray(shape.vertices, dtype=float))
    bvh.addTriangles(np.ascontiguousarray(shape.triangles, dtype=np.int64))
    bvh.endModel()
    if shape.kind is ShapeKind.CONVEX:
        bvh.buildConvexHull(True, "Qt")
        return bvh.convex
    return bvh


def _se3(m: np.ndarray) -> pin.SE3:
    return pin.SE3(np.ascontiguousarray(m[:3, :3]), np.ascontiguousarray(m[:3, 3]))


class CollisionChecker:
    """Validity of Panda arm configurations in one snapshot, with timing counters."""

    def __init__(
        self, robot: PandaModel, scene: SceneSnapshot, config: CollisionConfig | None = None
    ) -> None:
        self.robot = robot
        self.scene = scene
        self.config = config or CollisionConfig()
        self.model = robot.model
        self.data = robot.model.createData()
        self.finger_q = np.asarray(scene.finger_qpos, dtype=float)
        self.calls = 0
        self.seconds = 0.0
        geom = robot.geometry.copy()
        n_robot = len(geom.geometryObjects)
        robot_ids = [i for i in range(n_robot) if geom.geometryObjects[i].parentJoint != 0]
        hand_ids = {
            i
            for i in robot_ids
            if robot.model.frames[geom.geometryObjects[i].parentFrame].name in HAND_LINKS
            or geom.geometryObjects[i].parentJoint == robot.hand_joint_id
        }
        # FK at the snapshot configuration places held shapes relative to the hand joint.
        q0 = robot.full_q(scene.arm_qpos, self.finger_q)
        pin.forwardKinematics(self.model, self.data, q0)
        hand_in_base = self.data.oMi[robot.hand_joint_id]
        scene_ids, held_ids = [], []
        for k, shape in enumerate(scene.shapes):
            name = f"{shape.owner}#{k}"
            if shape.owner == scene.held:
                placement = hand_in_base.actInv(_se3(shape.pose))
                obj = pin.GeometryObject(
                    name, robot.hand_joint_id, placement, _coal_geometry(shape)
                )
                held_ids.append(geom.addGeometryObject(obj))
            else:
                obj = pin.GeometryObject(name, 0, _se3(shape.pose), _coal_geometry(shape))
                scene_ids.append(geom.addGeometryObject(obj))
        env_pairs = [(r, s) for r in robot_ids for s in scene_ids]
        env_pairs += [(h, s) for h in held_ids for s in scene_ids]
        held_self = [(r, h) for r in robot_ids if r not in hand_ids for h in held_ids]
        for a, b in env_pairs + held_self:
            geom.addCollisionPair(pin.CollisionPair(a, b))
        self.geometry = geom
        env_set = {frozenset(p) for p in env_pairs}
        self._is_env_pair = np.array(
            [frozenset((cp.first, cp.second)) in env_set for cp in geom.collisionPairs]
        )
        self._gdata = {
            "exact": self._make_data(0.0),
            "padded": self._make_data(self.config.padding),
            "relaxed": self._make_data(-self.config.contact_tolerance),
        }
        self._broadphase = (
            {
                view: pin.BroadPhaseManager_DynamicAABBTreeCollisionManager(
                    self.model, self.geometry, gdata
                )
                for view, gdata in self._gdata.items()
            }
            if self.config.broadphase
            else None
        )
        self._levers = self._joint_levers()
        tcp_frame = self.model.frames[robot.tcp_frame_id]
        self._tcp_joint = tcp_frame.parentJoint
        self._tcp_in_joint = tcp_frame.placement.translation.copy()
        self.start_points = self.points(scene.arm_qpos)
        self.goal_points: list[np.ndarray] = []

    def _make_data(self, env_margin: float) -> pin.GeometryData:
        gdata = pin.GeometryData(self.geometry)
        for k in np.flatnonzero(self._is_env_pair):
            gdata.collisionRequests[int(k)].security_margin = env_margin
        return gdata

    def _joint_levers(self) -> np.ndarray:
        """[7] upper bound on the distance of any robot/held point from each arm joint's origin.

        A point at distance r from joint j moves at most r * |dq_j| when joint j turns by dq_j;
        summing over joints bounds its displacement along a joint-space segment, whatever the
        configuration. For every geometry attached distal to joint j the bound adds the joint
        offsets down the chain (plus the travel of prismatic finger joints) to the geometry's own
        bounding sphere.
        """
        model = self.model
        levers = np.zeros(7)
        arm_ids = [model.getJointId(f"panda_joint{i}") for i in range(1, 8)]
        for obj in self.geometry.geometryObjects:
            if obj.parentJoint == 0:
                continue
            obj.geometry.computeLocalAABB()
            reach = float(
                np.linalg.norm(obj.placement.act(obj.geometry.aabb_center))
                + obj.geometry.aabb_radius
            )
            chain = []  # joints from the geometry's parent up to the root
            j = obj.parentJoint
            while j != 0:
                chain.append(j)
                j = model.parents[j]
            dist = reach
            for j in chain:  # walking rootwards: dist = bound from joint j's origin
                if j in arm_ids:
                    a = arm_ids.index(j)
                    levers[a] = max(levers[a], dist)
                travel = float(model.upperPositionLimit[model.joints[j].idx_q])
                prismatic = "Prismatic" in model.joints[j].shortname()
                dist += float(np.linalg.norm(model.jointPlacements[j].translation))
                dist += travel if prismatic else 0.0
        return levers

    def points(self, arm_q: np.ndarray) -> np.ndarray:
        """[6, 3] positions of joints 3-7 and the TCP: where the arm is, for relax regions."""
        q = self.robot.full_q(arm_q, self.finger_q)
        pin.forwardKinematics(self.model, self.data, q)
        return self._points_from_data()

    def _points_from_data(self) -> np.ndarray:
        """Points from the joint placements of the last FK (collision calls update only oMi)."""
        pts = [self.data.oMi[j].translation for j in range(3, 8)]
        pts.append(self.data.oMi[self._tcp_joint].act(self._tcp_in_joint))
        return np.array(pts)

    def set_goals(self, goals: list[np.ndarray]) -> None:
        """Configurations around which `padded` relaxes to `exact` (the approach goals)."""
        self.goal_points = [self.points(g) for g in goals]

    def _collides(self, arm_q: np.ndarray, view: str) -> bool:
        t0 = time.perf_counter()
        q = self.robot.full_q(arm_q, self.finger_q)
        if self._broadphase is not None:
            hit = pin.computeCollisions(self.model, self.data, self._broadphase[view], q, True)
        else:
            hit = pin.computeCollisions(
                self.model, self.data, self.geometry, self._gdata[view], q, True
            )
        self.seconds += time.perf_counter() - t0
        self.calls += 1
        return bool(hit)

    def in_collision(self, arm_q: np.ndarray, view: str = "exact") -> bool:
        """Whether `arm_q` collides in the given view ('exact', 'padded' or 'relaxed')."""
        return self._collides(np.asarray(arm_q, dtype=float), view)

    def colliding_pairs(self, arm_q: np.ndarray, view: str = "exact") -> list[tuple[str, str]]:
        """Names of all colliding geometry pairs at `arm_q` (for error messages)."""
        q = self.robot.full_q(np.asarray(arm_q, dtype=float), self.finger_q)
        gdata = self._gdata[view]
        pin.computeCollisions(self.model, self.data, self.geometry, gdata, q, False)
        names = []
        for k, res in enumerate(gdata.collisionResults):
            if res.isCollision():
                cp = self.geometry.collisionPairs[k]
                names.append(
                    (
                        self.geometry.geometryObjects[cp.first].name,
                        self.geometry.geometryObjects[cp.second].name,
                    )
                )
        return names

    def _near(self, refs: list[np.ndarray], radius: float) -> bool:
        if not refs or radius <= 0:
            return False
        pts = self._points_from_data()
        return any(float(np.linalg.norm(pts - r, axis=1).max()) <= radius for r in refs)

    def is_valid(self, arm_q: np.ndarray, padded: bool = True) -> bool:
        """Planner validity: `padded` (or `exact` if not `padded`), relaxed near start and goals."""
        q = np.asarray(arm_q, dtype=float)
        if not self._collides(q, "padded" if padded else "exact"):
            return True
        cfg = self.config
        near_goal = padded and self._near(self.goal_points, cfg.goal_relax_radius)
        if near_goal and not self._collides(q, "exact"):
            return True
        if self._near([self.start_points], cfg.start_relax_radius):
            return not self._collides(q, "relaxed")
        return False

    def segment_steps(self, qa: np.ndarray, qb: np.ndarray) -> int:
        """Number of sub-steps so that no robot point moves more than `dense_resolution`."""
        bound = float(np.dot(self._levers, np.abs(np.asarray(qb) - np.asarray(qa))))
        return max(1, int(np.ceil(bound / self.config.dense_resolution)))

    def first_invalid_state(self, path: np.ndarray) -> np.ndarray | None:
        """Densely check a joint polyline in the `exact` view; the first colliding state or None.

        States are spaced so that no robot (or held-object) point moves more than
        `dense_resolution` between consecutive checks; near the start the `relaxed` view applies.
        """
        path = np.asarray(path, dtype=float)
        if not self.is_valid(path[0], padded=False):
            return path[0]
        for qa, qb in itertools.pairwise(path):
            n = self.segment_steps(qa, qb)
            for s in np.arange(1, n + 1) / n:
                q = qa + s * (qb - qa)
                if not self.is_valid(q, padded=False):
                    return q
        return None
