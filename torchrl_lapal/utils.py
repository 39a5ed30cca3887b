"""Small utilities: ``key=value`` config overrides for dataclass configs, matmul precision."""

from __future__ import annotations

import dataclasses
import json
import typing
from collections.abc import Sequence
from typing import Any, TypeVar

__all__ = [
    "MATMUL_PRECISIONS",
    "apply_overrides",
    "config_help",
    "option",
    "run_cli",
    "set_matmul_precision",
]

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


#: Values of :class:`set_matmul_precision`: ``ieee`` (full float32, the default),
#: ``bf16`` (CPU: oneDNN multiplies bfloat16-rounded inputs, accumulating in float32)
#: and ``tf32`` (CUDA: TensorFloat-32 tensor cores).
MATMUL_PRECISIONS = ("ieee", "bf16", "tf32")


class set_matmul_precision:
    """Sets how float32 matrix products run, process-wide; also a context manager that restores.

    Float32 tensors, parameters and optimiser states stay float32; only the inputs of
    matrix products (``mm``, ``addmm``, ``bmm``, ``linear``, compiled or eager) are
    rounded for the multiply. ``bf16`` uses the CPU's AVX512-BF16/AMX units through
    oneDNN: on this project's 2-core benchmark machine it made the LAPAL update 1.28x
    faster at Humanoid-v5 sizes and 1.04x at HalfCheetah-v5 sizes, where small
    kernels dominate (``benchmarks/throughput/``). ``tf32`` does the same with CUDA
    tensor cores. ``ieee`` restores full float32 products.

    Raises ``ValueError`` for an unknown precision, and for ``bf16`` on a CPU without
    bfloat16 support in oneDNN (it would silently be emulated, slower).

    Examples:
        >>> import torch
        >>> with set_matmul_precision("ieee"):
        ...     torch.backends.mkldnn.matmul.fp32_precision
        'ieee'
        >>> set_matmul_precision("fp16")
        Traceback (most recent call last):
        ...
        ValueError: matmul_precision must be one of ('ieee', 'bf16', 'tf32'), got 'fp16'
    """

    def __init__(self, precision: str) -> None:
        import torch

        if precision not in MATMUL_PRECISIONS:
            raise ValueError(
                f"matmul_precision must be one of {MATMUL_PRECISIONS}, got {precision!r}"
            )
        if precision == "bf16" and not torch.ops.mkldnn._is_mkldnn_bf16_supported():
            raise ValueError(
                "matmul_precision=bf16 needs a CPU with bfloat16 support in oneDNN "
                "(AVX512-BF16 or AMX); this one has none: use ieee"
            )
        cpu, cuda = _matmul_backends()
        self.previous = (cpu.fp32_precision, cuda.fp32_precision)
        cpu.fp32_precision = "bf16" if precision == "bf16" else "ieee"
        cuda.fp32_precision = "tf32" if precision == "tf32" else "ieee"

    def __enter__(self) -> set_matmul_precision:
        return self

    def __exit__(self, *exc) -> None:
        cpu, cuda = _matmul_backends()
        cpu.fp32_precision, cuda.fp32_precision = self.previous


def _matmul_backends() -> tuple[Any, Any]:
    """The oneDNN (CPU) and CUDA matmul settings objects (torch imported lazily, like the CLI)."""
    import torch

    return torch.backends.mkldnn.matmul, torch.backends.cuda.matmul  # type: ignore[attr-defined]
