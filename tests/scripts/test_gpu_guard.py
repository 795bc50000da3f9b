"""tests/gpu_guard.py: a gpu tier that skips, or selects nothing, fails."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from tests.scripts.conftest import ROOT

INI = "[pytest]\nmarkers =\n    gpu: needs CUDA\n"


def run_tier(tmp_path, body: str, *extra: str):
    """pytest -m gpu over one test file with the guard loaded, in a clean folder."""
    (tmp_path / "pytest.ini").write_text(INI)
    (tmp_path / "test_tier.py").write_text("import pytest\n\n" + body)
    out = tmp_path / "gpu_tests.json"
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST_")}
    env["PYTHONPATH"] = str(ROOT)
    env["PYTEST_DISABLE_PLUGIN_AUTOLOAD"] = "1"  # only the guard: faster, and nothing else counts
    cmd = [sys.executable, "-m", "pytest", "-p", "tests.gpu_guard", "--gpu-guard-json", str(out)]
    cmd += ["-m", "gpu", "-p", "no:cacheprovider", "-q", *extra, "test_tier.py"]
    res = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    record = json.loads(out.read_text()) if out.exists() else None
    return res, record


PASSING = """
@pytest.mark.gpu
def test_a():
    assert True

@pytest.mark.gpu
def test_b():
    assert 1 + 1 == 2

def test_cpu_only():  # deselected by -m gpu
    assert True
"""


SKIPPING = """
@pytest.mark.gpu
def test_skips():
    pytest.skip("CUDA is not available on this machine")
"""

FAILING = """
@pytest.mark.gpu
def test_fails():
    assert False
"""


def test_a_tier_that_runs_and_passes_passes(tmp_path):
    res, record = run_tier(tmp_path, PASSING)
    assert res.returncode == 0, res.stdout
    assert record["ok"] is True and record["final"] is True
    assert record["counts"]["passed"] == 2
    assert set(record["tests"]) == {"test_tier.py::test_a", "test_tier.py::test_b"}
    assert "gpu-guard: 2 passed" in res.stdout


def test_one_skipped_gpu_test_fails_the_tier(tmp_path):
    res, record = run_tier(tmp_path, PASSING + SKIPPING)
    assert res.returncode == 1, res.stdout
    assert record["ok"] is False
    assert record["tests"]["test_tier.py::test_skips"]["outcome"] == "skipped"
    assert "CUDA is not available" in record["tests"]["test_tier.py::test_skips"]["reason"]
    assert "gpu-guard: FAILED" in res.stdout


def test_a_skip_marker_fails_the_tier_too(tmp_path):
    # tests/conftest.py adds exactly such a marker to every gpu test when CUDA is absent
    body = """
@pytest.mark.gpu
@pytest.mark.skip(reason="CUDA is not available on this machine")
def test_a():
    assert True
"""
    res, record = run_tier(tmp_path, body)
    assert res.returncode == 1
    assert record["counts"]["skipped"] == 1


def test_xfail_is_not_a_pass(tmp_path):
    body = """
@pytest.mark.gpu
@pytest.mark.xfail(reason="known broken")
def test_a():
    assert False
"""
    res, record = run_tier(tmp_path, body)
    assert res.returncode == 1
    assert record["tests"]["test_tier.py::test_a"]["outcome"] == "xfailed"


def test_selecting_no_gpu_test_fails(tmp_path):
    res, record = run_tier(tmp_path, "def test_cpu():\n    assert True\n")
    assert res.returncode == 1  # pytest alone would exit 5, which the old script accepted
    assert record["problems"] == ["no gpu test was selected"]


def test_a_module_skipped_while_collecting_fails(tmp_path):
    body = 'pytest.importorskip("a_module_that_does_not_exist")\n' + PASSING
    res, record = run_tier(tmp_path, body)
    assert res.returncode == 1
    assert any("skipped while collecting" in p for p in record["problems"])


def test_a_failure_keeps_pytests_exit_code_and_is_recorded(tmp_path):
    res, record = run_tier(tmp_path, PASSING + FAILING)
    assert res.returncode == 1
    assert record["tests"]["test_tier.py::test_fails"]["outcome"] == "failed"
    assert record["counts"]["passed"] == 2


def test_tests_left_unrun_by_a_stop_are_problems(tmp_path):
    body = """
@pytest.mark.gpu
def test_a():
    assert False

@pytest.mark.gpu
def test_b():
    assert True
"""
    res, record = run_tier(tmp_path, body, "-x")
    assert res.returncode == 1
    assert record["tests"]["test_tier.py::test_b"]["outcome"] == "not run"
    assert "not run: test_tier.py::test_b" in record["problems"]


def test_collect_only_is_left_alone(tmp_path):
    res, _ = run_tier(tmp_path, PASSING, "--collect-only")
    assert res.returncode == 0, res.stdout
