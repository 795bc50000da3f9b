from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import torch

from league_ms.skills.checkpoint import (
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
