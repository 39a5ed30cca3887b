"""Assembling an imitation run: the expert, the generator's SAC loss and the discriminator side."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from tensordict.utils import NestedKey
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import Compose, EnvBase
from torchrl.envs.transforms import Transform

from torchrl_lapal.data.policies import load_policy
from torchrl_lapal.envs.arm_reach import ArmReachEnv, ArmReachExpert
from torchrl_lapal.envs.factory import is_arm_reach
from torchrl_lapal.envs.transforms import DiscriminatorReward, LatentActionTransform
from torchrl_lapal.modules.cvae import ActionCVAE
from torchrl_lapal.modules.discriminator import Discriminator
from torchrl_lapal.objectives.discriminator import DiscriminatorLoss
from torchrl_lapal.objectives.sac import FastSACLoss
from torchrl_lapal.objectives.task_aware import TaskAwareSACLoss
from torchrl_lapal.trainers.adversarial import AdversarialRewardUpdater

__all__ = [
    "LAPAL_MODES",
    "check_mode",
    "make_adversarial_updater",
    "make_expert_policy",
    "make_sac_loss",
]


def make_expert_policy(
    env_name: str, base_env: EnvBase, expert_path: str | None = None, *, noise_std: float = 0.0
) -> TensorDictModule:
    """The expert: analytic IK for ``ArmReach`` (task-space noise ``noise_std``), else a policy file."""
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
            f"env {env_name!r} has no built-in expert: pass expert_path=<file saved by save_policy>"
        )
    return load_policy(expert_path)


#: The two LAPAL modes: frozen CVAE, or encoder and decoder trained inside the game.
LAPAL_MODES = ("task_agnostic", "task_aware")


def check_mode(mode: str) -> str:
    """Returns ``mode`` if it is one of :data:`LAPAL_MODES`, else raises ``ValueError``."""
    if mode not in LAPAL_MODES:
        raise ValueError(f"mode must be one of {LAPAL_MODES}, got {mode!r}")
    return mode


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
    max_updates_per_call: int = 1,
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

    For fast loops the returned updater also carries ``reward_model`` (the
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
        compile=compile,
        compile_mode=compile_mode,
        cpp_wrapper=cpp_wrapper,
    )
    updater.reward_model = reward_model
    updater.reward_action_key = reward_action_key
    updater.encode = encode
    return updater
