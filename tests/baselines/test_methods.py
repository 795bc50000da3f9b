"""Every baseline end to end on StackAtTarget at a tiny budget, resume, and per-goal evaluation.

Budgets are a few hundred env steps with 5-step skill horizons (so flat episodes last 20-30
steps): enough to run every stage (setup, training rounds, evaluations, policy files,
checkpoints), not to learn anything.
"""

from __future__ import annotations

from dataclasses import replace

import pytest

from league_ms.baselines.common import POLICY_FILE, BaselineState
from league_ms.baselines.config import (
    BASELINES_FILE,
    BaselinesConfig,
    CRLConfig,
    HRLConfig,
    SymbMPConfig,
)
from league_ms.baselines.evaluation import EvaluationError, evaluate_run, evaluator
from league_ms.config import dump_config
from league_ms.league.config import CurriculumConfig, EvalConfig, LeagueConfig
from league_ms.league.execution import ExecutionConfig
from league_ms.league.runs import RunDir
from league_ms.league.train_command import TrainConfig, train_main
from league_ms.learning.sac import SACConfig
from league_ms.methods import METHODS, method_runner

TINY = LeagueConfig(
    task="StackAtTarget-v0",
    execution=ExecutionConfig(horizon=5, approach="none"),
    curriculum=CurriculumConfig(
        episodes_per_round=1,
        train_steps=60,
        max_rounds=2,
        budget_steps=120,
        workers=1,
        asynchronous=False,
        scripted=("Place",),
    ),
    sac=SACConfig(hidden=(16, 16), learning_starts=20, buffer_size=500, batch_size=16),
    eval=EvalConfig(episodes=1, every_rounds=1),
)
BASELINES = BaselinesConfig(
    crl=CRLConfig(ladder_episodes=1, window=1),
    hrl=HRLConfig(hidden=(16, 16), learning_starts=4, batch_size=4),
    symb_mp=SymbMPConfig(approach="scripted"),
)
FLAT = ("sac", "crl", "hrl")


def make_run(root, method: str, cfg: LeagueConfig = TINY) -> tuple[LeagueConfig, RunDir]:
    cfg = replace(cfg, method=method)
    run = RunDir.create(root, cfg.task, method, cfg.seed, dump_config(cfg))
    (run.path / BASELINES_FILE).write_text(dump_config(BASELINES))
    return cfg, run


def tiny_config(method: str) -> LeagueConfig:
    if method == "crl":  # the ladder (one scripted plan execution) counts into the budget
        return replace(TINY, curriculum=replace(TINY.curriculum, budget_steps=300))
    if method == "symb-rl":  # each round builds a skill env: one round is enough here
        return replace(TINY, curriculum=replace(TINY.curriculum, max_rounds=1))
    return TINY


@pytest.fixture(scope="module", params=["sac", "crl", "hrl", "symb-mp", "symb-rl"])
def finished(request, tmp_path_factory):
    """(method, cfg, run, state) of a tiny run of each method, trained once per module."""
    method = request.param
    cfg, run = make_run(tmp_path_factory.mktemp(method), method, tiny_config(method))
    state = method_runner(method)(cfg, run, resume=False, progress=False)
    return method, cfg, run, state


def test_method_runs_a_tiny_budget_end_to_end(finished) -> None:
    method, cfg, run, state = finished
    assert method in METHODS
    records = run.metrics()
    rounds = [r for r in records if r["kind"] == "round"]
    evals = [r for r in records if r["kind"] == "eval"]
    assert rounds and len(evals) == len(rounds)  # eval.every_rounds = 1
    steps = [r["step"] for r in rounds]
    assert steps == sorted(steps)
    assert [r["round"] for r in rounds] == list(range(1, len(rounds) + 1))
    for ev in evals:
        assert ev["goal"] == "train" and ev["episodes"] == 1
        assert 0.0 <= ev["progress_mean"] <= 1.0
    assert state.round == len(rounds)
    if method == "symb-mp":  # nothing to learn: one evaluation at step 0
        assert state.env_steps == 0 and steps == [0] and state.converged
        assert rounds[0]["skills"]["Pick"]["attempts"] == 1
        return
    cur = cfg.curriculum
    assert state.env_steps == steps[-1] > 0
    assert state.env_steps >= cur.budget_steps or state.round == cur.max_rounds
    if method in FLAT:
        assert isinstance(state, BaselineState)
        assert (run.path / POLICY_FILE).is_file() and run.latest_checkpoint.is_file()
        assert all(r["training_episodes"] >= 1 for r in rounds)
    if method == "crl":
        assert rounds[0]["step"] > cur.train_steps  # ladder steps + round 1
        assert all(r["rung"] >= 1 for r in rounds)
    if method == "symb-rl":
        assert rounds[0]["trained"] == ["Pick"]


def test_finished_run_evaluates_on_every_goal(finished) -> None:
    _, _, run, _ = finished
    evs = evaluate_run(run.path, ["train", "test_swapped"], episodes=1, seed=500)
    assert [e.goal for e in evs] == ["train", "test_swapped"]
    for e in evs:
        assert len(e.progress) == 1 and 0.0 <= e.progress[0] <= 1.0


def test_flat_run_resumes_without_gap_or_repeat(tmp_path) -> None:
    one = replace(TINY, curriculum=replace(TINY.curriculum, max_rounds=1))
    cfg, run = make_run(tmp_path, "hrl", one)
    first = method_runner("hrl")(cfg, run, resume=False, progress=False)
    run.log({"kind": "round", "round": 99, "step": 10**9})  # written after the checkpoint
    resumed = method_runner("hrl")(replace(TINY, method="hrl"), run, resume=True, progress=False)
    rounds = [r for r in run.metrics() if r["kind"] == "round"]
    assert [r["round"] for r in rounds] == [1, 2]
    assert rounds[0]["step"] == first.env_steps < rounds[1]["step"] == resumed.env_steps
    assert rounds[1]["decisions"] > rounds[0]["decisions"]  # the learner carried over


def test_unknown_method_has_no_evaluator() -> None:
    with pytest.raises(EvaluationError, match="no evaluator for method 'nope'"):
        evaluator("nope")


def test_train_cli_dispatches_to_a_baseline(tmp_path, capsys) -> None:
    """`league-ms train StackAtTarget --method symb-mp`: the OMPL motion primitive + scripted
    skills, one evaluation episode, plots written like every other method's."""
    code = train_main(
        TrainConfig(
            task="StackAtTarget",
            method="symb-mp",
            seed=3,
            set=(f"runs_dir={tmp_path}", "eval.episodes=1", "execution.horizon=40"),
            progress=False,
        )
    )
    assert code == 0
    (run_path,) = (tmp_path / "StackAtTarget-v0" / "symb-mp").iterdir()
    run = RunDir.open(run_path)
    rnd, ev = run.metrics()
    assert rnd["approach"] == "motion" and ev["kind"] == "eval"
    assert (run.plots_dir / "progress.png").is_file()
    assert "eval progress" in capsys.readouterr().out
