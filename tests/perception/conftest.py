"""One SAPIEN tag scene per test session: the shader start-up (~5-12 s on lavapipe) is paid once."""

from __future__ import annotations

import pytest

from tests.perception.scenes import build_scene, hide_all


@pytest.fixture(scope="session")
def tag_scene():
    scene = build_scene()
    yield scene


@pytest.fixture
def scene(tag_scene):
    """The shared scene with every body parked out of view."""
    hide_all(tag_scene)
    return tag_scene
