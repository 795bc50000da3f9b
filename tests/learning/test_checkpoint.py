from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import torch

from league_ms.learning.checkpoint import (
    MAGIC,
    CheckpointCorruptError,
    CheckpointError,
    CheckpointTruncatedError,
    CheckpointVersionError,
    NotACheckpointError,
    load_checkpoint,
    read_header,
    save_checkpoint,
)


def _payload() -> dict:
    g = torch.Generator().manual_seed(3)
    return {
        "w": torch.randn(17, 5, generator=g),
        "nested": {"steps": 12, "name": "Pick", "rng": g.get_state(), "xs": [1.5, 2.5]},
    }


def test_round_trip_restores_tensors_and_scalars(tmp_path: Path) -> None:
    path = save_checkpoint(tmp_path / "a.ckpt", _payload(), kind="test")
    out = load_checkpoint(path, kind="test")
    ref = _payload()
    assert torch.equal(out["w"], ref["w"])
    assert out["nested"]["steps"] == 12 and out["nested"]["name"] == "Pick"
    assert torch.equal(out["nested"]["rng"], ref["nested"]["rng"])
    header = read_header(path)
    assert header.kind == "test" and header.payload_bytes > 0 and len(header.sha256) == 64
    assert [p.name for p in tmp_path.iterdir()] == ["a.ckpt"]  # no temp files left behind


@pytest.mark.parametrize("keep", [5, len(MAGIC) + 10, -1, -100])
def test_truncated_file_is_refused_naming_the_file(tmp_path: Path, keep: int) -> None:
    path = save_checkpoint(tmp_path / "learner.ckpt", _payload(), kind="test")
    raw = path.read_bytes()
    path.write_bytes(raw[:keep])
    with pytest.raises(CheckpointTruncatedError, match=r"learner\.ckpt.*(truncated|ends after)"):
        load_checkpoint(path)


def test_corrupt_payload_is_refused_by_checksum(tmp_path: Path) -> None:
    path = save_checkpoint(tmp_path / "learner.ckpt", _payload(), kind="test")
    raw = bytearray(path.read_bytes())
    raw[-20] ^= 0xFF
    path.write_bytes(bytes(raw))
    with pytest.raises(CheckpointCorruptError, match=r"learner\.ckpt.*checksum mismatch"):
        load_checkpoint(path)


def test_corrupt_header_and_foreign_files_are_refused(tmp_path: Path) -> None:
    path = save_checkpoint(tmp_path / "x.ckpt", _payload(), kind="test")
    raw = path.read_bytes()
    head_end = raw.index(b"\n", len(MAGIC))
    path.write_bytes(MAGIC + b"{not json" + raw[head_end:])
    with pytest.raises(CheckpointCorruptError, match="unreadable header"):
        load_checkpoint(path)
    other = tmp_path / "model.pt"
    torch.save({"w": torch.zeros(3)}, other)
    with pytest.raises(NotACheckpointError, match=r"model\.pt.*not a league_ms checkpoint"):
        load_checkpoint(other)
    with pytest.raises(CheckpointError, match="does not exist"):
        load_checkpoint(tmp_path / "missing.ckpt")


def test_wrong_kind_and_version_are_refused(tmp_path: Path) -> None:
    path = save_checkpoint(tmp_path / "b.ckpt", _payload(), kind="replay-buffer")
    with pytest.raises(
        CheckpointVersionError, match="'replay-buffer' payload, expected 'sac-train'"
    ):
        load_checkpoint(path, kind="sac-train")
    raw = path.read_bytes().replace(b'"format_version": 1', b'"format_version": 9', 1)
    path.write_bytes(raw)
    with pytest.raises(CheckpointVersionError, match="format version 9"):
        load_checkpoint(path)


def test_failed_save_keeps_the_previous_file(tmp_path: Path) -> None:
    path = save_checkpoint(tmp_path / "c.ckpt", _payload(), kind="test")
    with pytest.raises(Exception):  # noqa: B017 - a lambda cannot be pickled
        save_checkpoint(path, {"bad": lambda: 0}, kind="test")
    assert torch.equal(load_checkpoint(path)["w"], _payload()["w"])
    assert [p.name for p in tmp_path.iterdir()] == ["c.ckpt"]


@dataclasses.dataclass
class _Custom:
    x: int = 1


def test_payload_with_arbitrary_objects_is_not_unpickled(tmp_path: Path) -> None:
    path = save_checkpoint(tmp_path / "d.ckpt", {"obj": _Custom()}, kind="test")
    with pytest.raises(CheckpointCorruptError, match="cannot be unpickled"):
        load_checkpoint(path)


# ------------------------------------------------ header fields and file modes (issue 17)
def test_header_fields_travel_with_the_file_and_cannot_replace_the_formats(tmp_path: Path):
    from league_ms.learning.checkpoint import inspect_checkpoint

    path = save_checkpoint(tmp_path / "w.ckpt", _payload(), "skill-weights", {"operator": "Pick"})
    header, digest = inspect_checkpoint(path)
    assert header.extra == {"operator": "Pick"} and header.kind == "skill-weights"
    import hashlib

    assert digest == hashlib.sha256(path.read_bytes()).hexdigest()
    with pytest.raises(CheckpointError, match=r"\['sha256'\] are the format's own"):
        save_checkpoint(tmp_path / "x.ckpt", _payload(), "k", {"sha256": "forged"})
    assert not (tmp_path / "x.ckpt").exists()


@pytest.mark.parametrize(("umask", "mode"), [(0o022, 0o644), (0o027, 0o640), (0o077, 0o600)])
def test_atomic_writes_honour_the_umask(tmp_path: Path, umask: int, mode: int) -> None:
    """mkstemp makes 0600 files whatever the umask; a shared skill library must be readable."""
    import os

    from league_ms.learning.checkpoint import atomic_write_text

    old = os.umask(umask)
    try:
        text = atomic_write_text(tmp_path / "manifest.json", "{}\n")
        ckpt = save_checkpoint(tmp_path / "w.ckpt", _payload(), "k")
    finally:
        os.umask(old)
    assert text.stat().st_mode & 0o777 == mode
    assert ckpt.stat().st_mode & 0o777 == mode
    assert sorted(p.name for p in tmp_path.iterdir()) == ["manifest.json", "w.ckpt"]  # no .tmp
