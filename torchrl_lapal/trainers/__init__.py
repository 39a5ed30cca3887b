"""Training pieces: the discriminator schedule/relabelling hook and pipeline helpers."""

from torchrl_lapal.trainers.adversarial import (
    AdversarialRewardUpdater,
    DiscriminatorHook,
    ImitationStep,
)
from torchrl_lapal.trainers.evaluation import (
    EpisodeStats,
    EvalCurve,
    evaluate_episodes,
    evaluate_policy,
    random_policy,
)
from torchrl_lapal.trainers.pipeline import (
    LAPAL_MODES,
    check_mode,
    env_folder_name,
    is_arm_reach,
    load_checkpoint,
    make_adversarial_updater,
    make_base_env,
    make_expert_policy,
    make_logger,
    make_sac_loss,
    make_success_fn,
    save_checkpoint,
    train_cvae,
)
from torchrl_lapal.trainers.replay_io import (
    load_replay_buffer,
    restore_replay,
    save_replay_buffer,
)
from torchrl_lapal.trainers.sac import SACUpdater
from torchrl_lapal.trainers.transfer import (
    TRANSFER_ROWS,
    TransferResult,
    train_behaviour_cloning,
    transfer_latent_policy,
)

__all__ = [
    "LAPAL_MODES",
    "TRANSFER_ROWS",
    "AdversarialRewardUpdater",
    "DiscriminatorHook",
    "EpisodeStats",
    "EvalCurve",
    "ImitationStep",
    "SACUpdater",
    "TransferResult",
    "check_mode",
    "env_folder_name",
    "evaluate_episodes",
    "evaluate_policy",
    "is_arm_reach",
    "load_checkpoint",
    "load_replay_buffer",
    "make_adversarial_updater",
    "make_base_env",
    "make_expert_policy",
    "make_logger",
    "make_sac_loss",
    "make_success_fn",
    "random_policy",
    "restore_replay",
    "save_checkpoint",
    "save_replay_buffer",
    "train_behaviour_cloning",
    "train_cvae",
    "transfer_latent_policy",
]
