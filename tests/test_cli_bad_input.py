"""Every bad input of issue 17 through `league-ms`'s one error boundary: exit status 2 (130 for
Ctrl-C), one or two lines on stderr naming the file / key / value at fault, no traceback; and
nothing made on disk for a refused start. `--debug` shows the traceback instead."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from league_ms import cli
from league_ms.cli import main
from league_ms.config import ConfigError, dump_config, load_config
from league_ms.league.commands import load_league_config
from league_ms.league.config import LeagueConfig
from league_ms.league.runs import RunDir
from league_ms.league.train_command import RESUME_SAFE

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "skills" / "stack_at_target"
SUITE = ROOT / "tests" / "symbolic" / "ipc"
BLOWUP = [str(SUITE / "blowup" / "domain.pddl"), str(SUITE / "blowup" / "task01.pddl")]


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """Files the cases point at: a StackAtTarget run (with and without a checkpoint), broken
    configs, an empty and a tampered skill library, a PDDL problem whose goal already holds."""
    root = tmp_path_factory.mktemp("bad_input")
    league = load_league_config("StackAtTarget-v0", None, (f"runs_dir={root / 'runs'}",))
    run = RunDir.create(root / "runs", "StackAtTarget-v0", "league", 0, dump_config(league))
    run.checkpoint_dir.mkdir()
    run.latest_checkpoint.write_bytes(b"stands in: a refused resume never reads it")
    bare = RunDir.create(root / "runs", "StackAtTarget-v0", "league", 1, dump_config(league))
    (root / "bad.yaml").write_text("curriculum:\n  episodes_per_round: 2\n  train_step: 10\n")
    (root / "broken.yaml").write_text("sac:\n  gamma: [0.9\n")
    (root / "gamma.yaml").write_text("sac:\n  gamma: 7.5\n")
    (root / "eval0.yaml").write_text("eval:\n  episodes: 0\n")
    (root / "other.yaml").write_text(f"sac:\n  gamma: {league.sac.gamma / 2}\n")
    (root / "empty_lib").mkdir()
    swapped = root / "swapped"
    shutil.copytree(SHIPPED, swapped)
    pick = json.loads((swapped / "Pick" / "manifest.json").read_text())
    place = json.loads((swapped / "Place" / "manifest.json").read_text())
    # Place's weights saved under Pick's name: the file Pick's manifest names holds Place's
    shutil.copy(swapped / "Place" / place["weights"], swapped / "Pick" / pick["weights"])
    bad_manifest = root / "bad_manifest"
    shutil.copytree(SHIPPED, bad_manifest)
    (bad_manifest / "Pick" / "manifest.json").write_text("{not json")
    (root / "trivial.pddl").write_text(
        "(define (problem trivial) (:domain blowup) (:objects o7 o8 o9 o10 o11 o12)\n"
        "  (:init (done)) (:goal (done)))\n"
    )
    return {"root": root, "run": run.path, "bare": bare.path, "league": league}


def fmt(world, args):
    return [a.format(root=world["root"], run=world["run"], bare=world["bare"]) for a in args]


# (id, argv, expected exit status, what the message must name)
CASES = [
    # -- train: flags and --set
    ("budget-negative", ["train", "--budget", "-5"], 2, ["budget_steps", "-5"]),
    ("workers-zero", ["train", "--set", "curriculum.workers=0"], 2, ["curriculum.workers=0"]),
    ("set-yaml-error", ["train", "--set", "curriculum.workers=[1"], 2, ["not valid YAML"]),
    ("set-empty-value", ["train", "--set", "a.b.c="], 2, ["unknown key 'a.b.c'"]),
    ("set-empty-key", ["train", "--set", "=3"], 2, ["the key is empty"]),
    ("set-no-equals", ["train", "--set", "curriculum"], 2, ["expected KEY=VALUE"]),
    ("set-into-a-value", ["train", "--set", "curriculum.workers.x=1"], 2, ["'workers' is a"]),
    ("set-gamma", ["train", "--set", "sac.gamma=7.5"], 2, ["sac.gamma=7.5", "[0, 1]"]),
    ("set-hidden", ["train", "--set", "sac.hidden=[-1]"], 2, ["hidden", "[-1]"]),
    ("set-tau", ["train", "--set", "sac.tau=0"], 2, ["tau", "(0, 1]"]),
    ("set-eval-episodes", ["train", "--set", "eval.episodes=0"], 2, ["eval.episodes=0"]),
    ("set-wrong-type", ["train", "--set", "curriculum.workers=two"], 2, ["must be int", "two"]),
    ("unknown-task", ["train", "NoSuchTask"], 2, ["unknown task 'NoSuchTask'"]),
    ("unknown-method", ["train", "--method", "nope"], 2, ["unknown method 'nope'"]),
    ("unknown-goal", ["train", "--set", "goal=nogoal"], 2, ["goal 'nogoal'", "train"]),
    ("frozen-unknown-op", ["train", "--set", "curriculum.frozen=[Lift]"], 2, ["Lift"]),
    ("seed-negative", ["train", "--seed", "-1"], 2, ["seed", "-1"]),
    # -- train: config files and skill libraries
    ("config-missing", ["train", "--config", "{root}/nope.yaml"], 2, ["nope.yaml"]),
    (
        "config-unknown-key",
        ["train", "--config", "{root}/bad.yaml"],
        2,
        ["bad.yaml:3", "train_step"],
    ),
    (
        "config-broken-yaml",
        ["train", "--config", "{root}/broken.yaml"],
        2,
        ["broken.yaml:", "YAML"],
    ),
    ("config-gamma", ["train", "--config", "{root}/gamma.yaml"], 2, ["gamma.yaml:", "7.5"]),
    (
        "config-eval-zero",
        ["train", "--config", "{root}/eval0.yaml"],
        2,
        ["eval0.yaml:", "episodes"],
    ),
    ("init-skills-empty", ["train", "--init-skills", "{root}/empty_lib"], 2, ["empty_lib"]),
    ("init-skills-swapped", ["train", "--init-skills", "{root}/swapped"], 2, ["Pick", "sha256"]),
    # -- train --resume
    ("resume-missing", ["train", "--resume", "{root}/nope"], 2, ["nope", "not a run directory"]),
    ("resume-no-checkpoint", ["train", "--resume", "{bare}"], 2, ["no checkpoint to resume"]),
    ("resume-other-task", ["train", "PegInHole", "--resume", "{run}"], 2, ["PegInHole-v0", "task"]),
    ("resume-other-method", ["train", "--method", "sac", "--resume", "{run}"], 2, ["'sac'"]),
    ("resume-other-seed", ["train", "--seed", "5", "--resume", "{run}"], 2, ["seed", "5"]),
    (
        "resume-unsafe-set",
        ["train", "--resume", "{run}", "--set", "curriculum.train_steps=10"],
        2,
        ["--set curriculum.train_steps", "not safe"],
    ),
    (
        "resume-other-config",
        ["train", "--resume", "{run}", "--config", "{root}/other.yaml"],
        2,
        ["other.yaml", "sac.gamma"],
    ),
    (
        "resume-bad-budget",
        ["train", "--resume", "{run}", "--budget", "0"],
        2,
        ["budget_steps", "0"],
    ),
    # -- eval / solve / demo
    ("eval-no-library", ["eval", "{root}/nope"], 2, ["nope", "no such skill library"]),
    ("eval-episodes-zero", ["eval", "scripted", "--episodes", "0"], 2, ["--episodes", "0"]),
    ("eval-unknown-goal", ["eval", "scripted", "--goal", "nogoal"], 2, ["'nogoal'", "train"]),
    ("eval-horizon", ["eval", "scripted", "--horizon", "0"], 2, ["--horizon", "0"]),
    ("eval-bad-manifest", ["eval", "{root}/bad_manifest"], 2, ["manifest.json", "JSON"]),
    ("eval-swapped-weights", ["eval", "{root}/swapped", "--episodes", "1"], 2, ["Pick", "sha256"]),
    ("eval-empty-library", ["eval", "{root}/empty_lib"], 2, ["no skill for Pick"]),
    ("solve-no-library", ["solve", "--skills", "{root}/nope"], 2, ["nope"]),
    ("solve-unknown-goal", ["solve", "--goal", "nogoal"], 2, ["'nogoal'"]),
    ("demo-no-library", ["demo", "--skills", "{root}/nope"], 2, ["nope"]),
    ("demo-episodes-zero", ["demo", "--episodes", "0"], 2, ["--episodes", "0"]),
    # -- plan (the planner's own limits; issue 18 built them)
    ("plan-missing-file", ["plan", BLOWUP[0], "{root}/none.pddl"], 2, ["none.pddl"]),
    ("plan-time-limit", ["plan", *BLOWUP, "--time-limit", "1"], 1, ["time limit of 1 s"]),
    ("plan-memory-limit", ["plan", *BLOWUP, "--memory-limit", "1"], 1, ["memory"]),
    # -- the other commands
    ("real-bad-source", ["real", "StackAtTarget", "--source", "tape"], 2, ["--source 'tape'"]),
    ("sweep-missing", ["sweep", "{root}/none.yaml"], 2, ["none.yaml"]),
    ("unknown-command", ["fly"], 2, ["unknown command 'fly'"]),
]


@pytest.mark.parametrize(
    ("argv", "code", "names"), [c[1:] for c in CASES], ids=[c[0] for c in CASES]
)
def test_bad_input_is_one_named_line(world, capsys, monkeypatch, argv, code, names):
    cwd = world["root"] / "cwd"  # the default runs_dir ("runs") resolves in here
    cwd.mkdir(exist_ok=True)
    monkeypatch.chdir(cwd)
    runs_before = sorted((world["root"] / "runs").rglob("*"))
    rc = main([*fmt(world, argv), *(["--no-progress"] if argv[0] == "train" else [])])
    out, err = capsys.readouterr()
    assert rc == code, err
    assert "Traceback" not in err and "Traceback" not in out
    lines = [line for line in err.splitlines() if line.strip()]
    if argv[0] == "fly":  # the usage follows the one line
        lines = lines[:1]
    assert 1 <= len(lines) <= 2, err
    for name in names:
        assert name in err, (name, err)
    # a refused start makes no run directory (none under runs_dir, none in the cwd's runs/)
    assert sorted((world["root"] / "runs").rglob("*")) == runs_before
    assert list(cwd.iterdir()) == []


def test_trivially_true_goal_is_the_empty_plan(world, capsys):
    assert main(["plan", BLOWUP[0], str(world["root"] / "trivial.pddl"), "--time-limit", "1"]) == 0
    out = capsys.readouterr().out
    assert "plan (0 steps) for trivial" in out and "ground operators 0" in out


def test_debug_shows_the_traceback(capsys):
    with pytest.raises(ConfigError, match="budget_steps must be >= 1"):
        main(["--debug", "train", "--budget", "-5", "--no-progress"])
    with pytest.raises(ConfigError, match="budget_steps must be >= 1"):
        main(["train", "--budget", "-5", "--debug"])  # anywhere on the line


def test_ctrl_c_is_one_line_and_130(monkeypatch, capsys):
    def interrupted(cfg):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "plan_main", interrupted)
    assert main(["plan", *BLOWUP]) == 130
    err = capsys.readouterr().err
    assert err == "league-ms plan: interrupted\n"


def test_bugs_keep_their_traceback(monkeypatch):
    """Only project errors (and OS / YAML errors) are turned into a line: a bug is not hidden."""

    def broken(cfg):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(cli, "plan_main", broken)
    with pytest.raises(ZeroDivisionError):
        main(["plan", *BLOWUP])


def test_long_messages_are_cut_to_two_lines():
    from league_ms.real.errors import TrajectoryLimitError
    from league_ms.real.trajectory import LimitKind, LimitViolation

    vs = [
        LimitViolation(LimitKind.VELOCITY, f"panda_joint{j}", 0.1, 0.2, 3.0, 2.175, 2, "rad/s")
        for j in range(1, 5)
    ]
    text = cli._message("league-ms real", TrajectoryLimitError(vs, "Pick(cube1, table)"))
    first, second = text.splitlines()
    assert first.startswith("league-ms real: error: Pick(cube1, table): 4 limit violation(s)")
    assert "panda_joint1" in second and "(+3 more; --debug shows all)" in second


def test_resume_safe_keys_are_real_keys():
    cfg = LeagueConfig()
    for key in RESUME_SAFE:
        obj = cfg
        for part in key.split("."):
            obj = getattr(obj, part)  # AttributeError: a documented key that does not exist


# -------------------------------------------------------------- through the installed script
def _script() -> str:
    return str(Path(sys.executable).with_name("league-ms"))


def test_the_script_exits_2_with_one_line():
    res = subprocess.run(
        [_script(), "train", "--budget", "-5"], capture_output=True, text=True, timeout=300
    )
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert res.stderr.strip().splitlines() == [
        "league-ms train: error: command line: curriculum.budget_steps=-5: budget_steps must "
        "be >= 1, got -5"
    ]


def test_ctrl_c_of_the_planner_through_the_script(tmp_path):
    """A real SIGINT to the whole process group, as a terminal's Ctrl-C sends it."""
    proc = subprocess.Popen(
        [_script(), "plan", *BLOWUP, "--time-limit", "120"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    time.sleep(3.0)  # well inside grounding (the limit is 120 s)
    os.killpg(proc.pid, signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        # say what the process printed (a swallowed interrupt shows as "Exception ignored")
        os.killpg(proc.pid, signal.SIGKILL)
        _, err = proc.communicate()
        pytest.fail(f"no exit 60 s after the SIGINT; its stderr: {err[-2000:]!r}")
    assert proc.returncode == 130, err
    assert err == "league-ms plan: interrupted\n"


@pytest.mark.slow
def test_ctrl_c_while_training_leaves_a_checkpoint_that_resumes(tmp_path):
    """SIGINT to the process group once the first checkpoint exists: exit 130, two lines naming
    the checkpoint and the resume command, no stale temporary file, and --resume continues."""
    sets = [
        f"runs_dir={tmp_path}",
        "curriculum.episodes_per_round=1",
        "curriculum.train_steps=200",
        "curriculum.workers=1",
        "eval.every_rounds=0",
        "sac.hidden=[16]",
        "sac.learning_starts=50",
        "sac.batch_size=16",
    ]
    argv = [_script(), "train", "--budget", "100000", "--no-progress", "--set", *sets]
    proc = subprocess.Popen(
        argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )
    deadline = time.time() + 900
    ckpt = None
    while time.time() < deadline and proc.poll() is None:
        found = list(tmp_path.glob("StackAtTarget-v0/league/*/checkpoints/latest.ckpt"))
        if found:
            ckpt = found[0]
            break
        time.sleep(1.0)
    assert ckpt is not None, proc.communicate()[1]
    time.sleep(2.0)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 2 and "interrupted" in lines[0] and str(ckpt) in lines[0], err
    run_dir = ckpt.parent.parent
    assert lines[1].strip() == f"resume with: league-ms train --resume {run_dir}"
    from league_ms.learning.checkpoint import read_header

    assert read_header(ckpt).kind  # whole and checked
    assert not list(run_dir.rglob("*.tmp"))
    cfg = load_config(run_dir / "config.yaml", LeagueConfig)
    assert cfg.curriculum.budget_steps == 100000
