"""pytest plugin: a `gpu` tier that skips is a failed tier.

Load it with `-p tests.gpu_guard` (scripts/gpu_check.sh does). After the run it fails the session
(exit code 1) when no `gpu`-marked test was selected, or when any selected `gpu` test was skipped
or xfailed instead of run: tests/conftest.py skips the whole tier without CUDA, and a tier that
skipped everything must not read as green. `--gpu-guard-json FILE` records every gpu test's
outcome and duration, rewritten after each test so that a run cut off by a timeout still leaves
what finished.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

MARK = "gpu"


class GpuGuard:
    def __init__(self, config: pytest.Config, json_path: str | None) -> None:
        self.config = config
        self.json_path = Path(json_path) if json_path else None
        self.selected: list[str] = []
        self.tests: dict[str, dict] = {}
        self.problems: list[str] = []
        self.skipped_modules: dict[str, str] = {}

    # -- collection
    @pytest.hookimpl(trylast=True)
    def pytest_collection_finish(self, session: pytest.Session) -> None:
        self.selected = [item.nodeid for item in session.items if MARK in item.keywords]
        for nodeid in self.selected:
            self.tests[nodeid] = {"outcome": "not run", "duration_s": 0.0}
        self._write()

    def pytest_collectreport(self, report: pytest.CollectReport) -> None:
        # a module skipped while collecting (importorskip, allow_module_level) hides its tests
        if report.skipped:
            self.skipped_modules[report.nodeid] = _skip_reason(report)

    # -- outcomes
    def pytest_runtest_logreport(self, report: pytest.TestReport) -> None:
        rec = self.tests.get(report.nodeid)
        if rec is None:
            return
        rec["duration_s"] = round(rec["duration_s"] + report.duration, 3)
        if report.skipped:
            rec["outcome"] = "xfailed" if hasattr(report, "wasxfail") else "skipped"
            rec["reason"] = _skip_reason(report)
        elif report.failed:
            rec["outcome"] = "error" if report.when != "call" else "failed"
        elif report.when == "call" and rec["outcome"] == "not run":
            rec["outcome"] = "passed"
        if report.when == "teardown":
            self._write()

    @pytest.hookimpl(trylast=True)
    def pytest_sessionfinish(self, session: pytest.Session, exitstatus: int) -> None:
        if self.config.option.collectonly:
            return
        self.problems = problems(self.tests, self.skipped_modules)
        if self.problems and session.exitstatus in (pytest.ExitCode.OK, 5):
            session.exitstatus = pytest.ExitCode.TESTS_FAILED
        self._write(final=True)

    def pytest_terminal_summary(self, terminalreporter) -> None:
        counts = count(self.tests)
        line = ", ".join(f"{n} {k}" for k, n in counts.items() if n) or "no gpu tests"
        if self.problems:
            terminalreporter.write_sep("=", "gpu-guard: FAILED", red=True)
            for p in self.problems:
                terminalreporter.write_line(f"gpu-guard: {p}")
        terminalreporter.write_line(f"gpu-guard: {line}")

    def _write(self, final: bool = False) -> None:
        if self.json_path is None:
            return
        record = {
            "final": final,
            "ok": final and not self.problems,
            "counts": count(self.tests),
            "problems": self.problems,
            "tests": self.tests,
        }
        self.json_path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.json_path.with_suffix(".tmp")
        tmp.write_text(json.dumps(record, indent=1) + "\n")
        tmp.replace(self.json_path)


def _skip_reason(report: pytest.TestReport | pytest.CollectReport) -> str:
    if isinstance(report.longrepr, tuple) and len(report.longrepr) == 3:
        return str(report.longrepr[2])
    return str(getattr(report, "wasxfail", "") or report.longrepr or "")


def count(tests: dict[str, dict]) -> dict[str, int]:
    out = dict.fromkeys(("passed", "failed", "error", "skipped", "xfailed", "not run"), 0)
    for rec in tests.values():
        out[rec["outcome"]] = out.get(rec["outcome"], 0) + 1
    return out


def problems(tests: dict[str, dict], skipped_modules: dict[str, str] | None = None) -> list[str]:
    """Why the gpu tier did not pass as a tier (failures are pytest's own to report)."""
    out = [f"skipped while collecting: {n} ({why})" for n, why in (skipped_modules or {}).items()]
    if not tests:
        return [*out, "no gpu test was selected"]
    for nodeid, rec in tests.items():
        if rec["outcome"] in ("skipped", "xfailed"):
            out.append(f"{rec['outcome']}: {nodeid} ({rec.get('reason', '')})")
        elif rec["outcome"] == "not run":
            out.append(f"not run: {nodeid}")
    return out


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--gpu-guard-json",
        default=None,
        help="write every gpu test's outcome and duration to this JSON file",
    )


def pytest_configure(config: pytest.Config) -> None:
    config.pluginmanager.register(
        GpuGuard(config, config.getoption("--gpu-guard-json")), "gpu-guard"
    )
