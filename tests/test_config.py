"""Strict YAML config loading: unknown keys, bad types and bad YAML name file, line and key."""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest

from league_ms.config import (
    ConfigError,
    apply_overrides,
    dump_config,
    load_config,
    parse_config,
)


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
