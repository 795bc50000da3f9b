"""Small fake wheels for the bundle tests."""

from __future__ import annotations

import base64
import hashlib
import zipfile
from pathlib import Path


def record_hash(data: bytes) -> str:
    return "sha256=" + base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()


def make_wheel(
    folder: Path,
    name: str,
    version: str,
    files: dict[str, bytes],
    requires: tuple[str, ...] = (),
    tag: str = "py3-none-any",
) -> Path:
    """A valid wheel (METADATA, WHEEL, RECORD with hashes), deflate-compressed like real ones."""
    dist = f"{name.replace('-', '_')}-{version}"
    meta = f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n"
    meta += "".join(f"Requires-Dist: {r}\n" for r in requires)
    wheel = f"Wheel-Version: 1.0\nGenerator: test\nRoot-Is-Purelib: true\nTag: {tag}\n"
    content = {**files, f"{dist}.dist-info/METADATA": meta.encode()}
    content[f"{dist}.dist-info/WHEEL"] = wheel.encode()
    record = "".join(f"{n},{record_hash(b)},{len(b)}\n" for n, b in content.items())
    record += f"{dist}.dist-info/RECORD,,\n"
    path = folder / f"{dist}-{tag}.whl"
    folder.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for n, b in content.items():
            z.writestr(n, b)
        z.writestr(f"{dist}.dist-info/RECORD", record)
    return path


def read_record(path: Path) -> dict[str, tuple[str, str]]:
    with zipfile.ZipFile(path) as z:
        info = next(n for n in z.namelist() if n.endswith(".dist-info/RECORD"))
        rows = [line.split(",") for line in z.read(info).decode().splitlines() if line]
    return {r[0]: (r[1], r[2]) for r in rows}
