"""Logits-based discriminator loss, expert vs agent, optionally through an action encoder."""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from tensordict import TensorDict, TensorDictBase
from tensordict.utils import NestedKey
from torchrl.objectives import LossModule

from torchrl_lapal.modules.cvae import ActionCVAE
from torchrl_lapal.modules.discriminator import Discriminator
from torchrl_lapal.objectives.cvae import gaussian_kl

__all__ = ["DiscriminatorLoss"]


class DiscriminatorLoss(LossModule):
    r"""Binary cross-entropy on logits, expert label 1, agent label 0.

    .. math::
        \mathcal L_D = \mathbb E_{E}\left[\operatorname{softplus}(-x)\right]
                     + \mathbb E_{\pi}\left[\operatorname{softplus}(x)\right]
                     + \lambda_{GP}\, \mathbb E_{\hat u}\left[(\lVert \nabla_{\hat u} x \rVert - c)^2\right]

    which is :math:`-\left(\mathbb E_E \log D + \mathbb E_\pi \log(1 - D)\right)`, the
    negated GAIL objective, plus an optional gradient penalty on inputs
    :math:`\hat u` interpolated between expert and agent pairs: by default the
    discriminator's own inputs :math:`(s, \bar a)` (:math:`(s, a)` for GAIL), with the
    latents held fixed. With ``gradient_penalty_through_encoder=True`` (task-aware
    LAPAL) :math:`\hat u` interpolates the *env* pairs :math:`(s, a)` and
    :math:`x = D(\hat s, g(\hat s, \hat a))`, so the penalty's gradient reaches the
    encoder too: it bounds how sharply the composed classifier :math:`D \circ g`
    changes over the env's (state, action) pairs, which the encoder could otherwise
    sharpen while :math:`D` alone stays smooth.

    With ``action_encoder`` (LAPAL) the loss reads *env* actions and encodes both
    expert and agent pairs with the same encoder :math:`\bar a = g(s, a)` before
    classifying :math:`(s, \bar a)`. With ``train_encoder=False`` (task-agnostic) the
    encoding runs without gradient; with ``train_encoder=True`` (task-aware,
    paper eq. 8) the gradient reaches the encoder as well. Without an encoder
    (GAIL) the discriminator classifies :math:`(s, a)` directly.

    Task-aware runs can add an encoder consistency term on the expert pairs,
    with the decoder held fixed (its mirror image trains the decoder in
    :class:`~torchrl_lapal.objectives.TaskAwareSACLoss`):

    .. math::
        \mathcal L_g = \lambda \left(\mathbb E_E \lVert h(s, \bar a_\epsilon) - a \rVert^2
                      + \beta\, D_{KL}\!\left[\mathcal N(\mu, \sigma^2) \,\Vert\, \mathcal N(0, I)\right]\right),
        \qquad \bar a_\epsilon = b \tanh(\mu + \sigma \epsilon)

    the CVAE loss of pre-training, so the moving encoder keeps producing latents the
    decoder maps back to the expert's actions. It is reported as
    ``loss_encoder_consistency``.

    Args:
        discriminator (Discriminator): the classifier network.

    Keyword Args:
        action_encoder (ActionCVAE, optional): CVAE whose encoder maps env actions to
            latents. Defaults to ``None`` (GAIL).
        train_encoder (bool, optional): let the gradient reach the encoder. Defaults to ``False``.
        gradient_penalty (float, optional): weight of the gradient penalty. Defaults to ``0``.
        gradient_penalty_target (float, optional): target gradient norm ``c``. Defaults to ``1``.
        gradient_penalty_through_encoder (bool, optional): interpolate env pairs and
            penalise :math:`D \circ g` (the gradient reaches the encoder); needs
            ``train_encoder=True``. Defaults to ``False`` (the discriminator's inputs).
        consistency_weight (float, optional): weight :math:`\lambda` of the encoder
            consistency term; needs ``train_encoder=True``. Defaults to ``0``.
        consistency_beta (float, optional): KL weight :math:`\beta` inside it. Defaults to ``1e-3``.

    Attributes:
        tensor_keys: ``expert_observation``, ``expert_action``, ``agent_observation``,
            ``agent_action`` (defaults: those names), settable with :meth:`set_keys`.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> loss = DiscriminatorLoss(Discriminator(4, 2, num_cells=(16,)))
        >>> data = TensorDict(
        ...     expert_observation=torch.randn(8, 4), expert_action=torch.randn(8, 2),
        ...     agent_observation=torch.randn(8, 4), agent_action=torch.randn(8, 2),
        ...     batch_size=[8])
        >>> out = loss(data)
        >>> sorted(k for k in out.keys() if k.startswith("loss"))
        ['loss_discriminator']
        >>> 0 <= float(out["accuracy_expert"]) <= 1
        True
    """

    @dataclass
    class _AcceptedKeys:
        """Configurable tensordict keys.

        Attributes:
            expert_observation (NestedKey): expert states. Defaults to ``"expert_observation"``.
            expert_action (NestedKey): expert (env) actions. Defaults to ``"expert_action"``.
            agent_observation (NestedKey): agent states. Defaults to ``"agent_observation"``.
            agent_action (NestedKey): agent (env) actions. Defaults to ``"agent_action"``.
        """

        expert_observation: NestedKey = "expert_observation"
        expert_action: NestedKey = "expert_action"
        agent_observation: NestedKey = "agent_observation"
        agent_action: NestedKey = "agent_action"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys

    def __init__(
        self,
        discriminator: Discriminator,
        *,
        action_encoder: ActionCVAE | None = None,
        train_encoder: bool = False,
        gradient_penalty: float = 0.0,
        gradient_penalty_target: float = 1.0,
        gradient_penalty_through_encoder: bool = False,
        consistency_weight: float = 0.0,
        consistency_beta: float = 1e-3,
    ) -> None:
        super().__init__()
        if train_encoder and action_encoder is None:
            raise ValueError("train_encoder=True needs an action_encoder")
        if consistency_weight < 0 or consistency_beta < 0:
            raise ValueError("consistency_weight and consistency_beta must be >= 0")
        if consistency_weight > 0 and not train_encoder:
            raise ValueError(
                "consistency_weight > 0 trains the encoder: it needs train_encoder=True"
            )
        if gradient_penalty < 0:
            raise ValueError(f"gradient_penalty must be >= 0, got {gradient_penalty}")
        if gradient_penalty_through_encoder and not train_encoder:
            raise ValueError(
                "gradient_penalty_through_encoder=True penalises the trained encoder: "
                "it needs train_encoder=True (task-aware LAPAL)"
            )
        self.discriminator = discriminator
        self.action_encoder = action_encoder
        self.train_encoder = train_encoder
        self.gradient_penalty = gradient_penalty
        self.gradient_penalty_target = gradient_penalty_target
        self.gradient_penalty_through_encoder = bool(gradient_penalty_through_encoder)
        self.consistency_weight = float(consistency_weight)
        self.consistency_beta = float(consistency_beta)

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass

    def discriminator_input(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """The action the discriminator sees: the latent ``g(s, a)`` with an encoder, else ``a``."""
        if self.action_encoder is None:
            return action
        with torch.set_grad_enabled(self.train_encoder and torch.is_grad_enabled()):
            return self.action_encoder.encode(observation, action)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        keys = self.tensor_keys
        out = self.loss_terms(
            tensordict.get(keys.expert_observation),
            tensordict.get(keys.expert_action),
            tensordict.get(keys.agent_observation),
            tensordict.get(keys.agent_action),
        )
        return TensorDict(out, batch_size=[])

    def loss_terms(
        self,
        expert_observation: torch.Tensor,
        expert_action: torch.Tensor,
        agent_observation: torch.Tensor,
        agent_action: torch.Tensor,
    ) -> dict[str, torch.Tensor]:
        """:meth:`forward` on tensors: the loss terms (``loss_*``) and metrics, by name.

        This is what :class:`~torchrl_lapal.trainers.AdversarialRewardUpdater`'s compiled
        update differentiates.
        """
        obs_e, obs_a, env_act_e = expert_observation, agent_observation, expert_action
        act_e = self.discriminator_input(obs_e, env_act_e)
        act_a = self.discriminator_input(obs_a, agent_action)
        logits_e = self.discriminator(obs_e, act_e)
        logits_a = self.discriminator(obs_a, act_a)
        loss = F.softplus(-logits_e).mean() + F.softplus(logits_a).mean()
        out = {
            "loss_discriminator": loss,
            "accuracy_expert": (logits_e > 0).float().mean().detach(),
            "accuracy_agent": (logits_a < 0).float().mean().detach(),
            "logits_expert": logits_e.detach().mean(),
            "logits_agent": logits_a.detach().mean(),
        }
        if self.gradient_penalty > 0:
            if self.gradient_penalty_through_encoder:
                assert self.action_encoder is not None
                dtype = self.action_encoder.action_loc.dtype
                penalty = self._gradient_penalty(
                    obs_e, env_act_e.to(dtype), obs_a, agent_action.to(dtype), encode=True
                )
            else:
                penalty = self._gradient_penalty(obs_e, act_e, obs_a, act_a)
            out["loss_gradient_penalty"] = self.gradient_penalty * penalty
        if self.consistency_weight > 0:
            assert self.action_encoder is not None
            cvae = self.action_encoder
            target = env_act_e.to(cvae.action_loc.dtype)
            latent, mean, std = cvae.sample_latent(obs_e, target)
            recon = cvae.decode(obs_e, latent, detach_decoder=True)
            sq_err = (recon - target).pow(2).sum(-1).mean()
            kl = gaussian_kl(mean, std).mean()
            out["loss_encoder_consistency"] = self.consistency_weight * (
                sq_err + self.consistency_beta * kl
            )
            out["encoder_reconstruction_mse"] = sq_err.detach() / target.shape[-1]
        return out

    def _gradient_penalty(
        self,
        obs_e: torch.Tensor,
        act_e: torch.Tensor,
        obs_a: torch.Tensor,
        act_a: torch.Tensor,
        *,
        encode: bool = False,
    ) -> torch.Tensor:
        """Mean ``(|grad_u x| - c)^2`` on ``u`` mixed between the expert and agent pairs.

        With ``encode`` the mixed pairs are env pairs, encoded (with gradient) before
        the discriminator, so ``grad_u`` is taken through the encoder.
        """
        dtype = act_e.dtype
        n = min(obs_e.shape[0], obs_a.shape[0])
        expert = torch.cat([obs_e[:n].to(dtype), act_e[:n]], -1).detach()
        agent = torch.cat([obs_a[:n].to(dtype), act_a[:n]], -1).detach()
        eps = torch.rand(n, 1, dtype=dtype, device=expert.device)
        mixed = (eps * expert + (1 - eps) * agent).requires_grad_(True)
        d_obs = obs_e.shape[-1]
        obs, act = mixed[..., :d_obs], mixed[..., d_obs:]
        if encode:
            assert self.action_encoder is not None
            act = self.action_encoder.encode(obs, act)
        logits = self.discriminator(obs, act)
        (grad,) = torch.autograd.grad(logits.sum(), mixed, create_graph=True)
        return (grad.norm(dim=-1) - self.gradient_penalty_target).pow(2).mean()
