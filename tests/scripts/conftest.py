"""Fixtures for the tests of scripts/: the scripts are loaded as modules from their files."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPTS = ROOT / "scripts"
VENV_PYTHON = Path(sys.executable)


def load_script(name: str) -> ModuleType:
    """Import scripts/NAME.py once (registered in sys.modules so dataclasses resolve)."""
    key = f"_league_ms_scripts_{name}"
    if key not in sys.modules:
        spec = importlib.util.spec_from_file_location(key, SCRIPTS / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[key] = module
        spec.loader.exec_module(module)
    return sys.modules[key]


@pytest.fixture(scope="session")
def gpu_bundle() -> ModuleType:
    return load_script("gpu_bundle")


@pytest.fixture(scope="session")
def gpu_tools() -> ModuleType:
    return load_script("gpu_bundle_check")
