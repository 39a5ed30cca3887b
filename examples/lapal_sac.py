"""LAPAL (or GAIL) with SAC, end to end: expert -> demos -> CVAE -> adversarial imitation -> eval.

Usage::

    python examples/lapal_sac.py                      # task-agnostic LAPAL on ArmReach (10 joints)
    python examples/lapal_sac.py algo=gail seed=1     # the GAIL baseline on identical code
    python examples/lapal_sac.py mode=task_aware      # task-aware LAPAL (encoder and decoder train)
    python examples/lapal_sac.py env=ArmReach-30 total_frames=60000 latent_dim=2
    python examples/lapal_sac.py env=HalfCheetah-v5 expert_path=experts/halfcheetah
    python examples/lapal_sac.py --help               # every option with its default

Everything lands in ``<run_dir>/<env>__<algo>__<seed>__<time>/``: ``config.json``,
``eval.csv``, CSV logs (or wandb with ``logger=wandb``), ``learning_curve.png``,
``checkpoint.pt`` and ``summary.json``. ``exp_name=<name> resume=true`` continues a
crashed run from its last checkpoint (networks, optimisers, frame counters, torch
RNG state and curve) and, with ``save_replay=true`` (default), the filled part of the
agent replay buffer (``replay/``: a snapshot, then each checkpoint appends only the
transitions written since, each write crash-safe). A resumed
run still draws new episodes and new random numbers, so it is not bit-identical to an
uninterrupted one; with ``save_replay=false`` it refills an empty buffer instead.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import torch

from torchrl_lapal.data import (
    collect_demonstrations,
    episode_returns,
    load_checkpoint,
    load_demonstrations,
    restore_replay,
    save_checkpoint,
    save_cvae,
    save_demonstrations,
    save_policy,
    save_replay_buffer,
)
from torchrl_lapal.envs import is_arm_reach, make_base_env, make_success_fn
from torchrl_lapal.trainers import (
    EvalCurve,
    OffPolicyLoop,
    build_imitation,
    evaluate_episodes,
    evaluate_policy,
    get_algorithm,
    make_collector,
    make_expert_policy,
    make_logger,
    random_policy,
)
from torchrl_lapal.utils import option, run_cli, set_matmul_precision
from torchrl_lapal.viz import plot_learning_curve

#: The Config fields that go to build_imitation under the same names.
BUILD_OPTIONS = (
    "latent_dim",
    "cvae_iterations",
    "cvae_beta",
    "cvae_lr",
    "actor_cells",
    "critic_cells",
    "sac_loss",
    "alpha_init",
    "gamma",
    "tau",
    "lr",
    "decoder_lr",
    "encoder_lr",
    "consistency_weight",
    "disc_lr",
    "disc_every_frames",
    "reward_form",
    "gradient_penalty",
    "spectral_norm",
    "env_reward",
    "batch_size",
    "buffer_size",
    "utd",
    "compile_mode",
    "device",
)


@dataclass
class Config:
    algo: str = option("lapal", "lapal (latent actions, see mode) or gail (no latent space)")
    mode: str = option(
        "task_agnostic",
        "LAPAL mode: task_agnostic (frozen CVAE) or task_aware (encoder trained with the "
        "discriminator, decoder with the policy, critic on env actions)",
    )
    consistency_weight: float = option(
        1.0, "task-aware: weight of the encoder/decoder expert-reconstruction terms (0: none)"
    )
    encoder_lr: float | None = option(None, "task-aware: encoder learning rate (default disc_lr)")
    decoder_lr: float | None = option(None, "task-aware: decoder learning rate (default lr)")
    env_reward: bool = option(
        False, "oracle diagnostic: train SAC on the env's reward, no discriminator"
    )
    env: str = option("ArmReach", "ArmReach, ArmReach-<N> or a gymnasium id such as HalfCheetah-v5")
    num_joints: int = option(10, "ArmReach joints when env=ArmReach")
    env_kwargs: str = option("{}", "JSON dict of extra env constructor arguments")
    expert_path: str | None = option(None, "expert policy file (save_policy) for non-ArmReach envs")
    seed: int = option(0, "seed of torch, envs and demos")
    device: str = option("cpu", "torch device of networks, replay storage and sampling (cpu, cuda)")
    sac_loss: str = option(
        "fast", "fast (FastSACLoss, batched critics) or torchrl (torchrl.objectives.SACLoss)"
    )
    compile: str = option(
        "auto",
        "compile the whole SAC step and the discriminator update: auto (fall back to eager), "
        "true, false",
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
    num_demos: int = option(64, "expert episodes")
    demos_path: str | None = option(
        None, "demonstrations folder, loaded if it exists, else written (default <run>/demos)"
    )
    demo_noise: float = option(
        0.03, "ArmReach demonstrator's task-space noise (fraction of reach per step)"
    )
    max_episode_steps: int = option(1000, "rollout cap for demos and evaluation")
    total_frames: int = option(30_000, "env frames of adversarial training")
    max_wall_s: float | None = option(
        None, "stop (evaluate, checkpoint, summarise) once the run has taken this many seconds"
    )
    num_envs: int = option(8, "envs stepped together by the collector")
    frames_per_batch: int = option(64, "frames per collector batch")
    utd: float = option(1.0, "SAC updates per env frame")
    init_random_frames: int = option(
        2_000, "uniform random (latent) actions before the policy acts"
    )
    batch_size: int = option(256, "SAC and discriminator batch size")
    buffer_size: int = option(1_000_000, "agent replay buffer capacity")
    gamma: float = option(0.99, "discount")
    tau: float = option(0.005, "target network soft-update rate")
    lr: float = option(3e-4, "actor, critic and alpha learning rate")
    alpha_init: float = option(0.05, "initial SAC entropy coefficient (tuned automatically after)")
    actor_cells: tuple[int, ...] = option((256, 256, 256), "actor hidden sizes (paper)")
    critic_cells: tuple[int, ...] = option((256, 256), "critic hidden sizes (paper)")
    latent_dim: int = option(4, "latent action dimension (paper: 4)")
    cvae_iterations: int = option(4_000, "CVAE pre-training steps (authors: 100k on MuJoCo)")
    cvae_beta: float = option(1e-3, "KL weight of the CVAE")
    cvae_lr: float = option(3e-4, "CVAE learning rate")
    disc_lr: float = option(3e-4, "discriminator learning rate (paper: 3e-5 over 6M frames)")
    disc_every_frames: int = option(4, "env frames per discriminator update (paper: 256)")
    reward_form: str = option(
        "log_d", "log_d (log D, authors' configs), gail (-log(1-D)) or airl (logit)"
    )
    gradient_penalty: float = option(0.0, "discriminator gradient-penalty weight")
    spectral_norm: bool = option(False, "spectral norm on the discriminator")
    eval_every_frames: int = option(5_000, "env frames between evaluations")
    eval_episodes: int = option(32, "deterministic episodes per evaluation")
    logger: str = option("csv", "csv, wandb or none")
    wandb_mode: str = option("offline", "offline or online (logger=wandb)")
    run_dir: str = option("runs", "parent folder of run folders")
    exp_name: str | None = option(None, "run folder name (default <env>__<algo>__<seed>__<time>)")
    resume: bool = option(False, "continue <run_dir>/<exp_name> from its checkpoint.pt")
    progress: bool = option(True, "progress bars")
    save_replay: bool = option(
        True, "write the replay buffer (<run>/replay) with each checkpoint, restored on resume"
    )


def main(cfg: Config) -> dict:
    algorithm = get_algorithm(cfg.algo, cfg.mode)  # the one place the variant is decided
    if algorithm.trains_cvae and cfg.sac_loss != "fast":
        raise ValueError("mode=task_aware needs sac_loss=fast (TaskAwareSACLoss)")
    if cfg.sac_loss not in ("fast", "torchrl"):
        raise ValueError(f"sac_loss must be 'fast' or 'torchrl', got {cfg.sac_loss!r}")
    label = algorithm.label
    if cfg.env_reward:  # the oracle diagnostic: SAC on the env's reward, in env or latent actions
        label = "sac_env_reward" if cfg.algo == "gail" else f"{label}_env_reward"
    compile_flags = {"auto": "auto", "true": True, "false": False}
    if str(cfg.compile).lower() not in compile_flags:
        raise ValueError(f"compile must be auto, true or false, got {cfg.compile!r}")
    if cfg.resume and not cfg.exp_name:
        raise ValueError("resume=true needs exp_name=<the run folder to continue>")
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.threads)
    set_matmul_precision(cfg.matmul_precision)
    t_start = time.time()
    name = cfg.exp_name or f"{cfg.env}__{label}__{cfg.seed}__{time.strftime('%Y%m%d-%H%M%S')}"
    run = Path(cfg.run_dir) / name
    if cfg.resume and not (run / "checkpoint.pt").is_file():
        raise FileNotFoundError(
            f"resume=true but there is no {run / 'checkpoint.pt'} to resume from"
        )
    ckpt = load_checkpoint(run / "checkpoint.pt") if cfg.resume else None
    wall_before = float(ckpt.get("wall_s", 0.0)) if ckpt is not None else 0.0

    def run_seconds() -> float:
        """Wall time of the run so far, earlier sessions of a resumed run included."""
        return wall_before + time.time() - t_start

    start_frames = ckpt["frames"] if ckpt is not None else 0
    run.mkdir(parents=True, exist_ok=True)
    config_file = f"config.resume-{start_frames}.json" if ckpt is not None else "config.json"
    (run / config_file).write_text(json.dumps(dataclasses.asdict(cfg), indent=2))
    logger = make_logger(
        cfg.logger, run, name, wandb_mode=cfg.wandb_mode, config=dataclasses.asdict(cfg)
    )
    env_kw = {
        "num_joints": cfg.num_joints,
        "device": cfg.device,
        "env_kwargs": json.loads(cfg.env_kwargs),
    }
    batched = is_arm_reach(cfg.env)  # ArmReach runs many episodes as one batched env

    # ---- expert, demonstrations and reference returns --------------------------------
    demo_env = make_base_env(
        cfg.env, num_envs=cfg.num_demos if batched else 1, seed=cfg.seed + 1000, **env_kw
    )
    expert = make_expert_policy(cfg.env, demo_env, cfg.expert_path, noise_std=cfg.demo_noise)
    action_spec = demo_env.action_spec
    demos_dir = Path(cfg.demos_path) if cfg.demos_path else run / "demos"
    if (demos_dir / "demonstrations.json").is_file():  # cached: validated on load
        demos = load_demonstrations(demos_dir, action_dim=action_spec.shape[-1])
    else:
        demos = collect_demonstrations(
            demo_env, expert, cfg.num_demos, max_steps=cfg.max_episode_steps
        )
        save_demonstrations(
            demos,
            demos_dir,
            metadata={
                "env": cfg.env,
                "seed": cfg.seed + 1000,
                "expert": cfg.expert_path or "ArmReachExpert",
                "demo_noise": cfg.demo_noise,
                "mean_return": float(episode_returns(demos).mean()),
            },
        )
    obs_dim = demos["observation"].shape[-1]
    eval_base = make_base_env(
        cfg.env, num_envs=cfg.eval_episodes if batched else 1, seed=cfg.seed + 2000, **env_kw
    )
    eval_kw = {"num_episodes": cfg.eval_episodes, "max_steps": cfg.max_episode_steps}
    if ckpt is not None:  # the first run's references, so resumed rows stay comparable
        references = ckpt["expert_return"], ckpt["random_return"]
    else:
        references = (
            evaluate_policy(eval_base, expert, **eval_kw)[0],
            evaluate_policy(eval_base, random_policy(eval_base), **eval_kw)[0],
        )
    curve = EvalCurve(run / "eval.csv", expert_return=references[0], random_return=references[1])
    print(
        f"[{name}] expert return {curve.expert_return:.2f} (demos {float(episode_returns(demos).mean()):.2f}), "
        f"random {curve.random_return:.2f}"
    )

    # ---- the imitation run: CVAE (LAPAL), SAC, discriminator, replay ------------------
    # A resumed run draws new episodes: its collection env is seeded past the first run's.
    collect_base = make_base_env(
        cfg.env, num_envs=cfg.num_envs, seed=cfg.seed + start_frames, **env_kw
    )
    run_parts = build_imitation(
        algorithm,
        demos,
        action_spec,
        cvae_state=ckpt.get("cvae") if ckpt is not None else None,
        progress=cfg.progress,
        compile=compile_flags[str(cfg.compile).lower()],
        **{name: getattr(cfg, name) for name in BUILD_OPTIONS},
    )
    if run_parts.cvae_metrics:
        log(logger, {f"cvae/{k}": v for k, v in run_parts.cvae_metrics.items()}, 0)
        print(
            f"[{name}] CVAE reconstruction MSE {run_parts.cvae_metrics['reconstruction_mse']:.5f}"
        )
    actor, cvae, updater, sac_step = (
        run_parts.actor,
        run_parts.cvae,
        run_parts.adversarial,
        run_parts.sac_step,
    )
    collect_env = run_parts.wrap_env(collect_base)
    eval_env = run_parts.wrap_env(eval_base)
    frames = start_frames
    if ckpt is not None:
        run_parts.load_state_dict(ckpt)
        torch.set_rng_state(ckpt["torch_rng"])
        curve.restore(frames)
        print(f"[{name}] resumed at {frames} env frames, {sac_step.num_updates} SAC updates")
    replay, step = run_parts.replay, run_parts.step
    restored = restore_replay(replay, run / "replay", frames, name) if ckpt is not None else 0
    collector = make_collector(
        collect_env,
        actor,
        frames=frames,
        total_frames=cfg.total_frames,
        frames_per_batch=cfg.frames_per_batch,
        init_random_frames=cfg.init_random_frames,
        resumed=ckpt is not None,
        device=cfg.device,
    )

    # ---- training loop: collect, store, update (discriminator schedule + SAC), evaluate ----
    success_fn = make_success_fn(cfg.env)

    def evaluate_and_record(at_frames: int) -> float:
        """Evaluates the policy, appends it to the curve, returns the mean return."""
        stats = evaluate_episodes(eval_env, actor, success_fn=success_fn, **eval_kw)
        curve.add(
            at_frames, stats.mean, stats.std, wall_s=run_seconds(), success_rate=stats.success_rate
        )
        return stats.mean

    if not curve.rows:
        evaluate_and_record(0)
    updates_at_start = sac_step.num_updates

    def on_evaluate(loop: OffPolicyLoop) -> None:
        mean = evaluate_and_record(loop.frames)
        metrics = {
            "eval/return": mean,
            "eval/normalized_return": curve.normalized(mean),
            "train/updates": sac_step.num_updates,
            "train/updates_per_s": (sac_step.num_updates - updates_at_start)
            / (time.time() - loop.started_at),
        }
        if curve.success[-1] is not None:
            metrics["eval/success_rate"] = curve.success[-1]
        if loop.losses is not None:
            metrics.update({f"sac/{k}": float(v) for k, v in loop.losses.items()})
        if updater.last_metrics is not None:
            metrics.update(
                {f"discriminator/{k}": float(v) for k, v in updater.last_metrics.items()}
            )
        log(logger, metrics, loop.frames)
        loop.bar.set_postfix(ret=f"{mean:.1f}", norm=f"{metrics['eval/normalized_return']:.2f}")
        state = {
            "frames": loop.frames,
            **run_parts.state_dict(),
            "torch_rng": torch.get_rng_state(),
        }
        state.update(wall_s=run_seconds(), expert_return=references[0], random_return=references[1])
        save_checkpoint(run / "checkpoint.pt", state)
        if cfg.save_replay:
            save_replay_buffer(replay, run / "replay", frames=loop.frames)

    loop = OffPolicyLoop(
        collector,
        run_parts.store,  # task-agnostic: each transition's latent is encoded once, here
        step,  # discriminator schedule, current-D rewards, SAC
        on_evaluate,
        frames=frames,
        total_frames=cfg.total_frames,
        learning_starts=OffPolicyLoop.learning_starts_after(
            frames,
            resumed=ckpt is not None,
            restored_rows=restored,
            init_random_frames=cfg.init_random_frames,
        ),
        utd=cfg.utd,
        eval_every_frames=cfg.eval_every_frames,
        max_wall_s=cfg.max_wall_s,
        run_seconds=run_seconds,
        progress=cfg.progress,
        desc=f"{label} SAC",
    ).run()
    frames = loop.frames

    # ---- summary ----------------------------------------------------------------------------
    final = curve.rows[-1][1]
    summary = {
        "algo": label,
        "mode": cfg.mode if cfg.algo == "lapal" else None,
        "env": cfg.env,
        "seed": cfg.seed,
        "env_frames": frames,
        "sac_updates": sac_step.num_updates,
        "discriminator_updates": updater.num_updates,
        "wall_s": round(time.time() - t_start, 1),
        "total_wall_s": round(run_seconds(), 1),
        "stopped_by_max_wall_s": loop.stopped_by_time,
        "train_wall_s": round(loop.train_seconds, 1),
        "expert_return": curve.expert_return,
        "random_return": curve.random_return,
        "final_return": final,
        "normalized_return": curve.normalized(final),
        "best_normalized_return": max(curve.normalized(r) for _, r, _ in curve.rows),
        "machine": f"{torch.get_num_threads()} torch threads, {cfg.device}, "
        f"{cfg.matmul_precision} matmuls",
        "sac_loss": cfg.sac_loss,
        "compiled": sac_step.compiled,
        "discriminator_compiled": updater.compiled,
        "resumed": ckpt is not None,
        "final_success_rate": curve.success[-1],
    }
    # The final policy (and latent space) as weights + JSON, for examples/transfer.py.
    meta = {"env": cfg.env, "env_kwargs": env_kw["env_kwargs"], "algo": label, "frames": frames}
    save_policy(
        actor, run / "policy", observation_dim=obs_dim, num_cells=cfg.actor_cells, metadata=meta
    )
    if cvae is not None:
        save_cvae(cvae, run / "cvae", metadata={**meta, "cvae_beta": cfg.cvae_beta})
    (run / "summary.json").write_text(json.dumps(summary, indent=2))
    plot_learning_curve(run / "eval.csv", run / "learning_curve.png", title=name)
    print(json.dumps(summary, indent=2))
    return summary


def log(logger, metrics: dict, step: int) -> None:
    if logger is not None:
        for key, value in metrics.items():
            logger.log_scalar(key, float(value), step=step)


if __name__ == "__main__":
    run_cli(Config(), main, __doc__, sys.argv[1:])
