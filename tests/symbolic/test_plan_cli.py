"""`league-ms plan`: parsed without tyro for plain arguments (same result as tyro), no torch or
simulator import, the IPC plan file, the validator and the exit codes."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import tyro

from league_ms.cli import PlanConfig, _plan_config, main
from league_ms.symbolic.pddl import read_domain, read_problem
from league_ms.symbolic.validate import read_plan_file, validate_plan

SUITE = Path(__file__).resolve().parent / "ipc"
ZENO = [str(SUITE / "zeno/domain.pddl"), str(SUITE / "zeno/task01.pddl")]


@pytest.mark.parametrize(
    "args",
    [
        ZENO,
        [*ZENO, "--search", "gbfs", "--heuristic", "hff"],
        [*ZENO, "--search=bfs", "--node-limit", "100", "--time-limit=2.5"],
        [*ZENO, "--node_limit", "None", "--memory-limit", "512", "--no-validate"],
        [ZENO[0], "--validate", ZENO[1], "--plan-out", "out.plan"],
    ],
)
def test_plain_arguments_parse_as_tyro_parses_them(args: list[str]) -> None:
    fast = _plan_config(args)
    assert fast is not None
    assert fast == tyro.cli(PlanConfig, args=args)


@pytest.mark.parametrize(
    "args",
    [
        ["--help"],
        [*ZENO, "-h"],
        [*ZENO, "--nodes", "3"],
        [*ZENO, "--node-limit", "many"],
        [*ZENO, "--node-limit"],
        [ZENO[0]],
        [*ZENO, "--validate=yes"],
    ],
)
def test_anything_else_is_left_to_tyro(args: list[str]) -> None:
    assert _plan_config(args) is None


def test_plan_starts_without_torch_tyro_or_the_simulator() -> None:
    code = (
        "import sys\n"
        "from league_ms.cli import main\n"
        f"assert main(['plan', {ZENO[0]!r}, {ZENO[1]!r}]) == 0\n"
        "heavy = {'torch', 'tyro', 'sapien', 'mani_skill', 'gymnasium', 'numpy'}\n"
        "print(sorted({m.split('.')[0] for m in sys.modules} & heavy))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]"
    assert "plan (4 steps)" in out.stdout


def test_plan_out_is_an_ipc_plan_the_validator_accepts(tmp_path: Path, capsys) -> None:
    out = tmp_path / "sas_plan"
    assert main(["plan", *ZENO, "--plan-out", str(out)]) == 0
    assert out.read_text().splitlines()[0] == "(fly a c2 c1)"
    d = read_domain(ZENO[0])
    assert validate_plan(d, read_problem(ZENO[1], d), read_plan_file(out)).valid
    assert capsys.readouterr().out.rstrip().endswith(", valid")


def test_exit_codes(tmp_path: Path, capsys) -> None:
    pairs = [str(SUITE / "pairs/domain.pddl"), str(SUITE / "pairs/task02.pddl")]
    assert main(["plan", *pairs]) == 1
    assert "no plan: search space exhausted" in capsys.readouterr().err
    blowup = [str(SUITE / "blowup/domain.pddl"), str(SUITE / "blowup/task01.pddl")]
    assert main(["plan", *blowup, "--time-limit", "0"]) == 1
    assert "time limit of 0 s reached while grounding" in capsys.readouterr().err
    assert main(["plan", ZENO[0], str(tmp_path / "missing.pddl")]) == 2
    assert "missing.pddl" in capsys.readouterr().err
