"""scripts/gpu_check.sh on this CUDA-less machine: it refuses at once, cleanly."""

from __future__ import annotations

import json
import os
import subprocess

from tests.scripts.conftest import ROOT, VENV_PYTHON

SCRIPT = ROOT / "scripts" / "gpu_check.sh"


def run_check(*args: str, env: dict | None = None, timeout: float = 120):
    full = {k: v for k, v in os.environ.items() if k not in ("OUT", "GPU_BUNDLE")}
    full |= env or {}
    return subprocess.run(
        ["bash", str(SCRIPT), *args],
        cwd=ROOT,
        env=full,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def python_without_packages(tmp_path):
    """This venv's interpreter with no site-packages: no torch, no mani_skill."""
    wrapper = tmp_path / "bare-python"
    wrapper.write_text(f'#!/bin/sh\nexec "{VENV_PYTHON}" -S "$@"\n')
    wrapper.chmod(0o755)
    return str(wrapper)


def test_a_cpu_torch_is_refused_in_one_line(tmp_path):
    out = tmp_path / "out"  # the old usage: OUT_DIR as the one argument
    res = run_check("--python", str(VENV_PYTHON), str(out))
    assert res.returncode == 3, res.stdout + res.stderr
    lines = res.stderr.splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("gpu_check: refused: torch ")
    assert "has no CUDA device" in lines[0]
    assert "Traceback" not in res.stdout + res.stderr
    assert res.stdout == ""
    assert out.is_dir() and not list(out.iterdir())  # refused before installing or testing


def test_no_torch_at_all_is_refused_in_one_line(tmp_path):
    res = run_check("--python", python_without_packages(tmp_path), str(tmp_path / "out"))
    assert res.returncode == 3
    assert res.stderr.splitlines() == [
        f"gpu_check: refused: torch is not importable by {VENV_PYTHON} "
        "(ModuleNotFoundError: No module named 'torch')"
    ]


def test_a_missing_interpreter_is_refused(tmp_path):
    res = run_check("--python", str(tmp_path / "no-such-python"), str(tmp_path / "out"))
    assert res.returncode == 3
    assert res.stderr.startswith("gpu_check: refused: no python")


def test_usage_errors(tmp_path):
    assert run_check("--frobnicate").returncode == 2
    assert run_check("--budget", "soon", str(tmp_path)).returncode == 2
    res = run_check(str(tmp_path / "a"), str(tmp_path / "b"))
    assert res.returncode == 2 and "one OUT_DIR only" in res.stderr


SKIP_PROBE = {"GPU_CHECK_UNSAFE_SKIP_CUDA_PROBE": "1"}


def test_a_damaged_bundle_stops_the_check(tmp_path):
    bundle = tmp_path / "bundle"
    bundle.mkdir()
    entry = {"path": "wheels/x.whl.xz", "kind": "wheel", "bytes": 1, "sha256": "0" * 64}
    manifest = {"format": 1, "python_version": "3.11", "files": [entry]}
    (bundle / "manifest.json").write_text(json.dumps(manifest))
    args = ("--python", str(VENV_PYTHON), "--bundle", str(bundle), str(tmp_path / "out"))
    res = run_check(*args, env=SKIP_PROBE)
    assert res.returncode == 2
    assert "gpu_check: bad bundle:" in res.stderr
    record = json.loads((tmp_path / "out" / "gpu_check.json").read_text())
    assert record["ok"] is False
    assert [(p["name"], p["rc"]) for p in record["parts"]] == [("probe", 1), ("install", 2)]


def test_no_bundle_and_no_packages_says_how_to_build_one(tmp_path):
    py = python_without_packages(tmp_path)
    args = ("--python", py, "--bundle", str(tmp_path / "none"), str(tmp_path / "out"))
    res = run_check(*args, env=SKIP_PROBE)
    assert res.returncode == 2
    assert "no bundle at" in res.stderr and "scripts/gpu_bundle.py" in res.stderr
    assert "Traceback" not in res.stderr
