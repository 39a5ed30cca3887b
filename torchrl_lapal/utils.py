"""Small utilities: ``key=value`` config overrides for dataclass configs."""

from __future__ import annotations

import dataclasses
import json
import typing
from collections.abc import Sequence
from typing import Any, TypeVar

__all__ = ["apply_overrides", "config_help", "option", "run_cli"]

T = TypeVar("T")


def _convert(name: str, raw: str, kind: Any) -> Any:
    origin = typing.get_origin(kind)
    args = [a for a in typing.get_args(kind) if a is not type(None)]
    if raw.lower() in ("none", "null") and type(None) in typing.get_args(kind):
        return None
    if origin is typing.Union or (
        origin is not None and str(origin) == "<class 'types.UnionType'>"
    ):
        kind = args[0]
        origin = typing.get_origin(kind)
    try:
        if kind is bool:
            if raw.lower() in ("1", "true", "yes", "on"):
                return True
            if raw.lower() in ("0", "false", "no", "off"):
                return False
            raise ValueError(raw)
        if kind in (int, float, str):
            return kind(float(raw)) if kind is int and "e" in raw.lower() else kind(raw)
        if origin in (tuple, list):
            values = json.loads(raw) if raw.startswith("[") else [v for v in raw.split(",") if v]
            elem = typing.get_args(kind)[0] if typing.get_args(kind) else str
            return origin(elem(v) for v in values)
    except (ValueError, json.JSONDecodeError) as err:
        raise ValueError(f"cannot read {name}={raw!r} as {kind}") from err
    return raw


def apply_overrides(config: T, overrides: Sequence[str]) -> T:
    """Returns a copy of dataclass ``config`` with ``key=value`` overrides applied.

    Examples:
        >>> from dataclasses import dataclass
        >>> @dataclass
        ... class C:
        ...     seed: int = 0
        ...     algo: str = "lapal"
        ...     cells: tuple[int, ...] = (256, 256)
        >>> apply_overrides(C(), ["seed=3", "algo=gail", "cells=64,64"])
        C(seed=3, algo='gail', cells=(64, 64))
        >>> apply_overrides(C(), ["sede=3"])
        Traceback (most recent call last):
        ...
        ValueError: unknown option 'sede'; options are: seed, algo, cells
    """
    fields = {f.name: f for f in dataclasses.fields(config)}  # type: ignore[arg-type]
    hints = typing.get_type_hints(type(config))
    changes: dict[str, Any] = {}
    for item in overrides:
        if "=" not in item:
            raise ValueError(f"expected key=value, got {item!r}")
        key, raw = item.split("=", 1)
        key = key.strip().lstrip("-").replace("-", "_")
        if key not in fields:
            raise ValueError(f"unknown option {key!r}; options are: {', '.join(fields)}")
        changes[key] = _convert(key, raw, hints[key])
    return dataclasses.replace(config, **changes)  # type: ignore[type-var]


def config_help(config: Any) -> str:
    """One line per field: name, default and the ``help`` metadata of the field."""
    lines = []
    for f in dataclasses.fields(config):
        lines.append(f"  {f.name}={getattr(config, f.name)!r}  {f.metadata.get('help', '')}")
    return "\n".join(lines)


def option(default: Any, help: str) -> Any:
    """A dataclass field with a default and the ``help`` text :func:`config_help` prints."""
    return dataclasses.field(default=default, metadata={"help": help})


def run_cli(config: Any, main: Any, doc: str | None, argv: Sequence[str]) -> Any:
    """``--help`` prints ``doc`` and every option; else ``main(config with key=value overrides)``."""
    if any(a in ("-h", "--help") for a in argv):
        print((doc or "") + "\nOptions (key=value):\n" + config_help(config))
        raise SystemExit(0)
    return main(apply_overrides(config, list(argv)))
