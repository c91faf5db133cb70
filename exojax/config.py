"""Typed configuration: frozen dataclasses filled from TOML / dicts, strictly.

Unknown keys, wrong types and out-of-range values fail with a message naming the key
(`env.scale_range`) and the source file, so a typo never silently falls back to a
default. Validation of ranges lives in each dataclass's `__post_init__` (raise
ValueError); this module handles structure and types.
"""

from __future__ import annotations

import dataclasses
import re
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")


class ConfigError(ValueError):
    """Input that cannot be used: a config key or file, a command-line value, a data or run folder.

    The message names the key, file or option and says what is wrong; the `exojax` command
    prints it without a traceback (any other error is a bug and keeps its traceback).
    """


def from_dict(cls: type[T], data: dict[str, Any], *, source: str = "config", prefix: str = "") -> T:
    """Build dataclass `cls` from a (nested) dict, rejecting unknown keys and wrong types."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: [{prefix or cls.__name__}] must be a table, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        where = f"{prefix}." if prefix else ""
        raise ConfigError(
            f"{source}: unknown key(s) {', '.join(where + k for k in unknown)}; "
            f"known: {', '.join(sorted(fields))}"
        )
    kwargs = {}
    for name, value in data.items():
        key = f"{prefix}.{name}" if prefix else name
        kwargs[name] = _coerce(hints[name], value, key=key, source=source)
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (ValueError, TypeError) as err:
        if not prefix:
            raise ConfigError(f"{source}: [{cls.__name__}] {err}") from None
        raise ConfigError(f"{source}: {_qualify(str(err), prefix, set(fields))}") from None


def _qualify(message: str, prefix: str, fields: set[str]) -> str:
    """A validation message of table `prefix` with its key written in full, once.

    `__post_init__` messages name the key as `train.num_env_steps`, `augment.probability`
    (relative to the parent) or a bare `gamma`; all become the full dotted key, so the
    table is not repeated as `[train] train.num_env_steps`.
    """
    last = prefix.rsplit(".", 1)[-1]
    if message.startswith(prefix + "."):
        return message
    if prefix != last and message.startswith(last + "."):
        return prefix + message[len(last):]
    head = re.match(r"\w+", message)
    if head and head.group() in fields:
        return f"{prefix}.{message}"
    return f"[{prefix}] {message}"


def _coerce(tp: Any, value: Any, *, key: str, source: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if dataclasses.is_dataclass(tp):
        return from_dict(tp, value, source=source, prefix=key)
    if origin in (typing.Union, types.UnionType):
        errors = []
        for option in args:
            if option is type(None) and value is None:
                return None
            try:
                return _coerce(option, value, key=key, source=source)
            except ConfigError as err:
                errors.append(str(err))
        raise ConfigError(f"{source}: {key} = {value!r} does not match {tp}")
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError(f"{source}: {key} = {value!r}, expected one of {', '.join(map(repr, args))}")
        return value
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{source}: {key} must be a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(args[0], v, key=f"{key}[{i}]", source=source) for i, v in enumerate(value))
        if len(args) != len(value):
            raise ConfigError(f"{source}: {key} must have {len(args)} entries, got {len(value)}")
        return tuple(_coerce(a, v, key=f"{key}[{i}]", source=source) for i, (a, v) in enumerate(zip(args, value)))
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{source}: {key} must be a number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{source}: {key} must be an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{source}: {key} must be true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{source}: {key} must be a string, got {value!r}")
        return value
    if tp is Any:
        return value
    raise ConfigError(f"{source}: {key}: unsupported config type {tp}")


def to_dict(obj: Any) -> dict[str, Any]:
    """A dataclass config as plain nested dicts/lists (for TOML/JSON output)."""
    def conv(v: Any) -> Any:
        if dataclasses.is_dataclass(v):
            return {f.name: conv(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, tuple):
            return [conv(x) for x in v]
        return v
    return conv(obj)


def load_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file, naming the file in any parse error."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"config file {path} does not exist") from None
    except IsADirectoryError:
        raise ConfigError(f"config file {path} is a directory; give a TOML file") from None
    except UnicodeDecodeError as err:
        raise ConfigError(f"{path}: not valid UTF-8 text (byte {err.start}); TOML files must be UTF-8") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path}: not valid TOML: {err}") from None


def apply_overrides(data: dict[str, Any], overrides: list[str], *, source: str = "--set") -> dict[str, Any]:
    """Apply `a.b.c=value` overrides (value parsed as a TOML value, bare words as strings)."""
    out = _deepcopy(data)
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"{source} {item!r}: expected key=value")
        key, raw = item.split("=", 1)
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw
        node = out
        parts = key.strip().split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ConfigError(f"{source} {item!r}: {p} is not a table")
        node[parts[-1]] = value
    return out


def _deepcopy(d: Any) -> Any:
    if isinstance(d, dict):
        return {k: _deepcopy(v) for k, v in d.items()}
    if isinstance(d, list):
        return [_deepcopy(v) for v in d]
    return d


def dump_toml(data: dict[str, Any]) -> str:
    """Write nested dicts of scalars/lists as TOML (enough for our resolved configs)."""
    lines: list[str] = []

    def scalar(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (int, float)):
            return repr(v)
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(scalar(x) for x in v) + "]"
        if v is None:
            raise ConfigError("TOML has no null; leave the key out instead")
        raise ConfigError(f"cannot write {type(v).__name__} to TOML")

    def table(d: dict[str, Any], name: str) -> None:
        plain = {k: v for k, v in d.items() if not isinstance(v, dict) and v is not None}
        subs = {k: v for k, v in d.items() if isinstance(v, dict)}
        if name and plain:
            lines.append(f"[{name}]")
        for k, v in plain.items():
            lines.append(f"{k} = {scalar(v)}")
        if plain:
            lines.append("")
        for k, v in subs.items():
            table(v, f"{name}.{k}" if name else k)

    table(data, "")
    return "\n".join(lines).rstrip() + "\n"
