"""Atomic, self-checking checkpoint files for learner state, replay buffers and skill weights.

A training run that dies mid-write must never leave a file that later loads as garbage: long
curriculum runs resume from these files and a silently wrong learner state wastes hours. So a
file is written to a temporary sibling, fsync'ed and moved into place with `os.replace` (atomic
on POSIX), and every file carries a header (magic, format version, payload length, SHA-256)
that is verified before a single byte of the payload is unpickled.

File layout::

    b"LEAGUE_MS_CKPT\\n"                                  magic
    {"format_version": 1, "kind": ..., "payload_bytes": n, "sha256": ..., ...}\\n   JSON header
    <n bytes of torch.save payload>

Payloads are loaded with `torch.load(weights_only=True)`: tensors, dicts, lists, tuples and
Python scalars only, so a checkpoint cannot execute code.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

import league_ms

MAGIC = b"LEAGUE_MS_CKPT\n"
FORMAT_VERSION = 1
_MAX_HEADER_BYTES = 64 * 1024


class CheckpointError(RuntimeError):
    """A checkpoint could not be written or read; `path` names the file."""

    def __init__(self, path: str | os.PathLike[str], message: str) -> None:
        self.path = Path(path)
        super().__init__(f"checkpoint {self.path}: {message}")


class NotACheckpointError(CheckpointError):
    """The file does not start with the league_ms checkpoint magic."""


class CheckpointTruncatedError(CheckpointError):
    """The file ends before the header or the payload is complete (an interrupted copy/write)."""


class CheckpointCorruptError(CheckpointError):
    """The payload's checksum does not match the header, or the header is unreadable."""


class CheckpointVersionError(CheckpointError):
    """The file was written with a format version or kind this code does not read."""


@dataclass(frozen=True)
class CheckpointHeader:
    """What the header of a checkpoint file says about its payload."""

    format_version: int
    kind: str
    payload_bytes: int
    sha256: str
    league_ms_version: str
    extra: dict[str, Any] = field(default_factory=dict)
    """What the writer added to the header (`save_checkpoint(header=...)`): a skill's weights
    name their operator and observation layout, so a file moved under another skill's name is
    refused. Empty for files written before."""


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write `data` to `path` so that readers see either the old file or the complete new one.

    tmp file in the same directory -> write -> flush -> fsync -> os.replace -> fsync(directory).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        # mkstemp creates 0600 whatever the umask; the file gets the mode open() would give it,
        # so a shared skill library or run directory is readable as the umask says
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp_name, path)
    except BaseException:
        Path(tmp_name).unlink(missing_ok=True)
        raise
    try:
        dir_fd = os.open(path.parent, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return path
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)
    return path


def _umask() -> int:
    """The process umask, read without changing it where Linux reports it (os.umask can only
    be read by setting it, which would race with other threads creating files)."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


_HEADER_FIELDS = ("format_version", "kind", "payload_bytes", "sha256", "league_ms_version")


def save_checkpoint(
    path: str | os.PathLike[str],
    payload: Mapping[str, Any],
    kind: str,
    header: Mapping[str, Any] | None = None,
) -> Path:
    """Serialise `payload` (tensors, dicts, lists, scalars) atomically under a checked header.

    `kind` says what the payload is ("sac-train", "replay-buffer", "skill-weights", ...) so that
    loading a buffer file where a learner is expected fails with a clear message. `header`:
    JSON-able fields repeated in the header (`CheckpointHeader.extra`), readable without
    unpickling the payload.
    """
    buf = io.BytesIO()
    torch.save(dict(payload), buf)
    body = buf.getvalue()
    clash = sorted(set(header or {}) & set(_HEADER_FIELDS))
    if clash:
        raise CheckpointError(path, f"header fields {clash} are the format's own")
    header = {
        **(header or {}),
        "format_version": FORMAT_VERSION,
        "kind": kind,
        "payload_bytes": len(body),
        "sha256": hashlib.sha256(body).hexdigest(),
        "league_ms_version": league_ms.__version__,
    }
    head = json.dumps(header, sort_keys=True).encode("utf-8") + b"\n"
    return atomic_write_bytes(path, MAGIC + head + body)


def _split(path: Path, raw: bytes) -> tuple[CheckpointHeader, bytes]:
    if not raw.startswith(MAGIC):
        if MAGIC.startswith(raw):
            raise CheckpointTruncatedError(
                path, f"file ends after {len(raw)} bytes, inside the magic"
            )
        raise NotACheckpointError(path, "not a league_ms checkpoint (missing LEAGUE_MS_CKPT magic)")
    end = raw.find(b"\n", len(MAGIC), len(MAGIC) + _MAX_HEADER_BYTES)
    if end < 0:
        if len(raw) < len(MAGIC) + _MAX_HEADER_BYTES:
            raise CheckpointTruncatedError(
                path, f"file ends after {len(raw)} bytes, inside the header"
            )
        raise CheckpointCorruptError(path, "header line is longer than 64 KiB")
    try:
        fields = json.loads(raw[len(MAGIC) : end].decode("utf-8"))
        header = CheckpointHeader(
            format_version=int(fields["format_version"]),
            kind=str(fields["kind"]),
            payload_bytes=int(fields["payload_bytes"]),
            sha256=str(fields["sha256"]),
            league_ms_version=str(fields.get("league_ms_version", "unknown")),
            extra={k: v for k, v in fields.items() if k not in _HEADER_FIELDS},
        )
    except (ValueError, KeyError, TypeError, UnicodeDecodeError) as e:
        raise CheckpointCorruptError(path, f"unreadable header ({e})") from e
    if header.format_version != FORMAT_VERSION:
        raise CheckpointVersionError(
            path,
            f"format version {header.format_version}; this league_ms reads {FORMAT_VERSION}",
        )
    body = raw[end + 1 :]
    if len(body) < header.payload_bytes:
        raise CheckpointTruncatedError(
            path, f"payload has {len(body)} of {header.payload_bytes} bytes (file is truncated)"
        )
    if len(body) > header.payload_bytes:
        raise CheckpointCorruptError(
            path, f"payload has {len(body)} bytes, header says {header.payload_bytes}"
        )
    digest = hashlib.sha256(body).hexdigest()
    if digest != header.sha256:
        raise CheckpointCorruptError(
            path,
            f"payload checksum mismatch (sha256 {digest[:12]}..., header {header.sha256[:12]}...)",
        )
    return header, body


def read_header(path: str | os.PathLike[str]) -> CheckpointHeader:
    """Verify a checkpoint file completely (length and checksum) and return its header."""
    path = Path(path)
    return _split(path, _read(path))[0]


def inspect_checkpoint(path: str | os.PathLike[str]) -> tuple[CheckpointHeader, str]:
    """Verify a checkpoint file completely and return its header and the SHA-256 of the whole
    file (what a skill manifest records), reading it once."""
    path = Path(path)
    raw = _read(path)
    return _split(path, raw)[0], hashlib.sha256(raw).hexdigest()


def _read(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except FileNotFoundError as e:
        raise CheckpointError(path, "file does not exist") from e
    except OSError as e:
        raise CheckpointError(path, f"cannot be read ({e})") from e


def load_checkpoint(
    path: str | os.PathLike[str],
    kind: str | None = None,
    map_location: str | torch.device | None = "cpu",
) -> dict[str, Any]:
    """Load a payload written by `save_checkpoint`, refusing truncated, corrupt or foreign files.

    With `kind`, a file of another kind is refused too. Tensors land on `map_location`.
    """
    path = Path(path)
    header, body = _split(path, _read(path))
    if kind is not None and header.kind != kind:
        raise CheckpointVersionError(path, f"holds a {header.kind!r} payload, expected {kind!r}")
    try:
        payload = torch.load(io.BytesIO(body), map_location=map_location, weights_only=True)
    except Exception as e:  # torch raises several unrelated types for bad pickles
        raise CheckpointCorruptError(path, f"payload cannot be unpickled ({e})") from e
    if not isinstance(payload, dict):
        raise CheckpointCorruptError(path, f"payload is a {type(payload).__name__}, not a dict")
    return payload
