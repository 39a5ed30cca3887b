"""LAPAL (or GAIL) with SAC, end to end: expert -> demos -> CVAE -> adversarial imitation -> eval.

Usage::

    python examples/lapal_sac.py                      # task-agnostic LAPAL on ArmReach (10 joints)
    python examples/lapal_sac.py algo=gail seed=1     # the GAIL baseline on identical code
    python examples/lapal_sac.py env=ArmReach-30 total_frames=60000 latent_dim=2
    python examples/lapal_sac.py env=HalfCheetah-v5 expert_path=experts/halfcheetah
    python examples/lapal_sac.py --help               # every option with its default

Everything lands in ``<run_dir>/<env>__<algo>__<seed>__<time>/``: ``config.json``,
``eval.csv``, CSV logs (or wandb with ``logger=wandb``), ``learning_curve.png``,
``checkpoint.pt`` and ``summary.json``.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import torch
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import Compose, TransformedEnv
from torchrl.objectives import SACLoss
from torchrl.record.loggers import CSVLogger
from tqdm.auto import tqdm

from torchrl_lapal import (
    ActionCVAE,
    Discriminator,
    DiscriminatorLoss,
    DiscriminatorReward,
    LatentActionTransform,
)
from torchrl_lapal.data import collect_demonstrations, episode_returns
from torchrl_lapal.modules.sac import make_sac_actor, make_sac_critic
from torchrl_lapal.trainers import (
    AdversarialRewardUpdater,
    SACUpdater,
    evaluate_policy,
    is_arm_reach,
    make_base_env,
    make_expert_policy,
    random_policy,
    train_cvae,
)
from torchrl_lapal.utils import apply_overrides, config_help
from torchrl_lapal.viz import plot_learning_curve


def opt(default, help: str):
    return field(default=default, metadata={"help": help})


@dataclass
class Config:
    algo: str = opt("lapal", "lapal (task-agnostic, frozen CVAE) or gail (no latent space)")
    env_reward: bool = opt(
        False, "oracle diagnostic: train SAC on the env's reward, no discriminator"
    )
    env: str = opt("ArmReach", "ArmReach, ArmReach-<N> or a gymnasium id such as HalfCheetah-v5")
    num_joints: int = opt(10, "ArmReach joints when env=ArmReach")
    env_kwargs: str = opt("{}", "JSON dict of extra env constructor arguments")
    expert_path: str | None = opt(None, "expert policy file (save_policy) for non-ArmReach envs")
    seed: int = opt(0, "seed of torch, envs and demos")
    device: str = opt("cpu", "torch device of networks, buffers and envs")
    threads: int = opt(2, "torch CPU threads")
    num_demos: int = opt(64, "expert episodes")
    demo_noise: float = opt(
        0.03, "ArmReach demonstrator's task-space noise (fraction of reach per step)"
    )
    max_episode_steps: int = opt(1000, "rollout cap for demos and evaluation")
    total_frames: int = opt(40_000, "env frames of adversarial training")
    num_envs: int = opt(8, "envs stepped together by the collector")
    frames_per_batch: int = opt(64, "frames per collector batch")
    utd: float = opt(0.5, "SAC updates per env frame")
    init_random_frames: int = opt(2_000, "uniform random (latent) actions before the policy acts")
    batch_size: int = opt(256, "SAC and discriminator batch size")
    buffer_size: int = opt(1_000_000, "agent replay buffer capacity")
    gamma: float = opt(0.99, "discount")
    tau: float = opt(0.005, "target network soft-update rate")
    lr: float = opt(3e-4, "actor, critic and alpha learning rate")
    alpha_init: float = opt(0.05, "initial SAC entropy coefficient (tuned automatically after)")
    actor_cells: tuple[int, ...] = opt((256, 256, 256), "actor hidden sizes (paper)")
    critic_cells: tuple[int, ...] = opt((256, 256), "critic hidden sizes (paper)")
    latent_dim: int = opt(4, "latent action dimension (paper: 4)")
    cvae_iterations: int = opt(4_000, "CVAE pre-training steps (authors: 100k on MuJoCo)")
    cvae_beta: float = opt(1e-3, "KL weight of the CVAE")
    cvae_lr: float = opt(3e-4, "CVAE learning rate")
    disc_lr: float = opt(3e-4, "discriminator learning rate (paper: 3e-5 over 6M frames)")
    disc_every_frames: int = opt(16, "env frames per discriminator update (paper: 256)")
    reward_form: str = opt("gail", "gail (-log(1-D)), log_d (log D) or airl (logit)")
    gradient_penalty: float = opt(0.0, "discriminator gradient-penalty weight")
    spectral_norm: bool = opt(False, "spectral norm on the discriminator")
    eval_every_frames: int = opt(4_000, "env frames between evaluations")
    eval_episodes: int = opt(16, "deterministic episodes per evaluation")
    logger: str = opt("csv", "csv, wandb or none")
    wandb_mode: str = opt("offline", "offline or online (logger=wandb)")
    run_dir: str = opt("runs", "parent folder of run folders")
    exp_name: str | None = opt(None, "run folder name (default <env>__<algo>__<seed>__<time>)")
    progress: bool = opt(True, "progress bars")


def main(cfg: Config) -> dict:
    if cfg.algo not in ("lapal", "gail"):
        raise ValueError(f"algo must be 'lapal' or 'gail', got {cfg.algo!r}")
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.threads)
    t_start = time.time()
    name = cfg.exp_name or f"{cfg.env}__{cfg.algo}__{cfg.seed}__{time.strftime('%Y%m%d-%H%M%S')}"
    run = Path(cfg.run_dir) / name
    run.mkdir(parents=True, exist_ok=True)
    (run / "config.json").write_text(json.dumps(dataclasses.asdict(cfg), indent=2))
    logger = make_logger(cfg, run, name)
    env_kw = {
        "num_joints": cfg.num_joints,
        "device": cfg.device,
        "env_kwargs": json.loads(cfg.env_kwargs),
    }

    # ---- expert and demonstrations --------------------------------------------------
    demo_env = make_base_env(
        cfg.env,
        num_envs=cfg.num_demos if is_arm_reach(cfg.env) else 1,
        seed=cfg.seed + 1000,
        **env_kw,
    )
    expert = make_expert_policy(cfg.env, demo_env, cfg.expert_path, noise_std=cfg.demo_noise)
    demos = collect_demonstrations(demo_env, expert, cfg.num_demos, max_steps=cfg.max_episode_steps)
    demo_return = float(episode_returns(demos).mean())
    obs_dim = demos["observation"].shape[-1]
    action_spec = demo_env.action_spec
    low, high = (
        action_spec.space.low.reshape(-1, action_spec.shape[-1])[0],
        action_spec.space.high.reshape(-1, action_spec.shape[-1])[0],
    )

    # ---- reference returns on the evaluation env -------------------------------------
    eval_base = make_base_env(
        cfg.env,
        num_envs=cfg.eval_episodes if is_arm_reach(cfg.env) else 1,
        seed=cfg.seed + 2000,
        **env_kw,
    )
    eval_kw = {"num_episodes": cfg.eval_episodes, "max_steps": cfg.max_episode_steps}
    expert_return, _ = evaluate_policy(eval_base, expert, **eval_kw)
    random_return, _ = evaluate_policy(eval_base, random_policy(eval_base), **eval_kw)
    print(
        f"[{name}] expert return {expert_return:.2f} (demos {demo_return:.2f}), random {random_return:.2f}"
    )

    # ---- latent action space (LAPAL) ---------------------------------------------------
    cvae = None
    collect_env = make_base_env(cfg.env, num_envs=cfg.num_envs, seed=cfg.seed, **env_kw)
    eval_env = eval_base
    if cfg.algo == "lapal":
        cvae = ActionCVAE(
            obs_dim,
            action_spec.shape[-1],
            latent_dim=cfg.latent_dim,
            action_low=low,
            action_high=high,
        ).to(cfg.device)
        cvae_metrics = train_cvae(
            cvae,
            demos,
            iterations=cfg.cvae_iterations,
            batch_size=cfg.batch_size,
            lr=cfg.cvae_lr,
            beta=cfg.cvae_beta,
            progress=cfg.progress,
        )
        cvae.requires_grad_(False)  # task-agnostic: the CVAE is frozen from here on
        log(logger, {f"cvae/{k}": v for k, v in cvae_metrics.items()}, 0)
        print(f"[{name}] CVAE reconstruction MSE {cvae_metrics['reconstruction_mse']:.5f}")
        collect_env = TransformedEnv(collect_env, LatentActionTransform(cvae))
        eval_env = TransformedEnv(eval_base, LatentActionTransform(cvae))
    policy_spec = collect_env.action_spec
    policy_dim = policy_spec.shape[-1]

    # ---- SAC in the (latent) action space ------------------------------------------------
    actor = make_sac_actor(
        obs_dim, policy_spec[(0,) * (policy_spec.ndim - 1)], num_cells=cfg.actor_cells
    ).to(cfg.device)
    critic = make_sac_critic(obs_dim, policy_dim, num_cells=cfg.critic_cells).to(cfg.device)
    with torch.no_grad():
        actor(collect_env.fake_tensordict().reshape(-1)[:1])
    sac = SACLoss(
        actor, critic, num_qvalue_nets=2, alpha_init=cfg.alpha_init, target_entropy="auto"
    )
    sac.make_value_estimator(gamma=cfg.gamma)
    sac_step = SACUpdater(sac, lr=cfg.lr, tau=cfg.tau)

    # ---- discriminator, reward relabelling, buffers ----------------------------------------
    disc = Discriminator(
        obs_dim, cfg.latent_dim if cvae is not None else policy_dim, spectral_norm=cfg.spectral_norm
    ).to(cfg.device)
    disc_loss = DiscriminatorLoss(disc, action_encoder=cvae, gradient_penalty=cfg.gradient_penalty)
    env_action_key = ("next", "env_action") if cvae is not None else "action"
    if cvae is not None:
        reward_transform = Compose(
            LatentActionTransform(cvae, decode=False),
            DiscriminatorReward(disc, action_key="latent_action", form=cfg.reward_form),
        )
    else:
        reward_transform = DiscriminatorReward(disc, action_key="action", form=cfg.reward_form)
    expert_buffer = TensorDictReplayBuffer(
        storage=LazyTensorStorage(demos.shape[0], device=cfg.device), batch_size=cfg.batch_size
    )
    expert_buffer.extend(demos.select("observation", "action"))
    updater = AdversarialRewardUpdater(
        disc_loss,
        torch.optim.Adam(disc.parameters(), lr=cfg.disc_lr),
        expert_buffer,
        reward_transform,
        update_every_frames=cfg.disc_every_frames,
        agent_action_key=env_action_key,
    )
    replay = TensorDictReplayBuffer(
        storage=LazyTensorStorage(cfg.buffer_size, device=cfg.device), batch_size=cfg.batch_size
    )
    collector = Collector(
        collect_env,
        actor,
        frames_per_batch=cfg.frames_per_batch,
        total_frames=cfg.total_frames,
        init_random_frames=cfg.init_random_frames,
        device=cfg.device,
    )

    # ---- training loop ------------------------------------------------------------------------
    curve = [(0, *evaluate_policy(eval_env, actor, **eval_kw))]
    write_eval(run, curve, expert_return, random_return)
    frames, updates, update_credit, next_eval = 0, 0, 0.0, cfg.eval_every_frames
    bar = tqdm(
        total=cfg.total_frames, desc=f"{cfg.algo} SAC", disable=not cfg.progress, mininterval=1.0
    )
    t_train = time.time()
    for data in collector:
        replay.extend(data.reshape(-1))
        frames += data.numel()
        bar.update(data.numel())
        if frames >= cfg.init_random_frames:
            update_credit += cfg.utd * data.numel()
        while update_credit >= 1:
            batch = replay.sample()
            if not cfg.env_reward:
                batch = updater(batch, frames)  # discriminator schedule + fresh rewards
            losses = sac_step(batch)
            updates += 1
            update_credit -= 1
        collector.update_policy_weights_()
        if frames >= next_eval or frames >= cfg.total_frames:
            next_eval += cfg.eval_every_frames
            mean, std = evaluate_policy(eval_env, actor, **eval_kw)
            curve.append((frames, mean, std))
            write_eval(run, curve, expert_return, random_return)
            metrics = {
                "eval/return": mean,
                "eval/normalized_return": normalize(mean, expert_return, random_return),
                "train/updates": updates,
                "train/updates_per_s": updates / (time.time() - t_train),
            }
            if updates:
                metrics.update({f"sac/{k}": float(v) for k, v in losses.items()})
            if updater.last_metrics is not None:
                metrics.update(
                    {f"discriminator/{k}": float(v) for k, v in updater.last_metrics.items()}
                )
            log(logger, metrics, frames)
            bar.set_postfix(ret=f"{mean:.1f}", norm=f"{metrics['eval/normalized_return']:.2f}")
            save_checkpoint(
                run / "checkpoint.pt",
                frames,
                actor=actor,
                sac=sac,
                disc=disc,
                cvae=cvae,
                sac_optim=sac_step.optimizer,
                disc_updater=updater,
            )
    bar.close()
    collector.shutdown()

    # ---- summary --------------------------------------------------------------------------------
    final_return = curve[-1][1]
    summary = {
        "algo": cfg.algo,
        "env": cfg.env,
        "seed": cfg.seed,
        "env_frames": frames,
        "sac_updates": updates,
        "wall_s": round(time.time() - t_start, 1),
        "train_wall_s": round(time.time() - t_train, 1),
        "expert_return": expert_return,
        "random_return": random_return,
        "final_return": final_return,
        "normalized_return": normalize(final_return, expert_return, random_return),
        "best_normalized_return": max(
            normalize(r, expert_return, random_return) for _, r, _ in curve
        ),
        "discriminator_updates": updater.num_updates,
        "machine": f"{torch.get_num_threads()} CPU threads, {cfg.device}",
    }
    (run / "summary.json").write_text(json.dumps(summary, indent=2))
    plot_learning_curve(run / "eval.csv", run / "learning_curve.png", title=name)
    print(json.dumps(summary, indent=2))
    return summary


def normalize(ret: float, expert: float, random: float) -> float:
    return (ret - random) / (expert - random)


def write_eval(run: Path, curve, expert_return: float, random_return: float) -> None:
    lines = ["env_frames,return_mean,return_std,normalized_return,expert_return,random_return"]
    lines += [
        f"{f},{m:.4f},{s:.4f},{normalize(m, expert_return, random_return):.4f},"
        f"{expert_return:.4f},{random_return:.4f}"
        for f, m, s in curve
    ]
    (run / "eval.csv").write_text("\n".join(lines) + "\n")


def make_logger(cfg: Config, run: Path, name: str):
    if cfg.logger == "csv":
        return CSVLogger(exp_name="logs", log_dir=str(run))
    if cfg.logger == "wandb":
        from torchrl.record.loggers import WandbLogger

        return WandbLogger(
            exp_name=name,
            save_dir=str(run),
            project="torchrl_lapal",
            offline=cfg.wandb_mode == "offline",
            config=dataclasses.asdict(cfg),
        )
    if cfg.logger == "none":
        return None
    raise ValueError(f"logger must be csv, wandb or none, got {cfg.logger!r}")


def log(logger, metrics: dict, step: int) -> None:
    if logger is not None:
        for key, value in metrics.items():
            logger.log_scalar(key, float(value), step=step)


def save_checkpoint(path: Path, frames: int, *, disc_updater, **modules) -> None:
    state = {"frames": frames, "discriminator_updater": disc_updater.state_dict()}
    state.update({k: m.state_dict() for k, m in modules.items() if m is not None})
    tmp = path.with_suffix(".tmp")
    torch.save(state, tmp)
    tmp.replace(path)  # atomic: a crash never leaves a half-written checkpoint


if __name__ == "__main__":
    if any(a in ("-h", "--help") for a in sys.argv[1:]):
        print(__doc__ + "\nOptions (key=value):\n" + config_help(Config()))
        sys.exit(0)
    main(apply_overrides(Config(), sys.argv[1:]))
