"""Camera sources: image folders, callables, and the optional RealSense."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from league_ms.perception import (
    CallableSource,
    FrameSource,
    ImageFolderSource,
    MissingDependencyError,
    RealSenseSource,
    SourceError,
)
from league_ms.perception.sources import write_image


def test_image_folder_replays_in_name_order(tmp_path):
    rng = np.random.default_rng(0)
    images = [rng.integers(0, 255, (12, 16, 3), dtype=np.uint8) for _ in range(3)]
    for i, img in enumerate(images):
        write_image(tmp_path / f"frame_{i:03d}.png", img)
    (tmp_path / "notes.txt").write_text("not an image")
    src = ImageFolderSource(tmp_path)
    assert isinstance(src, FrameSource) and len(src) == 3
    frames = list(src)
    assert [f.index for f in frames] == [0, 1, 2]
    for f, img in zip(frames, images, strict=True):
        np.testing.assert_array_equal(f.image, img)  # RGB in, RGB out (png is lossless)
        assert f.origin.endswith(".png")
    with pytest.raises(SourceError, match="all 3 images read"):
        src.read()
    looping = ImageFolderSource(tmp_path, loop=True)
    assert [looping.read().index for _ in range(4)][-1] == 0


def test_image_folder_errors(tmp_path):
    with pytest.raises(SourceError, match="does not exist"):
        ImageFolderSource(tmp_path / "missing")
    with pytest.raises(SourceError, match="has no images"):
        ImageFolderSource(tmp_path)
    (tmp_path / "broken.png").write_bytes(b"not a png")
    with pytest.raises(SourceError, match="cannot read image"):
        ImageFolderSource(tmp_path).read()


def test_callable_source_validates_frames():
    gray = np.zeros((4, 5), np.uint8)
    src = CallableSource(lambda: gray, "sim")
    f = src.read()
    assert f.image.shape == (4, 5, 3) and f.origin == "sim" and f.index == 0
    assert CallableSource(lambda: np.zeros((4, 5, 4), np.uint8)).read().image.shape == (4, 5, 3)
    with pytest.raises(SourceError, match="uint8"):
        CallableSource(lambda: np.zeros((4, 5, 3), np.float32), "sim").read()
    with pytest.raises(SourceError, match="shape"):
        CallableSource(lambda: np.zeros((4, 5, 2), np.uint8), "sim").read()


def test_realsense_without_pyrealsense2_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyrealsense2", None)  # makes `import pyrealsense2` fail
    with pytest.raises(MissingDependencyError, match=r"pip install -e '\.\[real\]'"):
        RealSenseSource()
    assert issubclass(MissingDependencyError, ImportError)


@pytest.mark.slow
def test_maniskill_camera_source_and_model_agree():
    """The sensor image and its CameraModel: the red cube lands where its centre projects."""
    import gymnasium as gym
    import mani_skill.envs  # noqa: F401  (registers PickCube-v1)

    from league_ms.perception import ManiSkillCameraSource

    env = gym.make("PickCube-v1", obs_mode="rgb", num_envs=1)
    try:
        env.reset(seed=0)
        src = ManiSkillCameraSource(env, "base_camera")
        frame = src.read()
        assert frame.image.shape == (128, 128, 3) and frame.image.dtype == np.uint8
        camera = src.camera_model()
        centre = env.unwrapped.cube.pose.p[0].cpu().numpy()
        px = camera.project_base([centre])[0]
        img = frame.image.astype(int)
        red = (img[..., 0] > 150) & (img[..., 1] < 50) & (img[..., 2] < 50)
        ys, xs = np.nonzero(red)
        assert red.sum() > 5
        assert abs(xs.mean() - px[0]) < 2.0 and abs(ys.mean() - px[1]) < 2.0
        with pytest.raises(SourceError, match="no sensor camera 'nope'"):
            ManiSkillCameraSource(env, "nope")
    finally:
        env.close()
