"""Assembling an imitation run: the expert, the generator's SAC loss and the discriminator side."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from tensordict.utils import NestedKey
from torch import nn
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer, TensorSpec
from torchrl.envs import Compose, EnvBase, TransformedEnv
from torchrl.envs.transforms import Transform
from torchrl.modules import ProbabilisticActor
from torchrl.objectives import SACLoss

from torchrl_lapal.data.demonstrations import TRANSITION_KEYS
from torchrl_lapal.data.policies import (
    load_cvae_with_metadata,
    load_policy,
    policy_metadata,
)
from torchrl_lapal.data.sampling import UniformStorageSampler
from torchrl_lapal.envs.arm_reach import ArmReachEnv, ArmReachExpert
from torchrl_lapal.envs.factory import is_arm_reach
from torchrl_lapal.envs.transforms import DiscriminatorReward, LatentActionTransform
from torchrl_lapal.modules.cvae import ActionCVAE
from torchrl_lapal.modules.discriminator import Discriminator
from torchrl_lapal.modules.sac import make_sac_actor, make_sac_critic
from torchrl_lapal.objectives.discriminator import DiscriminatorLoss
from torchrl_lapal.objectives.sac import FastSACLoss
from torchrl_lapal.objectives.task_aware import TaskAwareSACLoss
from torchrl_lapal.trainers.adversarial import AdversarialRewardUpdater, ImitationStep
from torchrl_lapal.trainers.averaging import ActorAverage, make_actor_average
from torchrl_lapal.trainers.configs import refuse_fast_only
from torchrl_lapal.trainers.cvae import cvae_fit, train_cvae
from torchrl_lapal.trainers.sac import SACUpdater

__all__ = [
    "GAIL",
    "LAPAL_MODES",
    "ImitationAlgorithm",
    "ImitationRun",
    "TaskAgnosticLAPAL",
    "TaskAwareLAPAL",
    "build_imitation",
    "check_mode",
    "check_policy_env",
    "get_algorithm",
    "make_adversarial_updater",
    "make_expert_policy",
    "make_sac_loss",
    "pretrained_cvae_state",
]


def make_expert_policy(
    env_name: str,
    base_env: EnvBase,
    expert_path: str | None = None,
    *,
    noise_std: float = 0.0,
    env_kwargs: dict | None = None,
) -> TensorDictModule:
    """The expert: analytic IK for ``ArmReach`` (task-space noise ``noise_std``), else a policy file.

    A policy file whose metadata records the env it was trained on (``env``, and
    ``env_kwargs`` as :func:`~torchrl_lapal.data.save_policy` writes them for
    ``examples/train_expert.py``) must match the env it is used in: ``ValueError``
    for another env id, or, when ``env_kwargs`` is given, for a recorded env
    keyword whose value differs or is left unset (an expert trained with
    ``arm_kp=3.0`` driving an arm at the default gain). Keywords the expert does
    not record (``horizon`` in the tests) may be set freely.
    """
    if is_arm_reach(env_name):
        assert isinstance(base_env, ArmReachEnv)
        net = ArmReachExpert(
            base_env.link_lengths,
            dt=base_env.dt,
            max_joint_speed=base_env.max_joint_speed,
            noise_std=noise_std,
        )
        return TensorDictModule(net, in_keys=["observation"], out_keys=["action"])
    if not expert_path:
        raise ValueError(
            f"env {env_name!r} has no built-in expert: pass env.expert_path=<file saved by save_policy> (expert_path= in Python)"
        )
    info = policy_metadata(expert_path)
    check_policy_env(info, env_name, env_kwargs, what=str(expert_path))
    return load_policy(expert_path, info=info)


def check_policy_env(
    info: dict, env_name: str, env_kwargs: dict | None = None, *, what: str = "policy"
) -> None:
    """Raises ``ValueError`` if a saved policy's recorded env (see :func:`make_expert_policy`) is not this one.

    Examples:
        >>> check_policy_env({"env": "Door-Sawyer-v0", "env_kwargs": {"arm_kp": 3.0}},
        ...                  "Door-Sawyer-v0", {"arm_kp": 3.0, "horizon": 20})
        >>> check_policy_env({"env": "Door-Sawyer-v0", "env_kwargs": {"arm_kp": 3.0}},
        ...                  "Door-Sawyer-v0", {}, what="experts/door-sawyer")  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        ValueError: expert experts/door-sawyer was trained with env.kwargs.arm_kp=3.0, this run has it unset ...
    """
    recorded = info.get("env")
    if recorded is not None and recorded != env_name:
        raise ValueError(
            f"expert {what} was trained on {recorded!r}, not on {env_name!r}: pass the "
            f"expert of {env_name} (env.expert_path=...)"
        )
    if env_kwargs is None or not isinstance(info.get("env_kwargs"), dict):
        return
    for key, value in info["env_kwargs"].items():
        if key not in env_kwargs or env_kwargs[key] != value:
            now = f"={env_kwargs[key]!r}" if key in env_kwargs else " unset (the env's default)"
            raise ValueError(
                f"expert {what} was trained with env.kwargs.{key}={value!r}, this run has it"
                f"{now}: its actions would drive a different env. Set env.kwargs.{key}={value!r} "
                "(the env preset does) or train an expert for this setting"
            )


#: The two LAPAL modes: frozen CVAE, or encoder and decoder trained inside the game.
LAPAL_MODES = ("task_agnostic", "task_aware")


def check_mode(mode: str) -> str:
    """Returns ``mode`` if it is one of :data:`LAPAL_MODES`, else raises ``ValueError``."""
    if mode not in LAPAL_MODES:
        raise ValueError(f"mode must be one of {LAPAL_MODES}, got {mode!r}")
    return mode


#: Where :class:`DiscriminatorLoss`'s gradient penalty interpolates (``discriminator.gradient_penalty_space``).
PENALTY_SPACES = ("input", "env_action")


def check_penalty_space(space: str, penalty: float, train_encoder: bool) -> bool:
    """Whether the gradient penalty (of weight ``penalty``) runs through the encoder
    (``space="env_action"``).

    Raises ``ValueError`` for a space not in :data:`PENALTY_SPACES`, or for
    ``"env_action"`` without a penalty or without a trained encoder (task-aware LAPAL).
    """
    if space not in PENALTY_SPACES:
        raise ValueError(f"gradient_penalty_space must be one of {PENALTY_SPACES}, got {space!r}")
    if space == "env_action" and not penalty:
        raise ValueError("gradient_penalty_space='env_action' needs gradient_penalty > 0")
    if space == "env_action" and not train_encoder:
        raise ValueError(
            "gradient_penalty_space='env_action' penalises through the trained encoder: "
            "it needs a CVAE and mode='task_aware'"
        )
    return space == "env_action"


def make_sac_loss(
    actor,
    critic,
    *,
    cvae: ActionCVAE | None = None,
    mode: str = "task_agnostic",
    consistency_weight: float = 1.0,
    **sac_kwargs,
) -> FastSACLoss:
    """The generator's SAC loss for GAIL, task-agnostic or task-aware LAPAL.

    * ``cvae=None`` (GAIL) or ``mode="task_agnostic"``: a :class:`FastSACLoss` on the
      policy's own actions (env actions for GAIL, latent actions for LAPAL, whose
      critic reads ``cat(observation, latent)``).
    * ``mode="task_aware"``: a :class:`TaskAwareSACLoss`: latent policy, critic over
      ``cat(observation, env action)``, decoder trained with the actor, plus the
      decoder consistency term of weight ``consistency_weight``.

    ``sac_kwargs`` go to ``SACLoss`` (``action_spec`` is the policy's spec).

    Examples:
        >>> from torchrl.data import Bounded
        >>> from torchrl_lapal.modules.sac import make_sac_actor, make_sac_critic
        >>> cvae = ActionCVAE(3, 4, latent_dim=2, num_cells=(8,))
        >>> latent = Bounded(-1, 1, shape=(2,))
        >>> loss = make_sac_loss(make_sac_actor(3, latent, num_cells=(8,)),
        ...                      make_sac_critic(3, 4, num_cells=(8,)), cvae=cvae,
        ...                      mode="task_aware", action_spec=latent)
        >>> type(loss).__name__, sorted(loss.parameter_groups())
        ('TaskAwareSACLoss', ['actor', 'alpha', 'critic', 'decoder'])
    """
    check_mode(mode)
    if cvae is not None and mode == "task_aware":
        return TaskAwareSACLoss(
            actor, critic, cvae, consistency_weight=consistency_weight, **sac_kwargs
        )
    return FastSACLoss(actor, critic, **sac_kwargs)


def make_adversarial_updater(
    discriminator: Discriminator,
    demos: TensorDictBase,
    *,
    cvae: ActionCVAE | None = None,
    mode: str = "task_agnostic",
    encoder_lr: float | None = None,
    consistency_weight: float = 1.0,
    consistency_beta: float = 1e-3,
    reward_form: str = "log_d",
    lr: float = 3e-5,
    update_every_frames: int = 256,
    batch_size: int = 256,
    gradient_penalty: float = 0.0,
    gradient_penalty_space: str = "input",
    max_updates_per_call: int = 1,
    lr_decay_frames: int | None = None,
    device: str | torch.device = "cpu",
    compile: bool | str = False,
    compile_mode: str | None = None,
    cpp_wrapper: bool | None = None,
) -> AdversarialRewardUpdater:
    """Wires the discriminator side of LAPAL (``cvae`` given) or GAIL (``cvae=None``).

    Builds the expert buffer from ``demos`` (``observation``, env ``action``), the
    :class:`DiscriminatorLoss`, the relabelling transform (``LatentActionTransform``
    encode + ``DiscriminatorReward`` for LAPAL; ``DiscriminatorReward`` on the env
    action for GAIL) and an Adam optimiser over the discriminator (plus the encoder
    when ``train_encoder``).

    Where the discriminator's latents come from:

    * GAIL (``cvae=None``): no latents; agent batches are read at ``"action"``.
    * Task-agnostic LAPAL (frozen ``cvae``): the encoding is a fixed function of a
      transition, so it is computed once: the expert latents when the expert buffer
      is built, each agent transition's latent when it is collected (apply the
      returned ``updater.encode`` to collected data; it writes ``"latent_action"``,
      where agent batches are read). This gives exactly the rewards and updates of
      re-encoding every sampled batch, at no per-update encoding cost.
    * Task-aware LAPAL (``mode="task_aware"``): the encoder moves, so expert and
      agent env actions (``("next", "env_action")``) are re-encoded by the current
      encoder in every discriminator update, with the gradient reaching it (plus the
      encoder consistency term of weight ``consistency_weight``, KL weight
      ``consistency_beta``; see :class:`DiscriminatorLoss`), and every reward
      encodes the sampled env action with the current encoder.

    ``gradient_penalty`` weights :class:`DiscriminatorLoss`'s gradient penalty, taken on
    the discriminator's inputs (``gradient_penalty_space="input"``) or, task-aware only,
    on env pairs through the encoder (``"env_action"``; :func:`check_penalty_space`).

    For fast loops the returned updater carries ``reward_model`` (the
    :class:`DiscriminatorReward`, whose :meth:`~DiscriminatorReward.reward` a
    :class:`~torchrl_lapal.trainers.SACUpdater` can compute inside its compiled step),
    ``reward_action_key`` (the action key that reward reads: ``"latent_action"`` for
    task-agnostic LAPAL, ``("next", "env_action")`` for task-aware LAPAL, ``"action"``
    for GAIL) and ``encode`` (the ``LatentActionTransform`` writing
    ``"latent_action"`` in task-agnostic mode, else ``None``).

    ``compile``, ``compile_mode`` and ``cpp_wrapper`` are :class:`AdversarialRewardUpdater`'s: ``True`` or
    ``"auto"`` runs each discriminator update as one compiled function (``"auto"``
    eagerly with a gradient penalty or spectral norm, which it does not cover).
    """
    check_mode(mode)
    train_encoder = cvae is not None and mode == "task_aware"
    frozen = cvae is not None and not train_encoder
    loss = DiscriminatorLoss(
        discriminator,
        action_encoder=None if frozen else cvae,
        train_encoder=train_encoder,
        gradient_penalty=gradient_penalty,
        gradient_penalty_through_encoder=check_penalty_space(
            gradient_penalty_space, gradient_penalty, train_encoder
        ),
        consistency_weight=consistency_weight if train_encoder else 0.0,
        consistency_beta=consistency_beta,
    )
    reward: Transform
    encode = LatentActionTransform(cvae, decode=False) if frozen and cvae is not None else None
    reward_action_key: NestedKey = "action"
    if cvae is not None:
        reward_action_key = "latent_action" if frozen else ("next", "env_action")
    reward_model = DiscriminatorReward(
        discriminator,
        action_encoder=cvae if train_encoder else None,
        action_key=reward_action_key,
        form=reward_form,
    )
    reward = Compose(encode, reward_model) if encode is not None else reward_model
    expert_buffer = TensorDictReplayBuffer(
        storage=LazyTensorStorage(demos.shape[0], device=device), batch_size=batch_size
    )
    expert = demos.select("observation", "action").to(device)
    if frozen:
        assert cvae is not None
        with torch.no_grad():
            expert["action"] = cvae.encode(expert["observation"], expert["action"])
    expert_buffer.extend(expert)
    groups = [{"params": list(discriminator.parameters()), "lr": lr, "name": "discriminator"}]
    if train_encoder:
        assert cvae is not None
        encoder_rate = lr if encoder_lr is None else encoder_lr
        groups.append(
            {"params": list(cvae.encoder.parameters()), "lr": encoder_rate, "name": "encoder"}
        )
    updater = AdversarialRewardUpdater(
        loss,
        torch.optim.Adam(groups),
        expert_buffer,
        reward,
        update_every_frames=update_every_frames,
        agent_action_key=reward_action_key,
        max_updates_per_call=max_updates_per_call,
        lr_decay_frames=lr_decay_frames,
        compile=compile,
        compile_mode=compile_mode,
        cpp_wrapper=cpp_wrapper,
        reward_model=reward_model,
        encode=encode,
    )
    return updater


class ImitationAlgorithm:
    """One adversarial imitation variant: what it trains and where its pieces read and write.

    The base class is GAIL (no latent space: the policy acts in env actions, the
    discriminator reads them). A variant is one subclass; :func:`build_imitation`
    assembles any of them, so the mode is decided here, once.
    """

    #: Name in run folders and results (``<env>__<label>__<seed>``).
    label = "gail"
    #: Whether the policy acts in a CVAE's latent space.
    uses_cvae = False
    #: The ``mode`` of :func:`make_sac_loss` and :func:`make_adversarial_updater`.
    mode = "task_agnostic"

    @property
    def trains_cvae(self) -> bool:
        """Whether the encoder and decoder keep training inside the game (task-aware)."""
        return self.uses_cvae and self.mode == "task_aware"

    def critic_action_dim(self, action_dim: int, latent_dim: int) -> int:
        """Width of the action the critic reads."""
        return latent_dim if self.uses_cvae and not self.trains_cvae else action_dim

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


class GAIL(ImitationAlgorithm):
    """GAIL with SAC: discriminator on ``(observation, env action)``."""


class TaskAgnosticLAPAL(ImitationAlgorithm):
    """LAPAL with a frozen CVAE: latent policy, critic and discriminator on latent actions."""

    label = "lapal"
    uses_cvae = True


class TaskAwareLAPAL(ImitationAlgorithm):
    """LAPAL whose encoder trains with the discriminator and decoder with the policy."""

    label = "lapal_task_aware"
    uses_cvae = True
    mode = "task_aware"


#: The variants by ``(algo, mode)`` as ``examples/lapal_sac.py`` names them.
ALGORITHMS: dict[tuple[str, str], type[ImitationAlgorithm]] = {
    ("gail", "task_agnostic"): GAIL,
    ("lapal", "task_agnostic"): TaskAgnosticLAPAL,
    ("lapal", "task_aware"): TaskAwareLAPAL,
}


def get_algorithm(algo: str, mode: str = "task_agnostic") -> ImitationAlgorithm:
    """The variant named by ``algo`` (``lapal`` or ``gail``) and LAPAL's ``mode``.

    Examples:
        >>> get_algorithm("lapal", "task_aware").label
        'lapal_task_aware'
        >>> get_algorithm("gail", "task_aware")
        Traceback (most recent call last):
        ...
        ValueError: mode applies to algo=lapal only (GAIL has no latent space)
    """
    if algo not in ("lapal", "gail"):
        raise ValueError(f"algo must be 'lapal' or 'gail', got {algo!r}")
    check_mode(mode)
    if algo == "gail" and mode != "task_agnostic":
        raise ValueError("mode applies to algo=lapal only (GAIL has no latent space)")
    return ALGORITHMS[algo, mode]()


@dataclass
class ImitationRun:
    """Every learning piece of a GAIL or LAPAL run, complete as built by :func:`build_imitation`.

    Attributes:
        algorithm: the variant.
        cvae: the action CVAE (``None`` for GAIL), pre-trained or restored.
        actor, critic: the SAC networks (the actor acts in :attr:`policy_spec`).
        loss: the generator's SAC loss (``FastSACLoss``, ``TaskAwareSACLoss`` or TorchRL's ``SACLoss``).
        sac_step: the SAC update, relabelling batches with the current discriminator
            inside its (compiled) step on the fast path.
        discriminator, adversarial: the discriminator and its update schedule/relabelling.
        replay: the agent replay buffer; :meth:`store` fills it.
        step: sample -> discriminator schedule -> relabel -> SAC update.
        stored_keys: the transition entries :meth:`store` keeps.
        cvae_metrics: the CVAE's reconstruction MSE and KL on the demos after pre-training
            or loading from ``cvae_path`` (empty when restored from a checkpoint, or GAIL).
        actor_average: the moving average of the actor's weights
            (:func:`~torchrl_lapal.trainers.make_actor_average`), updated after every SAC
            update; ``None`` without ``actor_average_decay``.
    """

    algorithm: ImitationAlgorithm
    cvae: ActionCVAE | None
    actor: ProbabilisticActor
    critic: TensorDictModule
    loss: SACLoss
    discriminator: Discriminator
    adversarial: AdversarialRewardUpdater
    sac_step: SACUpdater
    replay: TensorDictReplayBuffer
    step: ImitationStep
    stored_keys: list
    policy_spec: TensorSpec
    cvae_metrics: dict = field(default_factory=dict)
    actor_average: ActorAverage | None = None

    @property
    def eval_actor(self) -> nn.Module:
        """The policy to evaluate and save: the averaged actor if there is one, else :attr:`actor`."""
        return self.actor if self.actor_average is None else self.actor_average.module

    def env_transform(self) -> LatentActionTransform | None:
        """The transform that decodes the policy's latent actions on an env (``None``: GAIL)."""
        return LatentActionTransform(self.cvae) if self.cvae is not None else None

    def wrap_env(self, env: EnvBase) -> EnvBase:
        """``env`` as the policy sees it: behind :meth:`env_transform` for LAPAL."""
        transform = self.env_transform()
        return env if transform is None else TransformedEnv(env, transform)

    def store(self, data: TensorDictBase) -> None:
        """Adds collected transitions to :attr:`replay` (encoded once, task-agnostic LAPAL)."""
        data = data.reshape(-1)
        if self.adversarial.encode is not None:
            data = self.adversarial.encode(data)
        self.replay.extend(data.select(*self.stored_keys))

    def state_dict(self) -> dict:
        """The learning state a checkpoint keeps (networks, optimisers, update counters)."""
        return {
            "sac": self.loss.state_dict(),
            "sac_optimizer": self.sac_step.optimizer.state_dict(),
            "sac_updates": self.sac_step.num_updates,
            "discriminator": self.discriminator.state_dict(),
            "discriminator_updater": self.adversarial.state_dict(),
            **({"cvae": self.cvae.state_dict()} if self.cvae is not None else {}),
            **(
                {"actor_average": self.actor_average.state_dict()}
                if self.actor_average is not None
                else {}
            ),
        }

    def load_state_dict(self, state: dict) -> None:
        """Restores :meth:`state_dict` (the CVAE is restored by :func:`build_imitation`)."""
        self.loss.load_state_dict(state["sac"])
        self.sac_step.load_state_dict(
            {"optimizer": state["sac_optimizer"], "num_updates": state["sac_updates"]}
        )
        self.discriminator.load_state_dict(state["discriminator"])
        self.adversarial.load_state_dict(state["discriminator_updater"])
        if self.actor_average is not None:
            if "actor_average" not in state:
                raise ValueError(
                    "the checkpoint has no averaged actor: it was saved by a run without "
                    "sac.actor_average_decay (actor_average_decay), which a resumed run cannot add"
                )
            self.actor_average.load_state_dict(state["actor_average"])


def _named(value):
    return value.__name__ if isinstance(value, type) else value


def pretrained_cvae_state(path: str | Path, like: ActionCVAE, *, env: str | None = None) -> dict:
    """The ``state_dict`` of the CVAE saved at ``path``, checked against the CVAE ``like``.

    Raises ``ValueError`` naming every difference in dimensions, hidden sizes, activation,
    latent bound or action bounds (a CVAE of another env or ``latent_dim``) and, when
    ``env`` is given and ``<path>.json`` records one, in the env name (HalfCheetah-v5 and
    Walker2d-v5 share every dimension and bound), and ``FileNotFoundError`` when
    ``<path>.pt`` or ``<path>.json`` is missing.

    Examples:
        >>> import tempfile
        >>> from torchrl_lapal.data import save_cvae
        >>> saved = ActionCVAE(3, 2, latent_dim=2, num_cells=(8,))
        >>> with tempfile.TemporaryDirectory() as d:
        ...     _ = save_cvae(saved, d + "/cvae")
        ...     state = pretrained_cvae_state(d + "/cvae", ActionCVAE(3, 2, latent_dim=2, num_cells=(8,)))
        ...     pretrained_cvae_state(d + "/cvae", ActionCVAE(3, 2, latent_dim=4, num_cells=(8,)))  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        ValueError: cvae.path .../cvae does not fit this run: latent_dim 2 (this run: 4)
        >>> with tempfile.TemporaryDirectory() as d:
        ...     _ = save_cvae(saved, d + "/cvae", metadata={"env": "Walker2d-v5"})
        ...     pretrained_cvae_state(d + "/cvae", saved, env="HalfCheetah-v5")  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        ValueError: cvae.path .../cvae does not fit this run: env Walker2d-v5 (this run: HalfCheetah-v5)
    """
    path = Path(path)
    if path.is_dir():
        raise ValueError(
            f"cvae.path {path} is a folder: pass the CVAE's stem, for example {path / 'cvae'}"
        )
    saved, info = load_cvae_with_metadata(path)
    wanted = {
        "observation_dim": like.observation_dim,
        "action_dim": like.action_dim,
        "latent_dim": like.latent_dim,
        "num_cells": like.num_cells,
        "latent_bound": like.latent_bound,
        "activation_class": like.activation_class,
    }
    wrong = [
        f"{k.removesuffix('_class')} {_named(getattr(saved, k))} (this run: {_named(v)})"
        for k, v in wanted.items()
        if getattr(saved, k) != v
    ]
    for name in ("action_loc", "action_scale"):
        ours, theirs = getattr(like, name), getattr(saved, name)
        if ours.shape == theirs.shape and not torch.allclose(ours, theirs.to(ours)):
            wrong.append(f"{name} {theirs.tolist()} (this run: {ours.tolist()})")
    saved_env = info.get("env")
    if env is not None and saved_env is not None and saved_env != env:
        wrong.append(f"env {saved_env} (this run: {env})")
    if wrong:
        raise ValueError(f"cvae.path {path} does not fit this run: " + "; ".join(wrong))
    return saved.state_dict()


def build_imitation(
    algorithm: ImitationAlgorithm,
    demos: TensorDictBase,
    action_spec: TensorSpec,
    *,
    latent_dim: int = 4,
    cvae_iterations: int = 4_000,
    cvae_beta: float = 1e-3,
    cvae_lr: float = 3e-4,
    cvae_observation_noise: float = 0.0,
    cvae_state: dict | None = None,
    cvae_path: str | Path | None = None,
    env_name: str | None = None,
    cvae_cells: Sequence[int] = (256, 256),
    actor_cells: Sequence[int] = (256, 256, 256),
    critic_cells: Sequence[int] = (256, 256),
    discriminator_cells: Sequence[int] = (256, 256),
    sac_loss: str = "fast",
    alpha_init: float = 0.05,
    gamma: float = 0.99,
    tau: float = 0.005,
    lr: float = 3e-4,
    actor_lr: float | None = None,
    decoder_lr: float | None = None,
    encoder_lr: float | None = None,
    consistency_weight: float = 1.0,
    disc_lr: float = 3e-4,
    disc_every_frames: int = 16,
    disc_lr_decay_frames: int | None = None,
    reward_form: str = "log_d",
    gradient_penalty: float = 0.0,
    gradient_penalty_space: str = "input",
    spectral_norm: bool = False,
    env_reward: bool = False,
    batch_size: int = 256,
    buffer_size: int = 1_000_000,
    utd: float = 1.0,
    actor_delay_frames: int = 0,
    latent_prior_weight: float = 0.0,
    expert_bc_weight: float = 0.0,
    actor_average_decay: float = 0.0,
    compile: bool | str = "auto",
    compile_discriminator: bool | str | None = None,
    compile_mode: str | None = None,
    cpp_wrapper: bool | None = None,
    device: str | torch.device = "cpu",
    progress: bool = True,
) -> ImitationRun:
    """Builds a whole GAIL or LAPAL run from expert demonstrations, ready to collect and train.

    In order (which fixes what a seed gives): the CVAE (LAPAL; pre-trained on ``demos``
    for ``cvae_iterations`` steps, or restored from ``cvae_state``), the actor over the
    policy's action space (the latent box for LAPAL), the critic, the SAC loss, the
    discriminator and its updater (expert buffer, reward hand-off, learning-rate groups),
    the SAC updater, the agent replay buffer and the :class:`ImitationStep`.

    Args:
        algorithm: the variant (:func:`get_algorithm`).
        demos: expert ``(observation, action)`` transitions.
        action_spec: the env's action spec (one env's, unbatched or batched).

    Keyword Args:
        sac_loss: ``"fast"`` (:class:`~torchrl_lapal.FastSACLoss`, the current
            discriminator's reward computed inside the (compiled) SAC step) or
            ``"torchrl"`` (TorchRL's ``SACLoss`` on batches relabelled by the
            discriminator's transform; eager).
        env_reward: the oracle diagnostic: SAC on the env's own reward (no discriminator updates).
        actor_lr: the actor's own learning rate (default ``lr``). Needs ``sac_loss="fast"``.
        actor_delay_frames: env frames before the actor and temperature (and the
            task-aware decoder) take their first step (:class:`ImitationStep`); the
            critic and the discriminator learn from the first update. Needs ``sac_loss="fast"``.
        latent_prior_weight: weight of the actor's pull towards the CVAE's prior, scaled
            by the batch's mean :math:`|Q|` (:class:`~torchrl_lapal.FastSACLoss`); 0
            (default) is plain SAC. LAPAL only; needs ``sac_loss="fast"``.
        expert_bc_weight: weight of behaviour cloning on expert batches drawn from the
            discriminator's expert buffer (the expert's latent actions for task-agnostic
            LAPAL, its env actions for GAIL), scaled like ``latent_prior_weight``
            (:class:`~torchrl_lapal.FastSACLoss`); 0 (default): none. Not task-aware; needs
            ``sac_loss="fast"``.
        actor_average_decay: with a value in ``(0, 1)``, an exponential moving average of
            the actor's weights with this decay (:attr:`ImitationRun.actor_average`),
            updated after every SAC update; :attr:`ImitationRun.eval_actor` is then the
            average, while the collector acts with :attr:`ImitationRun.actor`. 0 (default):
            none. For task-aware LAPAL the averaged actor's latents go through the
            current (online) decoder.
        compile: ``"auto"``, ``True`` or ``False`` for the SAC step and the discriminator
            update (the latter runs eagerly with a gradient penalty or spectral norm).
        compile_discriminator: the discriminator update's own setting (default: ``compile``).
        cvae_state: a trained CVAE's ``state_dict`` (of ``cvae_cells``, ``latent_dim``):
            used as is instead of pre-training one (a checkpoint's, on resume).
        cvae_path: a CVAE saved by :func:`~torchrl_lapal.data.save_cvae` (a run's
            ``cvae`` or ``best_cvae``), the run's starting CVAE instead of pre-training
            one when ``cvae_state`` is not given: several runs then share one latent space
            (task-aware LAPAL trains on from it). Its dimensions, hidden sizes, activation
            and action bounds must match ``demos``, ``action_spec``, ``latent_dim`` and
            ``cvae_cells`` (``ValueError`` naming what differs otherwise); ``cvae_metrics``
            then holds its fit on ``demos``. LAPAL only.
        env_name: the run's env, checked against the env ``cvae_path`` records (if any).
        The others are ``examples/lapal_sac.py``'s options (``disc_lr`` is ``discriminator.lr``, ``cvae_iterations`` is ``cvae.iterations``, ``disc_lr_decay_frames`` is ``collector.total_frames`` with ``discriminator.lr_decay=true``, ...).

    Examples:
        >>> from torchrl_lapal.data import collect_demonstrations
        >>> from torchrl_lapal.envs import ArmReachEnv
        >>> env = ArmReachEnv(3, batch_size=[4], seed=0)
        >>> expert = make_expert_policy("ArmReach-3", env, noise_std=0.03)
        >>> demos = collect_demonstrations(env, expert, 4, max_steps=50)
        >>> run = build_imitation(get_algorithm("lapal"), demos, env.action_spec, latent_dim=2,
        ...                       cvae_iterations=10, actor_cells=(16,), critic_cells=(16,),
        ...                       batch_size=32, compile=False, progress=False)
        >>> run.policy_spec.shape, type(run.loss).__name__, run.adversarial.reward_action_key
        (torch.Size([2]), 'FastSACLoss', 'latent_action')
        >>> with torch.no_grad():
        ...     run.store(run.wrap_env(env).rollout(20, run.actor))
        >>> len(run.replay), sorted(run.step(frames=80).keys())[:2]
        (80, ['alpha', 'entropy'])
    """
    if sac_loss not in ("fast", "torchrl"):
        raise ValueError(f"sac_loss must be 'fast' or 'torchrl', got {sac_loss!r}")
    if cvae_path is not None and not algorithm.uses_cvae:
        raise ValueError(f"cvae_path is for LAPAL; {algorithm.label} has no CVAE")
    if latent_prior_weight and not algorithm.uses_cvae:
        raise ValueError(
            f"latent_prior_weight pulls a latent policy towards the CVAE's prior; "
            f"{algorithm.label} has no latent space"
        )
    if expert_bc_weight and env_reward:
        raise ValueError(
            "expert_bc_weight clones the demonstrations; env_reward=True is the oracle "
            "trained on the env's reward alone"
        )
    if expert_bc_weight and algorithm.trains_cvae:
        raise ValueError(
            "expert_bc_weight is for GAIL and task-agnostic LAPAL; task-aware LAPAL's decoder "
            "has its consistency term instead"
        )
    fast_only = dict(
        actor_lr=actor_lr,
        actor_delay_frames=actor_delay_frames,
        latent_prior_weight=latent_prior_weight,
        expert_bc_weight=expert_bc_weight,
    )
    refuse_fast_only(sac_loss, fast_only)
    if algorithm.trains_cvae and sac_loss != "fast":
        raise ValueError("task-aware LAPAL needs sac_loss='fast' (TaskAwareSACLoss)")
    if compile not in (True, False, "auto"):
        raise ValueError(f"compile must be True, False or 'auto', got {compile!r}")
    if not 0.0 <= actor_average_decay < 1.0:
        raise ValueError(f"actor_average_decay must be in [0, 1), got {actor_average_decay!r}")
    obs_dim = demos["observation"].shape[-1]
    action_dim = action_spec.shape[-1]
    spec = action_spec[(0,) * (action_spec.ndim - 1)]  # one env's spec
    cvae, cvae_metrics = None, {}
    policy_spec = spec
    if algorithm.uses_cvae:
        low = spec.space.low.reshape(-1, action_dim)[0]
        high = spec.space.high.reshape(-1, action_dim)[0]
        cvae = ActionCVAE(
            obs_dim,
            action_dim,
            latent_dim=latent_dim,
            num_cells=cvae_cells,
            action_low=low,
            action_high=high,
        ).to(device)
        if cvae_state is not None:
            cvae.load_state_dict(cvae_state)
        elif cvae_path is not None:  # shared: measured on this run's demos, for the log
            cvae.load_state_dict(pretrained_cvae_state(cvae_path, cvae, env=env_name))
            cvae_metrics = cvae_fit(cvae, demos)
        else:
            cvae_metrics = train_cvae(
                cvae,
                demos,
                iterations=cvae_iterations,
                batch_size=batch_size,
                lr=cvae_lr,
                beta=cvae_beta,
                observation_noise=cvae_observation_noise,
                progress=progress,
            )
        cvae.eval().requires_grad_(algorithm.trains_cvae)
        policy_spec = LatentActionTransform(cvae).transform_action_spec(spec.clone())

    actor = make_sac_actor(obs_dim, policy_spec, num_cells=actor_cells).to(device)
    critic_dim = algorithm.critic_action_dim(action_dim, policy_spec.shape[-1])
    critic = make_sac_critic(obs_dim, critic_dim, num_cells=critic_cells).to(device)
    fast = sac_loss == "fast"
    sac_kw = {"num_qvalue_nets": 2, "alpha_init": alpha_init, "action_spec": policy_spec}
    if fast:
        loss: SACLoss = make_sac_loss(
            actor,
            critic,
            cvae=cvae,
            mode=algorithm.mode,
            consistency_weight=consistency_weight,
            latent_prior_weight=latent_prior_weight,
            expert_bc_weight=expert_bc_weight,
            **sac_kw,
        )
    else:
        loss = SACLoss(actor, critic, **sac_kw)
    loss.make_value_estimator(gamma=gamma)
    discriminator = Discriminator(
        obs_dim,
        policy_spec.shape[-1] if cvae is not None else action_dim,
        num_cells=discriminator_cells,
        spectral_norm=spectral_norm,
    ).to(device)
    compile_flag = compile if fast else False
    # The compiled discriminator update covers neither a gradient penalty nor spectral norm:
    # with those, compile=True still compiles the SAC step and runs the discriminator eagerly.
    disc_compile = compile_flag if compile_discriminator is None else compile_discriminator
    if disc_compile is True and (gradient_penalty > 0 or spectral_norm):
        disc_compile = "auto"
    adversarial = make_adversarial_updater(
        discriminator,
        demos,
        cvae=cvae,
        mode=algorithm.mode,
        encoder_lr=encoder_lr,
        consistency_weight=consistency_weight,
        consistency_beta=cvae_beta,
        reward_form=reward_form,
        lr=disc_lr,
        update_every_frames=disc_every_frames,
        batch_size=batch_size,
        gradient_penalty=gradient_penalty,
        gradient_penalty_space=gradient_penalty_space,
        # Called once per SAC update: enough updates per call to keep up at low UTD.
        max_updates_per_call=max(1, math.ceil(1 / (utd * disc_every_frames))),
        lr_decay_frames=disc_lr_decay_frames,
        device=device,
        compile=disc_compile,
        compile_mode=compile_mode,
        cpp_wrapper=cpp_wrapper,
    )
    rates: float | dict[str, float] = lr
    if algorithm.trains_cvae or actor_lr is not None:  # per-group learning rates
        rates = {"actor": lr if actor_lr is None else actor_lr, "critic": lr, "alpha": lr}
        if algorithm.trains_cvae:  # the decoder is a fourth parameter group of the generator step
            rates["decoder"] = lr if decoder_lr is None else decoder_lr
    relabel_inside = fast and not env_reward
    assert adversarial.reward_model is not None  # make_adversarial_updater always sets it
    sac_step = SACUpdater(
        loss,
        lr=rates,
        tau=tau,
        compile=compile_flag,
        compile_mode=compile_mode,
        cpp_wrapper=cpp_wrapper,
        reward_fn=adversarial.reward_model.reward if relabel_inside else None,
        reward_keys=("observation", adversarial.reward_action_key),
    )
    replay = TensorDictReplayBuffer(
        storage=LazyTensorStorage(buffer_size, device=device), batch_size=batch_size
    )
    # Only what the updates read is stored (a shorter gather per sample).
    stored_keys: list = list(TRANSITION_KEYS)
    if cvae is not None:
        stored_keys.append(("next", "env_action"))
    if adversarial.encode is not None:
        stored_keys.append("latent_action")
    actor_average = make_actor_average(actor, actor_average_decay) if actor_average_decay else None
    step = ImitationStep(
        sac_step,
        UniformStorageSampler(replay, batch_size).sample if fast else replay.sample,
        None if env_reward else adversarial,
        # Task-aware: expert pairs for the decoder's consistency term; with behaviour
        # cloning: the expert buffer's pairs (latent actions for task-agnostic LAPAL).
        expert_sample=adversarial.expert_buffer.sample
        if (algorithm.trains_cvae and consistency_weight > 0) or expert_bc_weight > 0
        else None,
        actor_delay_frames=actor_delay_frames,
        post_optim=[partial(actor_average.update_parameters, actor)]
        if actor_average is not None
        else (),
    )
    return ImitationRun(
        algorithm,
        cvae,
        actor,
        critic,
        loss,
        discriminator,
        adversarial,
        sac_step,
        replay,
        step,
        stored_keys,
        policy_spec,
        cvae_metrics,
        actor_average,
    )
