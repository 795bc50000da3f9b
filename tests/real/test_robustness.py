"""Bad images from a rendered StackThreeAtTarget scene: an occluded tag, motion blur, a wrong
tag id and an image of the wrong size each give the right report or typed error, and no bad
estimate gets through to the simulator (or to a trajectory: see test_loop)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import yaml

from league_ms.perception import ImageSizeError, Perceiver, parse_perception_config
from league_ms.real.bindings import resolve_bindings
from league_ms.real.errors import MissingTaskObjectError
from league_ms.real.sync import sync
from tests.real.conftest import CONFIGS


@pytest.fixture(scope="module")
def clean(stack_world):
    """The rendered scene (seed 3: all cubes on the table) and its detections."""
    stack_world.real.env.reset(seed=3)
    image = stack_world.source.render()
    return image, stack_world.perceiver.detect(image)


def cover_tags(image: np.ndarray, detections, tag_ids) -> np.ndarray:
    """Paint table-coloured quads (1.6x the black square: tag + white ring) over tags."""
    out = image.copy()
    colour = tuple(int(c) for c in np.median(image.reshape(-1, 3), axis=0))
    for tid in tag_ids:
        c = detections.by_id[tid].corners
        centre = c.mean(0)
        quad = np.round(centre + 1.6 * (c - centre)).astype(np.int32)
        cv2.fillConvexPoly(out, quad, colour)
    return out


def cube_tags(world, cube: str) -> list[int]:
    return list(world.config.object(cube).tag_ids)


def test_occluded_object_is_reported_missing_and_sync_refuses(stack_world, clean):
    w = stack_world
    image, dets = clean
    seen = [t for t in cube_tags(w, "cube2") if t in dets.by_id]
    assert len(seen) >= 2  # top + a side face
    est = w.perceiver.perceive([cover_tags(image, dets, seen)] * 3)
    assert set(est.missing) == {"cube2"} and set(est.objects) == {"cube1", "cube3", "target"}
    w.assert_estimate_accurate(est)
    with pytest.raises(MissingTaskObjectError, match="cube2: not estimated") as e:
        sync(w.plan, est, w.bindings, w.real.state())
    assert "not detected" in e.value.reasons["cube2"]


def test_one_occluded_tag_is_covered_by_the_others(stack_world, clean):
    w = stack_world
    image, dets = clean
    seen = [t for t in cube_tags(w, "cube2") if t in dets.by_id]
    est = w.perceiver.perceive([cover_tags(image, dets, seen[:1])] * 3)
    assert not est.missing
    assert seen[0] not in est.objects["cube2"].tag_ids
    w.assert_estimate_accurate(est)
    report = sync(w.plan, est, w.bindings, w.real.state())
    assert report.atoms == w.real.env.symbolic_state(0)


@pytest.mark.parametrize("length", [3, 5, 9, 25])
def test_motion_blur_never_gives_a_wrong_pose(stack_world, clean, length):
    """Horizontal blur over `length` px (a tag cell is 4-8 px here): what is estimated is
    accurate (on its support, blurred corners counted as noisier), what is not is reported with
    the reason (blurred past the gate, too uncertain, or not even found), and then the sync
    refuses."""
    w = stack_world
    image, _ = clean
    kernel = np.zeros((length, length), np.float32)
    kernel[length // 2, :] = 1.0 / length
    blurred = cv2.filter2D(image, -1, kernel)
    est = w.perceiver.perceive([blurred] * 3)
    w.assert_estimate_accurate(est)  # whatever is estimated is right
    if length <= 5:
        assert not est.missing, {n: m.message for n, m in est.missing.items()}
    if length >= 25:
        assert set(est.missing) == {"cube1", "cube2", "cube3", "target"}
    reasons = ("blurred", "not detected", "pose uncertainty", "edge contrasts", "two poses")
    for miss in est.missing.values():
        assert any(r in miss.message for r in reasons), miss.message
    if est.missing:
        with pytest.raises(MissingTaskObjectError):
            sync(w.plan, est, w.bindings, w.real.state())
    else:
        sharp = w.perceiver.perceive([image] * 3)
        for name, obj in est.objects.items():  # blurred corners are reported less certain
            assert obj.rotation_std_deg >= sharp.objects[name].rotation_std_deg


def test_wrong_tag_ids_are_reported_not_used(stack_world, clean):
    """cube2 wears tags 5..9 but the config says 100..104 (a mislabelled cube): the seen ids
    are reported as unconfigured and ignored, cube2 is missing, the sync refuses."""
    w = stack_world
    image, _ = clean
    data = yaml.safe_load((CONFIGS / "stack_three_at_target.yaml").read_text())
    for k, tag in enumerate(data["objects"]["cube2"]["tags"]):
        tag["id"] = 100 + k
    perceiver = Perceiver(parse_perception_config(data, "mislabelled"))
    est = perceiver.perceive([image] * 3)
    assert est.unknown_tag_ids and est.unknown_tag_ids <= set(range(5, 10))
    assert set(est.missing) == {"cube2"} and "tag 100 not detected" in est.missing["cube2"].message
    w.assert_estimate_accurate(est)
    with pytest.raises(MissingTaskObjectError, match="cube2"):
        sync(w.plan, est, resolve_bindings(w.real.env, perceiver.config), w.real.state())


def test_wrong_image_size_is_a_typed_error(stack_world, clean):
    image, _ = clean
    small = cv2.resize(image, (1280, 720))
    with pytest.raises(ImageSizeError, match="image is 1280x720 but the camera model is 1920x1080"):
        stack_world.perceiver.perceive([small])
