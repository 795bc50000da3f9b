"""scripts/gpu_bundle.py: what goes into the offline GPU bundle, on small fake wheels."""

from __future__ import annotations

import lzma
import subprocess
import sys
import zipfile

import pytest

from tests.scripts.wheels import make_wheel, read_record, record_hash

URDF = b"""<robot name="panda">
  <link name="link0"><visual><geometry>
    <mesh filename="franka_description/meshes/visual/link0.glb"/></geometry></visual>
  <collision><geometry><mesh filename="franka_description/meshes/collision/link0.stl"/>
  </geometry></collision></link>
</robot>"""

PANDA = "mani_skill/assets/robots/panda/"
KEPT = {
    "mani_skill/__init__.py": b"",
    "mani_skill/agents/robots/fetch/fetch.py": b"# code of another robot stays",
    PANDA + "panda_v2.urdf": URDF,
    PANDA + "panda_v2.srdf": b"<robot/>",
    PANDA + "franka_description/meshes/visual/link0.glb": b"glb" * 100,
    PANDA + "franka_description/meshes/collision/link0.stl": b"stl" * 50,
    PANDA + "franka_description/meshes/collision/link0.stl.convex.stl": b"cvx",
    "mani_skill/assets/partnet_mobility/meta/info_cabinet_drawer_train.json": b"{}",
    "mani_skill/utils/scene_builder/table/scene_builder.py": b"# table",
    "mani_skill/utils/scene_builder/table/assets/table.glb": b"table" * 40,
    "mani_skill/utils/building/assets/grid_texture.png": b"png",
    "mani_skill/utils/visualization/UbuntuSansMono-Regular.ttf": b"font",
    "mani_skill/envs/tasks/humanoid/transport_box.py": b"# code",
}
DROPPED = {
    PANDA + "panda_v3.urdf": b"<robot/>",
    PANDA + "realsense2_description/meshes/d415.stl": b"d415" * 1000,
    "mani_skill/assets/robots/fetch/fetch.urdf": b"<robot/>",
    "mani_skill/assets/environment_maps/default.hdr": b"hdr" * 5000,
    "mani_skill/utils/scene_builder/replicacad/autumn_field_puresky_4k.hdr": b"sky" * 3000,
    "mani_skill/utils/scene_builder/table/assets/Dining_Table_204_1.glb": b"dining",
    "mani_skill/utils/building/assets/floor_tiles_06_diff_2k_aligned.png": b"tiles" * 100,
    "mani_skill/envs/tasks/humanoid/assets/apple_1.glb": b"apple",
}


@pytest.fixture
def maniskill_wheel(tmp_path):
    return make_wheel(tmp_path / "in", "mani_skill", "3.0.1", {**KEPT, **DROPPED})


def trim(gpu_bundle, src, dst_dir):
    with zipfile.ZipFile(src) as z:
        keep = gpu_bundle.maniskill_keep(z.namelist(), z.read)
    return gpu_bundle.repack_wheel(src, dst_dir / src.name, keep, note="test")


def test_maniskill_trim_keeps_the_panda_the_table_and_code(gpu_bundle, maniskill_wheel, tmp_path):
    rp = trim(gpu_bundle, maniskill_wheel, tmp_path / "out")
    with zipfile.ZipFile(rp.path) as z:
        names = set(z.namelist())
        stored = {i.compress_type for i in z.infolist()}
        note = z.read("mani_skill-3.0.1.dist-info/LEAGUE_MS_TRIMMED.txt").decode()
    content = {n for n in names if ".dist-info/" not in n}
    assert content == set(KEPT)
    assert rp.dropped == sorted(DROPPED)
    assert rp.dropped_bytes == sum(len(b) for b in DROPPED.values())
    assert stored == {zipfile.ZIP_STORED}  # xz compresses stored data far better than deflate
    for name in DROPPED:
        assert name in note


def test_the_trimmed_wheels_record_matches_its_files(gpu_bundle, maniskill_wheel, tmp_path):
    rp = trim(gpu_bundle, maniskill_wheel, tmp_path / "out")
    record = read_record(rp.path)
    with zipfile.ZipFile(rp.path) as z:
        for name in z.namelist():
            if name.endswith("/RECORD"):
                assert record[name] == ("", "")
                continue
            data = z.read(name)
            assert record[name] == (record_hash(data), str(len(data))), name
    assert not set(DROPPED) & set(record)


def test_the_trimmed_wheel_installs_with_pip_offline(gpu_bundle, maniskill_wheel, tmp_path):
    rp = trim(gpu_bundle, maniskill_wheel, tmp_path / "out")
    site = tmp_path / "site"
    cmd = [sys.executable, "-m", "pip", "install", "-q", "--no-index", "--no-deps"]
    res = subprocess.run([*cmd, "--target", str(site), str(rp.path)], capture_output=True)
    assert res.returncode == 0, res.stderr.decode()
    assert (site / PANDA / "franka_description/meshes/visual/link0.glb").is_file()
    assert not (site / "mani_skill/assets/environment_maps/default.hdr").exists()


def test_the_repack_is_reproducible(gpu_bundle, maniskill_wheel, tmp_path):
    a = trim(gpu_bundle, maniskill_wheel, tmp_path / "a").path.read_bytes()
    b = trim(gpu_bundle, maniskill_wheel, tmp_path / "b").path.read_bytes()
    assert a == b  # so that the xz cache can reuse an earlier compression


def test_a_mesh_the_panda_urdf_needs_must_not_be_trimmed(gpu_bundle, tmp_path):
    files = dict(KEPT)
    del files[PANDA + "franka_description/meshes/collision/link0.stl"]
    src = make_wheel(tmp_path, "mani_skill", "3.0.1", files)
    with zipfile.ZipFile(src) as z, pytest.raises(gpu_bundle.BundleError, match=r"link0\.stl"):
        gpu_bundle.maniskill_keep(z.namelist(), z.read)


def test_the_panda_urdf_must_exist(gpu_bundle, tmp_path):
    files = {k: v for k, v in KEPT.items() if not k.endswith("panda_v2.urdf")}
    src = make_wheel(tmp_path, "mani_skill", "3.0.1", files)
    with zipfile.ZipFile(src) as z, pytest.raises(gpu_bundle.BundleError, match=r"panda_v2\.urdf"):
        gpu_bundle.maniskill_keep(z.namelist(), z.read)


def test_sapien_trim_keeps_what_its_libraries_link(gpu_bundle):
    names = [
        "sapien/__init__.py",
        "sapien/pysapien.cpython-312-x86_64-linux-gnu.so",
        "sapien/oidn_library/libOpenImageDenoise.so.2.0.1",
        "sapien/oidn_library/libOpenImageDenoise_core.so.2.0.1",
        "sapien/oidn_library/libOpenImageDenoise_device_cuda.so.2.0.1",
        "sapien/vulkan_library/libvulkan.so.1.3.224",
        "sapien/vulkan_library/libvulkan.1.3.290.dylib",
        "sapien/vulkan_shader/minimal/gbuffer.frag",
        "sapien/include/vulkan/vulkan.hpp",
        "sapien/sensor/assets/patterns/d415.png",
        "sapien/sensor/stereodepth.py",
        "sapien.libs/libsvulkan2.so",
    ]
    keep = gpu_bundle.sapien_keep(names, lambda n: b"")
    dropped = {n for n in names if not keep(n)}
    assert dropped == {
        "sapien/oidn_library/libOpenImageDenoise_device_cuda.so.2.0.1",
        "sapien/vulkan_library/libvulkan.1.3.290.dylib",
        "sapien/include/vulkan/vulkan.hpp",
        "sapien/sensor/assets/patterns/d415.png",
    }


def test_requirements_are_bundled_in_the_image_or_left_out_with_a_reason(gpu_bundle):
    requires = {
        "mani-skill": [
            "gymnasium>=1.0",
            "numpy",
            "mplib",
            "importlib_resources; python_version < '3.9'",
            "pytest; extra == 'dev'",
            "brand-new-dependency>=2",
        ],
        "tyro": ["typeguard>=5"],
    }
    got = gpu_bundle.classify_requirements(
        requires, {"gymnasium": "1.4.0", "typeguard": "4.7.0"}, "3.12"
    )
    assert got.unclassified == [("mani-skill", "brand-new-dependency>=2")]
    assert got.version_conflicts == ["tyro needs typeguard>=5, bundle has typeguard 4.7.0"]
    assert got.left_out == {"mplib": ["mani-skill"]}
    assert set(got.needed) == {"gymnasium", "numpy", "typeguard"}


def test_markers_are_read_for_the_target_python(gpu_bundle):
    reqs = {"x": ["brand-new-dependency; python_version < '3.12'"]}
    assert gpu_bundle.classify_requirements(reqs, {}, "3.12").unclassified == []
    assert gpu_bundle.classify_requirements(reqs, {}, "3.11").unclassified == [
        ("x", "brand-new-dependency; python_version < '3.12'")
    ]


def test_nothing_is_both_bundled_and_expected_in_the_image(gpu_bundle):
    assert not set(gpu_bundle.BUNDLED) & gpu_bundle.BARE_IMAGE_PACKAGES
    assert not set(gpu_bundle.NOT_BUNDLED) & set(gpu_bundle.BUNDLED)
    assert set(gpu_bundle.KEEP_RULES) <= set(gpu_bundle.BUNDLED)


@pytest.mark.parametrize(
    ("filename", "fits_312", "fits_311"),
    [
        ("sapien-3.0.3-cp312-cp312-manylinux_2_28_x86_64.whl", True, False),
        ("sapien-3.0.3-cp311-cp311-manylinux_2_28_x86_64.whl", False, True),
        ("ompl-2.0.1-cp312-cp312-manylinux_2_17_x86_64.manylinux2014_x86_64.whl", True, False),
        ("gymnasium-1.4.0-py3-none-any.whl", True, True),
        ("defusedxml-0.7.1-py2.py3-none-any.whl", True, True),
        ("sapien-3.0.3-cp312-cp312-macosx_12_0_arm64.whl", False, False),
        ("pin-4.1.0-0-cp312-cp312-manylinux_2_28_aarch64.whl", False, False),
    ],
)
def test_wheel_tags(gpu_bundle, filename, fits_312, fits_311):
    wn = gpu_bundle.WheelName.parse(filename)
    assert (wn.fits("3.12"), wn.fits("3.11")) == (fits_312, fits_311)


def test_find_wheel_picks_the_one_for_the_target_python(gpu_bundle, tmp_path):
    for tag in ("cp311-cp311-manylinux_2_28_x86_64", "cp312-cp312-manylinux_2_28_x86_64"):
        (tmp_path / f"sapien-3.0.3-{tag}.whl").write_bytes(b"")
    (tmp_path / "sapien-3.0.2-cp312-cp312-manylinux_2_28_x86_64.whl").write_bytes(b"")
    got = gpu_bundle.find_wheel(tmp_path, "sapien", "3.0.3", "3.12")
    assert got.name == "sapien-3.0.3-cp312-cp312-manylinux_2_28_x86_64.whl"
    with pytest.raises(gpu_bundle.BundleError, match=r"no sapien==3\.0\.3 wheel for CPython 3\.13"):
        gpu_bundle.find_wheel(tmp_path, "sapien", "3.0.3", "3.13")


def test_size_limits(gpu_bundle):
    mib = gpu_bundle.MIB
    assert gpu_bundle.check_size(40 * mib, 60, 14 * mib) == []
    over_cap = gpu_bundle.check_size(61 * mib, 60, None)
    assert len(over_cap) == 1 and "over the 60 MiB cap" in over_cap[0]
    # 40 MiB fits the cap but not one device call beside a 30 MiB working tree
    carry = gpu_bundle.check_size(40 * mib, 60, 30 * mib)
    assert len(carry) == 1 and "exceed what one device call carries" in carry[0]


def test_xz_cache_reuses_an_identical_input(gpu_bundle, tmp_path):
    src = tmp_path / "w.whl"
    src.write_bytes(b"wheel bytes " * 1000)
    cache = tmp_path / "cache"
    assert gpu_bundle.xz_file(src, tmp_path / "a.xz", 0, cache) is False
    assert gpu_bundle.xz_file(src, tmp_path / "b.xz", 0, cache) is True
    assert lzma.decompress((tmp_path / "b.xz").read_bytes()) == src.read_bytes()
    src.write_bytes(b"other bytes")
    assert gpu_bundle.xz_file(src, tmp_path / "c.xz", 0, cache) is False


def test_tree_size_counts_what_travels_but_not_the_bundle(gpu_bundle, tmp_path):
    def git(*args):
        subprocess.run(["git", *args], cwd=tmp_path, check=True, capture_output=True)

    git("init", "-q")
    (tmp_path / ".gitignore").write_text("ignored/\n")  # 9 bytes, untracked, travels
    (tmp_path / "tracked.txt").write_bytes(b"x" * 100)
    git("add", "tracked.txt")
    (tmp_path / "untracked.txt").write_bytes(b"y" * 50)
    (tmp_path / "ignored").mkdir()
    (tmp_path / "ignored" / "big").write_bytes(b"z" * 5000)
    (tmp_path / "bundle").mkdir()
    (tmp_path / "bundle" / "w.xz").write_bytes(b"w" * 7000)
    got = gpu_bundle.tree_bytes(tmp_path, exclude=[tmp_path / "bundle"])
    assert got == 100 + 50 + 9
    assert gpu_bundle.tree_bytes(tmp_path) == 100 + 50 + 9 + 7000
