"""Functional building blocks shared by the networks and the fast losses."""

from __future__ import annotations

from typing import TypeGuard

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torchrl.modules import MLP

__all__ = ["linear", "sequential"]


def linear(x: Tensor, weight: Tensor, bias: Tensor | None) -> Tensor:
    """``F.linear``; under ``torch.compile`` a matmul plus a separate bias add.

    ``weight`` is ``[out, in]``, or ``[E, out, in]`` for an ensemble applied to ``x``
    ``[E, B, in]`` with ``bias`` ``[E, 1, out]`` (eagerly then ``baddbmm``).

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
        if weight.dim() == 2:
            return F.linear(x, weight, bias)
        if bias is None:  # an ensemble: one weight per leading index
            return torch.matmul(x, weight.mT)
        return torch.baddbmm(bias, x, weight.mT)
    out = torch.matmul(x, weight.mT)
    if bias is None:
        return out
    # The view keeps Inductor's post-grad pass from folding `mm + bias` back into addmm.
    return (out.unsqueeze(0) + bias).squeeze(0)


def _hooked(module: nn.Module) -> bool:
    return bool(module._forward_hooks or module._forward_pre_hooks)


def _plain_linear(layer: nn.Module) -> TypeGuard[nn.Linear]:
    """An ``nn.Linear`` whose call is ``nn.Linear.forward`` (parametrized weights allowed)."""
    return (
        isinstance(layer, nn.Linear)
        and type(layer).forward is nn.Linear.forward
        and not _hooked(layer)
    )


# Containers whose call, on one input, is running their layers in turn.
_SEQUENTIAL_FORWARDS = (nn.Sequential.forward, MLP.forward)


def sequential(net: nn.Module, x: Tensor, *, detach_params: bool = False) -> Tensor:
    """``net(x)`` for a sequential MLP, its ``nn.Linear`` layers through :func:`linear`.

    With ``detach_params=True`` the network's parameters act as constants (the
    gradient reaches ``x`` but not them): ``torch.func.functional_call`` with detached
    parameters eagerly, detached weights and biases in the unrolled layers under compile.

    Used by :class:`~torchrl_lapal.Discriminator` and :class:`~torchrl_lapal.ActionCVAE`,
    so that they run this way inside the compiled SAC step. Eagerly, and for any
    ``net`` whose call does more than run its layers in turn (another ``forward``, a
    TorchRL ``MLP`` that reshapes its output, hooks on it), it is ``net(x)``; layers
    other than plain ``nn.Linear`` ones (a subclass with its own ``forward``, hooks)
    are called as they are.

    Examples:
        >>> import torch
        >>> from torch import nn
        >>> net = nn.Sequential(nn.Linear(3, 8), nn.Tanh(), nn.Linear(8, 2))
        >>> x = torch.randn(4, 3)
        >>> torch.allclose(torch.compile(sequential)(net, x), net(x), atol=1e-6)
        True
    """
    plain = (
        isinstance(net, nn.Sequential)
        and type(net).forward in _SEQUENTIAL_FORWARDS
        and not getattr(net, "_reshape_out", False)
        and not _hooked(net)
    )
    unrolled = plain and torch.compiler.is_compiling()
    if unrolled and detach_params:  # a layer called as it is would keep its parameters
        unrolled = all(
            _plain_linear(layer) or not list(layer.parameters()) for layer in net.children()
        )
    if not unrolled:
        if detach_params:
            frozen = {k: v.detach() for k, v in net.named_parameters()}
            return torch.func.functional_call(net, frozen, (x,))
        return net(x)
    for layer in net.children():
        if _plain_linear(layer):
            weight: Tensor = layer.weight
            bias: Tensor | None = layer.bias
            if detach_params:
                weight, bias = weight.detach(), None if bias is None else bias.detach()
            x = linear(x, weight, bias)
        else:
            x = layer(x)
    return x
