"""Functional building blocks shared by the networks and the fast losses."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

__all__ = ["linear", "sequential"]


def linear(x: Tensor, weight: Tensor, bias: Tensor | None) -> Tensor:
    """``F.linear``; under ``torch.compile`` a matmul plus a separate bias add.

    Inductor lowers ``F.linear`` on the CPU to ``addmm``, which first copies the
    broadcast bias into the output and then accumulates the product onto it. As a
    separate add the bias fuses into the elementwise kernel that follows (the
    activation), saving that copy. Eagerly, ``addmm`` is the faster of the two.
    The result is the same up to float rounding (the bias is added after the
    product instead of before its accumulation).

    Examples:
        >>> import torch
        >>> x, w, b = torch.randn(4, 3), torch.randn(5, 3), torch.randn(5)
        >>> compiled = torch.compile(linear)(x, w, b)
        >>> torch.allclose(compiled, torch.nn.functional.linear(x, w, b), atol=1e-6)
        True
    """
    if not torch.compiler.is_compiling():
        return F.linear(x, weight, bias)
    out = torch.matmul(x, weight.mT)
    if bias is None:
        return out
    # The view keeps Inductor's post-grad pass from folding `mm + bias` back into addmm.
    return (out.unsqueeze(0) + bias).squeeze(0)


def sequential(net: nn.Sequential, x: Tensor) -> Tensor:
    """``net(x)`` for a sequential MLP, its ``nn.Linear`` layers through :func:`linear`.

    Used by :class:`~torchrl_lapal.Discriminator` and :class:`~torchrl_lapal.ActionCVAE`,
    so that they run this way inside the compiled SAC step. Eagerly it is ``net(x)``.
    """
    if not torch.compiler.is_compiling():
        return net(x)
    for layer in net:
        x = linear(x, layer.weight, layer.bias) if isinstance(layer, nn.Linear) else layer(x)
    return x
