r"""A fast SAC loss: TorchRL's :class:`~torchrl.objectives.SACLoss`, written as one functional program.

:class:`FastSACLoss` *is* a :class:`~torchrl.objectives.SACLoss` (same constructor,
tensordict keys, ``set_keys``, ``make_value_estimator``, parameters, targets and
``state_dict``), so it drops into TorchRL's ``SACTrainer``, ``SoftUpdate`` and our
hooks, and checkpoints move freely between the two. Only ``forward`` differs: the
twin critics run as one batched ensemble (``bmm`` over stacked weights instead of
``vmap`` over a ``TensorDictModule``), the observation half of the critics' first
layer is computed once and shared by the critic loss and the actor loss, and no
TensorDict is built inside the loss. The same computation is exposed on plain
tensors by :meth:`FastSACLoss.functional_losses`, which
:class:`~torchrl_lapal.trainers.SACUpdater` differentiates with ``torch.func`` and
compiles together with the Adam step, the target update and reward relabelling.
Two layout choices serve that compiled step (``benchmarks/step_ablation.py`` times
them): under ``torch.compile`` the bias adds are kept out of the matrix products
(:func:`~torchrl_lapal.modules.functional.linear`), so Inductor fuses them into the
activations instead of copying each broadcast bias into an ``addmm`` output, and
with more observation features than batch rows the critics' first layer is computed
as ``W @ obs^T``, so that its weight gradient comes out in the weight's own layout and
Adam reads it contiguously (at Humanoid sizes that ``[2, 256, 352]`` weight, 348
observation + 4 latent inputs, is the largest of the update); with fewer, as
``obs @ W^T``, which keeps the hidden activations in row order.

The losses are those of SAC v2 with automatic entropy tuning, exactly as in
``SACLoss`` (``tests/test_fast_sac.py`` checks losses and gradients against it):

.. math::

    y &= r + \gamma (1 - d) \left[\min_i Q_{\bar\theta_i}(s', a') - \alpha \log\pi(a'|s')\right],
    \quad a' \sim \pi(\cdot|s') \\
    L_Q &= \textstyle\sum_i \ell\left(Q_{\theta_i}(s, a), y\right), \qquad
    L_\pi = \alpha \log\pi(\tilde a|s) - \min_i Q_{\theta_i}(s, \tilde a)\big|_{\theta\ \text{fixed}},
    \quad \tilde a \sim \pi(\cdot|s) \\
    L_\alpha &= -\log\alpha \left(\log\pi(\tilde a|s) + \bar{\mathcal H}\right)

averaged over the batch, with :math:`\ell` the ``loss_function`` (``"smooth_l1"``
by default, like ``SACLoss``) and :math:`d` the ``terminated`` flag.

One option goes beyond ``SACLoss``: ``latent_prior_weight`` :math:`w > 0` (default 0,
for a LAPAL latent policy) adds a pull towards the centre of the CVAE's prior
:math:`p(\bar a) = \mathcal N(0, I)`, where the decoder gives roughly the demonstrated
action for the state (its behaviour-cloning guess), to the actor loss,

.. math::

    L_\pi \mathrel{+}= w\,\overline{|Q|}\;\tfrac12 \lVert \tilde a \rVert^2,

with :math:`\overline{|Q|}` the batch's mean :math:`|\min_i Q_{\theta_i}(s, \tilde a)|`
(no gradient) and :math:`\tilde a` the latent sample (not the decoded action), so that
one weight fits reward scales that differ by orders of magnitude (TD3+BC divides its Q
term by that mean instead; multiplying the prior term leaves the entropy term's scale
as in SAC).

A second option, ``expert_bc_weight`` :math:`w_{BC} > 0` (default 0), adds behaviour
cloning on expert pairs :math:`(s_E, a_E)` given with each batch (an expert batch under
``"expert"``; for a LAPAL latent policy :math:`a_E` is the expert's latent action
:math:`g(s_E, a_E)`), on the policy's deterministic action :math:`\mu(s_E)`, with the
same :math:`\overline{|Q|}` scale:

.. math::

    L_\pi \mathrel{+}= w_{BC}\,\overline{|Q|}\;\tfrac12 \lVert \mu(s_E) - a_E \rVert^2,

reported as ``expert_bc_mse`` (the squared error per action dimension).

Supported networks are the ones :func:`~torchrl_lapal.modules.sac.make_sac_actor`
and :func:`~torchrl_lapal.modules.sac.make_sac_critic` build (and any TorchRL
actor/critic of the same shape): an MLP actor ending in a ``NormalParamExtractor``
with a ``TanhNormal`` distribution, and an MLP critic over
``cat(observation, action)``. The constructor checks its functional program against
the modules numerically and raises a ``ValueError`` naming the mismatch otherwise;
use ``torchrl.objectives.SACLoss`` for other architectures.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import cast

import torch
import torch.nn.functional as F
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import NormalParamExtractor
from tensordict.utils import NestedKey
from torch import Tensor, nn
from torchrl.modules import TanhNormal
from torchrl.objectives import SACLoss
from torchrl.objectives.utils import ValueEstimators
from torchrl.objectives.value import TD0Estimator

from torchrl_lapal.modules.functional import linear, mlp_forward, mlp_structure

__all__ = ["FastSACLoss"]


_DISTANCES = {"smooth_l1": F.smooth_l1_loss, "l2": F.mse_loss, "l1": F.l1_loss}
_LOG_SQRT_2PI = 0.5 * math.log(2 * math.pi)


def _ensemble_tail(
    params: Sequence[Tensor], h0: Tensor, action: Tensor, action_weight: Tensor, activations
) -> Tensor:
    """Critic ensemble from its first layer's observation part ``h0`` ``[E, B, H]`` on; ``[E, B]``."""
    x = h0 + torch.matmul(action, action_weight.transpose(1, 2))
    n = len(params) // 2
    for i in range(1, n):
        x = linear(activations[i - 1](x), params[2 * i], params[2 * i + 1].unsqueeze(1))
    return x.squeeze(-1)


class FastSACLoss(SACLoss):
    """:class:`~torchrl.objectives.SACLoss` computed as one functional program over a critic ensemble.

    Takes the arguments of ``SACLoss`` (see its documentation) plus
    ``latent_prior_weight`` and ``expert_bc_weight``; the options that change the algorithm beyond SAC v2 with
    TD(0) targets are rejected with a ``ValueError``: a state-value network,
    ``reduction`` other than ``"mean"``, ``skip_done_states`` and prioritized weights.

    Args:
        actor_network (ProbabilisticActor): MLP + ``NormalParamExtractor`` actor with a
            ``TanhNormal`` distribution (:func:`~torchrl_lapal.modules.sac.make_sac_actor`).
        qvalue_network (TensorDictModule): MLP critic over ``cat(observation, action)``
            (:func:`~torchrl_lapal.modules.sac.make_sac_critic`).

    Keyword Args:
        latent_prior_weight (float, optional): weight :math:`w` of the actor's pull
            towards the latent prior (module docstring). Defaults to ``0`` (SAC).
        expert_bc_weight (float, optional): weight :math:`w_{BC}` of behaviour cloning
            on the expert pairs at ``expert_observation`` / ``expert_action`` (module
            docstring). Defaults to ``0`` (SAC; no expert data read).
        **kwargs: the keyword arguments of ``SACLoss`` (``num_qvalue_nets``,
            ``loss_function``, ``alpha_init``, ``min_alpha``, ``max_alpha``,
            ``action_spec``, ``fixed_alpha``, ``target_entropy``, ...).

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import Bounded
        >>> from torchrl_lapal.modules.sac import make_sac_actor, make_sac_critic
        >>> spec = Bounded(-1, 1, shape=(2,))
        >>> loss = FastSACLoss(make_sac_actor(3, spec, num_cells=(8,)),
        ...                    make_sac_critic(3, 2, num_cells=(8,)), action_spec=spec)
        >>> loss.make_value_estimator(gamma=0.99)
        >>> batch = TensorDict({"observation": torch.randn(4, 3), "action": torch.rand(4, 2),
        ...     ("next", "observation"): torch.randn(4, 3), ("next", "reward"): torch.randn(4, 1),
        ...     ("next", "done"): torch.zeros(4, 1, dtype=torch.bool),
        ...     ("next", "terminated"): torch.zeros(4, 1, dtype=torch.bool)}, batch_size=[4])
        >>> out = loss(batch)
        >>> sorted(out.keys())
        ['alpha', 'entropy', 'loss_actor', 'loss_alpha', 'loss_qvalue']
        >>> out["loss_actor"].backward()  # gradients reach the parameters, as with SACLoss
    """

    @dataclass
    class _AcceptedKeys(SACLoss._AcceptedKeys):
        """``SACLoss``'s keys plus the expert pairs that ``expert_bc_weight > 0`` reads.

        Attributes:
            expert_observation (NestedKey): Defaults to ``("expert", "observation")``.
            expert_action (NestedKey): the expert's action in the policy's action space.
                Defaults to ``("expert", "action")``.
        """

        expert_observation: NestedKey = ("expert", "observation")
        expert_action: NestedKey = ("expert", "action")

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    #: Names of :meth:`functional_objective`'s outputs; those starting with ``loss_`` are summed.
    #: With ``expert_bc_weight > 0`` an instance adds ``expert_bc_mse``.
    output_names: tuple[str, ...] = ("loss_actor", "loss_qvalue", "loss_alpha", "alpha", "entropy")
    _defer_build = False

    def __init__(
        self,
        actor_network,
        qvalue_network,
        value_network=None,
        *,
        latent_prior_weight: float = 0.0,
        expert_bc_weight: float = 0.0,
        **kwargs,
    ) -> None:
        for name, weight in (
            ("latent_prior_weight", latent_prior_weight),
            ("expert_bc_weight", expert_bc_weight),
        ):
            if not (math.isfinite(weight) and weight >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {weight}")
        if value_network is not None:
            raise ValueError("FastSACLoss implements SAC v2 (no state-value network)")
        for option, default in (
            ("reduction", "mean"),
            ("skip_done_states", False),
            ("separate_losses", False),
            ("delay_actor", False),
        ):
            if kwargs.get(option, default) not in (default, None):
                raise ValueError(
                    f"FastSACLoss does not support {option}={kwargs[option]!r}; "
                    "use torchrl.objectives.SACLoss"
                )
        if kwargs.get("loss_function", "smooth_l1") not in _DISTANCES:
            raise ValueError(
                f"loss_function must be one of {sorted(_DISTANCES)}, got {kwargs['loss_function']!r}"
            )
        if kwargs.get("delay_qvalue", True) is not True:
            raise ValueError("FastSACLoss needs target critics (delay_qvalue=True)")
        kwargs.setdefault("use_prioritized_weights", False)
        if kwargs["use_prioritized_weights"] not in (False, "auto"):
            raise ValueError("FastSACLoss does not apply prioritized-replay weights")
        super().__init__(actor_network, qvalue_network, **kwargs)
        #: Weight of the actor's pull towards the latent prior (module docstring); 0: SAC.
        self.latent_prior_weight = float(latent_prior_weight)
        #: Weight of behaviour cloning on the expert pairs (module docstring); 0: none.
        self.expert_bc_weight = float(expert_bc_weight)
        if self.expert_bc_weight > 0:  # right after FastSACLoss's own outputs, as computed
            base = len(FastSACLoss.output_names)
            names = type(self).output_names
            self.output_names = (*names[:base], "expert_bc_mse", *names[base:])
        self.target_entropy  # noqa: B018 - SACLoss creates this buffer lazily; not inside a transform
        if not self._defer_build:  # subclasses that add networks build once those exist
            self._build_program()

    # ---- structure -------------------------------------------------------------------
    def _build_program(self) -> None:
        actor, critic = self.actor_network, self.qvalue_network
        actor_paths, self._actor_activations = mlp_structure(actor, "actor")
        critic_paths, self._critic_activations = mlp_structure(critic, "critic")
        extractors = [m for m in actor.modules() if isinstance(m, NormalParamExtractor)]
        if len(extractors) != 1:
            raise ValueError("FastSACLoss: the actor must end in one NormalParamExtractor")
        self._scale_mapping = extractors[0].scale_mapping
        self._scale_lb = float(extractors[0].scale_lb)
        dist_class = getattr(actor, "distribution_class", None)
        if dist_class is None:  # ProbabilisticActor: the distribution lives in its last module
            dist_class = getattr(actor.module[-1], "distribution_class", None)
        if dist_class is not TanhNormal:
            raise ValueError(f"FastSACLoss needs a TanhNormal actor, got {dist_class}")
        dist_kwargs = dict(actor.module[-1].distribution_kwargs)
        if dist_kwargs.get("tanh_loc", False):
            raise ValueError("FastSACLoss does not support TanhNormal(tanh_loc=True)")
        low = torch.as_tensor(dist_kwargs.get("low", -1.0), dtype=torch.float32)
        high = torch.as_tensor(dist_kwargs.get("high", 1.0), dtype=torch.float32)
        device = self.log_alpha.device
        self.register_buffer("_action_mid", ((high + low) / 2).to(device), persistent=False)
        self.register_buffer("_action_half", ((high - low) / 2).to(device), persistent=False)
        self._actor_keys = [(*p, w) for p in actor_paths for w in ("weight", "bias")]
        self._critic_keys = [(*p, w) for p in critic_paths for w in ("weight", "bias")]
        for keys, td in (
            (self._actor_keys, self.actor_network_params),
            (self._critic_keys, self.qvalue_network_params),
        ):
            missing = [k for k in keys if k not in td.keys(include_nested=True)]
            if missing:
                raise ValueError(f"FastSACLoss: Linear layers without weight and bias: {missing}")
        obs_keys = list(actor.in_keys)
        if len(obs_keys) != 1:
            raise ValueError(f"FastSACLoss needs a single observation key, got {obs_keys}")
        self._obs_key = obs_keys[0]
        first_w = self.qvalue_network_params.get(self._critic_keys[0])
        out_w = self.actor_network_params.get(self._actor_keys[-2])
        self._action_dim = out_w.shape[0] // 2
        self._obs_dim = self.actor_network_params.get(self._actor_keys[0]).shape[-1]
        if first_w.shape[-1] != self._obs_dim + self._critic_action_dim():
            raise ValueError(
                f"{type(self).__name__}: the critic reads {first_w.shape[-1]} inputs, expected "
                f"observation ({self._obs_dim}) + action ({self._critic_action_dim()})"
            )
        self._check_program()

    def _critic_action_dim(self) -> int:
        """Size of the action the critic reads (the policy's action here)."""
        return self._action_dim

    @torch.no_grad()
    def _check_program(self) -> None:
        """Compares the functional program with the modules on random inputs."""
        obs = torch.randn(5, self._obs_dim, device=self.log_alpha.device)
        act = torch.rand(5, self._critic_action_dim(), device=obs.device) * 2 - 1
        td = TensorDict({self._obs_key: obs}, batch_size=[5])
        for key in self.qvalue_network.in_keys:  # the critic's action, whatever its key
            if key != self._obs_key:
                td.set(key, act)
        with self.actor_network_params.to_module(self.actor_network):
            dist = self.actor_network.get_dist(td.clone())
        loc, scale = self._loc_scale(self._actor_params(), obs)
        ref_loc, ref_scale = dist.loc, dist.scale
        if not (
            torch.allclose(loc, ref_loc, atol=1e-5) and torch.allclose(scale, ref_scale, atol=1e-5)
        ):
            raise ValueError(
                "FastSACLoss: the actor's loc/scale differ from an MLP + NormalParamExtractor "
                "reading of it; use torchrl.objectives.SACLoss for this actor"
            )
        critic_params = self._critic_params()
        q = self._critic_ensemble(critic_params, obs, act)
        for i in range(self.num_qvalue_nets):
            with self.qvalue_network_params[i].to_module(self.qvalue_network):
                ref = self.qvalue_network(td.clone()).get(self.tensor_keys.state_action_value)
            if not torch.allclose(q[i], ref.reshape(-1), atol=1e-4, rtol=1e-4):
                raise ValueError(
                    "FastSACLoss: the critic differs from an MLP over cat(observation, action); "
                    "use torchrl.objectives.SACLoss for this critic"
                )

    def make_value_estimator(self, value_type: ValueEstimators | None = None, **hyperparams):
        """As ``SACLoss.make_value_estimator``; only TD(0) targets are implemented."""
        if value_type not in (None, ValueEstimators.TD0):
            raise NotImplementedError(
                f"FastSACLoss computes TD(0) targets only, got {value_type}; use SACLoss"
            )
        return super().make_value_estimator(value_type, **hyperparams)

    def discount(self) -> float:
        """The TD(0) estimator's ``gamma``."""
        estimator = self.value_estimator
        if not isinstance(estimator, TD0Estimator):
            raise NotImplementedError("FastSACLoss computes TD(0) targets only")
        return float(estimator.gamma)

    # ---- parameters as flat lists ---------------------------------------------------------
    def _actor_params(self) -> list[Tensor]:
        return [self.actor_network_params.get(k) for k in self._actor_keys]

    def _critic_params(self) -> list[Tensor]:
        return [self.qvalue_network_params.get(k) for k in self._critic_keys]

    def _target_critic_params(self) -> list[Tensor]:
        return [self.target_qvalue_network_params.get(k) for k in self._critic_keys]

    def parameter_groups(self) -> dict[str, list[Tensor]]:
        """The trainable tensors by group: ``actor``, ``critic`` and (unless fixed) ``alpha``."""
        groups = {"actor": self._actor_params(), "critic": self._critic_params()}
        if isinstance(self.log_alpha, nn.Parameter):
            groups["alpha"] = [self.log_alpha]
        return groups

    def target_parameters(self) -> list[Tensor]:
        """Target critic tensors, in the order of ``parameter_groups()["critic"]``."""
        return self._target_critic_params()

    # ---- the functional program ------------------------------------------------------------
    def _loc_scale(self, actor_params: Sequence[Tensor], obs: Tensor) -> tuple[Tensor, Tensor]:
        loc, raw = mlp_forward(actor_params, obs, self._actor_activations).chunk(2, -1)
        return loc, self._scale_mapping(raw).clamp_min(self._scale_lb)

    def sample_action(
        self, actor_params: Sequence[Tensor], obs: Tensor, noise: Tensor
    ) -> tuple[Tensor, Tensor]:
        """Reparameterised tanh-Gaussian action and its log-probability (as ``TanhNormal``)."""
        loc, scale = self._loc_scale(actor_params, obs)
        pre = loc + scale * noise
        lim = 1.0 - torch.finfo(pre.dtype).resolution
        squashed = pre.tanh().clamp(-lim, lim)
        log_prob = (
            -0.5 * noise.pow(2)
            - scale.log()
            - _LOG_SQRT_2PI
            - 2.0 * (math.log(2.0) - pre - F.softplus(-2.0 * pre))
            - self._action_half.log()
        ).sum(-1)
        return squashed * self._action_half + self._action_mid, log_prob

    def _critic_obs_part(self, critic_params: Sequence[Tensor], obs: Tensor) -> Tensor:
        w0 = critic_params[0][..., : self._obs_dim]  # [E, H, obs]
        bias = critic_params[1].unsqueeze(1)
        # One GEMM for the whole ensemble, oriented so that the smaller of two tensors is
        # the one read across its rows: W @ obs^T leaves the hidden activations transposed
        # ([E, H, B]) and gives the weight's gradient in its own layout; obs @ W^T does
        # the reverse. With more observation features than batch rows (Humanoid: 348 >
        # 256), the transposed gradient would be the larger, so W @ obs^T.
        if self._obs_dim > obs.shape[0]:
            h = torch.matmul(w0.flatten(0, 1), obs.mT)
            return h.unflatten(0, w0.shape[:2]).transpose(1, 2) + bias
        h = torch.matmul(obs, w0.flatten(0, 1).mT)
        return h.unflatten(-1, w0.shape[:2]).transpose(0, 1) + bias

    def _critic_ensemble(self, critic_params: Sequence[Tensor], obs: Tensor, act: Tensor) -> Tensor:
        h0 = self._critic_obs_part(critic_params, obs)
        w_act = critic_params[0][..., self._obs_dim :]
        return _ensemble_tail(critic_params, h0, act, w_act, self._critic_activations)

    def _log_alpha(self, log_alpha: Tensor) -> Tensor:
        if self.min_log_alpha is not None or self.max_log_alpha is not None:
            log_alpha = log_alpha.clamp(self.min_log_alpha, self.max_log_alpha)
        return log_alpha

    def functional_losses(
        self,
        actor_params: Sequence[Tensor],
        critic_params: Sequence[Tensor],
        target_params: Sequence[Tensor],
        log_alpha: Tensor,
        observation: Tensor,
        action: Tensor,
        reward: Tensor,
        next_observation: Tensor,
        terminated: Tensor,
        next_noise: Tensor,
        noise: Tensor,
        gamma: float | None = None,
        *,
        to_critic: Callable[[Tensor, Tensor], Tensor] | None = None,
        expert: tuple[Tensor, Tensor] | None = None,
    ) -> tuple[Tensor, ...]:
        """The SAC losses on plain tensors: ``(loss_actor, loss_qvalue, loss_alpha, alpha, entropy)``.

        With ``expert=(observation, action)`` and ``expert_bc_weight > 0`` the actor loss
        has the behaviour-cloning term and ``expert_bc_mse`` is appended.

        ``reward`` and ``terminated`` have shape ``[B]`` or ``[B, 1]``; ``next_noise``
        and ``noise`` are standard-normal ``[B, action_dim]`` draws for the next and
        the current action; ``gamma`` defaults to the value estimator's. Differentiable in the parameter lists and ``log_alpha``;
        each loss's gradient reaches only its own parameters. ``to_critic(obs, policy_action)``,
        if given, maps a policy sample to the action the critic reads (a decoder).
        """
        batch = observation.shape[0]
        gamma = self.discount() if gamma is None else gamma
        reward = reward.reshape(batch)
        not_done = (~terminated.reshape(batch)).to(reward.dtype)
        log_alpha = self._log_alpha(log_alpha)
        alpha = log_alpha.detach().exp()
        with torch.no_grad():
            next_action, next_log_prob = self.sample_action(
                actor_params, next_observation, next_noise
            )
            if to_critic is not None:
                next_action = to_critic(next_observation, next_action)
            next_q = self._critic_ensemble(target_params, next_observation, next_action)
            next_value = (next_q - alpha * next_log_prob).min(0).values
            target = reward + gamma * not_done * next_value
        h0 = self._critic_obs_part(critic_params, observation)
        w_act = critic_params[0][..., self._obs_dim :]
        q = _ensemble_tail(critic_params, h0, action, w_act, self._critic_activations)
        distance = _DISTANCES[self.loss_function]
        loss_qvalue = distance(q, target.expand_as(q), reduction="none").sum(0).mean()
        policy_action, log_prob = self.sample_action(actor_params, observation, noise)
        new_action = policy_action
        if to_critic is not None:
            new_action = to_critic(observation, policy_action)
        fixed = [p.detach() for p in critic_params]
        q_pi = (
            _ensemble_tail(fixed, h0.detach(), new_action, w_act.detach(), self._critic_activations)
            .min(0)
            .values
        )
        loss_actor = (alpha * log_prob - q_pi).mean()
        if self.latent_prior_weight > 0:  # a Python constant: no branch in the compiled graph
            prior = 0.5 * policy_action.pow(2).sum(-1).mean()
            loss_actor = loss_actor + self.latent_prior_weight * q_pi.detach().abs().mean() * prior
        loss_alpha = (-log_alpha * (log_prob.detach() + self.target_entropy)).mean()
        out: tuple[Tensor, ...] = (
            loss_actor,
            loss_qvalue,
            loss_alpha,
            alpha,
            -log_prob.detach().mean(),
        )
        if self.expert_bc_weight > 0 and expert is not None:
            expert_obs, expert_action = expert
            mode, _ = self.sample_action(actor_params, expert_obs, torch.zeros_like(expert_action))
            sq_err = (mode - expert_action).pow(2).sum(-1).mean()
            scale = self.expert_bc_weight * q_pi.detach().abs().mean()
            out = (loss_actor + scale * 0.5 * sq_err, *out[1:], sq_err.detach() / mode.shape[-1])
        return out

    def functional_objective(
        self,
        params: Mapping[str, Sequence[Tensor]],
        targets: Sequence[Tensor],
        tensors: Sequence[Tensor | None],
        next_noise: Tensor,
        noise: Tensor,
        gamma: float | None = None,
    ) -> tuple[Tensor, ...]:
        """The outputs named :attr:`output_names`, from parameter groups and :meth:`batch_tensors`.

        ``params`` maps the names of :meth:`parameter_groups` to tensors (the fixed
        ``log_alpha`` is used when there is no ``"alpha"`` group). This is what
        :class:`~torchrl_lapal.trainers.SACUpdater` differentiates.
        """
        log_alpha = params["alpha"][0] if "alpha" in params else self.log_alpha
        obs, action, reward, next_obs, terminated = (cast(Tensor, t) for t in tensors[:5])
        return self.functional_losses(
            params["actor"],
            params["critic"],
            targets,
            log_alpha,
            obs,
            action,
            reward,
            next_obs,
            terminated,
            next_noise,
            noise,
            gamma=gamma,
            to_critic=self._to_critic(params),
            expert=self._expert_pairs(tensors),
        )

    def _expert_pairs(self, tensors: Sequence[Tensor | None]) -> tuple[Tensor, Tensor] | None:
        """The expert ``(observation, action)`` that :meth:`batch_tensors` read, if any."""
        if self.expert_bc_weight == 0:
            return None
        return cast(Tensor, tensors[5]), cast(Tensor, tensors[6])

    def _to_critic(
        self, params: Mapping[str, Sequence[Tensor]]
    ) -> Callable[[Tensor, Tensor], Tensor] | None:
        """Map from a policy sample to the critic's action; ``None``: the critic reads the sample."""
        return None

    def draw_noise(self, observation: Tensor) -> tuple[Tensor, Tensor]:
        """Standard-normal noise for the next and the current action, in ``SACLoss``'s draw order."""
        shape = (*observation.shape[:-1], self._action_dim)
        device, dtype = observation.device, observation.dtype
        return torch.randn(shape, device=device, dtype=dtype), torch.randn(
            shape, device=device, dtype=dtype
        )

    def batch_tensors(self, tensordict: TensorDictBase) -> tuple[Tensor, ...]:
        """``(observation, action, reward, next_observation, terminated)`` read with the loss's keys,
        then ``(expert_observation, expert_action)`` with ``expert_bc_weight > 0``."""
        keys = self.tensor_keys
        tensors = (
            tensordict.get(self._obs_key),
            tensordict.get(keys.action),
            tensordict.get(("next", keys.reward)),
            tensordict.get(("next", self._obs_key)),
            tensordict.get(("next", keys.terminated)),
        )
        if self.expert_bc_weight == 0:
            return tensors
        expert_obs, expert_action = self._expert_batch(tensordict, "expert_bc_weight")
        return (*tensors, expert_obs, expert_action.to(tensors[0].dtype))

    def _expert_batch(self, tensordict: TensorDictBase, option: str) -> tuple[Tensor, Tensor]:
        """The expert ``(observation, action)`` at the loss's expert keys; ``KeyError`` naming
        ``option`` (the weight that reads them) when the batch has none."""
        keys = self.tensor_keys
        expert_obs = tensordict.get(keys.expert_observation, None)
        expert_action = tensordict.get(keys.expert_action, None)
        if expert_obs is None or expert_action is None:
            raise KeyError(
                f"{type(self).__name__}({option}={getattr(self, option)}) reads expert pairs at "
                f"{keys.expert_observation!r} and {keys.expert_action!r}; attach an expert batch "
                f"(ImitationStep(expert_sample=...)) or pass {option}=0"
            )
        return expert_obs, expert_action

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        tensors = self.batch_tensors(tensordict)
        # Drawn in SACLoss's order (next action first), so equal seeds give equal samples.
        next_noise, noise = self.draw_noise(tensors[0])
        out = self.functional_objective(
            self.parameter_groups(), self.target_parameters(), tensors, next_noise, noise
        )
        return TensorDict(dict(zip(self.output_names, out, strict=True)), batch_size=[])
