"""The `league-ms` dispatcher: every subcommand parses, unknown ones are refused, plan runs."""

from __future__ import annotations

import pytest

from league_ms.cli import BENCH, COMMANDS, main


@pytest.mark.parametrize("name", [n for n in COMMANDS if n != "plan"])
def test_every_command_has_help(name: str, capsys) -> None:
    with pytest.raises(SystemExit) as e:
        main([name, "--help"])
    assert e.value.code == 0
    assert "usage: league-ms " + name in capsys.readouterr().out


@pytest.mark.parametrize("name", list(BENCH))
def test_every_benchmark_has_help(name: str, capsys) -> None:
    with pytest.raises(SystemExit) as e:
        main(["bench", name, "--help"])
    assert e.value.code == 0
    assert f"usage: league-ms bench {name}" in capsys.readouterr().out


def test_bench_learn_with_a_skill_goes_to_the_simulator_benchmark(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["bench", "learn", "--skill", "Pick", "--help"])
    assert "usage: league-ms bench learn-skill" in capsys.readouterr().out


def test_unknown_command_is_refused(capsys) -> None:
    assert main(["fly"]) == 2
    assert "unknown command 'fly'" in capsys.readouterr().err


def test_plan_prints_the_plan_and_statistics(capsys) -> None:
    code = main(
        [
            "plan",
            "examples/pddl/stow_hammer/domain.pddl",
            "examples/pddl/stow_hammer/problem.pddl",
            "--heuristic",
            "hadd",
        ]
    )
    out = capsys.readouterr().out
    assert code == 0
    assert "plan (8 steps)" in out and "1. Pull(cabinet0)" in out and "expanded" in out


def test_plan_reports_a_bad_file(tmp_path, capsys) -> None:
    bad = tmp_path / "d.pddl"
    bad.write_text("(define (domain x) (:requirements :strips) (:predicates (P ?a - nope)))")
    assert main(["plan", str(bad), str(bad)]) == 2
    assert "d.pddl:1:" in capsys.readouterr().err


def test_eval_runs_a_library_as_trained_unless_told_otherwise(tmp_path) -> None:
    """`league-ms eval` takes the primitive mode from the library's config.yaml (a library
    trained with the scripted primitive, where the default is OMPL's "motion"); `--approach`
    overrides it, and a mode that does not exist is refused by the CLI with the choices."""
    from pathlib import Path

    from league_ms.league.commands import _exec_config

    shipped = Path(__file__).resolve().parents[1] / "skills" / "stack_at_target"
    text = (shipped / "config.yaml").read_text()
    assert "approach: motion" in text
    (tmp_path / "config.yaml").write_text(text.replace("approach: motion", "approach: scripted"))
    lib = str(tmp_path)
    assert _exec_config("StackAtTarget-v0", None, lib).approach == "scripted"
    assert _exec_config("StackAtTarget-v0", None, lib, "motion").approach == "motion"
    assert _exec_config("StackAtTarget-v0", None, str(shipped)).approach == "motion"
    assert _exec_config("StackAtTarget-v0", 40, lib, "none").horizon == 40
    with pytest.raises(SystemExit):
        main(["eval", lib, "--approach", "bogus"])
