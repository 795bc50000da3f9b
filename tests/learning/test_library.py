from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

import league_ms
from league_ms.learning.checkpoint import CheckpointCorruptError
from league_ms.learning.layout import LayoutError, ObservationLayout
from league_ms.learning.library import (
    ObservationLayoutMismatchError,
    SkillLibrary,
    SkillLibraryError,
    SkillNotFoundError,
)
from league_ms.learning.ppo import PPO, PPOConfig, train_ppo
from league_ms.learning.sac import SAC, SACConfig, train_sac
from league_ms.learning.toy_envs import PointReach, PointReachConfig
from league_ms.symbolic.structs import LiftedAtom, LiftedOperator, Predicate, Type, Variable

PEG = Type("peg")
X = Variable("?object", PEG)
HOLDING = Predicate("Holding", (PEG,))
HANDEMPTY = LiftedAtom(Predicate("HandEmpty", ()), ())
PICK = LiftedOperator("Pick", (X,), {HANDEMPTY}, {LiftedAtom(HOLDING, (X,))}, {HANDEMPTY})
LAYOUT = ObservationLayout.of([("robot.tcp_pos", 2), ("?object.pos", 2)])


def _trained_sac() -> SAC:
    env = PointReach(PointReachConfig(num_envs=4), seed=0)
    cfg = SACConfig(hidden=(32, 32), learning_starts=100, buffer_size=2_000)
    agent = SAC(env.obs_dim, env.act_dim, cfg)
    train_sac(env, cfg, 120, agent=agent, progress=False)
    return agent


def test_sac_skill_round_trip(tmp_path: Path) -> None:
    lib = SkillLibrary(tmp_path / "skills")
    agent = _trained_sac()
    path = lib.save(PICK, agent, LAYOUT, task="StackAtTarget")
    manifest = json.loads(path.read_text())
    assert manifest["operator"] == "Pick" and manifest["parameters"] == [["?object", "peg"]]
    assert manifest["algorithm"] == "sac" and manifest["training_steps"] == 120
    assert manifest["task"] == "StackAtTarget"
    assert manifest["league_ms_version"] == league_ms.__version__
    assert manifest["observation"] == [
        {"name": "robot.tcp_pos", "size": 2},
        {"name": "?object.pos", "size": 2},
    ]
    assert manifest["config"]["hidden"] == [32, 32]
    assert lib.names() == ["Pick"] and PICK in lib and "Place" not in lib

    skill = lib.load(PICK, LAYOUT, act_dim=2)
    obs = torch.rand(10, 4) * 2 - 1
    assert torch.equal(skill.act(obs), agent.act(obs, deterministic=True))
    assert skill.learner.cfg.hidden == (32, 32) and skill.learner.env_steps == 120
    assert skill.manifest.task == "StackAtTarget"


def test_a_fine_tuning_anchor_is_not_part_of_the_saved_skill(tmp_path: Path) -> None:
    """SAC.anchor belongs to the run that keeps training a loaded skill; the library ships the
    skill alone, so a library loaded later is anchored afresh to what it loads."""
    lib = SkillLibrary(tmp_path / "skills")
    agent = _trained_sac()
    agent.anchor_to_current(1.0)
    lib.save(PICK, agent, LAYOUT, task="StackAtTarget")
    loaded = lib.load(PICK, LAYOUT).learner
    assert loaded.anchor is None and loaded.anchor_weight == 0.0
    assert agent.anchor is not None  # saving left the run's learner as it was


def test_ppo_skill_round_trip(tmp_path: Path) -> None:
    cfg = PPOConfig(hidden=(16,), num_steps=10, num_minibatches=2, normalize_obs=True)
    agent = PPO(4, 2, cfg)
    train_ppo(
        PointReach(PointReachConfig(num_envs=4), seed=1), cfg, 80, agent=agent, progress=False
    )
    lib = SkillLibrary(tmp_path)
    lib.save("Pick", agent, LAYOUT, task="StowHammer", parameters=[("?object", "peg")])
    skill = lib.load("Pick", LAYOUT)
    obs = torch.rand(5, 4)
    assert skill.manifest.algorithm == "ppo"
    assert torch.equal(skill.act(obs), agent.act(obs, deterministic=True))


def test_mismatched_observation_layout_is_refused_naming_the_segment(tmp_path: Path) -> None:
    lib = SkillLibrary(tmp_path)
    lib.save(PICK, _trained_sac(), LAYOUT, task="StowHammer")
    other = ObservationLayout.of([("robot.tcp_pos", 2), ("?object.quat", 2)])
    with pytest.raises(
        ObservationLayoutMismatchError,
        match=r"Pick \(trained in StowHammer\).*segment 1 is \?object\.pos\[2\] in the library "
        r"but \?object\.quat\[2\] in the target",
    ):
        lib.load(PICK, other)
    longer = ObservationLayout.of(
        [*((s.name, s.size) for s in LAYOUT.segments), ("?object.vel", 3)]
    )
    with pytest.raises(
        ObservationLayoutMismatchError, match=r"extra segment\(s\) \?object\.vel\[3\] in the target"
    ):
        lib.load(PICK, longer)


def test_signature_act_dim_and_missing_skills_are_refused(tmp_path: Path) -> None:
    lib = SkillLibrary(tmp_path)
    lib.save(PICK, _trained_sac(), LAYOUT, task="StowHammer")
    hammer = Type("hammer")
    pick_hammer = LiftedOperator("Pick", (Variable("?object", hammer),), set(), set(), set())
    with pytest.raises(SkillLibraryError, match=r"saved signature \[\('\?object', 'peg'\)\]"):
        lib.load(pick_hammer, LAYOUT)
    with pytest.raises(SkillLibraryError, match="saved act_dim 2, target env has 3"):
        lib.load(PICK, LAYOUT, act_dim=3)
    with pytest.raises(SkillNotFoundError, match=r"'Place' is not in the library .*has: Pick"):
        lib.load("Place", LAYOUT)
    with pytest.raises(SkillLibraryError, match="observation layout has 5 dims"):
        lib.save(PICK, _trained_sac(), ObservationLayout.of([("x", 5)]), task="T")


def test_corrupt_weights_are_refused(tmp_path: Path) -> None:
    lib = SkillLibrary(tmp_path)
    lib.save(PICK, _trained_sac(), LAYOUT, task="StowHammer")
    (weights,) = (tmp_path / "Pick").glob("weights-*.ckpt")
    raw = bytearray(weights.read_bytes())
    raw[-7] ^= 0x55
    weights.write_bytes(bytes(raw))
    with pytest.raises(CheckpointCorruptError, match=r"Pick/weights-[0-9a-f]{12}\.ckpt.*checksum"):
        lib.load(PICK, LAYOUT)
    (tmp_path / "Pick" / "manifest.json").write_text("{")
    with pytest.raises(SkillLibraryError, match="manifest is not valid JSON"):
        lib.load(PICK, LAYOUT)


def test_layout_validation() -> None:
    assert LAYOUT.dim == 4 and LAYOUT.slices()["?object.pos"] == slice(2, 4)
    assert ObservationLayout.from_json(LAYOUT.to_json()) == LAYOUT
    assert LAYOUT.mismatch(LAYOUT) is None
    with pytest.raises(LayoutError, match="duplicate"):
        ObservationLayout.of([("a", 1), ("a", 2)])
    with pytest.raises(LayoutError, match="size 0 must be > 0"):
        ObservationLayout.of([("a", 0)])


def test_saving_again_replaces_the_skill_and_its_weights(tmp_path: Path) -> None:
    lib = SkillLibrary(tmp_path)
    first, second = _trained_sac(), _trained_sac()
    with torch.no_grad():
        for p in second.actor.parameters():
            p.add_(0.5)
    lib.save(PICK, first, LAYOUT, task="StowHammer")
    lib.save(PICK, second, LAYOUT, task="MakeCoffee")
    assert len(list((tmp_path / "Pick").glob("weights-*.ckpt"))) == 1
    skill = lib.load(PICK, LAYOUT)
    obs = torch.rand(4, 4)
    assert skill.manifest.task == "MakeCoffee"
    assert torch.equal(skill.act(obs), second.act(obs, deterministic=True))
    with pytest.raises(SkillLibraryError, match="cannot save a str"):
        lib.save(PICK, "not a learner", LAYOUT, task="T")  # type: ignore[arg-type]


# ------------------------------------------------ weights tied to their manifest (issue 17)
PLACE = LiftedOperator("Place", (X,), {LiftedAtom(HOLDING, (X,))}, {HANDEMPTY}, set())


def _untrained_sac(seed: int) -> SAC:
    return SAC(4, 2, SACConfig(hidden=(8,), seed=seed))


def _two_skills(tmp_path: Path) -> SkillLibrary:
    lib = SkillLibrary(tmp_path / "skills")
    lib.save(PICK, _untrained_sac(0), LAYOUT, task="T")
    lib.save(PLACE, _untrained_sac(1), LAYOUT, task="T")
    return lib


def test_manifest_records_the_weights_sha256_and_the_header_repeats_the_skill(tmp_path):
    import hashlib

    from league_ms.learning.checkpoint import read_header

    lib = _two_skills(tmp_path)
    m = lib.manifest("Pick")
    weights = tmp_path / "skills" / "Pick" / m.weights
    assert m.weights_sha256 == hashlib.sha256(weights.read_bytes()).hexdigest()
    header = read_header(weights)
    assert header.extra == {"operator": "Pick", "observation": LAYOUT.to_json()}
    assert lib.verify("Pick") == m


def test_another_skills_weights_under_this_name_are_refused_naming_both(tmp_path):
    """Place's weights saved under Pick's name used to load silently (same layout, same dims)."""
    lib = _two_skills(tmp_path)
    pick, place = lib.manifest("Pick"), lib.manifest("Place")
    folder = tmp_path / "skills"
    (folder / "Pick" / pick.weights).write_bytes((folder / "Place" / place.weights).read_bytes())
    with pytest.raises(SkillLibraryError, match=r"skill Pick: .*sha256 .* not this skill's"):
        lib.load(PICK, LAYOUT)
    # a manifest edited to match the moved file: the file's header still says Place
    data = json.loads((folder / "Pick" / "manifest.json").read_text())
    data["weights_sha256"] = place.weights_sha256
    (folder / "Pick" / "manifest.json").write_text(json.dumps(data))
    with pytest.raises(SkillLibraryError, match=r"holds the weights of Place .* not of Pick"):
        lib.load(PICK, LAYOUT)


def test_weights_saved_for_another_layout_are_refused(tmp_path):
    lib = SkillLibrary(tmp_path / "skills")
    other = ObservationLayout.of([("robot.tcp_pos", 2), ("?object.rel_tcp", 2)])
    lib.save(PICK, _untrained_sac(0), other, task="T")
    m = lib.manifest("Pick")
    path = tmp_path / "skills" / "Pick" / "manifest.json"
    data = json.loads(path.read_text())
    data["observation"] = LAYOUT.to_json()  # the manifest claims the layout the target has
    path.write_text(json.dumps(data))
    with pytest.raises(SkillLibraryError, match=r"saved for observation layout .*rel_tcp"):
        lib.load(PICK, LAYOUT)
    assert m.observation == other


def test_a_manifest_without_sha256_loads_with_one_warning_line(tmp_path, capsys):
    import hashlib

    lib = _two_skills(tmp_path)
    path = tmp_path / "skills" / "Pick" / "manifest.json"
    data = json.loads(path.read_text())
    del data["weights_sha256"]
    path.write_text(json.dumps(data))
    lib.load(PICK, LAYOUT)
    lib.load(PICK, LAYOUT)  # once per manifest and process
    err = capsys.readouterr().err
    digest = hashlib.sha256((path.parent / data["weights"]).read_bytes()).hexdigest()
    assert err.count("\n") == 1 and "has no weights_sha256" in err
    assert f'"weights_sha256": "{digest}"' in err  # what to pin it with


def test_a_manifest_config_out_of_range_is_a_library_error(tmp_path):
    lib = _two_skills(tmp_path)
    path = tmp_path / "skills" / "Pick" / "manifest.json"
    data = json.loads(path.read_text())
    data["config"]["gamma"] = 7.5
    path.write_text(json.dumps(data))
    with pytest.raises(SkillLibraryError, match=r"manifest.json: config does not fit .*gamma"):
        lib.load(PICK, LAYOUT)


@pytest.mark.parametrize(
    "library", ["stack_at_target", "peg_in_hole", "stow_hammer", "make_coffee"]
)
def test_shipped_libraries_verify_without_a_warning(library, capsys):
    lib = SkillLibrary(Path(__file__).resolve().parents[2] / "skills" / library)
    assert lib.names()
    for name in lib.names():
        m = lib.verify(name)
        assert m.weights_sha256 is not None
        lib.load(name, None)
    assert capsys.readouterr().err == ""
