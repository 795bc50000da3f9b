"""scripts/gpu_bundle_check.py: the pieces gpu_check.sh runs on the CUDA machine."""

from __future__ import annotations

import hashlib
import json
import lzma
import sys

import pytest

from tests.scripts.wheels import make_wheel

# -------------------------------------------------------------------- pytest summary lines


@pytest.mark.parametrize(
    ("text", "counts", "why"),
    [
        ("===== 12 passed in 80.10s (0:01:20) =====", {"passed": 12}, None),
        (
            "== 3 passed, 1 skipped, 2 deselected in 1.23s ==",
            {"passed": 3, "skipped": 1, "deselected": 2},
            "1 skipped",
        ),
        ("18 skipped, 103 deselected in 6.68s", {"skipped": 18, "deselected": 103}, "18 skipped"),
        (
            "=== 1 failed, 2 passed, 1 error, 3 warnings in 3.00s ===",
            {"failed": 1, "passed": 2, "errors": 1, "warnings": 3},
            "1 failed, 1 errors",
        ),
        ("== 2 passed, 1 xfailed in 1.00s ==", {"passed": 2, "xfailed": 1}, "1 xfailed"),
        ("== 2 passed, 1 xpassed in 1.00s ==", {"passed": 2, "xpassed": 1}, None),
        ("====== no tests ran in 0.01s ======", {}, "no test passed"),
        ("=== 5 deselected in 0.20s ===", {"deselected": 5}, "no test passed"),
    ],
)
def test_summary_lines(gpu_tools, text, counts, why):
    log = "tests/a.py::test_x PASSED\nsome output mentioning 3 skipped things\n" + text + "\n"
    got = gpu_tools.parse_pytest_summary(log)
    assert {k: v for k, v in got.items() if v} == counts
    assert gpu_tools.judge_summary(got) == why


def test_a_log_without_a_summary_fails(gpu_tools):
    log = "collected 18 items\ntests/a.py::test_x PASSED\n"  # killed mid-run
    assert gpu_tools.parse_pytest_summary(log) is None
    assert "no pytest summary" in gpu_tools.judge_summary(None)


def test_the_last_summary_line_counts(gpu_tools):
    log = "== 4 passed in 1.0s ==\nrerun:\n== 1 passed, 3 skipped in 2.0s ==\n"
    assert gpu_tools.judge_summary(gpu_tools.parse_pytest_summary(log)) == "3 skipped"


def test_summary_command_exit_code(gpu_tools, tmp_path, capsys):
    log = tmp_path / "gpu_tests.log"
    log.write_text("== 7 passed in 9.0s ==\n")
    assert gpu_tools.main(["summary", str(log)]) == 0
    log.write_text("== 6 passed, 1 skipped in 9.0s ==\n")
    assert gpu_tools.main(["summary", str(log)]) == 1
    out = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [o["ok"] for o in out] == [True, False]


# -------------------------------------------------------------------- which files hold gpu tests


def test_gpu_test_files_and_the_motion_stack(gpu_tools, tmp_path):
    files = {
        "tests/a/test_gpu.py": "import pytest\npytestmark = pytest.mark.gpu\n",
        "tests/b/test_plans.py": "@pytest.mark.gpu\ndef test_x(): ...\n",
        "tests/m/test_gpu.py": "from league_ms.motion import (\n  X,\n)\n@pytest.mark.gpu\n",
        "tests/m/test_ompl.py": "import ompl\npytestmark = [pytest.mark.gpu]\n",
        "tests/c/test_cpu.py": "def test_y(): ...  # mentions gpu but no mark\n",
        "tests/c/helpers.py": "pytest.mark.gpu\n",
    }
    for rel, text in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    every, none_left = gpu_tools.gpu_test_files(tmp_path, without_motion=False)
    assert every == [
        "tests/a/test_gpu.py",
        "tests/b/test_plans.py",
        "tests/m/test_gpu.py",
        "tests/m/test_ompl.py",
    ]
    assert none_left == {}
    run, left = gpu_tools.gpu_test_files(tmp_path, without_motion=True)
    assert run == ["tests/a/test_gpu.py", "tests/b/test_plans.py"]
    assert set(left) == {"tests/m/test_gpu.py", "tests/m/test_ompl.py"}
    assert all("motion stack" in why for why in left.values())


def test_the_repository_has_gpu_tests_to_run(gpu_tools):
    run, left = gpu_tools.gpu_test_files(gpu_tools.ROOT, without_motion=True)
    assert run, "no test file holds gpu tests: the check would have nothing to run"
    assert "tests/motion/test_gpu.py" in left


# -------------------------------------------------------------------- bundle verification


def sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


@pytest.fixture
def bundle(tmp_path):
    """A one-wheel bundle laid out and described as scripts/gpu_bundle.py writes it."""
    wheel = make_wheel(tmp_path / "src", "tiny-pkg", "1.0", {"tiny_pkg/__init__.py": b"X = 1\n"})
    data = wheel.read_bytes()
    root = tmp_path / "bundle"
    (root / "wheels").mkdir(parents=True)
    xz = lzma.compress(data, preset=0)
    (root / "wheels" / f"{wheel.name}.xz").write_bytes(xz)
    entry = {
        "path": f"wheels/{wheel.name}.xz",
        "kind": "wheel",
        "package": "tiny-pkg",
        "version": "1.0",
        "bytes": len(xz),
        "sha256": sha(xz),
        "wheel": wheel.name,
        "wheel_sha256": sha(data),
    }
    manifest = {
        "format": 1,
        "python_version": f"{sys.version_info[0]}.{sys.version_info[1]}",
        "project": {"commit": "0123456789abcdef", "dirty": False},
        "files": [entry],
    }
    (root / "manifest.json").write_text(json.dumps(manifest))
    return root


def test_unpack_gives_back_the_wheel(gpu_tools, bundle, tmp_path, capsys):
    record = tmp_path / "bundle.json"
    assert gpu_tools.unpack(bundle, tmp_path / "work", record) == 0
    (wheel,) = (tmp_path / "work" / "wheels").glob("*.whl")
    assert wheel.name == "tiny_pkg-1.0-py3-none-any.whl"
    assert json.loads(record.read_text())["wheels"] == {"tiny-pkg": "1.0"}
    assert "bundle ok: 1 wheels" in capsys.readouterr().out


def test_unpack_refuses_a_truncated_file(gpu_tools, bundle, tmp_path, capsys):
    (xz,) = (bundle / "wheels").glob("*.xz")
    xz.write_bytes(xz.read_bytes()[:-10])
    assert gpu_tools.unpack(bundle, tmp_path / "work") == gpu_tools.BAD_BUNDLE
    assert "does not match its manifest entry" in capsys.readouterr().err


def test_unpack_refuses_a_missing_file(gpu_tools, bundle, tmp_path, capsys):
    next((bundle / "wheels").glob("*.xz")).unlink()
    assert gpu_tools.unpack(bundle, tmp_path / "work") == gpu_tools.BAD_BUNDLE
    assert "is missing (was the bundle carried whole?)" in capsys.readouterr().err


def test_unpack_refuses_another_python(gpu_tools, bundle, tmp_path, capsys):
    manifest = json.loads((bundle / "manifest.json").read_text())
    manifest["python_version"] = "3.99"
    (bundle / "manifest.json").write_text(json.dumps(manifest))
    assert gpu_tools.unpack(bundle, tmp_path / "work") == gpu_tools.BAD_BUNDLE
    err = capsys.readouterr().err
    assert "wheels for Python 3.99" in err and "--python-version" in err


def test_unpack_needs_a_manifest(gpu_tools, tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert gpu_tools.unpack(tmp_path / "empty", tmp_path / "work") == gpu_tools.BAD_BUNDLE
    assert "manifest.json is missing" in capsys.readouterr().err


# -------------------------------------------------------------------- CUDA probe and the report


def test_probe_refuses_this_cpu_torch_in_one_line(gpu_tools, capsys):
    import torch

    if torch.cuda.is_available():
        pytest.fail("this test expects a machine without CUDA (the probe would pass here)")
    assert gpu_tools.probe_cuda(None) == gpu_tools.REFUSED
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("gpu_check: refused: torch ")
    assert "has no CUDA device" in lines[0] and captured.out == ""


def write_parts(work, rows):
    work.mkdir(parents=True, exist_ok=True)
    (work / "parts.tsv").write_text("".join("\t".join(map(str, r)) + "\n" for r in rows))


def test_report_passes_only_when_every_part_did(gpu_tools, tmp_path, capsys):
    out, work = tmp_path / "out", tmp_path / "work"
    out.mkdir()
    (out / "bench_sim_gpu.json").write_text(json.dumps({"rows": [{"task": "StackCube-v1"}]}))
    write_parts(work, [("probe", 0, 3, 20, ""), ("tests", 0, 100, 170, ""), ("bench", 0, 60, 75)])
    assert gpu_tools.report(out / "gpu_check.json", work, started=0) == 0
    record = json.loads((out / "gpu_check.json").read_text())
    assert record["ok"] is True
    assert [p["name"] for p in record["parts"]] == ["probe", "tests", "bench"]
    assert record["bench_sim"]["rows"][0]["task"] == "StackCube-v1"
    assert "gpu_check: OK" in capsys.readouterr().out

    write_parts(work, [("probe", 0, 3, 20, ""), ("tests", 1, 100, 170, "18 skipped")])
    assert gpu_tools.report(out / "gpu_check.json", work, started=0) == 1
    assert json.loads((out / "gpu_check.json").read_text())["ok"] is False
    assert "FAILED: tests (18 skipped)" in capsys.readouterr().out


def test_report_with_no_parts_fails(gpu_tools, tmp_path):
    write_parts(tmp_path / "work", [])
    assert gpu_tools.report(tmp_path / "gpu_check.json", tmp_path / "work", started=0) == 1
