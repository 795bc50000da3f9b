"""league-ms compare: runs' evaluations in one plot and a table, from metrics.jsonl alone."""

from __future__ import annotations

import json

from league_ms.league.compare import CompareConfig, compare_main, summary


def _run(path, evals: list[tuple[int, float]], wall_s: float):
    path.mkdir(parents=True)
    lines = []
    for k, (step, p) in enumerate(evals, 1):
        lines.append({"kind": "round", "round": k, "step": step, "wall_s": wall_s * k})
        lines.append({"kind": "eval", "round": k, "step": step, "progress_mean": p})
    (path / "metrics.jsonl").write_text("\n".join(json.dumps(r) for r in lines) + "\n")
    return path


def test_compare_plots_and_tabulates_each_run(tmp_path, capsys) -> None:
    a = _run(tmp_path / "scratch", [(1000, 0.1), (5000, 0.5), (9000, 0.95)], 60.0)
    b = _run(tmp_path / "transfer", [(1000, 0.6), (3000, 0.92)], 30.0)
    out = tmp_path / "fig7.png"
    cfg = CompareConfig(runs=(str(a), str(b)), labels=("scratch", "from StowHammer"), out=str(out))
    assert compare_main(cfg) == 0
    assert out.stat().st_size > 1000
    table = out.with_suffix(".md").read_text()
    assert "| scratch | 3 | 9000 | 3.0 | 0.950 | 0.950 | 9000 |" in table
    assert "| from StowHammer | 2 | 3000 | 1.0 | 0.920 | 0.920 | 3000 |" in table
    assert "plot:" in capsys.readouterr().out
    assert summary([], 0.9)["first_at_threshold"] is None


def test_compare_refuses_bad_input_with_a_named_line(tmp_path, capsys) -> None:
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "metrics.jsonl").write_text('{"kind": "round"}\n{oops\n')
    assert compare_main(CompareConfig(runs=(str(bad),), out=str(tmp_path / "x.png"))) == 2
    assert "metrics.jsonl:2" in capsys.readouterr().err
    assert compare_main(CompareConfig(runs=(str(bad),), labels=("a", "b"))) == 2
    assert compare_main(CompareConfig(runs=(str(tmp_path / "none"),))) == 2
    assert "no metrics.jsonl" in capsys.readouterr().err
