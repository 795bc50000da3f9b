"""Collision views, relax regions, dense re-check spacing, held objects and SRDF filtering."""

from __future__ import annotations

import re

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from league_ms.motion.collision import CollisionChecker, CollisionConfig
from league_ms.motion.robot_model import load_panda_model
from tests.motion.scenes import OPEN, REST_Q, TABLE, box, snapshot

ROBOT = load_panda_model()
FAR_Q = REST_Q + np.array([1.2, -0.3, 0, 0.3, 0, 0, 0])
"""A start configuration far from REST_Q (so REST_Q is outside the start relax region)."""
TCP = ROBOT.tcp_pose(REST_Q, OPEN)[:3, 3]


def plate(top: float):
    """A 30 x 30 cm plate, 2 cm thick, centred under the rest TCP, its top at height `top`."""
    return box("plate", [TCP[0], TCP[1], top - 0.01], [0.15, 0.15, 0.01])


def contact_height(q=REST_Q) -> float:
    """Plate height at which the gripper at `q` starts to touch it (exact view), by bisection."""
    lo, hi = TCP[2] - 0.2, TCP[2]
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        if CollisionChecker(ROBOT, snapshot([plate(mid)], FAR_Q)).in_collision(q):
            hi = mid
        else:
            lo = mid
    return hi


H = contact_height()


def test_fingertips_end_about_a_centimetre_below_the_tcp():
    assert TCP[2] - H == pytest.approx(0.0095, abs=0.002)


def test_views_inflate_or_deflate_scene_pairs():
    clear_5mm = CollisionChecker(ROBOT, snapshot([plate(H - 0.005)], FAR_Q))
    assert not clear_5mm.in_collision(REST_Q, "exact")
    assert clear_5mm.in_collision(REST_Q, "padded")  # 1 cm padding
    pen_2mm = CollisionChecker(ROBOT, snapshot([plate(H + 0.002)], FAR_Q))
    assert pen_2mm.in_collision(REST_Q, "exact")
    assert not pen_2mm.in_collision(REST_Q, "relaxed")  # 3 mm contact tolerance
    pen_5mm = CollisionChecker(ROBOT, snapshot([plate(H + 0.005)], FAR_Q))
    assert pen_5mm.in_collision(REST_Q, "relaxed")
    assert pen_5mm.colliding_pairs(REST_Q)
    assert all("plate" in b for _, b in pen_5mm.colliding_pairs(REST_Q))


def test_padding_relaxes_only_near_start_and_goals():
    near_plate = [plate(H - 0.005)]
    far_start = CollisionChecker(ROBOT, snapshot(near_plate, FAR_Q))
    assert not far_start.is_valid(REST_Q)  # padded view, far from start and goals
    far_start.set_goals([REST_Q])
    assert far_start.is_valid(REST_Q)  # a goal may sit closer than the padding
    touching = CollisionChecker(ROBOT, snapshot([plate(H + 0.002)], REST_Q))
    touching.set_goals([FAR_Q])  # FK elsewhere must not confuse the start region test
    assert touching.is_valid(REST_Q, padded=False)  # the skill left the fingers touching
    assert touching.is_valid(REST_Q)  # also for the planner (padded view)
    lifted = REST_Q.copy()
    lifted[3] += 0.15  # moves the TCP by several cm: outside the start region
    assert touching.in_collision(lifted) == (not touching.is_valid(lifted, padded=False))


def test_dense_check_catches_a_thin_wall_between_valid_endpoints():
    wall = box("wall", [TCP[0], 0.0, TCP[2]], [0.03, 0.001, 0.03])  # 2 mm thick
    checker = CollisionChecker(ROBOT, snapshot([TABLE, wall], FAR_Q))
    a, b = REST_Q.copy(), REST_Q.copy()
    a[0], b[0] = -0.4, 0.4  # the TCP sweeps through the wall
    assert not checker.in_collision(a) and not checker.in_collision(b)
    bad = checker.first_invalid_state(np.stack([a, b]))
    assert bad is not None and checker.in_collision(bad)
    assert checker.first_invalid_state(np.stack([a, a + 0.01])) is None


def _robot_points(q: np.ndarray) -> np.ndarray:
    """Every frame origin plus every vertex of the hand's convex hull, in the base frame."""
    data = ROBOT.model.createData()
    pin.framesForwardKinematics(ROBOT.model, data, ROBOT.full_q(q, OPEN))
    pts = [f.translation for f in data.oMf]
    hand = next(o for o in ROBOT.geometry.geometryObjects if o.name == "panda_hand_0")
    m = data.oMf[hand.parentFrame] * hand.placement
    pts += [m.act(p) for p in hand.geometry.points()]
    return np.array(pts)


@settings(max_examples=10, deadline=None)
@given(st.integers(0, 10_000))
def test_dense_steps_bound_every_robot_point_displacement(seed):
    rng = np.random.default_rng(seed)
    qa, qb = rng.uniform(ROBOT.lower, ROBOT.upper, size=(2, 7))
    qb = qa + (qb - qa) * rng.uniform(0.01, 1.0)
    checker = CollisionChecker(ROBOT, snapshot([], qa))
    n = checker.segment_steps(qa, qb)
    fine = 6  # look between the dense states too
    states = qa + np.linspace(0, 1, n * fine + 1)[:, None] * (qb - qa)
    pts = np.stack([_robot_points(q) for q in states])
    # any point's displacement between two consecutive dense states (fine sub-steps apart)
    for k in range(n):
        seg = pts[k * fine : (k + 1) * fine + 1]
        moved = np.linalg.norm(seg - seg[0], axis=2).max()
        assert moved <= checker.config.dense_resolution + 1e-9


def test_held_object_moves_with_the_hand_and_may_touch_the_fingers():
    cube = box("cube", TCP - np.array([0, 0, 0.0]), [0.02, 0.02, 0.02])  # between the fingers
    gripping = np.array([0.02, 0.02])  # fingers pressed on the cube's faces
    holds = CollisionChecker(ROBOT, snapshot([cube], REST_Q, held="cube", finger_q=gripping))
    assert not holds.in_collision(REST_Q)  # cube vs fingers/hand is not a collision
    low = plate(TCP[2] - 0.015)  # below the fingertips (-9.5 mm) but above the cube (-20 mm)
    with_plate = snapshot([cube, low], REST_Q, held="cube", finger_q=gripping)
    assert CollisionChecker(ROBOT, with_plate).in_collision(REST_Q)
    assert not CollisionChecker(ROBOT, with_plate.without(["cube"])).in_collision(REST_Q)
    turned = REST_Q.copy()
    turned[0] += 0.5  # the hand swings round the base: so does the held cube
    tcp_turned = ROBOT.tcp_pose(turned, gripping)[:3, 3]
    marker = box("marker", tcp_turned - np.array([0, 0, 0.03]), [0.01, 0.01, 0.01])
    moved = snapshot([cube, marker], REST_Q, held="cube", finger_q=gripping)
    assert CollisionChecker(ROBOT, moved).in_collision(turned)
    assert not CollisionChecker(ROBOT, moved.without(["cube"])).in_collision(turned)


def test_srdf_disabled_pairs_are_not_checked():
    srdf = ROBOT.urdf_path.with_suffix(".srdf").read_text()
    disabled = {
        frozenset(m) for m in re.findall(r'disable_collisions link1="(\w+)" link2="(\w+)"', srdf)
    }
    objs = ROBOT.geometry.geometryObjects

    def link(i):
        return ROBOT.model.frames[objs[i].parentFrame].name

    pairs = {frozenset((link(p.first), link(p.second))) for p in ROBOT.geometry.collisionPairs}
    assert pairs and not pairs & disabled
    # and a folded-back arm does collide with itself
    folded = np.array([0.0, 0.0, 0.0, -3.0, 0.0, 0.0, 0.0])
    checker = CollisionChecker(ROBOT, snapshot([]), CollisionConfig())
    assert checker.in_collision(folded)
    pairs = checker.colliding_pairs(folded)
    assert all(a.startswith("panda") and b.startswith("panda") for a, b in pairs)
