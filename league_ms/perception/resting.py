"""The resting prior applied to one frame: which surface carries each object, and its 3-DoF fit.

Objects with a `resting` spec are resolved bottom-up (by the height of their 6-DoF estimate), so
that what carries an object is known before it. The surfaces an object can rest on are, under
its centre: the top of an object resolved before it (within that object's footprint), the tray
floor of a drawer whose tag is seen (and whose parent is resolved, or is the base), or else the
table; and, when `SupportConfig.hidden_supports` is on, the top of a configured resting object
that this frame does not resolve standing on one of those (the lower cube of a stack hidden
under the overhang of the upper one). Each candidate is fit over (x, y, yaw) with
`support.fit_resting` from every 6-DoF start whose bottom is within the height gap of it; the
fit must explain every used tag's corners within `SupportConfig.max_residual_px`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from league_ms.perception.detector import TagDetection
from league_ms.perception.geometry import F64, invert, rotation_angle_deg
from league_ms.perception.specs import (
    DrawerSpec,
    FusionConfig,
    Miss,
    ObjectSpec,
    estimate_drawer,
)
from league_ms.perception.support import (
    TABLE,
    SupportConfig,
    fit_resting,
    height_std,
    pose_covariance,
    tilt_deg,
    yaw_of,
)

Hypothesis = tuple[tuple[TagDetection, ...], tuple[F64, ...]]
"""A set of tags of one object and the camera-frame object poses to start its fit from."""


@dataclass(frozen=True, eq=False)
class Evidence:
    """What one frame says about a resting object before the prior: its 6-DoF hypotheses."""

    spec: ObjectSpec
    hypotheses: tuple[Hypothesis, ...]
    consistent: bool
    """True: one set of tags that agree (the best fit is taken); False: single tags that
    disagree in 6 DoF (the support decides only if exactly one distinct fit remains)."""


@dataclass(frozen=True, eq=False)
class Rested:
    """A support-constrained estimate of one object."""

    T_base_obj: F64
    used: tuple[TagDetection, ...]
    support: str
    rms_px: float
    position_std: float
    yaw_std_deg: float
    gap: float
    """Distance of the start's bottom from the support surface, metres."""


@dataclass(frozen=True, eq=False)
class Surface:
    """A horizontal support surface: its frame (origin at its centre, on top) and extent."""

    name: str
    T_base: F64
    half_xy: tuple[float, float]


def corner_points(
    spec: ObjectSpec, used: Sequence[TagDetection], config: FusionConfig
) -> tuple[F64, F64, F64]:
    """Body corners, their pixels and each corner's noise (px) of the used tags."""
    mounts = {m.tag_id: m for m in spec.tags}
    obj = np.concatenate([mounts[d.tag_id].corners_in_body() for d in used])
    sigma = [np.hypot(config.corner_sigma_px, config.blur_sigma_per_px * d.blur_px) for d in used]
    return obj, np.concatenate([d.corners for d in used]), np.repeat(sigma, 4)


def object_surface(name: str, r: Rested, spec: ObjectSpec) -> Surface:
    assert spec.resting is not None
    T = r.T_base_obj.copy()
    T[2, 3] += spec.resting.top
    return Surface(name, T, spec.resting.half_xy)


def drawer_surfaces(
    drawers: Sequence[DrawerSpec],
    by_id: Mapping[int, TagDetection],
    resolved: Mapping[str, Rested],
    T_base_cam: F64,
) -> list[Surface]:
    """Tray floors of the drawers whose parent is resolved (or the base) and whose tag is seen."""
    out = []
    for d in drawers:
        det = by_id.get(d.tag.tag_id)
        if d.floor is None or det is None:
            continue
        if d.parent is None:
            T_parent = np.eye(4)
        elif d.parent in resolved:
            T_parent = resolved[d.parent].T_base_obj
        else:
            continue
        joint = estimate_drawer(d, det, T_base_cam, T_parent)
        if isinstance(joint, Miss):
            continue
        local = np.array([*d.floor.centre_xy, d.floor.height]) + joint.q * d.axis
        T = T_parent.copy()
        T[:3, 3] = T_parent[:3, :3] @ local + T_parent[:3, 3]
        out.append(Surface(d.name, T, d.floor.half_xy))
    return out


def supports(
    xy: F64,
    surfaces: Sequence[Surface],
    hidden: Sequence[tuple[str, float]],
    cfg: SupportConfig,
) -> list[tuple[str, float]]:
    """(name, height) of the surfaces that could carry an object centred at `xy`: those whose
    footprint holds it, or the table where none does (the table under a cube, a carcass or a
    tray is covered by it); with `hidden` (name, thickness) objects, instead the tops of those
    objects standing on each of these surfaces.
    """
    out = []
    m = cfg.footprint_margin
    for s in surfaces:
        local = s.T_base[:2, :2].T @ (xy - s.T_base[:2, 3])
        hx, hy = s.half_xy
        if abs(local[0]) <= hx + m and abs(local[1]) <= hy + m:
            out.append((s.name, float(s.T_base[2, 3])))
    out = out or [(TABLE, cfg.table_z)]
    if not hidden:
        return out
    # objects of equal thickness (the cubes of a stack) are one candidate: any of them
    by_thickness: dict[float, list[str]] = {}
    for name, thickness in hidden:
        by_thickness.setdefault(round(thickness, 4), []).append(name)
    return [
        (f"{'|'.join(names)} (hidden) on {base}", height + t)
        for base, height in out
        for t, names in by_thickness.items()
    ]


def _hidden_candidates(
    name: str,
    objects: Sequence[ObjectSpec],
    evidence: Mapping[str, Evidence],
    resolved: Mapping[str, Rested],
    T_base_cam: F64,
    cfg: SupportConfig,
) -> list[tuple[str, float]]:
    """(name, thickness) of the resting objects that could stand unseen under `name`: not
    resolved, of some thickness, and not placed elsewhere by a 6-DoF estimate of this frame (an
    object seen at all must be seen below `name` and within its own footprint's reach)."""
    if not cfg.hidden_supports:
        return []
    T_self = T_base_cam @ evidence[name].hypotheses[0][1][0]
    out = []
    for spec in objects:
        rest = spec.resting
        if spec.name == name or spec.name in resolved or rest is None:
            continue
        if rest.top - rest.bottom <= 0:
            continue
        ev = evidence.get(spec.name)
        if ev is not None:
            T = T_base_cam @ ev.hypotheses[0][1][0]
            reach = float(np.hypot(*rest.half_xy)) + cfg.footprint_margin
            if T[2, 3] >= T_self[2, 3] or np.linalg.norm(T[:2, 3] - T_self[:2, 3]) > reach:
                continue
        out.append((spec.name, rest.top - rest.bottom))
    return out


def fit_on_supports(
    spec: ObjectSpec,
    hypotheses: Sequence[Hypothesis],
    candidates: Sequence[Surface],
    hidden: Sequence[tuple[str, float]],
    T_base_cam: F64,
    K: F64,
    fusion: FusionConfig,
    cfg: SupportConfig,
) -> list[Rested]:
    """Every constrained fit of `spec` that explains its tags' corners, best first.

    A start must be upright within `max_tilt_deg` and its bottom within the allowed height gap
    of a surface under its centre (with `hidden` objects: of the top of one of them standing on
    that surface).
    """
    rest = spec.resting
    assert rest is not None
    T_cam_base = invert(T_base_cam)
    fits: list[Rested] = []
    for used, starts in hypotheses:
        obj, img, sigma = corner_points(spec, used, fusion)
        for T_cam_obj in starts:
            T = T_base_cam @ T_cam_obj
            if tilt_deg(T[:3, :3]) > cfg.max_tilt_deg:
                continue
            bottom = T[2, 3] + rest.bottom
            sz = height_std(pose_covariance(obj, img, T_cam_obj, K, sigma), T_base_cam[:3, :3])
            allowed = min(cfg.max_height_gap, max(cfg.min_height_gap, cfg.height_gap_sigmas * sz))
            for name, height in supports(T[:2, 3], candidates, hidden, cfg):
                if abs(bottom - height) > allowed:
                    continue
                init = (T[0, 3], T[1, 3], yaw_of(T[:3, :3]))
                fit = fit_resting(obj, img, K, T_cam_base, height - rest.bottom, init, sigma)
                if fit is None:
                    continue
                per_tag = np.sqrt(np.mean(fit.residual_px.reshape(-1, 4) ** 2, axis=1))
                if per_tag.max() > cfg.max_residual_px:
                    continue
                rms = float(np.sqrt(np.mean(fit.residual_px**2)))
                gap = abs(bottom - height)
                fits.append(
                    Rested(
                        fit.T_base_obj,
                        tuple(used),
                        name,
                        rms,
                        fit.position_std,
                        fit.yaw_std_deg,
                        gap,
                    )
                )
    # more tags first, then the surface nearest the 6-DoF estimate (one small tag's corners fit
    # on a tray floor 14 mm up about as well as on the table), then the best fit
    fits.sort(key=lambda f: (-len(f.used), round(f.gap, 3), f.rms_px))
    return fits


def distinct(fits: Sequence[Rested], pos: float = 0.005, rot_deg: float = 3.0) -> list[Rested]:
    """One fit per distinct pose (several starts usually converge to the same one)."""
    out: list[Rested] = []
    for f in fits:
        if all(
            np.linalg.norm(f.T_base_obj[:3, 3] - g.T_base_obj[:3, 3]) > pos
            or rotation_angle_deg(f.T_base_obj[:3, :3], g.T_base_obj[:3, :3]) > rot_deg
            for g in out
        ):
            out.append(f)
    return out


def resolve_resting(
    objects: Sequence[ObjectSpec],
    evidence: Mapping[str, Evidence],
    drawers: Sequence[DrawerSpec],
    by_id: Mapping[int, TagDetection],
    T_base_cam: F64,
    K: F64,
    fusion: FusionConfig,
    cfg: SupportConfig,
) -> dict[str, Rested]:
    """Support-constrained estimates of the resting objects the prior explains, by name.

    `objects` are all configured objects; `evidence` holds those with a `resting` spec that this
    frame has tags of. A hidden support is tried only when no seen surface explains an object
    (it assumes more). Objects the prior does not explain (held, tipped: no fit within the
    gates; or disagreeing tags of which more or less than one rests) are left out and keep their
    6-DoF treatment.
    """
    resolved: dict[str, Rested] = {}
    if not cfg.enabled:
        return resolved
    specs = {n: ev.spec for n, ev in evidence.items()}

    def start_height(name: str) -> float:
        return float((T_base_cam @ evidence[name].hypotheses[0][1][0])[2, 3])

    for name in sorted(evidence, key=start_height):
        ev = evidence[name]
        surfaces = [object_surface(n, r, specs[n]) for n, r in resolved.items()]
        surfaces += drawer_surfaces(drawers, by_id, resolved, T_base_cam)
        args = (ev.spec, ev.hypotheses, surfaces)
        fits = fit_on_supports(*args, (), T_base_cam, K, fusion, cfg)
        hidden = _hidden_candidates(name, objects, evidence, resolved, T_base_cam, cfg)
        if not fits and hidden:
            fits = fit_on_supports(*args, hidden, T_base_cam, K, fusion, cfg)
        if ev.consistent:
            # tags that agree in 6 DoF but not on the support: the object is not resting (held
            # a centimetre up, tipped); dropping tags until one fits would pull it down
            if fits:
                resolved[name] = fits[0]
        else:
            # tags that disagree in 6 DoF: the support decides if exactly one of them rests
            fits = distinct(fits)
            if len(fits) == 1:
                resolved[name] = fits[0]
    return resolved
