"""CVAE loss for the action encoder-decoder (paper eq. 3, ``eq:cvae_loss``)."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.utils import NestedKey
from torchrl.objectives import LossModule

from torchrl_lapal.modules.cvae import ActionCVAE

__all__ = ["CVAELoss", "gaussian_kl"]


def gaussian_kl(mean: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
    """``KL(N(mean, std^2) || N(0, I))`` summed over the last dimension."""
    return 0.5 * (mean.pow(2) + std.pow(2) - 1 - 2 * torch.log(std)).sum(-1)


class CVAELoss(LossModule):
    r"""Reconstruction plus :math:`\beta`-weighted KL loss of an :class:`ActionCVAE`.

    .. math::
        \mathcal L = \lVert a - h(s, g(s, a)) \rVert_2^2
                     + \beta\, D_{KL}\!\left[\mathcal N(\mu, \sigma^2) \,\Vert\, \mathcal N(0, I)\right]

    with the latent sampled by reparameterisation. Both terms are averaged over
    the batch and summed over dimensions.

    Args:
        cvae (ActionCVAE): the model to train.

    Keyword Args:
        beta (float, optional): KL weight. Defaults to ``1e-3`` (authors' HalfCheetah/Ant).

    Attributes:
        tensor_keys: ``observation`` (default ``"observation"``) and ``action``
            (default ``"action"``), settable with :meth:`set_keys`.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> cvae = ActionCVAE(4, 3, latent_dim=2, num_cells=(16,))
        >>> loss = CVAELoss(cvae, beta=1e-3)
        >>> data = TensorDict(observation=torch.randn(8, 4), action=torch.rand(8, 3), batch_size=[8])
        >>> out = loss(data)
        >>> sorted(out.keys())
        ['kl', 'loss_kl', 'loss_reconstruction', 'reconstruction_mse']
    """

    @dataclass
    class _AcceptedKeys:
        """Configurable tensordict keys.

        Attributes:
            observation (NestedKey): conditioning state. Defaults to ``"observation"``.
            action (NestedKey): env action to reconstruct. Defaults to ``"action"``.
        """

        observation: NestedKey = "observation"
        action: NestedKey = "action"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys

    def __init__(self, cvae: ActionCVAE, *, beta: float = 1e-3) -> None:
        super().__init__()
        if beta < 0:
            raise ValueError(f"beta must be >= 0, got {beta}")
        self.cvae = cvae
        self.beta = beta

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        obs = tensordict.get(self.tensor_keys.observation)
        action = tensordict.get(self.tensor_keys.action).to(self.cvae.action_loc.dtype)
        recon, mean, std = self.cvae(obs, action)
        sq_err = (recon - action).pow(2).sum(-1)
        kl = gaussian_kl(mean, std)
        return TensorDict(
            {
                "loss_reconstruction": sq_err.mean(),
                "loss_kl": self.beta * kl.mean(),
                "reconstruction_mse": sq_err.detach().mean() / action.shape[-1],
                "kl": kl.detach().mean(),
            },
            batch_size=[],
        )
