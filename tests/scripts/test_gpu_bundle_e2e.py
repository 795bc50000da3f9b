"""A real bundle, built and installed into a stand-in for the bare CUDA machine (slow).

The bundle is built for this machine's CPython (3.11) instead of the device's 3.12, so that it can
be installed and run here; everything else (selection, trimming, xz, manifest, the install path of
gpu_check.sh) is what the device gets. The first run downloads the wheels (about 150 MB) into
build/gpu_bundle_downloads; later runs reuse them.
"""

from __future__ import annotations

import json
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

from tests.scripts.conftest import ROOT, load_script
from tests.scripts.fake_bare import bare_python, make_bare_site

pytestmark = pytest.mark.slow
PYVER = f"{sys.version_info[0]}.{sys.version_info[1]}"
SMOKE_TASKS = ("StackAtTarget-v0", "StowHammer-v0", "StackCube-v1")


def run(cmd, timeout=900, **kw):
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, **kw)
    return res


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """(bundle folder, manifest) of a real build."""
    gpu_bundle = load_script("gpu_bundle")
    out = tmp_path_factory.mktemp("bundle") / "gpu_bundle"
    cmd = [sys.executable, str(ROOT / "scripts/gpu_bundle.py"), "--out", str(out)]
    cmd += ["--python-version", PYVER, "--no-debs", "--no-carry-check", "--xz-preset", "0"]
    res = run(cmd, cwd=ROOT)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    return out, json.loads((out / gpu_bundle.MANIFEST).read_text())


@pytest.fixture(scope="module")
def installed(built, tmp_path_factory):
    """(bare python, site folder) after gpu_check.sh --install-only."""
    gpu_bundle = load_script("gpu_bundle")
    root = tmp_path_factory.mktemp("bare")
    make_bare_site(gpu_bundle, root / "image", Path(sysconfig.get_paths()["purelib"]))
    py = bare_python(root, root / "image")
    cmd = ["bash", str(ROOT / "scripts/gpu_check.sh"), "--python", py, "--bundle", str(built[0])]
    res = run([*cmd, "--install-only", str(root / "install")], cwd=ROOT)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "installed into" in res.stdout
    return py, root / "install" / "site"


def test_the_manifest_describes_the_files(built):
    out, manifest = built
    load = load_script("gpu_bundle_check")
    load.verify_bundle(out, manifest, PYVER)  # sizes and sha256 of every file
    total = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    assert total <= 60 * (1 << 20)
    by_package = {e["package"]: e for e in manifest["files"]}
    assert {"mani-skill", "sapien", "gymnasium", "tyro", "league-ms"} <= set(by_package)
    assert by_package["mani-skill"]["trimmed_bytes"] > 150 * (1 << 20)
    assert by_package["sapien"]["trimmed_files"] > 0
    assert {"ompl", "pin"} <= set(manifest["left_out"])


def test_the_trimmed_maniskill_keeps_the_panda_only(built, tmp_path):
    import lzma

    out, manifest = built
    entry = next(e for e in manifest["files"] if e["package"] == "mani-skill")
    wheel = tmp_path / entry["wheel"]
    wheel.write_bytes(lzma.decompress((out / entry["path"]).read_bytes()))
    names = zipfile.ZipFile(wheel).namelist()
    robots = {n.split("/")[3] for n in names if n.startswith("mani_skill/assets/robots/")}
    assert robots == {"panda"}
    assert not any(n.endswith(".hdr") for n in names)
    assert "mani_skill/utils/scene_builder/table/assets/table.glb" in names


def test_the_bundle_alone_runs_the_tasks(installed, tmp_path):
    py, site = installed
    code = f"""
import gymnasium as gym, league_ms, mani_skill, sapien
import mani_skill.envs, tasks
assert league_ms.__file__.startswith({str(site)!r}), league_ms.__file__
assert mani_skill.__file__.startswith({str(site)!r}), mani_skill.__file__
for env_id in {SMOKE_TASKS!r}:
    kw = dict(obs_mode="state", render_backend="none")
    if env_id == "StackCube-v1":
        kw |= dict(robot_uids="panda", control_mode="pd_ee_target_delta_pose")
    env = gym.make(env_id, **kw)
    env.reset(seed=0)
    for _ in range(2):
        env.step(env.action_space.sample())
    env.close()
    print("ok", env_id)
"""
    # from a folder outside the checkout, with the bundle's site folder only
    env = {"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin"}
    res = run([py, "-c", code], cwd=tmp_path, env=env)
    assert res.returncode == 0, res.stdout + res.stderr[-3000:]
    assert res.stdout.split() == [w for t in SMOKE_TASKS for w in ("ok", t)]


def test_the_gpu_tier_collects_with_the_bundle(installed, tmp_path):
    py, site = installed
    tools = str(ROOT / "scripts/gpu_bundle_check.py")
    files = run([py, tools, "gpu-test-files", "--without-motion"], cwd=ROOT).stdout.split()
    assert files
    cmd = [py, "-m", "pytest", "--collect-only", "-q", "-m", "gpu", "-o", "addopts="]
    cmd += ["-p", "tests.gpu_guard", "-p", "no:cacheprovider", *files]
    env = {"PYTHONPATH": f"{ROOT}:{site}", "PATH": "/usr/bin:/bin"}
    res = run(cmd, cwd=ROOT, env=env)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-2000:]
    assert "error" not in res.stdout.splitlines()[-1]


def test_bench_sim_writes_json(installed, tmp_path):
    py, site = installed
    out = tmp_path / "bench.json"
    cmd = [py, str(ROOT / "scripts/gpu_bundle_check.py"), "bench-sim", "--json", str(out), "--"]
    cmd += ["--backend", "cpu", "--tasks", *SMOKE_TASKS, "--steps", "3", "--rounds", "1"]
    cmd += ["--episode-steps", "2", "--out", str(tmp_path / "bench.md")]
    res = run(cmd, cwd=ROOT, env={"PYTHONPATH": f"{ROOT}:{site}", "PATH": "/usr/bin:/bin"})
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    record = json.loads(out.read_text())
    assert [r["task"] for r in record["rows"]] == list(SMOKE_TASKS)
    assert all(r["steps_per_s"] > 0 for r in record["rows"])
    assert record["command"].startswith("league-ms bench sim --backend cpu")


def test_the_whole_check_fails_on_a_cpu_machine_because_the_tier_skips(built, installed, tmp_path):
    """With the CUDA probe skipped (test-only), every gpu test skips here: the check must fail on
    that alone, and say so, not pass as the old script did."""
    py, _ = installed
    out = tmp_path / "out"
    cmd = ["bash", str(ROOT / "scripts/gpu_check.sh"), "--python", py, "--bundle", str(built[0])]
    env = {"PATH": "/usr/bin:/bin", "GPU_CHECK_UNSAFE_SKIP_CUDA_PROBE": "1", "HOME": str(tmp_path)}
    res = run([*cmd, str(out)], cwd=ROOT, env=env)
    assert res.returncode == 1, res.stdout[-3000:] + res.stderr[-3000:]
    record = json.loads((out / "gpu_check.json").read_text())
    parts = {p["name"]: p for p in record["parts"]}
    assert parts["install"]["ok"] is True
    assert parts["tests"]["ok"] is False and "skipped" in parts["tests"]["note"]
    assert parts["bench"]["ok"] is False  # no CUDA device for physx_cuda
    assert record["tests"]["counts"]["skipped"] > 0
    assert "tests/motion/test_gpu.py" in record["left_out_test_files"]
    assert "gpu_check: FAILED" in res.stdout
    assert sorted(p.name for p in out.iterdir()) == [
        "bench_sim_gpu.log",
        "gpu_check.json",
        "gpu_tests.json",
        "gpu_tests.log",
    ]
