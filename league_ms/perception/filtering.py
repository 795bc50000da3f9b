"""Temporal filtering of per-frame estimates, with a per-object missing report.

Each object's poses over the last `window` frames are reduced robustly: the medoid (the sample
closest to all others) is the reference, samples farther than the gates from it are outliers
(a flipped pose, a bumped tag), and the inliers are fused by their component-wise median
(positions; rotations as rotation vectors about the inliers' chordal mean). A mean would let
one bad frame inside the gates pull the estimate by gate / n (2 mm for a frame 1 cm off among
five); the median moves by at most the spread of the good frames, so one bad frame cannot move
the sync. An object with fewer than `min_observations` inliers is reported missing with the
reason, never estimated from too little evidence: the paper's failure mode is an occluded tag,
and the sync must refuse to run a skill on a guessed pose.
"""

from __future__ import annotations

from collections import Counter, deque
from collections.abc import Collection, Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from league_ms.perception.errors import MissingObjectError
from league_ms.perception.geometry import (
    F64,
    average_poses,
    make_transform,
    pose_distance,
    pq_from_pose,
)
from league_ms.perception.objects import FrameEstimate, Miss, ObservationStatus


@dataclass(frozen=True)
class FilterConfig:
    """Temporal filter settings."""

    window: int = 5
    """Frames kept per object (the newest `window` frames)."""
    min_observations: int = 3
    """Inlier observations an object needs within the window to be estimated."""
    max_translation: float = 0.01
    """Outlier gate on position distance from the robust reference, metres."""
    max_rotation_deg: float = 5.0
    """Outlier gate on rotation angle from the robust reference, degrees."""
    max_joint_deviation: float = 0.005
    """Outlier gate on a drawer joint position from the median, metres."""

    def __post_init__(self) -> None:
        if self.window < 1:
            raise ValueError(f"FilterConfig.window must be >= 1, got {self.window}")
        if not 1 <= self.min_observations <= self.window:
            raise ValueError(
                f"FilterConfig.min_observations must be in [1, window={self.window}], got "
                f"{self.min_observations}"
            )
        for name in ("max_translation", "max_rotation_deg", "max_joint_deviation"):
            if not getattr(self, name) > 0:
                raise ValueError(f"FilterConfig.{name} must be positive, got {getattr(self, name)}")


@dataclass(frozen=True, eq=False)
class RobustPose:
    """Result of `robust_average`."""

    T: F64
    inliers: tuple[int, ...]
    outliers: tuple[int, ...]
    translation_spread: float
    """Largest inlier distance from the average, metres."""
    rotation_spread_deg: float
    """Largest inlier rotation from the average, degrees."""


def median_pose(poses: Sequence[F64]) -> F64:
    """Component-wise median position and median rotation (rotation vectors about the chordal
    mean) of poses that are already known to agree."""
    ref = average_poses(poses)
    t = np.median(np.stack([T[:3, 3] for T in poses]), axis=0)
    if len(poses) < 3:
        return make_transform(ref[:3, :3], t)
    vecs = np.stack([cv2.Rodrigues(ref[:3, :3].T @ T[:3, :3])[0].reshape(3) for T in poses])
    R = ref[:3, :3] @ cv2.Rodrigues(np.median(vecs, axis=0).reshape(3, 1))[0]
    return make_transform(R, t)


def robust_average(poses: Sequence[F64], config: FilterConfig) -> RobustPose:
    """Medoid-gated median of several poses of one object."""
    if not poses:
        raise ValueError("robust_average: no poses given")
    n = len(poses)
    cost = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1, n):
            dt, dr = pose_distance(poses[i], poses[j])
            cost[i, j] = cost[j, i] = dt / config.max_translation + dr / config.max_rotation_deg
    ref = poses[int(np.argmin(cost.sum(1)))]
    for _ in range(2):  # gate against the medoid, then once more against the inlier mean
        d = [pose_distance(T, ref) for T in poses]
        inl = [
            i
            for i, (dt, dr) in enumerate(d)
            if dt <= config.max_translation and dr <= config.max_rotation_deg
        ]
        if not inl:
            inl = [int(np.argmin(cost.sum(1)))]
        ref = median_pose([poses[i] for i in inl])
    d = [pose_distance(poses[i], ref) for i in inl]
    return RobustPose(
        ref,
        tuple(inl),
        tuple(i for i in range(n) if i not in inl),
        max(x[0] for x in d),
        max(x[1] for x in d),
    )


@dataclass(frozen=True, eq=False)
class ObjectEstimate:
    """A filtered object pose in the robot base frame."""

    name: str
    T_base_obj: F64
    n_observations: int
    """Inlier frames averaged."""
    n_outliers: int
    n_frames: int
    """Frames in the window."""
    translation_spread: float
    rotation_spread_deg: float
    tag_ids: tuple[int, ...]
    """Tags that contributed in any inlier frame."""
    support: str | None = None
    """What most inlier frames constrained it to rest on (None: 6-DoF estimates)."""
    position_std: float = float("nan")
    """Median per-frame position standard deviation of the inliers, metres (frames of one view
    share their bias, so fusing them is not counted as reducing it; nan: unknown)."""
    rotation_std_deg: float = float("nan")
    """Median per-frame rotation standard deviation of the inliers, degrees."""

    def pq(self) -> tuple[F64, F64]:
        """(position, [w, x, y, z] quaternion), ready for `sapien.Pose` / ManiSkill `Pose`."""
        return pq_from_pose(self.T_base_obj)


@dataclass(frozen=True)
class DrawerEstimate:
    """A filtered drawer joint position."""

    name: str
    q: float
    n_observations: int
    n_outliers: int
    n_frames: int


@dataclass(frozen=True, eq=False)
class SceneEstimate:
    """Everything perception knows after a window of frames, and what it could not estimate."""

    objects: Mapping[str, ObjectEstimate]
    drawers: Mapping[str, DrawerEstimate]
    missing: Mapping[str, Miss]
    """Objects and drawers without an estimate, with the reason."""
    unknown_tag_ids: frozenset[int]
    """Tag ids seen in any frame that are not configured (ignored)."""
    n_frames: int
    frames: tuple[FrameEstimate, ...] = field(default=(), repr=False)

    def require(self, names: Collection[str]) -> None:
        """Raise `MissingObjectError` naming every needed object/drawer without an estimate."""
        known = set(self.objects) | set(self.drawers) | set(self.missing)
        reasons = {n: self.missing[n].message for n in names if n in self.missing}
        reasons |= {n: "not in the perception config" for n in names if n not in known}
        if reasons:
            raise MissingObjectError(reasons)

    def pose(self, name: str) -> F64:
        """T_base_obj of an estimated object (raises `MissingObjectError` otherwise)."""
        self.require([name])
        if name not in self.objects:
            raise MissingObjectError({name: "is a drawer, not a rigid object"})
        return self.objects[name].T_base_obj

    def joint(self, name: str) -> float:
        """Joint position of an estimated drawer (raises `MissingObjectError` otherwise)."""
        self.require([name])
        if name not in self.drawers:
            raise MissingObjectError({name: "is a rigid object, not a drawer"})
        return self.drawers[name].q


class TemporalFilter:
    """Keeps the last `window` frame estimates and reduces them to a `SceneEstimate`."""

    def __init__(
        self,
        object_names: Iterable[str],
        drawer_names: Iterable[str] = (),
        config: FilterConfig | None = None,
    ) -> None:
        self.config = config or FilterConfig()
        self.object_names = tuple(object_names)
        self.drawer_names = tuple(drawer_names)
        self._frames: deque[FrameEstimate] = deque(maxlen=self.config.window)
        self._unknown: set[int] = set()

    def reset(self) -> None:
        self._frames.clear()
        self._unknown.clear()

    def update(self, frame: FrameEstimate) -> None:
        self._frames.append(frame)
        self._unknown |= frame.unknown_tag_ids

    def _miss(self, name: str, kind: str, n_obs: int, n_out: int) -> Miss:
        frames = list(self._frames)
        n = len(frames)
        if n_obs + n_out == 0:
            last = next((f.missing[name] for f in reversed(frames) if name in f.missing), None)
            status = last.status if last is not None else ObservationStatus.NOT_SEEN
            why = last.message if last is not None else f"{kind} {name!r} not observed"
            return Miss(name, status, f"not estimated in any of {n} frame(s); last: {why}")
        return Miss(
            name,
            ObservationStatus.TOO_FEW_OBSERVATIONS,
            f"{kind} {name!r}: {n_obs} consistent observation(s) in {n} frame(s) "
            f"({n_out} outlier(s)); need {self.config.min_observations}",
        )

    def estimate(self) -> SceneEstimate:
        c = self.config
        frames = list(self._frames)
        objects: dict[str, ObjectEstimate] = {}
        drawers: dict[str, DrawerEstimate] = {}
        missing: dict[str, Miss] = {}
        for name in self.object_names:
            obs = [f.objects[name] for f in frames if name in f.objects]
            if not obs:
                missing[name] = self._miss(name, "object", 0, 0)
                continue
            rp = robust_average([o.T_base_obj for o in obs], c)
            if len(rp.inliers) < c.min_observations:
                missing[name] = self._miss(name, "object", len(rp.inliers), len(rp.outliers))
                continue
            inliers = [obs[i] for i in rp.inliers]
            tags = sorted({t for o in inliers for t in o.tag_ids})
            supports = Counter(o.support for o in inliers).most_common(1)
            objects[name] = ObjectEstimate(
                name,
                rp.T,
                len(rp.inliers),
                len(rp.outliers),
                len(frames),
                rp.translation_spread,
                rp.rotation_spread_deg,
                tuple(tags),
                supports[0][0],
                float(np.median([o.position_std for o in inliers])),
                float(np.median([o.rotation_std_deg for o in inliers])),
            )
        for name in self.drawer_names:
            qs = np.array([f.drawers[name].q for f in frames if name in f.drawers])
            if qs.size == 0:
                missing[name] = self._miss(name, "drawer", 0, 0)
                continue
            inl = np.abs(qs - np.median(qs)) <= c.max_joint_deviation
            n_in, n_out = int(inl.sum()), int((~inl).sum())
            if n_in < c.min_observations:
                missing[name] = self._miss(name, "drawer", n_in, n_out)
                continue
            drawers[name] = DrawerEstimate(name, float(qs[inl].mean()), n_in, n_out, len(frames))
        return SceneEstimate(
            objects, drawers, missing, frozenset(self._unknown), len(frames), tuple(frames)
        )
