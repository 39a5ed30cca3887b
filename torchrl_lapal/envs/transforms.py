"""TorchRL transforms of LAPAL: latent action decoding/encoding and the learned reward."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey, unravel_key
from torchrl.data import Bounded, Composite, TensorSpec, Unbounded
from torchrl.envs.transforms import Transform

from torchrl_lapal.modules.cvae import ActionCVAE
from torchrl_lapal.modules.discriminator import Discriminator
from torchrl_lapal.objectives.rewards import check_reward_form, logits_to_reward

__all__ = ["DiscriminatorReward", "LatentActionTransform"]


def _strip_next(key: NestedKey) -> NestedKey:
    key = unravel_key(key)
    if isinstance(key, tuple) and key[0] == "next":
        return key[1:] if len(key) > 2 else key[1]
    raise ValueError(f"expected a ('next', ...) key, got {key!r}")


class LatentActionTransform(Transform):
    """Runs a policy in the latent action space of an :class:`ActionCVAE`.

    **On an env** (inverse path) the policy's latent action ``action_key`` is
    decoded into the env action ``h(s, z)``, conditioned on the current
    ``observation_key`` in its outermost transformed form (train the CVAE on the
    observations the env emits). The env exposes the latent spec
    ``Bounded(-b, b, latent_dim)`` as its action spec. Because TorchRL passes a
    copy to the base env, the action the base env stepped with is also written
    to ``("next", env_action_key)``: in collected data, ``td["next", "env_action"]``
    is the env action applied at that step (the root ``"env_action"`` entry,
    filled by ``step_mdp``, holds the previous step's action and zeros after a
    reset).

    **On a replay buffer** (forward path, at sample time) the env action read
    from ``encode_action_key`` is encoded into the latent ``b * tanh(mean)``,
    written to ``latent_action_key``. Expert and agent data go through the same
    function, and every latent lies strictly inside the latent policy's box.
    Replay buffers apply ``inv`` on ``extend``: build buffer instances with
    ``decode=False``.

    Args:
        cvae (ActionCVAE): the action encoder-decoder.

    Keyword Args:
        observation_key (NestedKey, optional): conditioning state. Defaults to ``"observation"``.
        action_key (NestedKey, optional): the latent action written by the policy and
            the env action read by the base env. Defaults to ``"action"``.
        env_action_key (NestedKey, optional): where the decoded env action is kept
            (under ``"next"``). Defaults to ``"env_action"``.
        encode_action_key (NestedKey, optional): env action encoded on the forward
            path. Defaults to ``("next", env_action_key)``; use ``"action"`` for
            expert demonstrations.
        latent_action_key (NestedKey, optional): output of the forward path.
            Defaults to ``"latent_action"``.
        decode (bool, optional): enable the inverse (decoding) path. Defaults to ``True``.

    Examples:
        >>> import torch
        >>> from torchrl.envs import TransformedEnv
        >>> from torchrl.envs.utils import check_env_specs
        >>> from torchrl_lapal import ActionCVAE, ArmReachEnv
        >>> base = ArmReachEnv(6, batch_size=[2], seed=0)
        >>> cvae = ActionCVAE(18, 6, latent_dim=2, num_cells=(32,))
        >>> env = TransformedEnv(base, LatentActionTransform(cvae))
        >>> env.action_spec.shape
        torch.Size([2, 2])
        >>> check_env_specs(env)
        >>> data = env.rollout(3)
        >>> data["action"].shape, data["next", "env_action"].shape
        (torch.Size([2, 3, 2]), torch.Size([2, 3, 6]))
        >>> encoder = LatentActionTransform(cvae, decode=False)
        >>> encoder(data)["latent_action"].shape
        torch.Size([2, 3, 2])
    """

    invertible = True

    def __init__(
        self,
        cvae: ActionCVAE,
        *,
        observation_key: NestedKey = "observation",
        action_key: NestedKey = "action",
        env_action_key: NestedKey = "env_action",
        encode_action_key: NestedKey | None = None,
        latent_action_key: NestedKey = "latent_action",
        decode: bool = True,
    ) -> None:
        if encode_action_key is None:
            encode_action_key = unravel_key(("next", env_action_key))
        # The forward keys act on replay-buffer samples only, so they stay out of
        # ``in_keys``/``out_keys`` (which TorchRL would require in the env's specs).
        self.encode_keys = (observation_key, unravel_key(encode_action_key))
        self.latent_action_key = latent_action_key
        super().__init__(
            in_keys=[],
            out_keys=[],
            in_keys_inv=[action_key] if decode else [],
            out_keys_inv=[action_key] if decode else [],
        )
        self.cvae = cvae
        self.observation_key = observation_key
        self.action_key = action_key
        self.env_action_key = env_action_key
        self.decode = decode

    # ---- replay-buffer (forward) path -------------------------------------------------
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        # A shallow copy: a replay buffer may hand out views of its storage.
        tensordict = tensordict.copy()
        obs_key, act_key = self.encode_keys
        with torch.no_grad():
            latent = self.cvae.encode(tensordict.get(obs_key), tensordict.get(act_key))
        tensordict.set(self.latent_action_key, latent)
        return tensordict

    # ---- env (inverse) path ---------------------------------------------------------
    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase:
        if not self.decode:
            return tensordict
        latent = tensordict.get(self.action_key)
        if latent.shape[-1] != self.cvae.latent_dim:
            raise ValueError(
                f"LatentActionTransform expected a latent action of size {self.cvae.latent_dim} "
                f"under {self.action_key!r}, got shape {tuple(latent.shape)}"
            )
        with torch.no_grad():
            env_action = self.cvae.decode(tensordict.get(self.observation_key), latent)
        tensordict.set(self.action_key, env_action)
        return tensordict

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        # ``tensordict`` is the post-inverse copy the base env stepped with.
        if self.decode:
            next_tensordict.set(self.env_action_key, tensordict.get(self.action_key))
        return next_tensordict

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        if self.decode:
            shape = (*tensordict_reset.batch_size, self.cvae.action_dim)
            tensordict_reset.set(
                self.env_action_key,
                torch.zeros(
                    shape, dtype=self.cvae.action_loc.dtype, device=tensordict_reset.device
                ),
            )
        return tensordict_reset

    def _latent_spec(self, leaf: TensorSpec) -> TensorSpec:
        if leaf.shape[-1] != self.cvae.action_dim:
            raise ValueError(
                f"The env's action has {leaf.shape[-1]} dimensions but the CVAE decodes "
                f"{self.cvae.action_dim}"
            )
        b = self.cvae.latent_bound
        return Bounded(
            -b,
            b,
            shape=(*leaf.shape[:-1], self.cvae.latent_dim),
            device=leaf.device,
            dtype=torch.float32,
        )

    def transform_action_spec(self, action_spec: TensorSpec) -> TensorSpec:
        if not self.decode:
            return action_spec
        if not isinstance(action_spec, Composite):
            return self._latent_spec(action_spec)
        action_spec = action_spec.clone()
        action_spec[self.action_key] = self._latent_spec(action_spec[self.action_key])
        return action_spec

    def transform_observation_spec(self, observation_spec: TensorSpec) -> TensorSpec:
        if not self.decode:
            return observation_spec
        low = (self.cvae.action_loc - self.cvae.action_scale).to(observation_spec.device)
        high = (self.cvae.action_loc + self.cvae.action_scale).to(observation_spec.device)
        observation_spec[self.env_action_key] = Bounded(
            low.expand(*observation_spec.shape, self.cvae.action_dim).clone(),
            high.expand(*observation_spec.shape, self.cvae.action_dim).clone(),
            shape=(*observation_spec.shape, self.cvae.action_dim),
            device=observation_spec.device,
        )
        return observation_spec

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(latent_dim={self.cvae.latent_dim}, action_dim={self.cvae.action_dim}, "
            f"action_key={self.action_key!r}, env_action_key={self.env_action_key!r}, decode={self.decode})"
        )


class DiscriminatorReward(Transform):
    """Writes the reward of the *current* discriminator, keeping the env reward aside.

    On a replay buffer (applied at sample time, or called on a sampled batch)
    it recomputes ``reward = f(D(s, g(s, a)))`` from the discriminator's logits,
    so rewards are never stale; the env's reward is moved once to
    ``env_reward_key``. On an env it does the same at every step, from the root
    observation and the action the base env receives (behind a
    :class:`LatentActionTransform`, the decoded env action: pass ``action_encoder``). ``f`` is one of the forms of
    :func:`~torchrl_lapal.objectives.rewards.logits_to_reward`.

    Args:
        discriminator (Discriminator): classifier returning logits.

    Keyword Args:
        action_encoder (ActionCVAE, optional): encode env actions before the
            discriminator (LAPAL). Defaults to ``None``: the action is used as is
            (GAIL, or an already encoded latent action).
        observation_key (NestedKey, optional): Defaults to ``"observation"``.
        action_key (NestedKey, optional): action fed to the discriminator (or the
            encoder). Defaults to ``"action"``.
        reward_key (NestedKey, optional): learned reward output. Defaults to ``("next", "reward")``.
            On an env, a key that is not the env's reward (``("next", "learned_reward")``)
            is declared in the observation spec and written beside the env's reward,
            which then stays where it is.
        env_reward_key (NestedKey, optional): where the env's reward is kept when the
            learned reward replaces it. Defaults to ``("next", "env_reward")``.
        form (str, optional): reward form. Defaults to ``"log_d"`` (``log D``).

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> disc = Discriminator(4, 2, num_cells=(16,))
        >>> t = DiscriminatorReward(disc, form="gail")
        >>> td = TensorDict({"observation": torch.randn(5, 4), "action": torch.randn(5, 2),
        ...                  ("next", "reward"): torch.zeros(5, 1)}, batch_size=[5])
        >>> td = t(td)
        >>> bool((td["next", "reward"] > 0).all()), td["next", "env_reward"].abs().sum().item()
        (True, 0.0)
    """

    def __init__(
        self,
        discriminator: Discriminator,
        *,
        action_encoder: ActionCVAE | None = None,
        observation_key: NestedKey = "observation",
        action_key: NestedKey = "action",
        reward_key: NestedKey = ("next", "reward"),
        env_reward_key: NestedKey = ("next", "env_reward"),
        form: str = "log_d",
    ) -> None:
        # Keys are kept as attributes: on an env the reward goes to the next step's
        # tensordict, which ``in_keys``/``out_keys`` cannot express.
        super().__init__(in_keys=[], out_keys=[])
        self.observation_key = observation_key
        self.action_key = action_key
        self.discriminator = discriminator
        self.action_encoder = action_encoder
        self.reward_key = unravel_key(reward_key)
        self.env_reward_key = unravel_key(env_reward_key)
        self.form = check_reward_form(form)

    @torch.no_grad()
    def reward(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """The learned reward for a batch of pairs, shape ``[..., 1]``."""
        if self.action_encoder is not None:
            action = self.action_encoder.encode(observation, action)
        return logits_to_reward(self.discriminator(observation, action), self.form)

    def _relabel(self, source: TensorDictBase, dest: TensorDictBase, reward_key, env_reward_key):
        reward = self.reward(source.get(self.observation_key), source.get(self.action_key))
        old = dest.get(reward_key, None)
        if old is not None:
            if env_reward_key not in dest.keys(True):
                dest.set(env_reward_key, old)
            reward = reward.to(old.dtype).reshape(old.shape)
        dest.set(reward_key, reward)
        return dest

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        # A shallow copy (nested levels included): a replay buffer may hand out views of its storage.
        tensordict = tensordict.copy()
        return self._relabel(tensordict, tensordict, self.reward_key, self.env_reward_key)

    def _replaces_env_reward(self) -> bool:
        """On an env: whether ``reward_key`` is one of the env's own reward keys."""
        parent = self.parent
        return parent is None or _strip_next(self.reward_key) in parent.full_reward_spec.keys(
            True, True
        )

    def _env_reward_spec(self) -> TensorSpec:
        """The spec of the env's (first) reward, whose shape the learned reward takes."""
        spec = self.parent.full_reward_spec
        key = (
            _strip_next(self.reward_key)
            if self._replaces_env_reward()
            else self.parent.reward_keys[0]
        )
        return spec[key]

    def _declared_key(self) -> NestedKey:
        """The entry this transform adds to the observation spec: the kept env reward, or the
        learned reward under its own key."""
        return _strip_next(self.env_reward_key if self._replaces_env_reward() else self.reward_key)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        return self._relabel(
            tensordict,
            next_tensordict,
            _strip_next(self.reward_key),
            _strip_next(self.env_reward_key),
        )

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        if self.parent is not None:
            tensordict_reset.set(self._declared_key(), self._env_reward_spec().zero())
        return tensordict_reset

    def transform_observation_spec(self, observation_spec: TensorSpec) -> TensorSpec:
        parent = self.parent
        reward_spec = self._env_reward_spec() if parent is not None else None
        shape = reward_spec.shape if reward_spec is not None else (*observation_spec.shape, 1)
        key = self._declared_key() if parent is not None else _strip_next(self.env_reward_key)
        observation_spec[key] = Unbounded(shape=shape, device=observation_spec.device)
        return observation_spec

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(form={self.form!r}, latent={self.action_encoder is not None}, "
            f"action_key={self.action_key!r}, reward_key={self.reward_key!r})"
        )
