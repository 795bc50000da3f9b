#!/usr/bin/env python3
"""Helpers that scripts/gpu_check.sh runs on the CUDA machine (standard library only).

probe-cuda [--info FILE]          exit 3 with one line on stderr unless torch sees a CUDA GPU
unpack --bundle DIR --dest DIR    check a bundle (manifest, sha256, Python), unxz its wheels
gpu-test-files [--without-motion] the test files holding `gpu` tests, one per line
summary LOG                       judge a pytest log's summary line (skips fail it)
bench-sim --json FILE -- ARGS     `league-ms bench sim ARGS`, rows also written as JSON
report --out FILE --work DIR      gather the parts into one JSON; exit 1 unless all passed
"""

from __future__ import annotations

import argparse
import hashlib
import json
import lzma
import os
import re
import shutil
import sys
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
REFUSED = 3
"""Exit code of a refusal: no CUDA, or no torch."""
BAD_BUNDLE = 2
MANIFEST = "manifest.json"
FORMAT = 1

MOTION_IMPORT = re.compile(
    r"^\s*(?:from|import)\s+(?:league_ms\.motion|ompl|pinocchio|coal)\b", re.MULTILINE
)
"""A test file importing the motion stack (OMPL, pinocchio, coal), which the bundle leaves out."""
GPU_MARK = re.compile(r"\bmark\.gpu\b")


def one_line(text: object) -> str:
    return " ".join(str(text).split())


def refuse(msg: str) -> int:
    print(f"gpu_check: refused: {one_line(msg)}", file=sys.stderr)
    return REFUSED


# ---------------------------------------------------------------- probe-cuda


def probe_cuda(info: Path | None) -> int:
    """Refuse, in one line and without a traceback, unless torch can use a CUDA device."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import torch
    except Exception as e:  # ImportError, or a torch that fails while importing
        return refuse(f"torch is not importable by {sys.executable} ({type(e).__name__}: {e})")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            available = torch.cuda.is_available() and torch.cuda.device_count() > 0
        except Exception as e:
            available, caught = False, [*caught, e]
    if not available:
        why = "; ".join(one_line(getattr(w, "message", w)) for w in caught)[:300]
        return refuse(
            f"torch {torch.__version__} at {sys.executable} has no CUDA device (built for CUDA "
            f"{torch.version.cuda or 'none'}{'; ' + why if why else ''}); this check needs a "
            "CUDA GPU"
        )
    try:
        x = torch.ones(8, device="cuda")
        total = float((x * 2).sum().item())
        props = torch.cuda.get_device_properties(0)
    except Exception as e:
        return refuse(f"torch sees CUDA but cannot use it ({type(e).__name__}: {e})")
    if total != 16.0:
        return refuse(f"a CUDA kernel computed {total} instead of 16")
    record = {
        "card": props.name,
        "memory_gib": round(props.total_memory / (1 << 30), 1),
        "devices": torch.cuda.device_count(),
        "torch": torch.__version__,
        "cuda": torch.version.cuda,
        "python": sys.version.split()[0],
        "python_executable": sys.executable,
    }
    line = (
        f"gpu_check: CUDA ok: {record['card']} ({record['memory_gib']} GiB), torch "
        f"{record['torch']}, CUDA {record['cuda']}, Python {record['python']}"
    )
    print(line)
    if info is not None:
        info.write_text(json.dumps(record, indent=1) + "\n")
    return 0


# ---------------------------------------------------------------- unpack


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


class BadBundle(RuntimeError):
    pass


def load_manifest(bundle: Path) -> dict:
    path = bundle / MANIFEST
    if not path.is_file():
        raise BadBundle(f"{path} is missing: build the bundle with scripts/gpu_bundle.py")
    manifest = json.loads(path.read_text())
    if manifest.get("format") != FORMAT:
        raise BadBundle(f"{path} has format {manifest.get('format')}, this check reads {FORMAT}")
    return manifest


def verify_bundle(bundle: Path, manifest: dict, python_version: str) -> None:
    """Raise BadBundle unless every listed file is there, whole, for this Python."""
    if manifest["python_version"] != python_version:
        raise BadBundle(
            f"the bundle holds wheels for Python {manifest['python_version']}, this python is "
            f"{python_version}: rebuild it with --python-version {python_version}"
        )
    for entry in manifest["files"]:
        path = bundle / entry["path"]
        if not path.is_file():
            raise BadBundle(f"{path} is missing (was the bundle carried whole?)")
        if path.stat().st_size != entry["bytes"] or sha256_file(path) != entry["sha256"]:
            raise BadBundle(f"{path} does not match its manifest entry (truncated or changed)")


def unpack(bundle: Path, dest: Path, record: Path | None = None) -> int:
    try:
        manifest = load_manifest(bundle)
        verify_bundle(bundle, manifest, f"{sys.version_info[0]}.{sys.version_info[1]}")
        wheels = dest / "wheels"
        wheels.mkdir(parents=True, exist_ok=True)
        for entry in manifest["files"]:
            if entry["kind"] != "wheel":
                continue
            out = wheels / entry["wheel"]
            with lzma.open(bundle / entry["path"]) as fin, open(out, "wb") as fout:
                shutil.copyfileobj(fin, fout, 1 << 20)
            if sha256_file(out) != entry["wheel_sha256"]:
                raise BadBundle(f"{out} decompressed to other bytes than the manifest says")
    except (BadBundle, OSError, lzma.LZMAError, KeyError, ValueError) as e:
        print(f"gpu_check: bad bundle: {one_line(e)}", file=sys.stderr)
        return BAD_BUNDLE
    project = manifest.get("project", {})
    wheels = {e["package"]: e["version"] for e in manifest["files"] if e["kind"] == "wheel"}
    size = sum(e["bytes"] for e in manifest["files"])
    print(
        f"gpu_check: bundle ok: {len(wheels)} wheels for Python {manifest['python_version']}, "
        f"{size / (1 << 20):.1f} MiB, built from {str(project.get('commit', '?'))[:12]}"
        f"{' (dirty)' if project.get('dirty') else ''}"
    )
    if record is not None:
        summary = {
            "path": str(bundle),
            "bytes": size,
            "created": manifest.get("created"),
            "project": project,
            "wheels": wheels,
            "left_out": sorted(manifest.get("left_out", {})),
        }
        record.write_text(json.dumps(summary, indent=1) + "\n")
    return 0


# ---------------------------------------------------------------- gpu-test-files


def gpu_test_files(root: Path, without_motion: bool) -> tuple[list[str], dict[str, str]]:
    """Test files that hold `gpu`-marked tests, and those left out with why."""
    run, left_out = [], {}
    for path in sorted((root / "tests").rglob("*.py")):
        if not (path.name.startswith("test_") or path.name.endswith("_test.py")):
            continue
        text = path.read_text(errors="replace")
        if not GPU_MARK.search(text):
            continue
        rel = path.relative_to(root).as_posix()
        if without_motion and MOTION_IMPORT.search(text):
            left_out[rel] = "imports the motion stack (ompl, pinocchio, coal), not in the bundle"
        else:
            run.append(rel)
    return run, left_out


# ---------------------------------------------------------------- summary

SUMMARY_WORDS = {
    "passed": "passed",
    "failed": "failed",
    "skipped": "skipped",
    "deselected": "deselected",
    "xfailed": "xfailed",
    "xpassed": "xpassed",
    "error": "errors",
    "errors": "errors",
    "warning": "warnings",
    "warnings": "warnings",
}
COUNT = re.compile(r"(\d+) (" + "|".join(sorted(SUMMARY_WORDS, key=len, reverse=True)) + r")\b")
FINAL = re.compile(r"(?:^|\s|=)(?:\d+ \w+.*|no tests ran) in [\d.]+s\b")


def parse_pytest_summary(text: str) -> dict[str, int] | None:
    """Counts from the last pytest summary line ('3 passed, 1 skipped in 2.0s'); None if the
    text has none (pytest was killed, or never started)."""
    lines = [ln for ln in text.splitlines() if FINAL.search(ln)]
    if not lines:
        return None
    counts = dict.fromkeys(set(SUMMARY_WORDS.values()), 0)
    for n, word in COUNT.findall(lines[-1]):
        counts[SUMMARY_WORDS[word]] += int(n)
    return counts


def judge_summary(counts: dict[str, int] | None) -> str | None:
    """Why a gpu tier's summary fails, or None when it passed: every selected test ran and
    passed, at least one did, and none was skipped or xfailed."""
    if counts is None:
        return "no pytest summary line (pytest was killed or crashed)"
    bad = [f"{counts[k]} {k}" for k in ("failed", "errors", "skipped", "xfailed") if counts[k]]
    if bad:
        return ", ".join(bad)
    if counts["passed"] == 0:
        return "no test passed"
    return None


def summary(log: Path) -> int:
    counts = parse_pytest_summary(log.read_text(errors="replace") if log.is_file() else "")
    why = judge_summary(counts)
    print(json.dumps({"counts": counts, "ok": why is None, "why": why}))
    return 0 if why is None else 1


# ---------------------------------------------------------------- bench-sim


def bench_sim(json_path: Path, args: list[str]) -> int:
    """`league-ms bench sim ARGS` (same flags, same function), plus its rows as JSON."""
    import torch
    import tyro

    from league_ms.bench import sim

    cfg = tyro.cli(sim.BenchSimConfig, args=args, prog="league-ms bench sim")
    t0 = time.perf_counter()
    rows = sim.main(cfg)
    record = {
        "command": "league-ms bench sim " + " ".join(args),
        "config": {k: getattr(cfg, k) for k in cfg.__dataclass_fields__},
        "card": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
        "torch": torch.__version__,
        "wall_s": round(time.perf_counter() - t0, 1),
        "rows": rows,
    }
    json_path.parent.mkdir(parents=True, exist_ok=True)
    json_path.write_text(json.dumps(record, indent=1) + "\n")
    return 0


# ---------------------------------------------------------------- report


def read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def read_parts(tsv: Path) -> list[dict]:
    parts = []
    for line in tsv.read_text().splitlines():
        if not line.strip():
            continue
        name, rc, seconds, budget, note = (line.split("\t") + [""] * 5)[:5]
        parts.append(
            {
                "name": name,
                "rc": int(rc),
                "seconds": int(seconds),
                "budget_s": int(budget),
                "ok": int(rc) == 0,
                "note": note,
            }
        )
    return parts


def report(out: Path, work: Path, started: float) -> int:
    """gpu_check.json beside the parts' own files in `out`'s folder, from `work`'s records."""
    parts = read_parts(work / "parts.tsv")
    record = {
        "ok": bool(parts) and all(p["ok"] for p in parts),
        "seconds": round(time.time() - started),
        "cuda": read_json(work / "gpu.json"),
        "bundle": read_json(work / "bundle.json"),
        "parts": parts,
        "tests": read_json(out.parent / "gpu_tests.json"),
        "left_out_test_files": read_json(work / "left_out.json"),
        "bench_sim": read_json(out.parent / "bench_sim_gpu.json"),
    }
    out.write_text(json.dumps(record, indent=1) + "\n")
    failed = [f"{p['name']} ({p['note'] or 'rc=' + str(p['rc'])})" for p in parts if not p["ok"]]
    status = "OK" if record["ok"] else "FAILED: " + "; ".join(failed)
    times = ", ".join(f"{p['name']} {p['seconds']}/{p['budget_s']} s" for p in parts)
    print(f"gpu_check: {status} in {record['seconds']} s ({times}); results in {out}")
    return 0 if record["ok"] else 1


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("probe-cuda")
    s.add_argument("--info", type=Path)
    s = sub.add_parser("unpack")
    s.add_argument("--bundle", type=Path, required=True)
    s.add_argument("--dest", type=Path, required=True)
    s.add_argument("--record", type=Path, help="write what the bundle holds as JSON")
    s = sub.add_parser("gpu-test-files")
    s.add_argument("--root", type=Path, default=ROOT)
    s.add_argument("--without-motion", action="store_true")
    s.add_argument("--left-out", type=Path, help="write the files left out, with why, as JSON")
    s = sub.add_parser("summary")
    s.add_argument("log", type=Path)
    s = sub.add_parser("bench-sim")
    s.add_argument("--json", type=Path, required=True)
    s.add_argument("args", nargs=argparse.REMAINDER)
    s = sub.add_parser("report")
    s.add_argument("--out", type=Path, required=True)
    s.add_argument("--work", type=Path, required=True, help="folder with parts.tsv and records")
    s.add_argument("--started", type=float, default=time.time())
    a = p.parse_args(argv)
    if a.cmd == "probe-cuda":
        return probe_cuda(a.info)
    if a.cmd == "unpack":
        return unpack(a.bundle, a.dest, a.record)
    if a.cmd == "gpu-test-files":
        run, left_out = gpu_test_files(a.root, a.without_motion)
        if a.left_out is not None:
            a.left_out.write_text(json.dumps(left_out, indent=1) + "\n")
        for rel, why in left_out.items():
            print(f"gpu_check: not run: {rel}: {why}", file=sys.stderr)
        print("\n".join(run))
        return 0 if run else 1
    if a.cmd == "summary":
        return summary(a.log)
    if a.cmd == "bench-sim":
        args = a.args[1:] if a.args[:1] == ["--"] else a.args
        return bench_sim(a.json, args)
    return report(a.out, a.work, a.started)


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    sys.exit(main())
