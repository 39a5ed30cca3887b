r"""Task-aware LAPAL's generator loss: SAC for the decoded policy :math:`h_{\omega_2} \circ \bar\pi_\theta`.

Task-aware LAPAL (paper, Section "Task-aware Action Embedding", eqs.
``task_aware_minimax_objective`` and ``task_aware_generator_gradient``) solves the
imitation problem in the *original* MDP: the generator is the latent policy
:math:`\bar\pi_\theta(\bar a|s)` followed by the decoder :math:`a = h_{\omega_2}(s, \bar a)`,
and both :math:`\theta` and :math:`\omega_2` minimise the objective. The paper states the
gradient with the policy-gradient theorem and says "any off-policy RL algorithm, e.g.
SAC"; it leaves open how SAC's pieces are placed. :class:`TaskAwareSACLoss` places them
as follows (the authors' code has no task-aware variant to compare with):

* **The critic lives in the env action space**, :math:`Q_\psi(s, a)`, like the paper's
  :math:`Q^\pi_{\theta,\omega_2}(s, a)`. It is trained on replayed env actions
  :math:`a` (``("next", "env_action")``, what the env really received), so old
  transitions stay valid while the decoder moves. The reward is
  :math:`r = f(D_\phi(s, g_{\omega_1}(s, a)))` from the current discriminator and encoder.
* **TD target** with the current decoder:
  :math:`y = r + \gamma(1-d)\,[\min_i Q_{\bar\psi_i}(s', h(s', \bar a')) - \alpha \log\bar\pi_\theta(\bar a'|s')]`,
  :math:`\bar a' \sim \bar\pi_\theta(\cdot|s')`, without gradient.
* **Actor/decoder loss**, reparameterised through both networks:

  .. math::
      L_{\pi}(\theta, \omega_2) = \mathbb E_{s,\ \epsilon}\left[\alpha \log\bar\pi_\theta(\bar a_\epsilon|s)
          - \min_i Q_{\psi_i}\big(s, h_{\omega_2}(s, \bar a_\epsilon)\big)\right],
      \qquad \bar a_\epsilon = \bar\pi_\theta(s, \epsilon)

  with the critic held fixed. :math:`\nabla_\theta` flows through
  :math:`\partial Q/\partial a \cdot \partial h/\partial \bar a \cdot \partial \bar a/\partial\theta`,
  :math:`\nabla_{\omega_2}` through :math:`\partial Q/\partial a \cdot \partial h/\partial \omega_2`:
  the decoder moves to make the decoded actions better under the critic.
* **Entropy is measured in the latent space**, :math:`-\log\bar\pi_\theta(\bar a|s)`,
  with target :math:`-\dim\bar a`. The decoded policy has no usable density: :math:`h`
  maps :math:`d` latent dimensions onto a :math:`d`-dimensional manifold of the
  :math:`m > d`-dimensional action space, so :math:`\log\pi(a|s)` is undefined; the
  latent entropy is the regulariser that is defined.
* **Consistency** (``consistency_weight`` :math:`\lambda`): the encoder moves with the
  discriminator, the decoder with the policy, so nothing ties them together any more.
  A reconstruction term on expert pairs keeps :math:`h(s, g(s, a)) \approx a`:

  .. math::
      L_h(\omega_2) = \lambda\, \mathbb E_{(s, a) \sim \mathcal B_E}
          \lVert h_{\omega_2}(s, \bar a) - a \rVert^2, \qquad
          \bar a = b\tanh(\mu + \sigma\epsilon),\ (\mu, \sigma) = g_{\omega_1}(s, a)\ \text{(no gradient)}

  and :class:`~torchrl_lapal.DiscriminatorLoss` adds the mirror term for the encoder
  (decoder held fixed). :math:`\lambda = 0` is the paper's objective as written.

Gradients reach the actor, critic, temperature and decoder only (the encoder output
and the critic inside the actor loss are detached); ``tests/test_task_aware.py``
checks this per parameter group.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torch import Tensor

from torchrl_lapal.modules.cvae import ActionCVAE
from torchrl_lapal.modules.functional import mlp_forward, mlp_structure
from torchrl_lapal.objectives.sac import FastSACLoss

__all__ = ["TaskAwareSACLoss"]


class TaskAwareSACLoss(FastSACLoss):
    """SAC over the decoded policy ``h(s, pi(s))``: critic on env actions, decoder trained with the actor.

    A :class:`FastSACLoss` (same keyword arguments, ``set_keys``, value estimator,
    compiled step in :class:`~torchrl_lapal.trainers.SACUpdater`) whose actor is the
    latent policy and whose critic reads ``cat(observation, env_action)``. The
    decoder's parameters form a fourth parameter group, ``"decoder"``; the module
    maths is in :mod:`torchrl_lapal.objectives.task_aware`.

    Args:
        actor_network (ProbabilisticActor): the latent policy (TanhNormal over the latent box).
        qvalue_network (TensorDictModule): critic over ``cat(observation, env action)``.
        action_decoder (ActionCVAE): the CVAE whose decoder is trained here (its
            encoder is only read, without gradient, for the consistency term).

    Keyword Args:
        consistency_weight (float, optional): weight :math:`\\lambda` of the expert
            reconstruction term of the decoder. ``0`` needs no expert data. Defaults to ``1.0``.
        **kwargs: the keyword arguments of ``SACLoss`` (``action_spec`` is the latent spec).

    Attributes:
        tensor_keys: those of ``SACLoss`` plus ``env_action`` (default
            ``("next", "env_action")``, the critic's action), ``expert_observation``
            and ``expert_action`` (defaults ``("expert", "observation")``,
            ``("expert", "action")``; read when ``consistency_weight > 0``).

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import Bounded
        >>> from torchrl_lapal import ActionCVAE
        >>> from torchrl_lapal.modules.sac import make_sac_actor, make_sac_critic
        >>> cvae = ActionCVAE(3, 4, latent_dim=2, num_cells=(8,))
        >>> latent = Bounded(-1, 1, shape=(2,))
        >>> loss = TaskAwareSACLoss(make_sac_actor(3, latent, num_cells=(8,)),
        ...                         make_sac_critic(3, 4, num_cells=(8,)), cvae, action_spec=latent)
        >>> loss.make_value_estimator(gamma=0.99)
        >>> batch = TensorDict({"observation": torch.randn(5, 3), "action": torch.rand(5, 2),
        ...     ("next", "env_action"): torch.rand(5, 4), ("next", "observation"): torch.randn(5, 3),
        ...     ("next", "reward"): torch.randn(5, 1),
        ...     ("next", "done"): torch.zeros(5, 1, dtype=torch.bool),
        ...     ("next", "terminated"): torch.zeros(5, 1, dtype=torch.bool),
        ...     ("expert", "observation"): torch.randn(5, 3), ("expert", "action"): torch.rand(5, 4),
        ... }, batch_size=[5])
        >>> out = loss(batch)
        >>> sorted(k for k in out.keys() if k.startswith("loss"))
        ['loss_actor', 'loss_alpha', 'loss_decoder', 'loss_qvalue']
        >>> sorted(loss.parameter_groups())
        ['actor', 'alpha', 'critic', 'decoder']
    """

    @dataclass
    class _AcceptedKeys(FastSACLoss._AcceptedKeys):
        """``SACLoss``'s keys plus the env action and the expert pairs.

        Attributes:
            env_action (NestedKey): env action the critic reads. Defaults to ``("next", "env_action")``.
            expert_observation (NestedKey): Defaults to ``("expert", "observation")``.
            expert_action (NestedKey): expert env action. Defaults to ``("expert", "action")``.
        """

        env_action: NestedKey = ("next", "env_action")
        expert_observation: NestedKey = ("expert", "observation")
        expert_action: NestedKey = ("expert", "action")

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    output_names = (*FastSACLoss.output_names, "loss_decoder", "reconstruction_mse")
    _defer_build = True

    def __init__(
        self,
        actor_network,
        qvalue_network,
        action_decoder: ActionCVAE,
        *,
        consistency_weight: float = 1.0,
        **kwargs,
    ) -> None:
        if not isinstance(action_decoder, ActionCVAE):
            raise TypeError(
                f"action_decoder must be an ActionCVAE, got {type(action_decoder).__name__}"
            )
        if consistency_weight < 0:
            raise ValueError(f"consistency_weight must be >= 0, got {consistency_weight}")
        if kwargs.get("expert_bc_weight", 0):
            raise ValueError(
                "TaskAwareSACLoss does not take expert_bc_weight: its expert pairs are env "
                "actions, its policy's are latents (use the consistency term)"
            )
        super().__init__(actor_network, qvalue_network, **kwargs)
        self.consistency_weight = float(consistency_weight)
        # The decoder is registered (its parameters are the loss's); the CVAE itself is only
        # referenced, so the encoder is no parameter of this loss.
        self.decoder_network = action_decoder.decoder
        self._cvae = (action_decoder,)
        self.register_buffer("_env_action_loc", action_decoder.action_loc.clone(), persistent=False)
        self.register_buffer(
            "_env_action_scale", action_decoder.action_scale.clone(), persistent=False
        )
        paths, self._decoder_activations = mlp_structure(self.decoder_network, "decoder")
        self._decoder_layers = [self.decoder_network.get_submodule(".".join(p)) for p in paths]
        if (
            self._decoder_layers[0].in_features
            != action_decoder.observation_dim + action_decoder.latent_dim
        ):
            raise ValueError("the decoder's input is not cat(observation, latent action)")
        self._build_program()

    @property
    def cvae(self) -> ActionCVAE:
        """The action encoder-decoder (not a submodule: only its decoder is)."""
        return self._cvae[0]

    def _critic_action_dim(self) -> int:
        return self.cvae.action_dim

    def _decoder_params(self) -> list[Tensor]:
        return [t for layer in self._decoder_layers for t in (layer.weight, layer.bias)]

    def parameter_groups(self) -> dict[str, list[Tensor]]:
        """``actor``, ``critic``, ``alpha`` (unless fixed) and ``decoder``."""
        return {**super().parameter_groups(), "decoder": self._decoder_params()}

    def decode(
        self, decoder_params: Sequence[Tensor], observation: Tensor, latent: Tensor
    ) -> Tensor:
        """``h(s, z)`` computed from a list of decoder tensors (functional form of ``ActionCVAE.decode``)."""
        out = mlp_forward(
            decoder_params, torch.cat([observation, latent], -1), self._decoder_activations
        )
        return self._env_action_loc + self._env_action_scale * torch.tanh(out)

    @torch.no_grad()
    def _check_program(self) -> None:
        super()._check_program()
        obs = torch.randn(5, self._obs_dim, device=self.log_alpha.device)
        z = torch.rand(5, self._action_dim, device=obs.device) * 2 - 1
        ref = self.cvae.decode(obs, z)
        if not torch.allclose(self.decode(self._decoder_params(), obs, z), ref, atol=1e-5):
            raise ValueError(
                "TaskAwareSACLoss: the decoder is not an MLP over cat(observation, latent)"
            )

    def batch_tensors(self, tensordict: TensorDictBase) -> tuple[Tensor | None, ...]:  # type: ignore[override]
        """``(observation, env_action, reward, next_observation, terminated, expert_observation,
        expert_latent, expert_action)``; the expert entries are ``None`` when ``consistency_weight == 0``.

        The expert latent is a reparameterised sample of the current encoder, without gradient.
        """
        keys = self.tensor_keys
        tensors: tuple[Tensor | None, ...] = (
            tensordict.get(self._obs_key),
            tensordict.get(keys.env_action),
            tensordict.get(("next", keys.reward)),
            tensordict.get(("next", self._obs_key)),
            tensordict.get(("next", keys.terminated)),
        )
        if self.consistency_weight == 0:
            return (*tensors, None, None, None)
        expert_obs, expert_action = self._expert_batch(tensordict, "consistency_weight")
        with torch.no_grad():
            latent, _, _ = self.cvae.sample_latent(expert_obs, expert_action)
        return (*tensors, expert_obs, latent, expert_action.to(latent.dtype))

    def _to_critic(
        self, params: Mapping[str, Sequence[Tensor]]
    ) -> Callable[[Tensor, Tensor], Tensor]:
        decoder = params["decoder"]
        return lambda obs, latent: self.decode(decoder, obs, latent)

    def functional_objective(
        self,
        params: Mapping[str, Sequence[Tensor]],
        targets: Sequence[Tensor],
        tensors: Sequence[Tensor | None],
        next_noise: Tensor,
        noise: Tensor,
        gamma: float | None = None,
    ) -> tuple[Tensor, ...]:
        out = super().functional_objective(params, targets, tensors, next_noise, noise, gamma)
        expert_obs, expert_latent, expert_action = tensors[5:]
        if expert_obs is None or expert_latent is None or expert_action is None:
            zero = torch.zeros((), device=out[0].device, dtype=out[0].dtype)
            return (*out, zero, zero)
        recon = self.decode(params["decoder"], expert_obs, expert_latent)
        sq_err = (recon - expert_action).pow(2).sum(-1)
        mse = sq_err.detach().mean() / expert_action.shape[-1]
        return (*out, self.consistency_weight * sq_err.mean(), mse)
