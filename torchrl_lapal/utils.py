"""Small utilities: float32 matmul precision.

The example scripts' command lines are Hydra configs: :mod:`torchrl_lapal.trainers.configs`.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "MATMUL_PRECISIONS",
    "set_matmul_precision",
]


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
