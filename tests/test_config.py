"""Strict YAML config loading: unknown keys, bad types and bad YAML name file, line and key."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import pytest
import yaml

from league_ms.config import (
    ConfigError,
    apply_overrides,
    dump_config,
    load_config,
    parse_config,
    to_dict,
)
from league_ms.league.config import SKILL_SAC, LeagueConfig


@dataclass(frozen=True)
class Inner:
    lr: float = 3e-4
    """learning rate"""
    hidden: tuple[int, ...] = (256, 256)
    """hidden sizes"""


@dataclass(frozen=True)
class Outer:
    name: str = "x"
    steps: int = 10
    device: str | None = None
    inner: Inner = field(default_factory=Inner)

    def __post_init__(self) -> None:
        if self.steps <= 0:
            raise ValueError(f"steps must be positive, got {self.steps}")


def test_nested_values_and_defaults() -> None:
    cfg = parse_config("steps: 5\ninner:\n  lr: 1\n  hidden: [64, 32]\n", Outer)
    assert cfg == Outer(steps=5, inner=Inner(lr=1.0, hidden=(64, 32)))
    assert parse_config("", Outer) == Outer()
    assert parse_config("device: null\n", Outer).device is None


def test_unknown_key_is_named_with_file_and_line(tmp_path) -> None:
    p = tmp_path / "task.yaml"
    p.write_text("steps: 5\ninner:\n  lr: 1\n  hiden: [1]\n")
    with pytest.raises(ConfigError, match=r"task\.yaml:4: unknown key 'inner\.hiden'"):
        load_config(p, Outer)


def test_wrong_type_is_named() -> None:
    with pytest.raises(ConfigError, match=r"<string>:1: key 'steps' must be int, got 'many'"):
        parse_config("steps: many\n", Outer)
    with pytest.raises(ConfigError, match=r"key 'inner\.hidden\[1\]' must be int"):
        parse_config("inner:\n  hidden: [1, x]\n", Outer)


def test_validation_and_malformed_yaml_and_missing_file(tmp_path) -> None:
    with pytest.raises(ConfigError, match="steps must be positive"):
        parse_config("steps: 0\n", Outer)
    with pytest.raises(ConfigError, match=r"bad\.yaml:2:\d+: malformed YAML"):
        parse_config("steps: 1\n  inner: [\n", Outer, "bad.yaml")
    with pytest.raises(ConfigError, match="cannot read config"):
        load_config(tmp_path / "missing.yaml", Outer)
    with pytest.raises(ConfigError, match="given twice"):
        parse_config("steps: 1\nsteps: 2\n", Outer)


def test_overrides_and_round_trip() -> None:
    cfg = apply_overrides(Outer(), {"inner.lr": 0.1, "steps": 3})
    assert cfg.inner.lr == 0.1 and cfg.steps == 3
    with pytest.raises(ConfigError, match=r"unknown key 'inner\.nope'"):
        apply_overrides(Outer(), {"inner.nope": 1})
    with pytest.raises(ConfigError, match="must be int"):
        apply_overrides(Outer(), {"steps": "x"})
    assert parse_config(dump_config(cfg), Outer) == cfg


# ------------------------------------------------ learner and run configs are range-checked
@pytest.mark.parametrize(
    ("yaml_text", "line", "message"),
    [
        ("sac:\n  gamma: 7.5\n", 2, r"sac: gamma must be in \[0, 1\], got 7.5"),
        ("sac:\n  hidden: [-1]\n", 2, r"sac: hidden must be a non-empty list of sizes >= 1"),
        ("sac:\n  hidden: []\n", 2, r"sac: hidden must be a non-empty list"),
        ("sac:\n  tau: 0.0\n", 2, r"sac: tau must be in \(0, 1\]"),
        ("sac:\n  batch_size: 0\n", 2, r"sac: batch_size must be > 0"),
        ("sac:\n  actor_lr: .nan\n", 2, r"sac: actor_lr must be > 0, got nan"),
        ("sac:\n  init_alpha: -1.0\n", 2, r"sac: init_alpha must be > 0"),
        ("sac:\n  log_std_min: 3.0\n", 2, r"sac: log_std_min \(3.0\) must be below"),
        ("sac:\n  buffer_size: 0\n", 2, r"sac: buffer_size must be > 0"),
        ("eval:\n  episodes: 0\n", 2, r"eval: episodes must be >= 1, got 0"),
        ("eval:\n  every_rounds: -1\n", 2, r"eval: every_rounds must be >= 0"),
        ("eval:\n  seed: -3\n", 2, r"eval: seed must be >= 0"),
        ("curriculum:\n  workers: 0\n", 2, r"curriculum: workers must be >= 1"),
        ("curriculum:\n  pool_size: 0\n", 2, r"curriculum: pool_size must be >= 1"),
        ("curriculum:\n  converge_rounds: 0\n", 2, r"curriculum: converge_rounds must be >= 1"),
        ("seed: -1\n", 1, r"LeagueConfig: seed must be >= 0"),
    ],
)
def test_league_config_ranges_are_checked_at_load(tmp_path, yaml_text, line, message) -> None:
    from league_ms.league.config import LeagueConfig

    path = tmp_path / "run.yaml"
    path.write_text(yaml_text)
    with pytest.raises(ConfigError, match=rf"run\.yaml:{line}: {message}"):
        load_config(path, LeagueConfig)


@pytest.mark.parametrize(
    "change",
    [
        {"gamma": 1.5},
        {"gae_lambda": -0.1},
        {"lr": 0.0},
        {"num_minibatches": 0},
        {"update_epochs": 0},
        {"clip_coef": 0.0},
        {"hidden": (0,)},
        {"target_kl": -1.0},
        {"max_grad_norm": float("inf")},
    ],
)
def test_ppo_config_ranges(change) -> None:
    from league_ms.learning.ppo import PPOConfig

    (name,) = change
    with pytest.raises(ValueError, match=rf"{name} must be"):
        PPOConfig(**change)


def test_defaults_and_shipped_configs_are_valid() -> None:
    from pathlib import Path

    from league_ms.league.config import LeagueConfig
    from league_ms.learning.ppo import PPOConfig
    from league_ms.learning.sac import SACConfig

    SACConfig(), PPOConfig(), LeagueConfig(), PPOConfig(target_kl=None)
    root = Path(__file__).resolve().parents[1]
    for path in sorted((root / "configs").glob("*.yaml")):
        load_config(path, LeagueConfig)
    for path in sorted((root / "skills").glob("*/config.yaml")):
        load_config(path, LeagueConfig)


def test_override_validation_names_the_key_and_value() -> None:
    from league_ms.league.config import LeagueConfig

    with pytest.raises(ConfigError, match=r"--set: sac.gamma=7.5: gamma must be in \[0, 1\]"):
        apply_overrides(LeagueConfig(), {"sac.gamma": 7.5}, "--set")
    with pytest.raises(ConfigError, match=r"'workers' is a single value, not a section"):
        apply_overrides(LeagueConfig(), {"curriculum.workers.x": 1}, "--set")


@dataclass(frozen=True)
class WithDefault:
    inner: Inner = field(default_factory=lambda: Inner(lr=0.5, hidden=(8,)))


def test_a_table_merges_into_its_fields_default() -> None:
    # `inner:` keeps the field default's hidden, not the bare Inner() one
    assert parse_config("inner:\n  lr: 2\n", WithDefault).inner == Inner(lr=2.0, hidden=(8,))
    assert parse_config("{}", WithDefault).inner == Inner(lr=0.5, hidden=(8,))
    with pytest.raises(ConfigError, match=r"<string>:2: unknown key 'inner.lr2'"):
        parse_config("inner:\n  lr2: 2\n", WithDefault)
    league = parse_config("sac:\n  gamma: 0.95\n", LeagueConfig)
    assert league.sac == replace(SKILL_SAC, gamma=0.95)


def _leaves(node: dict, prefix: str = "") -> dict[str, object]:
    out: dict[str, object] = {}
    for key, value in node.items():
        if isinstance(value, dict):
            out.update(_leaves(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


@pytest.mark.parametrize(
    "path",
    sorted((Path(__file__).resolve().parents[1] / "configs").glob("*.yaml")),
    ids=lambda p: p.name,
)
def test_task_configs_list_only_what_differs_from_the_defaults(path) -> None:
    defaults = to_dict(LeagueConfig())
    same = []
    for key, value in _leaves(yaml.safe_load(path.read_text()) or {}).items():
        default: object = defaults
        for part in key.split("."):
            default = default[part]  # type: ignore[index]
        if value == default or (isinstance(default, tuple) and tuple(value) == default):
            same.append(key)
    assert not same, f"{path} repeats defaults: {same}"
