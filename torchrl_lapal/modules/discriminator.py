"""Discriminator network over (state, action) or (state, latent action)."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict.nn import TensorDictModule
from tensordict.utils import NestedKey
from torch import nn
from torchrl.modules import MLP

from torchrl_lapal.modules.functional import sequential

__all__ = ["Discriminator"]


class Discriminator(nn.Module):
    """MLP producing the logit that a (state, action) pair comes from the expert.

    ``D(s, a) = sigmoid(logit)``; everything downstream works on the logit for
    numerical stability. For LAPAL the "action" is the latent action.

    Args:
        observation_dim (int): state dimension.
        action_dim (int): (latent) action dimension.

    Keyword Args:
        num_cells (sequence of int, optional): hidden sizes. Defaults to ``(256, 256)`` (paper).
        activation_class (type, optional): hidden activation. Defaults to ``nn.Tanh`` (paper).
        spectral_norm (bool, optional): wrap every linear layer in spectral normalisation.
            Defaults to ``False``.
        logit_clip (float, optional): logits are soft-clipped to ``(-logit_clip, logit_clip)``
            with ``c * tanh(x / c)``. The authors clamp hard at 10, which zeroes the
            gradient of every sample past the bound (a confidently wrong logit can
            never be pushed back); the soft clip keeps it. ``None`` disables it.
            Defaults to ``10.0``.

    Examples:
        >>> import torch
        >>> disc = Discriminator(6, 2, num_cells=(32, 32))
        >>> disc(torch.randn(5, 6), torch.randn(5, 2)).shape
        torch.Size([5, 1])
        >>> module = disc.as_module(in_keys=["observation", "latent_action"])
        >>> module.out_keys
        ['logits']
    """

    def __init__(
        self,
        observation_dim: int,
        action_dim: int,
        *,
        num_cells: Sequence[int] = (256, 256),
        activation_class: type[nn.Module] = nn.Tanh,
        spectral_norm: bool = False,
        logit_clip: float | None = 10.0,
    ) -> None:
        super().__init__()
        self.observation_dim = observation_dim
        self.action_dim = action_dim
        self.logit_clip = logit_clip
        self.net = MLP(
            in_features=observation_dim + action_dim,
            out_features=1,
            num_cells=list(num_cells),
            activation_class=activation_class,
        )
        if spectral_norm:
            for name, layer in list(self.net.named_children()):
                if isinstance(layer, nn.Linear):
                    setattr(self.net, name, nn.utils.parametrizations.spectral_norm(layer))

    def forward(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        dtype = next(self.parameters()).dtype
        logits = sequential(self.net, torch.cat([observation.to(dtype), action.to(dtype)], -1))
        if self.logit_clip is not None:
            logits = self.logit_clip * torch.tanh(logits / self.logit_clip)
        return logits

    def as_module(
        self,
        *,
        in_keys: Sequence[NestedKey] = ("observation", "action"),
        out_keys: Sequence[NestedKey] = ("logits",),
    ) -> TensorDictModule:
        """This network as a :class:`~tensordict.nn.TensorDictModule`."""
        return TensorDictModule(self, in_keys=list(in_keys), out_keys=list(out_keys))
