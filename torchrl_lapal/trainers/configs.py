"""Typed, grouped configurations of the example scripts, for Hydra.

Each script of ``examples/`` has one top-level dataclass here (:class:`LapalSACConfig`,
:class:`ExpertConfig`, :class:`DemosScriptConfig`, :class:`TransferConfig`) made of
groups (``env``, ``collector``, ``cvae``, ``discriminator``, ``sac``, ``eval``,
``compute``, ``logger``, ``run``), the way TorchRL's own
``torchrl.trainers.algorithms.configs`` are dataclasses. Every field carries a one-line
help text that ``--help`` prints, and ``__post_init__`` refuses values that cannot work
(negative learning rates, zero batch sizes, unknown choices) with a message naming the
option, before anything is built.

The YAML files in ``examples/configs/`` hold the same values and the ``env`` presets;
:func:`register_configs` puts the dataclass into Hydra's ``ConfigStore`` as the schema
the YAML is checked against (unknown keys and wrong types are Hydra errors).
The dataclasses work without Hydra: ``main(LapalSACConfig(seed=1))`` runs a script's
job from Python.

Examples:
    >>> cfg = LapalSACConfig(seed=3)
    >>> cfg.collector.total_frames, cfg.cvae.latent_dim
    (30000, 4)
    >>> SACConfig(lr=-1.0)
    Traceback (most recent call last):
    ...
    ValueError: sac.lr must be > 0, got -1.0
"""

from __future__ import annotations

import dataclasses
import json
import typing
from collections.abc import Collection
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = [
    "FAST_SAC_ONLY",
    "FLAT_NAMES",
    "HOW_IT_COMPUTES",
    "CVAEConfig",
    "CollectorConfig",
    "ComputeConfig",
    "DemosConfig",
    "DemosScriptConfig",
    "DiscriminatorConfig",
    "EnvConfig",
    "EvalConfig",
    "ExpertCollectorConfig",
    "ExpertConfig",
    "ExpertEvalConfig",
    "ExpertRunConfig",
    "ExpertSACConfig",
    "LapalSACConfig",
    "LoggerConfig",
    "RunConfig",
    "SACConfig",
    "TaskAwareConfig",
    "TransferCVAEConfig",
    "TransferConfig",
    "config_help",
    "flat_config",
    "grouped_config",
    "hydra_main",
    "register_configs",
    "resume_config",
    "resumed_config",
    "save_run_config",
    "to_dict",
]


#: The SAC options that only ``FastSACLoss`` (``sac.loss=fast``) implements: their value
#: when unused and the reason torchrl's ``SACLoss`` cannot take them. :func:`refuse_fast_only`
#: checks them for the config and for :func:`~torchrl_lapal.build_imitation` alike.
FAST_SAC_ONLY: dict[str, tuple[Any, str]] = {
    "actor_lr": (None, "per-group learning rates"),
    "actor_delay_frames": (0, "per-group learning rates"),
    "latent_prior_weight": (0.0, "FastSACLoss"),
    "expert_bc_weight": (0.0, "FastSACLoss"),
}


def refuse_fast_only(
    loss: str, values: dict[str, Any], prefix: str = "", needs: str = "sac_loss='fast'"
) -> None:
    """Raises ``ValueError`` for a :data:`FAST_SAC_ONLY` option set (other than its unused
    value) while ``loss`` is not ``"fast"``. ``values`` holds every one of them
    (``KeyError`` otherwise); ``prefix`` and ``needs`` spell the names in the message."""
    if loss == "fast":
        return
    for name, (unused, why) in FAST_SAC_ONLY.items():
        if values[name] != unused:
            raise ValueError(f"{prefix}{name} needs {needs} ({why})")


def option(default: Any, help: str) -> Any:
    """A dataclass field with a default (lists and dicts copied per instance) and its help."""
    if isinstance(default, list | dict):
        return field(default_factory=lambda: type(default)(default), metadata={"help": help})
    return field(default=default, metadata={"help": help})


def group(cls: type, help: str) -> Any:
    """A nested group field (a dataclass of its own) with its help."""
    return field(default_factory=cls, metadata={"help": help})


class _Checks:
    """``__post_init__`` helpers: each raises ``ValueError`` naming ``<group>.<key>``."""

    _group = ""

    def _name(self, key: str) -> str:
        return f"{self._group}.{key}" if self._group else key

    def positive(self, *keys: str, allow_none: bool = False) -> None:
        for key in keys:
            value = getattr(self, key)
            if value is None and allow_none:
                continue
            if value is None or not value > 0:
                raise ValueError(f"{self._name(key)} must be > 0, got {value!r}")

    def non_negative(self, *keys: str) -> None:
        for key in keys:
            value = getattr(self, key)
            if not value >= 0:
                raise ValueError(f"{self._name(key)} must be >= 0, got {value!r}")

    def choice(self, key: str, choices: tuple[str, ...]) -> None:
        value = getattr(self, key)
        if value not in choices:
            raise ValueError(f"{self._name(key)} must be one of {choices}, got {value!r}")

    def sizes(self, key: str) -> None:
        value = list(getattr(self, key))
        if not value or any(int(c) < 1 for c in value):
            raise ValueError(
                f"{self._name(key)} must be a non-empty list of sizes >= 1, got {value}"
            )

    def fraction(self, key: str) -> None:
        value = getattr(self, key)
        if value is not None and not 0.0 <= value <= 1.0:
            raise ValueError(f"{self._name(key)} must be in [0, 1], got {value!r}")


# ---- groups shared by the scripts ----------------------------------------------------------


@dataclass
class EnvConfig(_Checks):
    """The environment: a preset of ``examples/configs/env/`` fills it (``env=<preset>``)."""

    _group = "env"
    name: str = option(
        "ArmReach", "ArmReach, ArmReach-<N>, a Door-<arm>-v0 id or a gymnasium id (HalfCheetah-v5)"
    )
    num_joints: int = option(10, "ArmReach joints when name=ArmReach")
    kwargs: dict[str, Any] = option(
        {}, "extra env constructor arguments (+env.kwargs.<key>=value adds one)"
    )
    expert_path: str | None = option(
        None, "expert policy (save_policy files, or a folder holding one) for non-ArmReach envs"
    )
    max_episode_steps: int = option(1000, "episode cap of demos and evaluation")

    def __post_init__(self) -> None:
        if not self.name:
            raise ValueError("env.name must be set (e.g. env=HalfCheetah-v5 or env.name=Hopper-v5)")
        self.positive("num_joints", "max_episode_steps")
        if self.name.startswith("ArmReach") and self.expert_path:
            raise ValueError(
                f"env.expert_path={self.expert_path!r} is not used on {self.name}: its expert "
                "is the built-in inverse-kinematics one; leave env.expert_path unset"
            )


@dataclass
class ComputeConfig(_Checks):
    """Where and how the networks compute."""

    _group = "compute"
    compile: str = option(
        "auto",
        "compile the SAC step (and discriminator update): auto (fall back to eager), true, false",
    )
    compile_mode: str | None = option(
        None, "torch.compile mode, e.g. reduce-overhead (CUDA graphs on a GPU)"
    )
    threads: int = option(2, "torch CPU threads")
    matmul_precision: str = option(
        "ieee",
        "float32 matmul precision: ieee (full float32), bf16 (CPU oneDNN bf16 products with "
        "float32 accumulation, AVX512-BF16/AMX CPUs) or tf32 (CUDA)",
    )

    def __post_init__(self) -> None:
        self.compile = str(self.compile).lower()
        self.choice("compile", ("auto", "true", "false"))
        self.positive("threads")
        self.choice("matmul_precision", ("ieee", "bf16", "tf32"))

    @property
    def compile_flag(self) -> bool | str:
        """``compile`` as the builders take it: ``"auto"``, ``True`` or ``False``."""
        flags: dict[str, bool | str] = {"auto": "auto", "true": True, "false": False}
        return flags[self.compile]


# ---- examples/lapal_sac.py ---------------------------------------------------------------


@dataclass
class DemosConfig(_Checks):
    _group = "demos"
    num: int = option(64, "expert episodes")
    path: str | None = option(
        None,
        "demonstrations folder, loaded if it exists, else written (default <run>/demos); "
        "minari:<dataset id> reads a local Minari dataset",
    )
    noise: float = option(
        0.03, "ArmReach demonstrator's task-space noise (fraction of reach per step)"
    )

    def __post_init__(self) -> None:
        self.positive("num")
        self.non_negative("noise")


@dataclass
class CollectorConfig(_Checks):
    _group = "collector"
    total_frames: int = option(30_000, "env frames of adversarial training")
    num_envs: int = option(8, "envs stepped together by the collector")
    frames_per_batch: int = option(64, "frames per collector batch")
    init_random_frames: int = option(
        2_000, "uniform random (latent) actions before the policy acts"
    )
    max_wall_s: float | None = option(
        None, "stop (evaluate, checkpoint, summarise) once the run has taken this many seconds"
    )
    backend: str = option(
        "local", "where envs step: local (this process) or ray (TorchRL's RayCollector workers)"
    )
    ray_workers: int = option(2, "ray: remote collectors, each stepping num_envs envs")
    ray_address: str | None = option(
        None,
        "ray: an existing cluster (auto, <head>:6379, ray://<head>:10001); "
        "none: a local Ray runtime on loopback",
    )
    ray_worker_cpus: float = option(1.0, "ray: CPUs each worker reserves")
    ray_worker_memory_gb: float = option(1.0, "ray: memory each worker reserves (GiB)")
    ray_object_store_gb: float = option(0.25, "ray: object store of a local runtime (GiB)")
    ray_decoder_sync_every: int = option(
        10, "ray, task-aware LAPAL: learner batches between pushes of the decoder to the workers"
    )

    def __post_init__(self) -> None:
        self.positive("total_frames", "num_envs", "frames_per_batch")
        self.non_negative("init_random_frames")
        self.positive("max_wall_s", allow_none=True)
        self.choice("backend", ("local", "ray"))
        self.positive(
            "ray_workers",
            "ray_worker_cpus",
            "ray_worker_memory_gb",
            "ray_object_store_gb",
            "ray_decoder_sync_every",
        )

    def ray_options(self):
        """The ``ray_*`` options as :class:`~torchrl_lapal.trainers.distributed.RayOptions`."""
        from torchrl_lapal.trainers.distributed import RayOptions

        return RayOptions(
            workers=self.ray_workers,
            address=self.ray_address,
            worker_cpus=self.ray_worker_cpus,
            worker_memory_gb=self.ray_worker_memory_gb,
            object_store_gb=self.ray_object_store_gb,
            decoder_sync_every=self.ray_decoder_sync_every,
        )


@dataclass
class CVAEConfig(_Checks):
    _group = "cvae"
    latent_dim: int = option(4, "latent action dimension (paper: 4)")
    iterations: int = option(4_000, "CVAE pre-training steps (authors: 100k on MuJoCo)")
    beta: float = option(1e-3, "KL weight of the CVAE")
    lr: float = option(3e-4, "CVAE learning rate")
    observation_noise: float = option(
        0.0,
        "Gaussian noise added to the states of each CVAE training batch, in standard "
        "deviations of each observation dimension (0: none)",
    )
    path: str | None = option(
        None,
        "a trained CVAE (<run>/cvae or <run>/best_cvae: the stem of its .pt/.json pair) used "
        "as is instead of pre-training one; its dimensions must match the env and latent_dim",
    )

    def __post_init__(self) -> None:
        self.positive("latent_dim", "iterations", "lr")
        self.non_negative("beta", "observation_noise")


@dataclass
class DiscriminatorConfig(_Checks):
    _group = "discriminator"
    lr: float = option(3e-4, "discriminator learning rate (paper: 3e-5 over 6M frames)")
    every_frames: int = option(16, "env frames per discriminator update (paper: 256)")
    lr_decay: bool = option(
        False, "decay the learning rate linearly to 0 at collector.total_frames (paper: constant)"
    )
    reward_form: str = option(
        "log_d", "log_d (log D, authors' configs), gail (-log(1-D)) or airl (logit)"
    )
    gradient_penalty: float = option(0.0, "gradient-penalty weight")
    gradient_penalty_space: str = option(
        "input",
        "where the penalty interpolates: input (the discriminator's inputs, latents held "
        "fixed) or env_action (env pairs, through the encoder; needs mode=task_aware)",
    )
    spectral_norm: bool = option(False, "spectral norm on the discriminator's layers")

    def __post_init__(self) -> None:
        self.positive("lr", "every_frames")
        self.choice("reward_form", ("log_d", "gail", "airl"))
        self.non_negative("gradient_penalty")
        self.choice("gradient_penalty_space", ("input", "env_action"))


@dataclass
class SACConfig(_Checks):
    _group = "sac"
    loss: str = option(
        "fast", "fast (FastSACLoss, batched critics) or torchrl (torchrl.objectives.SACLoss)"
    )
    lr: float = option(3e-4, "actor, critic and alpha learning rate")
    actor_lr: float | None = option(
        None, "the actor's own learning rate (default sac.lr); needs sac.loss=fast"
    )
    alpha_init: float = option(0.05, "initial entropy coefficient (tuned automatically after)")
    gamma: float = option(0.99, "discount")
    tau: float = option(0.005, "target network soft-update rate")
    actor_cells: list[int] = option([256, 256, 256], "actor hidden sizes (paper)")
    critic_cells: list[int] = option([256, 256], "critic hidden sizes (paper)")
    batch_size: int = option(256, "SAC and discriminator batch size")
    buffer_size: int = option(1_000_000, "agent replay buffer capacity")
    utd: float = option(1.0, "SAC updates per env frame")
    actor_delay_frames: int = option(
        0,
        "env frames before the actor and temperature (and the task-aware decoder) take their "
        "first step; the critic and the discriminator learn from the first update; needs "
        "sac.loss=fast",
    )
    latent_prior_weight: float = option(
        0.0,
        "LAPAL: weight of the actor's pull towards the CVAE's prior N(0, I), scaled by the "
        "batch's mean |Q| (0: plain SAC); needs sac.loss=fast",
    )
    expert_bc_weight: float = option(
        0.0,
        "weight of behaviour cloning of the expert's actions (LAPAL: its latent actions) "
        "on expert states, scaled by the batch's mean |Q| (0: none); GAIL or task-agnostic "
        "LAPAL, needs sac.loss=fast",
    )
    actor_average_decay: float = option(
        0.0,
        "decay of an exponential moving average of the actor's weights, updated after every "
        "SAC update (e.g. 0.999): evaluated into eval.csv and saved as policy.* and "
        "best_policy.*; the online actor collects, is evaluated too (eval_online.csv, twice "
        "the evaluation time) and saved as online_policy.*; 0: none",
    )
    env_reward: bool = option(
        False, "oracle diagnostic: train SAC on the env's reward, no discriminator"
    )

    def __post_init__(self) -> None:
        self.choice("loss", ("fast", "torchrl"))
        self.positive("lr", "alpha_init", "tau", "batch_size", "buffer_size", "utd")
        self.positive("actor_lr", allow_none=True)
        self.non_negative("actor_delay_frames", "latent_prior_weight", "expert_bc_weight")
        values = {name: getattr(self, name) for name in FAST_SAC_ONLY}
        refuse_fast_only(self.loss, values, prefix="sac.", needs="sac.loss=fast")
        self.fraction("gamma")
        if not 0.0 <= self.actor_average_decay < 1.0:
            raise ValueError(
                f"sac.actor_average_decay must be in [0, 1), got {self.actor_average_decay!r}"
            )
        self.sizes("actor_cells")
        self.sizes("critic_cells")


@dataclass
class TaskAwareConfig(_Checks):
    _group = "task_aware"
    consistency_weight: float = option(
        1.0, "weight of the encoder/decoder expert-reconstruction terms (0: none)"
    )
    encoder_lr: float | None = option(None, "encoder learning rate (default discriminator.lr)")
    decoder_lr: float | None = option(None, "decoder learning rate (default sac.lr)")

    def __post_init__(self) -> None:
        self.non_negative("consistency_weight")
        self.positive("encoder_lr", "decoder_lr", allow_none=True)


@dataclass
class EvalConfig(_Checks):
    _group = "eval"
    every_frames: int = option(5_000, "env frames between evaluations")
    episodes: int = option(32, "deterministic episodes per evaluation")
    same_episodes: bool = option(
        True,
        "replay the same episodes (starts, goals) at every evaluation: the eval env is "
        "re-seeded before each, so a curve's changes are the policy's, not the draw's",
    )

    def __post_init__(self) -> None:
        self.positive("every_frames", "episodes")


@dataclass
class LoggerConfig(_Checks):
    _group = "logger"
    backend: str = option("csv", "csv, wandb or none")
    wandb_mode: str = option("offline", "offline or online (logger.backend=wandb)")
    every_frames: int | None = option(
        None,
        "env frames between logs of the training scalars (sac/*, discriminator/*), each the "
        "mean over the updates since the last; null: the last update's at each evaluation",
    )

    def __post_init__(self) -> None:
        self.choice("backend", ("csv", "wandb", "none"))
        self.choice("wandb_mode", ("offline", "online"))
        self.positive("every_frames", allow_none=True)


@dataclass
class RunConfig(_Checks):
    _group = "run"
    dir: str = option("runs", "parent folder of run folders")
    name: str | None = option(None, "run folder name (default <env>__<algo>__<seed>__<time>)")
    resume: bool = option(
        False, "continue <run.dir>/<run.name> from its checkpoint.pt, with its saved options"
    )
    overwrite: bool = option(False, "delete an existing run of the same name and start over")
    save_replay: bool = option(
        True, "write the replay buffer (<run>/replay) with each checkpoint, restored on resume"
    )
    progress: bool = option(True, "progress bars")

    def __post_init__(self) -> None:
        if self.resume and not self.name:
            raise ValueError("run.resume=true needs run.name=<the run folder to continue>")


@dataclass
class LapalSACConfig(_Checks):
    """``examples/lapal_sac.py``: LAPAL (or GAIL) with SAC, end to end."""

    algo: str = option("lapal", "lapal (latent actions, see mode) or gail (no latent space)")
    mode: str = option(
        "task_agnostic",
        "LAPAL mode: task_agnostic (frozen CVAE) or task_aware (encoder trained with the "
        "discriminator, decoder with the policy, critic on env actions)",
    )
    seed: int = option(0, "seed of torch, envs and demos")
    device: str = option("cpu", "torch device of networks, replay storage and sampling (cpu, cuda)")
    env: EnvConfig = group(EnvConfig, "the environment (env=<preset>)")
    demos: DemosConfig = group(DemosConfig, "expert demonstrations")
    collector: CollectorConfig = group(CollectorConfig, "env frames and their collection")
    cvae: CVAEConfig = group(CVAEConfig, "the latent action space (LAPAL)")
    discriminator: DiscriminatorConfig = group(DiscriminatorConfig, "the discriminator and reward")
    sac: SACConfig = group(SACConfig, "SAC")
    task_aware: TaskAwareConfig = group(TaskAwareConfig, "task-aware LAPAL (mode=task_aware)")
    eval: EvalConfig = group(EvalConfig, "deterministic evaluations")
    compute: ComputeConfig = group(ComputeConfig, "compilation, threads, precision")
    logger: LoggerConfig = group(LoggerConfig, "metrics logging")
    run: RunConfig = group(RunConfig, "the run folder, checkpoints and resume")

    def __post_init__(self) -> None:
        self.choice("algo", ("lapal", "gail"))
        self.choice("mode", ("task_agnostic", "task_aware"))
        if self.algo == "lapal" and self.mode == "task_aware" and self.sac.loss != "fast":
            raise ValueError("mode=task_aware needs sac.loss=fast (TaskAwareSACLoss)")
        if self.algo == "gail" and self.cvae.path:
            raise ValueError(f"cvae.path={self.cvae.path!r} is for algo=lapal; GAIL has no CVAE")
        if self.algo == "gail" and self.sac.latent_prior_weight:
            raise ValueError(
                "sac.latent_prior_weight is for algo=lapal (a latent policy); GAIL has no CVAE prior"
            )
        if self.sac.expert_bc_weight and self.algo == "lapal" and self.mode == "task_aware":
            raise ValueError(
                "sac.expert_bc_weight is for algo=gail or mode=task_agnostic (task-aware LAPAL's "
                "decoder has its consistency term instead)"
            )
        if self.sac.expert_bc_weight and self.sac.env_reward:
            raise ValueError(
                "sac.expert_bc_weight clones the demonstrations; sac.env_reward=true is the "
                "oracle trained on the env's reward alone"
            )
        disc = self.discriminator
        if disc.gradient_penalty_space == "env_action" and not disc.gradient_penalty:
            raise ValueError(
                "discriminator.gradient_penalty_space=env_action needs "
                "discriminator.gradient_penalty > 0"
            )
        if self.discriminator.gradient_penalty_space == "env_action" and not (
            self.algo == "lapal" and self.mode == "task_aware"
        ):
            raise ValueError(
                "discriminator.gradient_penalty_space=env_action penalises through the trained "
                "encoder: it needs algo=lapal mode=task_aware (elsewhere use input)"
            )
        check_ray_device(self.collector, self.device)


#: Options of how a run computes, not of what it learns: a resumed run may change them
#: (each script's ``RESUME_SAFE`` includes them).
HOW_IT_COMPUTES = (
    "collector.backend",
    "collector.ray_workers",
    "collector.ray_address",
    "collector.ray_worker_cpus",
    "collector.ray_worker_memory_gb",
    "collector.ray_object_store_gb",
    "collector.ray_decoder_sync_every",
    "compute.compile",
    "compute.compile_mode",
    "compute.threads",
    "compute.matmul_precision",
)


def check_ray_device(collector: CollectorConfig, device: str) -> None:
    """Ray workers receive the policy pickled: its weights must be on the CPU."""
    if collector.backend == "ray" and device != "cpu":
        raise ValueError(
            f"collector.backend=ray needs device=cpu (got {device!r}): the remote collectors "
            "receive the learner's policy, and a CUDA policy does not unpickle on CPU workers"
        )


# ---- examples/train_expert.py ------------------------------------------------------------


@dataclass
class ExpertCollectorConfig(CollectorConfig):
    total_frames: int = option(3_000_000, "env frames at most")
    num_envs: int = option(1, "envs stepped together")
    frames_per_batch: int = option(1000, "frames per collector batch")
    init_random_frames: int = option(10_000, "uniform random actions before the policy acts")


@dataclass
class ExpertSACConfig(_Checks):
    _group = "sac"
    lr: float = option(3e-4, "actor, critic and alpha learning rate")
    alpha_init: float = option(1.0, "initial entropy coefficient (tuned automatically)")
    gamma: float = option(0.99, "discount")
    tau: float = option(0.005, "target soft-update rate")
    cells: list[int] = option([256, 256], "actor and critic hidden sizes")
    batch_size: int = option(256, "SAC batch size")
    buffer_size: int = option(1_000_000, "replay capacity")
    utd: float = option(1.0, "SAC updates per env frame")
    loss_function: str = option(
        "l2", "critic loss: l2 (SB3/CleanRL's squared TD error) or smooth_l1 (TorchRL's default)"
    )

    def __post_init__(self) -> None:
        self.positive("lr", "alpha_init", "tau", "batch_size", "buffer_size", "utd")
        self.fraction("gamma")
        self.sizes("cells")
        self.choice("loss_function", ("l2", "smooth_l1"))


@dataclass
class ExpertEvalConfig(_Checks):
    _group = "eval"
    every_frames: int = option(20_000, "env frames between evaluations")
    episodes: int = option(5, "deterministic episodes per evaluation")
    final_episodes: int = option(16, "deterministic episodes of the final evaluation")
    target_return: float | None = option(
        None,
        "stop early once an evaluation's mean return reaches this, confirmed over "
        "final_episodes episodes",
    )
    target_success: float | None = option(
        None,
        "with a success test (Door): stop early once an evaluation's success rate reaches "
        "this (and target_return, if set), confirmed over final_episodes episodes",
    )

    def __post_init__(self) -> None:
        self.positive("every_frames", "episodes", "final_episodes")
        self.fraction("target_success")


@dataclass
class ExpertRunConfig(_Checks):
    _group = "run"
    out_dir: str | None = option(None, "output folder (default experts/<env folder>)")
    resume: bool = option(False, "continue out_dir from its checkpoint.pt, with its saved options")
    overwrite: bool = option(False, "delete an existing run in out_dir and start over")
    save_replay: bool = option(
        True, "write the replay buffer (<out_dir>/replay) with each checkpoint, for an exact resume"
    )
    progress: bool = option(True, "progress bar")


@dataclass
class ExpertConfig(_Checks):
    """``examples/train_expert.py``: a SAC expert on an env's true reward."""

    seed: int = option(0, "seed of torch and the envs")
    device: str = option("cpu", "torch device of networks, replay storage and sampling")
    env: EnvConfig = group(EnvConfig, "the environment (env=<preset>)")
    collector: ExpertCollectorConfig = group(ExpertCollectorConfig, "env frames")
    sac: ExpertSACConfig = group(ExpertSACConfig, "SAC")
    eval: ExpertEvalConfig = group(ExpertEvalConfig, "evaluations and early stopping")
    compute: ComputeConfig = group(ComputeConfig, "compilation, threads, precision")
    run: ExpertRunConfig = group(ExpertRunConfig, "the output folder and resume")

    def __post_init__(self) -> None:
        check_ray_device(self.collector, self.device)


# ---- examples/make_demos.py --------------------------------------------------------------


@dataclass
class DemosScriptConfig(_Checks):
    """``examples/make_demos.py``: expert demonstrations written to a folder."""

    num: int = option(64, "deterministic expert episodes")
    seed: int = option(0, "seed of the envs' initial states")
    num_envs: int = option(8, "envs stepped together")
    out_dir: str | None = option(None, "output folder (default demos/<env folder>)")
    threads: int = option(2, "torch CPU threads")
    env: EnvConfig = group(
        EnvConfig, "the environment (env=<preset>); env.expert_path is the expert"
    )

    def __post_init__(self) -> None:
        self.positive("num", "num_envs", "threads")


# ---- examples/transfer.py ----------------------------------------------------------------


@dataclass
class TransferCVAEConfig(_Checks):
    _group = "cvae"
    iterations: int | None = option(None, "target CVAE training steps (default: the source's)")
    beta: float | None = option(None, "target CVAE KL weight (default: the source CVAE's)")
    lr: float = option(3e-4, "target CVAE and behaviour-cloning learning rate")
    batch_size: int = option(256, "target CVAE and behaviour-cloning batch size")

    def __post_init__(self) -> None:
        self.positive("iterations", allow_none=True)
        self.positive("lr", "batch_size")


@dataclass
class TransferConfig(_Checks):
    """``examples/transfer.py``: a latent policy behind a new robot's decoder."""

    source_run: str = option("", "finished examples/lapal_sac.py run folder (policy.*, cvae.*)")
    source_policy: str = option(
        "final",
        "final: the run's last policy (policy.*, cvae.*); best: its best-evaluated one "
        "(best_policy.*, best_cvae.*), chosen with the source env's own reward; online: the "
        "online actor of a run with sac.actor_average_decay (online_policy.*, online_cvae.*)",
    )
    demos_path: str | None = option(
        None, "target demonstrations folder, loaded if it exists, else written"
    )
    num_demos: int = option(64, "target demonstration episodes (paper: 64)")
    target_init: str = option(
        "scratch",
        "scratch: train the target CVAE from a fresh start (paper, Section 4.4); source: "
        "fine-tune a copy of the source CVAE on the target demos",
    )
    episodes: int = option(16, "deterministic evaluation episodes per row (paper: 16)")
    seed: int = option(0, "seed of the trainings, the target env and the demos")
    threads: int = option(2, "torch CPU threads")
    out_dir: str | None = option(None, "output folder (default <source_run>/transfer/<target>)")
    render: bool = option(False, "robosuite: also write frames.png and episodes.gif")
    progress: bool = option(True, "progress bars")
    env: EnvConfig = group(
        EnvConfig, "the TARGET robot's env (env=<preset>); env.expert_path is its expert"
    )
    cvae: TransferCVAEConfig = group(TransferCVAEConfig, "the target robot's CVAE")

    def __post_init__(self) -> None:
        if not self.source_run:
            raise ValueError("source_run=<a finished examples/lapal_sac.py run folder> is required")
        self.positive("num_demos", "episodes", "threads")
        self.choice("source_policy", ("final", "best", "online"))
        self.choice("target_init", ("scratch", "source"))


# ---- Hydra glue --------------------------------------------------------------------------


def _fields(cls: type) -> list[dataclasses.Field]:
    return [f for f in dataclasses.fields(cls) if not f.name.startswith("_")]


def config_help(cls: type, doc: str | None = None, values: dict | None = None) -> str:
    """The ``--help`` text: ``doc``, then every option as ``group.key=value  help``.

    ``values`` (a composed config as a nested dict) gives the values shown; by default
    they are ``cls``'s field defaults.
    """
    hints = typing.get_type_hints(cls)
    lines = [(doc or "").rstrip(), "", "Options (key=value; groups as group.key=value):"]
    values = values or {}
    for f in _fields(cls):  # defaults read from the fields: no __post_init__ (source_run="")
        default = f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
        given = values.get(f.name)
        if dataclasses.is_dataclass(hints[f.name]):
            lines.append(f"  {f.name}:  {f.metadata.get('help', '')}")
            shown = given if isinstance(given, dict) else {}
            for sub in _fields(hints[f.name]):
                value = shown.get(sub.name, getattr(default, sub.name))
                lines.append(f"    {f.name}.{sub.name}={value!r}  {sub.metadata.get('help', '')}")
        else:
            value = given if f.name in values else default
            lines.append(f"  {f.name}={value!r}  {f.metadata.get('help', '')}")
    lines += [
        "",
        "Presets: env=<name> (examples/configs/env/). Print the composed config: --cfg job.",
    ]
    if "run" in {f.name for f in _fields(cls)} and "name" in {
        f.name for f in _fields(hints["run"])
    }:
        lines.append("Seed sweeps: --multirun seed=0,1,2 (one run folder per seed).")
    return "\n".join(lines) + "\n"


def register_configs(name: str, cls: type, doc: str | None = None) -> None:
    """Stores ``cls`` in Hydra's ``ConfigStore`` as ``<name>_schema`` and its ``--help`` text.

    The script's YAML lists ``<name>_schema`` first in its defaults and overrides
    ``hydra/help`` with ``<name>``.
    """
    from hydra.core.config_store import ConfigStore

    store = ConfigStore.instance()
    store.store(name=f"{name}_schema", node=cls)
    # Hydra's help template goes through OmegaConf: escape interpolation markers.
    template = config_help(cls, doc).replace("${", "\\${")
    store.store(group="hydra/help", name=name, node={"template": template})


def to_dict(cfg: Any) -> dict:
    """A config dataclass as a plain nested dict (JSON-ready), private fields left out."""
    if dataclasses.is_dataclass(cfg):
        return {f.name: to_dict(getattr(cfg, f.name)) for f in _fields(type(cfg))}
    if isinstance(cfg, list | tuple):
        return [to_dict(v) for v in cfg]  # type: ignore[return-value]
    if isinstance(cfg, dict):
        return {k: to_dict(v) for k, v in cfg.items()}
    return cfg


def hydra_main(name: str, cls: type, main: Any, doc: str | None, config_dir: str) -> Any:
    """The command line of an example script: Hydra composes ``<config_dir>/<name>.yaml``.

    The composed config is checked against ``cls`` (unknown keys and wrong types are
    Hydra errors), turned into a ``cls`` instance (its ``__post_init__`` checks run) and
    handed to ``main``. ``--help`` prints ``doc`` and every option; ``--multirun``
    sweeps. Call the returned function with no arguments (Hydra reads ``sys.argv``).
    """
    import hydra
    from omegaconf import OmegaConf

    register_configs(name, cls, doc)

    @hydra.main(config_path=config_dir, config_name=name, version_base=None)
    def cli(cfg: Any) -> Any:
        return main(OmegaConf.to_object(cfg))

    def run() -> Any:
        import sys

        if any(a in ("-h", "--help") for a in sys.argv[1:]):
            # The values of the composed config (preset and overrides applied), not the
            # schema's field defaults.
            from hydra import compose, initialize_config_dir

            overrides = [a for a in sys.argv[1:] if not a.startswith("-")]
            with initialize_config_dir(config_dir=config_dir, version_base=None):
                composed = compose(config_name=name, overrides=overrides)
            values = dict(OmegaConf.to_container(composed))  # type: ignore[arg-type]
            values.pop("hydra", None)
            print(config_help(cls, doc, values), end="")
            raise SystemExit(0)
        return cli()

    return run


#: Grouped option -> the flat name the example scripts used before their configs were
#: grouped (older run folders' ``config.json`` files hold these); unlisted keys keep
#: their own name.
FLAT_NAMES = {
    ("env", "name"): "env",
    ("env", "kwargs"): "env_kwargs",
    ("demos", "num"): "num_demos",
    ("demos", "path"): "demos_path",
    ("demos", "noise"): "demo_noise",
    ("cvae", "iterations"): "cvae_iterations",
    ("cvae", "beta"): "cvae_beta",
    ("cvae", "lr"): "cvae_lr",
    ("discriminator", "lr"): "disc_lr",
    ("discriminator", "every_frames"): "disc_every_frames",
    ("sac", "loss"): "sac_loss",
    ("eval", "every_frames"): "eval_every_frames",
    ("eval", "episodes"): "eval_episodes",
    ("logger", "backend"): "logger",
    ("logger", "every_frames"): "log_every_frames",
    ("run", "dir"): "run_dir",
    ("run", "name"): "exp_name",
}


def flat_config(config: dict) -> dict:
    """A run folder's ``config.json`` with one flat key per option, grouped or not.

    Readers of run folders (benchmarks, transfer) use it so that folders written before
    and after the configs were grouped read alike. ``env_kwargs`` comes back a dict.

    Examples:
        >>> flat = flat_config(to_dict(LapalSACConfig(seed=2)))
        >>> flat["env"], flat["latent_dim"], flat["disc_lr"], flat["seed"]
        ('ArmReach', 4, 0.0003, 2)
        >>> flat_config({"env": "Door-Panda-v0", "env_kwargs": "{}"})["env_kwargs"]
        {}
    """
    out: dict[str, Any] = {}
    for key, value in config.items():
        if isinstance(value, dict) and key != "env_kwargs":
            for sub, sub_value in value.items():
                name = FLAT_NAMES.get((key, sub), str(sub))
                out[name] = sub_value
        else:
            out[key] = value
    if isinstance(out.get("env_kwargs"), str):
        out["env_kwargs"] = json.loads(out["env_kwargs"] or "{}")
    return out


def _leaves(tree: dict, prefix: str = "") -> dict[str, Any]:
    """``{"group.key": value}`` for every option of a nested config dict (dict options whole)."""
    out: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict) and not name.endswith("kwargs"):
            out.update(_leaves(value, name + "."))
        else:
            out[name] = value
    return out


def grouped_config(saved: dict, cls: type) -> dict:
    """A ``config.json`` as ``cls``'s nested dict; flat files of older runs are regrouped.

    Flat names map back through :data:`FLAT_NAMES` (``env`` -> ``env.name``,
    ``cvae_iterations`` -> ``cvae.iterations``...) or the field's own name; flat keys that
    no field takes are dropped.

    Examples:
        >>> grouped = grouped_config({"env": "Door-Panda-v0", "env_kwargs": "{}", "cells": [64]},
        ...                          ExpertConfig)
        >>> grouped["env"]["name"], grouped["sac"]["cells"]
        ('Door-Panda-v0', [64])
    """
    if isinstance(saved.get("env"), dict):
        return saved
    hints = typing.get_type_hints(cls)
    out: dict[str, Any] = {}
    for f in _fields(cls):
        if dataclasses.is_dataclass(hints[f.name]):
            group_out = {}
            for sub in _fields(hints[f.name]):
                flat = FLAT_NAMES.get((f.name, sub.name), sub.name)
                if flat in saved:
                    group_out[sub.name] = saved[flat]
            out[f.name] = group_out
        elif f.name in saved:
            out[f.name] = saved[f.name]
    kwargs = out.get("env", {}).get("kwargs")
    if isinstance(kwargs, str):
        out["env"]["kwargs"] = json.loads(kwargs or "{}")
    return out


#: The value an option takes when a resumed run's saved config predates the option: the
#: behaviour that run had (its curve stays one protocol), unless the command line sets it.
PREDATING_VALUES: dict[str, Any] = {"eval.same_episodes": False}


def resume_config(cls: type, saved: dict, current: Any, *, safe: Collection[str]) -> Any:
    """The config a resumed run continues with: its saved config, plus the safe changes.

    For every option: an option in ``safe`` (``"collector.total_frames"``, ...) takes its
    current value; an option whose current value is the schema's default takes the
    saved value (it was not given on the command line: the run keeps its own); any other
    difference from the saved value is refused, by name, with both values. Options the
    saved file lacks keep their current value, or, not given now, the value of
    :data:`PREDATING_VALUES` where it lists them.

    Raises:
        ValueError: listing every refused option and the options that may change.

    Examples:
        >>> saved = to_dict(LapalSACConfig(seed=3, collector=CollectorConfig(total_frames=9000)))
        >>> cfg = resume_config(LapalSACConfig, saved,
        ...                     LapalSACConfig(collector=CollectorConfig(total_frames=20000)),
        ...                     safe={"collector.total_frames"})
        >>> cfg.seed, cfg.collector.total_frames
        (3, 20000)
        >>> resume_config(LapalSACConfig, saved, LapalSACConfig(seed=1), safe=())
        Traceback (most recent call last):
        ...
        ValueError: run.resume=true continues the run with its saved config; refused: seed (the run has 3, now 1). Options that may change on resume: none
    """
    from omegaconf import OmegaConf

    then = _leaves(grouped_config(saved, cls))
    now = _leaves(to_dict(current))
    default = _leaves(OmegaConf.to_container(OmegaConf.structured(cls)))  # type: ignore[arg-type]
    merged, refused = {}, []
    for key, value in now.items():
        if key not in then and key in PREDATING_VALUES and value == default.get(key):
            merged[key] = PREDATING_VALUES[key]  # the run began before the option existed
        elif key in safe or key not in then or value == then[key]:
            merged[key] = value
        elif value == default.get(key):
            merged[key] = then[key]  # not given now: the run's own value
        else:
            refused.append(f"{key} (the run has {then[key]!r}, now {value!r})")
    if refused:
        raise ValueError(
            "run.resume=true continues the run with its saved config; refused: "
            + "; ".join(refused)
            + ". Options that may change on resume: "
            + (", ".join(sorted(safe)) or "none")
        )
    tree: dict[str, Any] = {}
    for key, value in merged.items():
        *groups, leaf = key.split(".")
        node = tree
        for g in groups:
            node = node.setdefault(g, {})
        node[leaf] = value
    return OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(cls), tree))


def resumed_config(cls: type, folder: str | Path, current: Any, *, safe: Collection[str]) -> Any:
    """``current``, or the config of the run in ``folder`` that ``current`` resumes.

    With ``current.run.resume`` set and a ``<folder>/config.json`` saved by
    :func:`save_run_config`, this is :func:`resume_config` of the two (the run's own
    options plus the ``safe`` changes; any other change refused by name). Otherwise
    ``current`` itself: a fresh run, or a resume whose folder
    :func:`~torchrl_lapal.data.claim_run_folder` will refuse for its missing checkpoint.
    """
    saved = Path(folder) / "config.json"
    if not (current.run.resume and saved.is_file()):
        return current
    return resume_config(cls, json.loads(saved.read_text()), current, safe=safe)


def save_run_config(folder: str | Path, cfg: Any, *, resumed_at: int | None = None) -> Path:
    """Writes ``cfg`` to ``<folder>/config.json``, or ``config.resume-<frames>.json`` on a resume.

    The first file is what :func:`resumed_config` reads back; each resume adds its own
    file, never replacing an earlier one (a second resume from the same frame writes
    ``config.resume-<frames>.2.json``), so the options of every session stay on record.
    """
    folder = Path(folder)
    if resumed_at is None:
        path = folder / "config.json"
    else:
        path, n = folder / f"config.resume-{resumed_at}.json", 1
        while path.exists():
            n += 1
            path = folder / f"config.resume-{resumed_at}.{n}.json"
    path.write_text(json.dumps(to_dict(cfg), indent=2))
    return path
