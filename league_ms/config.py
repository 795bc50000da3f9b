"""Strict YAML -> typed dataclass configs, with errors that name the file, line and key.

    cfg = load_config("configs/stack_at_target.yaml", LeagueConfig)
    cfg = apply_overrides(cfg, {"curriculum.episodes_per_round": 4})

Unknown keys, wrong types and malformed YAML are refused (`ConfigError`), never half-loaded. Nested
dataclasses are filled from nested mappings; a field may be a dataclass, a scalar (bool, int, float,
str), `X | None`, a tuple/list of scalars, or a `dict[str, scalar]`.

A YAML table merges into its field's default key by key (so `sac: {gamma: 0.95}` keeps the rest of
`LeagueConfig.sac`'s default, not of a bare `SACConfig()`); a list or a dict replaces the default.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml

T = TypeVar("T")


class ConfigError(ValueError):
    """A config file or override is malformed: the message names the file, line and key."""


def _where(file: str, node: yaml.Node | None) -> str:
    if node is None:
        return file
    return f"{file}:{node.start_mark.line + 1}"


def _scalar(node: yaml.Node) -> Any:
    return yaml.safe_load(yaml.serialize(node))


def _convert(tp: Any, node: yaml.Node, file: str, key: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if isinstance(node, yaml.ScalarNode) and _scalar(node) is None and type(None) in args:
            return None
        errors = []
        for arg in (a for a in args if a is not type(None)):
            try:
                return _convert(arg, node, file, key)
            except ConfigError as e:
                errors.append(str(e))
        raise ConfigError(errors[-1])
    if dataclasses.is_dataclass(tp):
        if not isinstance(node, yaml.MappingNode):
            raise ConfigError(f"{_where(file, node)}: key '{key}' must be a mapping of fields")
        return _build(tp, node, file, key)
    if origin in (tuple, list):
        if not isinstance(node, yaml.SequenceNode):
            raise ConfigError(f"{_where(file, node)}: key '{key}' must be a list")
        item_tp = args[0] if args else Any
        items = [_convert(item_tp, n, file, f"{key}[{i}]") for i, n in enumerate(node.value)]
        return tuple(items) if origin is tuple else items
    if origin is dict:
        if not isinstance(node, yaml.MappingNode):
            raise ConfigError(f"{_where(file, node)}: key '{key}' must be a mapping")
        val_tp = args[1] if len(args) == 2 else Any
        return {_scalar(k): _convert(val_tp, v, file, f"{key}.{_scalar(k)}") for k, v in node.value}
    if not isinstance(node, yaml.ScalarNode):
        raise ConfigError(f"{_where(file, node)}: key '{key}' must be a single value")
    value = _scalar(node)
    return _coerce(tp, value, f"{_where(file, node)}: key '{key}'")


def _coerce(tp: Any, value: Any, where: str) -> Any:
    if tp is Any:
        return value
    if tp is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if tp in (bool, int, float, str):
        if type(value) is not tp:
            raise ConfigError(f"{where} must be {tp.__name__}, got {value!r}")
        return value
    if typing.get_origin(tp) is typing.Literal:
        if value not in typing.get_args(tp):
            raise ConfigError(f"{where} must be one of {list(typing.get_args(tp))}, got {value!r}")
        return value
    raise ConfigError(f"{where}: unsupported field type {tp}")


def _default(f: dataclasses.Field, base: Any) -> Any:
    """The value a nested table merges into: the enclosing default's, else the field's own."""
    if base is not None:
        return getattr(base, f.name)
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None


def _build(
    cls: type[T], node: yaml.MappingNode, file: str, prefix: str = "", base: Any = None
) -> T:
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}  # type: ignore[arg-type]
    values: dict[str, Any] = {}
    for key_node, value_node in node.value:
        key = _scalar(key_node)
        path = f"{prefix}.{key}" if prefix else str(key)
        if key not in fields:
            raise ConfigError(
                f"{_where(file, key_node)}: unknown key '{path}' "
                f"(valid keys{' of ' + prefix if prefix else ''}: {', '.join(sorted(fields))})"
            )
        if key in values:
            raise ConfigError(f"{_where(file, key_node)}: key '{path}' is given twice")
        if dataclasses.is_dataclass(hints[key]) and isinstance(value_node, yaml.MappingNode):
            default = _default(fields[key], base)
            values[key] = _build(hints[key], value_node, file, path, default)
        else:
            values[key] = _convert(hints[key], value_node, file, path)
    try:
        return dataclasses.replace(base, **values) if base is not None else cls(**values)
    except TypeError as e:  # a required field is missing
        raise ConfigError(f"{_where(file, node)}: {prefix or cls.__name__}: {e}") from None
    except ValueError as e:  # the dataclass' own validation
        raise ConfigError(f"{_where(file, node)}: {prefix or cls.__name__}: {e}") from None


def parse_config(text: str, cls: type[T], file: str = "<string>") -> T:
    try:
        node = yaml.compose(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        line = f":{mark.line + 1}:{mark.column + 1}" if mark else ""
        raise ConfigError(f"{file}{line}: malformed YAML: {getattr(e, 'problem', e)}") from None
    if node is None:
        return _build(cls, yaml.MappingNode("tag:yaml.org,2002:map", []), file)
    if not isinstance(node, yaml.MappingNode):
        raise ConfigError(f"{_where(file, node)}: the top level must be a mapping of keys")
    return _build(cls, node, file)


def load_config(path: str | Path, cls: type[T]) -> T:
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise ConfigError(f"{path}: cannot read config: {e.strerror}") from None
    return parse_config(text, cls, str(path))


def apply_overrides(cfg: T, overrides: Mapping[str, Any], source: str = "override") -> T:
    """Replace dotted keys (`"curriculum.episodes_per_round": 4`) in a frozen config."""
    for dotted, value in overrides.items():
        cfg = _replace_path(cfg, dotted.split("."), value, dotted, source)
    return cfg


def _replace_path(obj: Any, parts: list[str], value: Any, dotted: str, source: str) -> Any:
    names = {f.name for f in dataclasses.fields(obj)}
    head = parts[0]
    if head not in names:
        raise ConfigError(f"{source}: unknown key '{dotted}' (valid: {', '.join(sorted(names))})")
    if len(parts) == 1:
        tp = typing.get_type_hints(type(obj))[head]
        node = yaml.compose(yaml.safe_dump(value))
        return _replaced(obj, head, _convert(tp, node, source, dotted), dotted, source, value)
    child = getattr(obj, head)
    if not dataclasses.is_dataclass(child):
        raise ConfigError(
            f"{source}: unknown key '{dotted}' ('{head}' is a single value, not a section)"
        )
    child = _replace_path(child, parts[1:], value, dotted, source)
    return _replaced(obj, head, child, dotted, source, value)


def _replaced(obj: Any, name: str, new: Any, dotted: str, source: str, value: Any) -> Any:
    """`dataclasses.replace` whose validation error (`__post_init__`) names the key and value."""
    try:
        return dataclasses.replace(obj, **{name: new})
    except ConfigError:
        raise
    except (TypeError, ValueError) as e:
        raise ConfigError(f"{source}: {dotted}={value!r}: {e}") from None


def check_fields(
    cfg: Any,
    *,
    positive: tuple[str, ...] = (),
    non_negative: tuple[str, ...] = (),
    unit: tuple[str, ...] = (),
    open_unit: tuple[str, ...] = (),
    finite: tuple[str, ...] = (),
    sizes: tuple[str, ...] = (),
) -> None:
    """Range checks for a config dataclass' `__post_init__`; raises ValueError naming the field
    and the value (load_config adds the file, line and section). A None value is not checked
    (`X | None` fields mean "off"/"default" by None). Every check refuses NaN.

    positive: finite and > 0; non_negative: finite and >= 0; unit: in [0, 1]; open_unit: in
    (0, 1]; finite: any finite number; sizes: a non-empty sequence of ints >= 1 (layer sizes).
    """
    checks = (
        (positive, lambda v: v > 0, "> 0"),
        (non_negative, lambda v: v >= 0, ">= 0"),
        (unit, lambda v: 0 <= v <= 1, "in [0, 1]"),
        (open_unit, lambda v: 0 < v <= 1, "in (0, 1]"),
        (finite, lambda v: True, "finite"),
    )
    for names, ok, what in checks:
        for name in names:
            value = getattr(cfg, name)
            if value is None:
                continue
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not math.isfinite(value)
                or not ok(value)
            ):
                raise ValueError(f"{name} must be {what}, got {value!r}")
    for name in sizes:
        value = getattr(cfg, name)
        items = tuple(value) if isinstance(value, (tuple, list)) else None
        if not items or any(isinstance(x, bool) or not isinstance(x, int) or x < 1 for x in items):
            raise ValueError(f"{name} must be a non-empty list of sizes >= 1, got {value!r}")


def to_dict(cfg: Any) -> dict[str, Any]:
    """A plain, YAML-safe dict of a config (tuples become lists)."""

    def plain(v: Any) -> Any:
        if dataclasses.is_dataclass(v):
            return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, (tuple, list)):
            return [plain(x) for x in v]
        if isinstance(v, dict):
            return {k: plain(x) for k, x in v.items()}
        return v

    return plain(cfg)


def dump_config(cfg: Any) -> str:
    return yaml.safe_dump(to_dict(cfg), sort_keys=False)
