"""Functional building blocks shared by the networks and the fast losses."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TypeGuard

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torchrl.modules import MLP

__all__ = ["has_hooks", "linear", "mlp_forward", "mlp_structure", "sequential"]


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


def has_hooks(module: nn.Module) -> bool:
    """Whether ``module`` has forward hooks or forward pre-hooks (which a functional call skips)."""
    return bool(module._forward_hooks or module._forward_pre_hooks)


def _plain_linear(layer: nn.Module) -> TypeGuard[nn.Linear]:
    """An ``nn.Linear`` whose call is ``nn.Linear.forward`` (parametrized weights allowed)."""
    return (
        isinstance(layer, nn.Linear)
        and type(layer).forward is nn.Linear.forward
        and not has_hooks(layer)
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
        and not has_hooks(net)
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


_ACTIVATIONS = (nn.ReLU, nn.Tanh, nn.ELU, nn.LeakyReLU, nn.SiLU, nn.GELU)


def mlp_structure(module: nn.Module, what: str) -> tuple[list[tuple[str, ...]], list[nn.Module]]:
    """Key paths of the Linear layers of ``module`` (in order) and the activations between them."""
    linear_paths: list[tuple[str, ...]] = []
    activations: list[nn.Module] = []
    for name, sub in module.named_modules():
        if isinstance(sub, nn.Linear):
            if len(activations) != len(linear_paths):
                raise ValueError(
                    f"FastSACLoss: the {what} has two Linear layers without an activation "
                    f"between them ({name}); use torchrl.objectives.SACLoss for it"
                )
            linear_paths.append(tuple(name.split(".")))
        elif isinstance(sub, _ACTIVATIONS):
            if len(activations) != len(linear_paths) - 1:
                raise ValueError(
                    f"FastSACLoss: the {what} has two activations in a row or one before any "
                    f"Linear layer ({name}); use torchrl.objectives.SACLoss for it"
                )
            activations.append(sub)
        elif isinstance(sub, nn.Dropout | nn.LayerNorm | nn.BatchNorm1d):
            raise ValueError(
                f"FastSACLoss supports plain MLPs; the {what} has {type(sub).__name__} at {name}. "
                "Use torchrl.objectives.SACLoss for it."
            )
    if not linear_paths or len(activations) != len(linear_paths) - 1:
        raise ValueError(
            f"FastSACLoss: the {what} must be Linear layers with one activation between "
            f"consecutive layers (found {len(linear_paths)} Linear, {len(activations)} activations)"
        )
    return linear_paths, activations


def mlp_forward(params: Sequence[Tensor], x: Tensor, activations: Sequence[nn.Module]) -> Tensor:
    """``x`` through the MLP whose ``[weight, bias, ...]`` are ``params`` (:func:`linear` layers)."""
    n = len(params) // 2
    for i in range(n):
        x = linear(x, params[2 * i], params[2 * i + 1])
        if i < n - 1:
            x = activations[i](x)
    return x
