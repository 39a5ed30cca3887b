"""Training pieces: SAC step, discriminator schedule, run assembly, CVAE pre-training, evaluation, transfer."""

from torchrl_lapal.trainers.adversarial import (
    AdversarialRewardUpdater,
    DiscriminatorHook,
    ImitationStep,
)
from torchrl_lapal.trainers.averaging import ActorAverage, make_actor_average
from torchrl_lapal.trainers.builder import (
    GAIL,
    LAPAL_MODES,
    ImitationAlgorithm,
    ImitationRun,
    TaskAgnosticLAPAL,
    TaskAwareLAPAL,
    build_imitation,
    check_mode,
    check_policy_env,
    get_algorithm,
    make_adversarial_updater,
    make_expert_policy,
    make_sac_loss,
    pretrained_cvae_state,
)
from torchrl_lapal.trainers.cvae import cvae_fit, train_cvae
from torchrl_lapal.trainers.evaluation import (
    EpisodeStats,
    EvalCurve,
    evaluate_episodes,
    evaluate_policy,
    random_policy,
)
from torchrl_lapal.trainers.loggers import ScalarMeans, make_logger
from torchrl_lapal.trainers.loop import OffPolicyLoop, collector_from_config, make_collector
from torchrl_lapal.trainers.sac import SACUpdater
from torchrl_lapal.trainers.transfer import (
    TRANSFER_ROWS,
    TransferResult,
    train_behaviour_cloning,
    transfer_latent_policy,
)

__all__ = [
    "GAIL",
    "LAPAL_MODES",
    "TRANSFER_ROWS",
    "ActorAverage",
    "AdversarialRewardUpdater",
    "DiscriminatorHook",
    "EpisodeStats",
    "EvalCurve",
    "ImitationAlgorithm",
    "ImitationRun",
    "ImitationStep",
    "OffPolicyLoop",
    "SACUpdater",
    "ScalarMeans",
    "TaskAgnosticLAPAL",
    "TaskAwareLAPAL",
    "TransferResult",
    "build_imitation",
    "check_mode",
    "check_policy_env",
    "collector_from_config",
    "cvae_fit",
    "evaluate_episodes",
    "evaluate_policy",
    "get_algorithm",
    "make_actor_average",
    "make_adversarial_updater",
    "make_collector",
    "make_expert_policy",
    "make_logger",
    "make_sac_loss",
    "pretrained_cvae_state",
    "random_policy",
    "train_behaviour_cloning",
    "train_cvae",
    "transfer_latent_policy",
]
