"""Run directories: everything needed to regenerate a figure or resume a run.

    runs/<task>/<method>/<seed>-<YYYYmmdd-HHMMSS>/
        config.yaml        the resolved config (after file + CLI overrides)
        meta.json          git revision, package versions, command line, start time
        metrics.jsonl      one JSON object per line, each with a monotone "step" (env steps)
        checkpoints/       atomic checkpoints (league_ms.learning.checkpoint), latest.ckpt last
        plots/, videos/

Resuming (`RunDir.open(path)`) truncates metrics.jsonl to the records the last checkpoint had
written, so a run killed between a metrics write and a checkpoint continues without a gap or a
repeat; `sweep_temp_files` removes what a killed atomic write left (`.latest.ckpt.*.tmp`).
A run directory is made only once its config, task and skills have been checked
(`league-ms train`), and one whose start failed before it wrote anything is removed again
(`discard_if_unused`).
"""

from __future__ import annotations

import datetime as dt
import importlib.metadata
import json
import platform
import re
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from league_ms.learning.checkpoint import atomic_write_text

PACKAGES = ("league-ms", "torch", "mani-skill", "sapien", "gymnasium", "numpy", "ompl", "pin")

_TEMP_FILE = re.compile(r"^\..+\.[a-z0-9_]{8}\.tmp$")
"""What `atomic_write_bytes` writes before its rename: `.<name>.<8 random chars>.tmp`."""
_CREATED = ("config.yaml", "meta.json", "metrics.jsonl")


class RunError(RuntimeError):
    """A run directory is missing files or holds inconsistent records."""


def git_revision(cwd: Path | None = None) -> str:
    try:
        rev = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=cwd,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return rev + ("-dirty" if dirty else "")


def package_versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


@dataclass(frozen=True)
class RunDir:
    path: Path

    @property
    def config_path(self) -> Path:
        return self.path / "config.yaml"

    @property
    def metrics_path(self) -> Path:
        return self.path / "metrics.jsonl"

    @property
    def checkpoint_dir(self) -> Path:
        return self.path / "checkpoints"

    @property
    def latest_checkpoint(self) -> Path:
        return self.checkpoint_dir / "latest.ckpt"

    @property
    def plots_dir(self) -> Path:
        return self.path / "plots"

    @property
    def videos_dir(self) -> Path:
        return self.path / "videos"

    @classmethod
    def create(
        cls, root: str | Path, task: str, method: str, seed: int, config_yaml: str
    ) -> RunDir:
        stamp = dt.datetime.now().strftime("%Y%m%d-%H%M%S")
        path = Path(root) / task / method / f"{seed}-{stamp}"
        suffix = 1
        while path.exists():
            path = Path(root) / task / method / f"{seed}-{stamp}-{suffix}"
            suffix += 1
        path.mkdir(parents=True)
        run = cls(path)
        atomic_write_text(run.config_path, config_yaml)
        meta = {
            "task": task,
            "method": method,
            "seed": seed,
            "started": dt.datetime.now().isoformat(timespec="seconds"),
            "git_revision": git_revision(Path(__file__).parent),
            "packages": package_versions(),
            "argv": sys.argv,
        }
        atomic_write_text(path / "meta.json", json.dumps(meta, indent=2) + "\n")
        run.metrics_path.touch()
        return run

    @classmethod
    def open(cls, path: str | Path) -> RunDir:
        run = cls(Path(path))
        for need in (run.config_path, run.path / "meta.json"):
            if not need.is_file():
                raise RunError(f"{run.path}: not a run directory ({need.name} is missing)")
        return run

    def meta(self) -> dict[str, Any]:
        return json.loads((self.path / "meta.json").read_text())

    def sweep_temp_files(self) -> list[Path]:
        """Remove the temporary files of atomic writes that a kill interrupted (in the run
        directory, checkpoints/ and each skills/<operator>/); returns what was removed. Only a
        run being resumed calls this, so no write of its own is in flight."""
        folders = [self.path, self.checkpoint_dir]
        skills = self.path / "skills"
        if skills.is_dir():
            folders += sorted(p for p in skills.iterdir() if p.is_dir())
        removed = []
        for folder in folders:
            if not folder.is_dir():
                continue
            for p in sorted(folder.iterdir()):
                if _TEMP_FILE.match(p.name) and p.is_file():
                    p.unlink(missing_ok=True)
                    removed.append(p)
        return removed

    def record_resume(self, config_yaml: str, changed: list[str]) -> None:
        """A resume that changed resume-safe keys: config.yaml says what the run now uses (so the
        next resume keeps it) and meta.json lists when and what was changed."""
        meta = self.meta()
        meta.setdefault("resumes", []).append(
            {
                "at": dt.datetime.now().isoformat(timespec="seconds"),
                "changed": changed,
                "argv": sys.argv,
            }
        )
        atomic_write_text(self.config_path, config_yaml)
        atomic_write_text(self.path / "meta.json", json.dumps(meta, indent=2) + "\n")

    def discard_if_unused(self) -> bool:
        """Remove this run directory if it holds only what `create` wrote (config, meta, an
        empty metrics file, empty folders): a start that failed before its first record. True
        when it was removed; anything else in it (a record, a checkpoint, a plot) keeps it."""
        if not self.path.is_dir():
            return False
        files = [p for p in self.path.rglob("*") if not p.is_dir()]
        if any(p.parent != self.path or p.name not in _CREATED for p in files):
            return False
        if self.metrics_path.is_file() and self.metrics_path.stat().st_size > 0:
            return False
        for p in files:
            p.unlink()
        for d in sorted((p for p in self.path.rglob("*") if p.is_dir()), reverse=True):
            d.rmdir()
        self.path.rmdir()
        for parent in (self.path.parent, self.path.parent.parent):  # <method>/, <task>/
            try:
                parent.rmdir()  # only when empty
            except OSError:
                break
        return True

    def log(self, record: dict[str, Any]) -> None:
        """Append one metrics record (must carry an int "step")."""
        if not isinstance(record.get("step"), int):
            raise RunError(f"metrics record needs an integer 'step': {record}")
        with self.metrics_path.open("a") as f:
            f.write(json.dumps(record, sort_keys=True) + "\n")
            f.flush()

    def metrics(self) -> list[dict[str, Any]]:
        return list(self._iter_metrics())

    def _iter_metrics(self) -> Iterator[dict[str, Any]]:
        if not self.metrics_path.exists():
            return
        for n, line in enumerate(self.metrics_path.read_text().splitlines(), 1):
            if not line.strip():
                continue
            try:
                yield json.loads(line)
            except json.JSONDecodeError as e:
                raise RunError(f"{self.metrics_path}:{n}: not a JSON record ({e.msg})") from None

    def metrics_line_count(self) -> int:
        return sum(1 for _ in self._iter_metrics())

    def truncate_metrics(self, keep: int) -> None:
        """Keep the first `keep` records (those written before the last checkpoint)."""
        records = self.metrics()
        if keep > len(records):
            raise RunError(
                f"{self.metrics_path}: checkpoint expects {keep} records, file has {len(records)}"
            )
        text = "".join(json.dumps(r, sort_keys=True) + "\n" for r in records[:keep])
        atomic_write_text(self.metrics_path, text)
