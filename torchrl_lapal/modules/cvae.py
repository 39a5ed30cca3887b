"""State-conditioned action CVAE: the latent action space of LAPAL."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict.nn import TensorDictModule
from tensordict.utils import NestedKey
from torch import nn
from torchrl.modules import MLP

from torchrl_lapal.modules.functional import sequential

__all__ = ["ActionCVAE"]

_LOG_STD_MIN, _LOG_STD_MAX = -5.0, 5.0
# Keeps tanh-squashed latents strictly inside the latent policy's open support.
_LATENT_EPS = 1e-5


class ActionCVAE(nn.Module):
    r"""Conditional VAE over actions, conditioned on the state.

    The encoder :math:`g_{\omega_1}(s, a)` outputs a diagonal Gaussian over a
    pre-squash variable :math:`u \in \mathbb{R}^d`; the latent action is
    :math:`\bar a = b \tanh(u)` with ``b = latent_bound``, so every encoded latent
    (expert or agent) lies strictly inside the box :math:`(-b, b)^d` where a
    tanh-squashed latent policy lives. The authors' code leaves the encoder
    unsquashed, so expert latents can fall outside the policy's support; here they
    cannot. The KL term is taken on :math:`u` against :math:`\mathcal N(0, I)`,
    which equals the KL between the pushforwards through the same bijection.

    The decoder :math:`h_{\omega_2}(s, \bar a)` maps a latent action back to an
    action, squashed by ``tanh`` into ``[action_low, action_high]``.

    Args:
        observation_dim (int): state dimension.
        action_dim (int): action dimension.

    Keyword Args:
        latent_dim (int, optional): latent action dimension. Defaults to ``4`` (paper).
        num_cells (sequence of int, optional): hidden sizes of encoder and decoder.
            Defaults to ``(256, 256)`` (paper).
        activation_class (type, optional): hidden activation. Defaults to ``nn.LeakyReLU``.
        action_low (float or Tensor, optional): lower action bound. Defaults to ``-1``.
        action_high (float or Tensor, optional): upper action bound. Defaults to ``1``.
        latent_bound (float, optional): half-width ``b`` of the latent box. Defaults to ``1``.

    Examples:
        >>> import torch
        >>> cvae = ActionCVAE(6, 3, latent_dim=2, num_cells=(32, 32))
        >>> obs, act = torch.randn(5, 6), torch.rand(5, 3) * 2 - 1
        >>> z = cvae.encode(obs, act)
        >>> z.shape, bool(z.abs().max() < 1)
        (torch.Size([5, 2]), True)
        >>> cvae.decode(obs, z).shape
        torch.Size([5, 3])
        >>> enc = cvae.encoder_module(in_keys=["observation", "action"], out_keys=["latent_action"])
        >>> from tensordict import TensorDict
        >>> enc(TensorDict(observation=obs, action=act, batch_size=[5]))["latent_action"].shape
        torch.Size([5, 2])
    """

    action_loc: torch.Tensor
    action_scale: torch.Tensor

    def __init__(
        self,
        observation_dim: int,
        action_dim: int,
        *,
        latent_dim: int = 4,
        num_cells: Sequence[int] = (256, 256),
        activation_class: type[nn.Module] = nn.LeakyReLU,
        action_low: float | torch.Tensor = -1.0,
        action_high: float | torch.Tensor = 1.0,
        latent_bound: float = 1.0,
    ) -> None:
        super().__init__()
        if latent_dim < 1:
            raise ValueError(f"latent_dim must be >= 1, got {latent_dim}")
        if latent_bound <= 0:
            raise ValueError(f"latent_bound must be > 0, got {latent_bound}")
        self.observation_dim = observation_dim
        self.action_dim = action_dim
        self.latent_dim = latent_dim
        self.latent_bound = float(latent_bound)
        self.num_cells = tuple(int(c) for c in num_cells)
        self.activation_class = activation_class
        self.encoder = MLP(
            in_features=observation_dim + action_dim,
            out_features=2 * latent_dim,
            num_cells=list(num_cells),
            activation_class=activation_class,
        )
        self.decoder = MLP(
            in_features=observation_dim + latent_dim,
            out_features=action_dim,
            num_cells=list(num_cells),
            activation_class=activation_class,
        )
        low = torch.as_tensor(action_low, dtype=torch.float32).expand(action_dim).clone()
        high = torch.as_tensor(action_high, dtype=torch.float32).expand(action_dim).clone()
        if not bool((high > low).all()):
            raise ValueError("action_high must be greater than action_low in every dimension")
        self.register_buffer("action_loc", (high + low) / 2)
        self.register_buffer("action_scale", (high - low) / 2)

    def _cast(self, x: torch.Tensor) -> torch.Tensor:
        return x.to(self.action_loc.dtype)

    def posterior(
        self, observation: torch.Tensor, action: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and standard deviation of the Gaussian over the pre-squash latent ``u``."""
        out = sequential(self.encoder, torch.cat([self._cast(observation), self._cast(action)], -1))
        mean, log_std = out.chunk(2, -1)
        return mean, log_std.clamp(_LOG_STD_MIN, _LOG_STD_MAX).exp()

    def squash(self, u: torch.Tensor) -> torch.Tensor:
        """Maps a pre-squash latent to the latent box ``(-b, b)^d``."""
        return self.latent_bound * torch.tanh(u).clamp(-1 + _LATENT_EPS, 1 - _LATENT_EPS)

    def encode(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Deterministic latent action ``b * tanh(mean)`` (used for rewards and the discriminator)."""
        mean, _ = self.posterior(observation, action)
        return self.squash(mean)

    def decode(
        self,
        observation: torch.Tensor,
        latent_action: torch.Tensor,
        *,
        detach_decoder: bool = False,
    ) -> torch.Tensor:
        """Action ``h(s, z)`` inside the action bounds.

        With ``detach_decoder=True`` the decoder's parameters act as constants: the
        gradient still flows to ``latent_action`` (and whatever produced it, such as
        the encoder) but never reaches the decoder.
        """
        x = torch.cat([self._cast(observation), self._cast(latent_action)], -1)
        out = sequential(self.decoder, x, detach_params=detach_decoder)
        return self.action_loc + self.action_scale * torch.tanh(out)

    def sample_latent(
        self, observation: torch.Tensor, action: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Reparameterised latent ``b * tanh(mean + std * eps)`` with the posterior's ``(mean, std)``."""
        mean, std = self.posterior(observation, action)
        return self.squash(mean + std * torch.randn_like(std)), mean, std

    def forward(
        self, observation: torch.Tensor, action: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Reparameterised pass: returns ``(reconstruction, mean, std)`` of the posterior."""
        latent, mean, std = self.sample_latent(observation, action)
        return self.decode(observation, latent), mean, std

    def encoder_module(
        self,
        *,
        in_keys: Sequence[NestedKey] = ("observation", "action"),
        out_keys: Sequence[NestedKey] = ("latent_action",),
    ) -> TensorDictModule:
        """The deterministic encoder as a :class:`~tensordict.nn.TensorDictModule`."""
        return TensorDictModule(
            _Method(self, "encode"), in_keys=list(in_keys), out_keys=list(out_keys)
        )

    def decoder_module(
        self,
        *,
        in_keys: Sequence[NestedKey] = ("observation", "latent_action"),
        out_keys: Sequence[NestedKey] = ("action",),
    ) -> TensorDictModule:
        """The decoder as a :class:`~tensordict.nn.TensorDictModule`."""
        return TensorDictModule(
            _Method(self, "decode"), in_keys=list(in_keys), out_keys=list(out_keys)
        )


class _Method(nn.Module):
    """Exposes one method of a module as ``forward`` while sharing its parameters."""

    def __init__(self, module: nn.Module, method: str) -> None:
        super().__init__()
        self.module = module
        self.method = method

    def forward(self, *args: torch.Tensor) -> torch.Tensor:
        return getattr(self.module, self.method)(*args)
