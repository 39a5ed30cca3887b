"""LAPAL (or GAIL) with SAC, end to end: expert -> demos -> CVAE -> adversarial imitation -> eval.

Usage::

    python examples/lapal_sac.py                      # task-agnostic LAPAL on ArmReach (10 joints)
    python examples/lapal_sac.py algo=gail seed=1     # the GAIL baseline on identical code
    python examples/lapal_sac.py mode=task_aware      # task-aware LAPAL (encoder and decoder train)
    python examples/lapal_sac.py env=ArmReach-30 collector.total_frames=60000 cvae.latent_dim=2
    python examples/lapal_sac.py env=HalfCheetah-v5   # the committed expert and its imitation preset
    python examples/lapal_sac.py --multirun seed=0,1,2  # a seed sweep, one run after another
    python examples/lapal_sac.py collector.backend=ray  # envs on 2 Ray workers (docs/distributed.md)
    python examples/lapal_sac.py --help               # every option with its default and help

The configuration is ``examples/configs/lapal_sac.yaml`` (groups ``env``, ``demos``,
``collector``, ``cvae``, ``discriminator``, ``sac``, ``task_aware``, ``eval``,
``compute``, ``logger``, ``run``), checked against
:class:`torchrl_lapal.trainers.configs.LapalSACConfig`; ``env=<preset>`` picks a file of
``examples/configs/env/`` and, where one exists, the imitation settings of
``examples/configs/imitation/`` (``docs/presets.md``; ``'~imitation'`` leaves them out).

Everything lands in ``<run.dir>/<env>__<algo>__<seed>__<time>/``: ``config.json``,
``eval.csv``, CSV logs (or wandb with ``logger.backend=wandb``), ``learning_curve.png``,
``checkpoint.pt``, ``summary.json``, the final policy (``policy.pt/json``; ``cvae.pt/json``
for LAPAL) and the best-evaluated one so far (``best_policy.*``, ``best_cvae.*``: kept
because an adversarial run can fall after a good evaluation; it is chosen with the env's
own reward). With ``sac.actor_average_decay`` the evaluations, ``eval.csv`` and the saved
policies are those of a moving average of the actor's weights, and ``eval_online.csv``
holds the online actor's evaluations (on the same episodes with ``eval.same_episodes=true``;
its final weights: ``online_policy.*``). ``run.name=<name> run.resume=true`` continues a
crashed run from its last checkpoint (networks, optimisers, frame counters, torch
RNG state and curve) and, with ``run.save_replay=true`` (default), the filled part of the
agent replay buffer (``replay/``: a snapshot, then each checkpoint appends only the
transitions written since, each write crash-safe). A resumed
run still draws new episodes and new random numbers, so it is not bit-identical to an
uninterrupted one; with ``run.save_replay=false`` it refills an empty buffer instead.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import torch

from torchrl_lapal.data import (
    claim_run_folder,
    episode_returns,
    load_checkpoint,
    load_or_collect_demonstrations,
    restore_replay,
    save_checkpoint,
    save_cvae,
    save_policy,
    save_replay_buffer,
)
from torchrl_lapal.envs import is_arm_reach, make_base_env, make_success_fn
from torchrl_lapal.trainers import (
    EvalCurve,
    OffPolicyLoop,
    ScalarMeans,
    build_imitation,
    collector_from_config,
    evaluate_episodes,
    evaluate_policy,
    get_algorithm,
    make_expert_policy,
    make_logger,
    random_policy,
)
from torchrl_lapal.trainers.configs import (
    HOW_IT_COMPUTES,
    LapalSACConfig,
    hydra_main,
    resumed_config,
    save_run_config,
    to_dict,
)
from torchrl_lapal.utils import set_matmul_precision
from torchrl_lapal.viz import plot_learning_curve


def build_options(cfg: LapalSACConfig) -> dict:
    """The config's values under the names :func:`build_imitation` takes."""
    sac, cvae, disc, aware = cfg.sac, cfg.cvae, cfg.discriminator, cfg.task_aware
    return {
        "latent_dim": cvae.latent_dim,
        "cvae_iterations": cvae.iterations,
        "cvae_beta": cvae.beta,
        "cvae_lr": cvae.lr,
        "cvae_observation_noise": cvae.observation_noise,
        "actor_cells": tuple(sac.actor_cells),
        "critic_cells": tuple(sac.critic_cells),
        "sac_loss": sac.loss,
        "alpha_init": sac.alpha_init,
        "gamma": sac.gamma,
        "tau": sac.tau,
        "lr": sac.lr,
        "actor_lr": sac.actor_lr,
        "batch_size": sac.batch_size,
        "buffer_size": sac.buffer_size,
        "utd": sac.utd,
        "actor_delay_frames": sac.actor_delay_frames,
        "latent_prior_weight": sac.latent_prior_weight,
        "expert_bc_weight": sac.expert_bc_weight,
        "actor_average_decay": sac.actor_average_decay,
        "env_reward": sac.env_reward,
        "decoder_lr": aware.decoder_lr,
        "encoder_lr": aware.encoder_lr,
        "consistency_weight": aware.consistency_weight,
        "disc_lr": disc.lr,
        "disc_every_frames": disc.every_frames,
        "disc_lr_decay_frames": cfg.collector.total_frames if disc.lr_decay else None,
        "reward_form": disc.reward_form,
        "gradient_penalty": disc.gradient_penalty,
        "gradient_penalty_space": disc.gradient_penalty_space,
        "spectral_norm": disc.spectral_norm,
        "compile_mode": cfg.compute.compile_mode,
        "device": cfg.device,
    }


#: What a resumed run may change; every other option comes from its saved config.json.
RESUME_SAFE = (
    "collector.total_frames",
    "collector.max_wall_s",
    "eval.every_frames",
    *HOW_IT_COMPUTES,
    "logger.backend",
    "logger.wandb_mode",
    "logger.every_frames",
    "run.dir",
    "run.name",
    "run.resume",
    "run.overwrite",
    "run.save_replay",
    "run.progress",
)


def main(cfg: LapalSACConfig) -> dict:
    t_start = time.time()
    if cfg.run.name:  # run.resume=true continues with the run's own options
        cfg = resumed_config(
            LapalSACConfig, Path(cfg.run.dir) / cfg.run.name, cfg, safe=RESUME_SAFE
        )
    algorithm = get_algorithm(cfg.algo, cfg.mode)  # the one place the variant is decided
    label = algorithm.label
    if cfg.sac.env_reward:  # the oracle diagnostic: SAC on the env's reward
        label = "sac_env_reward" if cfg.algo == "gail" else f"{label}_env_reward"
    name = cfg.run.name or f"{cfg.env.name}__{label}__{cfg.seed}__{time.strftime('%Y%m%d-%H%M%S')}"
    run = Path(cfg.run.dir) / name
    lock = claim_run_folder(run, resume=cfg.run.resume, overwrite=cfg.run.overwrite)
    try:
        return train(cfg, algorithm, label, name, run, t_start)
    finally:
        lock.release()


def train(cfg: LapalSACConfig, algorithm, label: str, name: str, run: Path, t_start: float) -> dict:
    """The run itself, in its claimed folder ``run``."""
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.compute.threads)
    set_matmul_precision(cfg.compute.matmul_precision)
    env_name = cfg.env.name
    ckpt = load_checkpoint(run / "checkpoint.pt") if cfg.run.resume else None
    wall_before = float(ckpt.get("wall_s", 0.0)) if ckpt is not None else 0.0

    def run_seconds() -> float:
        """Wall time of the run so far, earlier sessions of a resumed run included."""
        return wall_before + time.time() - t_start

    start_frames = ckpt["frames"] if ckpt is not None else 0
    run.mkdir(parents=True, exist_ok=True)
    save_run_config(run, cfg, resumed_at=start_frames if ckpt is not None else None)
    logger = make_logger(
        cfg.logger.backend, run, name, wandb_mode=cfg.logger.wandb_mode, config=to_dict(cfg)
    )
    env_kw = {
        "num_joints": cfg.env.num_joints,
        "device": cfg.device,
        "env_kwargs": dict(cfg.env.kwargs),
    }
    batched = is_arm_reach(env_name)  # ArmReach runs many episodes as one batched env
    max_steps = cfg.env.max_episode_steps

    # ---- expert, demonstrations and reference returns --------------------------------
    demo_env = make_base_env(
        env_name, num_envs=cfg.demos.num if batched else 1, seed=cfg.seed + 1000, **env_kw
    )
    expert = make_expert_policy(
        env_name,
        demo_env,
        cfg.env.expert_path,
        noise_std=cfg.demos.noise,
        env_kwargs=env_kw["env_kwargs"],
    )
    action_spec = demo_env.action_spec
    demos, _ = load_or_collect_demonstrations(
        cfg.demos.path or run / "demos",
        demo_env,
        expert,
        cfg.demos.num,
        max_steps=max_steps,
        metadata={
            "env": env_name,
            "seed": cfg.seed + 1000,
            "expert": cfg.env.expert_path or "ArmReachExpert",
            "demo_noise": cfg.demos.noise,
        },
    )
    obs_dim = demos["observation"].shape[-1]
    eval_base = make_base_env(
        env_name, num_envs=cfg.eval.episodes if batched else 1, seed=cfg.seed + 2000, **env_kw
    )
    eval_kw = {
        "num_episodes": cfg.eval.episodes,
        "max_steps": max_steps,
        "seed": cfg.seed + 2000 if cfg.eval.same_episodes else None,
    }
    if ckpt is not None:  # the first run's references, so resumed rows stay comparable
        references = ckpt["expert_return"], ckpt["random_return"]
    else:
        references = (
            evaluate_policy(eval_base, expert, **eval_kw)[0],
            evaluate_policy(eval_base, random_policy(eval_base), **eval_kw)[0],
        )
    curve = EvalCurve(run / "eval.csv", expert_return=references[0], random_return=references[1])
    # With sac.actor_average_decay, eval.csv is the averaged actor's; the online one's beside it.
    online_curve = (
        EvalCurve(run / "eval_online.csv", expert_return=references[0], random_return=references[1])
        if cfg.sac.actor_average_decay
        else None
    )
    print(
        f"[{name}] expert return {curve.expert_return:.2f} (demos {float(episode_returns(demos).mean()):.2f}), "
        f"random {curve.random_return:.2f}"
    )

    # ---- the imitation run: CVAE (LAPAL), SAC, discriminator, replay ------------------
    run_parts = build_imitation(
        algorithm,
        demos,
        action_spec,
        cvae_state=ckpt.get("cvae") if ckpt is not None else None,
        cvae_path=cfg.cvae.path,
        env_name=env_name,
        progress=cfg.run.progress,
        compile=cfg.compute.compile_flag,
        **build_options(cfg),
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
    eval_env = run_parts.wrap_env(eval_base)
    frames = start_frames
    if ckpt is not None:
        run_parts.load_state_dict(ckpt)
        torch.set_rng_state(ckpt["torch_rng"])
        curve.restore(frames)
        if online_curve is not None:
            online_curve.restore(frames)
        print(f"[{name}] resumed at {frames} env frames, {sac_step.num_updates} SAC updates")
    replay, step = run_parts.replay, run_parts.step
    restored = restore_replay(replay, run / "replay", frames, name) if ckpt is not None else 0
    # Local envs or Ray workers (each decoding latents with its own copy of the CVAE);
    # a resumed run draws new episodes: its collection envs are seeded past the first run's.
    collector = collector_from_config(
        cfg.collector,
        env_name,
        actor,
        seed=cfg.seed + start_frames,
        frames=frames,
        resumed=ckpt is not None,
        transform=run_parts.env_transform(),
        decoder_of=cvae if algorithm.trains_cvae else None,
        **env_kw,
    )

    # ---- training loop: collect, store, update (discriminator schedule + SAC), evaluate ----
    success_fn = make_success_fn(env_name)

    def evaluate_and_record(at_frames: int) -> float:
        """Evaluates the policy, appends it to the curve, returns the mean return.

        The policy is the averaged actor with ``sac.actor_average_decay`` (the online
        actor is then evaluated too, first, into ``eval_online.csv``)."""
        if online_curve is not None:
            online = evaluate_episodes(eval_env, actor, success_fn=success_fn, **eval_kw)
            online_curve.add(
                at_frames,
                online.mean,
                online.std,
                wall_s=run_seconds(),
                success_rate=online.success_rate,
            )
        stats = evaluate_episodes(eval_env, run_parts.eval_actor, success_fn=success_fn, **eval_kw)
        curve.add(
            at_frames, stats.mean, stats.std, wall_s=run_seconds(), success_rate=stats.success_rate
        )
        if curve.last_is_best():  # kept in case a later evaluation falls (adversarial runs can)
            save_snapshot(
                "best_",
                frames=at_frames,
                return_mean=stats.mean,
                normalized_return=curve.normalized(stats.mean),
                success_rate=stats.success_rate,
                selected_by="highest evaluation return so far (the env's own reward)",
            )
        return stats.mean

    def save_snapshot(prefix: str, policy=None, **metadata) -> None:
        """``<prefix>policy.*`` (and ``<prefix>cvae.*`` for LAPAL) in the run folder: ``policy``,
        by default the evaluated one (the averaged actor with ``sac.actor_average_decay``)."""
        meta = {"env": env_name, "env_kwargs": env_kw["env_kwargs"], "algo": label, **metadata}
        if policy is None:
            policy = run_parts.eval_actor
        if policy is not actor:  # the weights saved are the averaged actor's
            meta["actor_average_decay"] = cfg.sac.actor_average_decay
        save_policy(
            policy,
            run / f"{prefix}policy",
            observation_dim=obs_dim,
            num_cells=tuple(cfg.sac.actor_cells),
            metadata=meta,
        )
        if cvae is not None:
            source = {"cvae_source": cfg.cvae.path} if cfg.cvae.path else {}
            save_cvae(
                cvae,
                run / f"{prefix}cvae",
                metadata={**meta, "cvae_beta": cfg.cvae.beta, **source},
            )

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
        if online_curve is not None:  # the online actor beside its average
            online_return = online_curve.rows[-1][1]
            metrics["eval/online_return"] = online_return
            metrics["eval/online_normalized_return"] = online_curve.normalized(online_return)
        if cfg.logger.every_frames is None:  # else on_log writes them, as means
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
        if cfg.run.save_replay:
            save_replay_buffer(replay, run / "replay", frames=loop.frames)

    log_means = cfg.logger.every_frames is not None and logger is not None
    if log_means:
        updater.metric_means = ScalarMeans()

    def on_log(loop: OffPolicyLoop, sac_means: dict[str, float]) -> None:
        """The training scalars as means over the updates since the last log."""
        metrics = {f"sac/{k}": v for k, v in sac_means.items()}
        disc_means = updater.metric_means.pop() if updater.metric_means is not None else {}
        metrics.update({f"discriminator/{k}": v for k, v in disc_means.items()})
        log(logger, metrics, loop.frames)

    loop = OffPolicyLoop(
        collector,
        run_parts.store,  # task-agnostic: each transition's latent is encoded once, here
        step,  # discriminator schedule, current-D rewards, SAC
        on_evaluate,
        frames=frames,
        total_frames=cfg.collector.total_frames,
        init_random_frames=cfg.collector.init_random_frames,
        resumed=ckpt is not None,
        restored_rows=restored,
        utd=cfg.sac.utd,
        eval_every_frames=cfg.eval.every_frames,
        on_log=on_log if log_means else None,
        log_every_frames=cfg.logger.every_frames,
        max_wall_s=cfg.collector.max_wall_s,
        run_seconds=run_seconds,
        progress=cfg.run.progress,
        desc=f"{label} SAC",
    ).run()
    frames = loop.frames

    # ---- summary ----------------------------------------------------------------------------
    final = curve.rows[-1][1]
    summary = {
        "algo": label,
        "mode": cfg.mode if cfg.algo == "lapal" else None,
        "env": env_name,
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
        f"{cfg.compute.matmul_precision} matmuls",
        "sac_loss": cfg.sac.loss,
        "compiled": sac_step.compiled,
        "discriminator_compiled": updater.compiled,
        "resumed": ckpt is not None,
        "final_success_rate": curve.success[-1],
        "collector": collector_label(cfg.collector),
    }
    if online_curve is not None:  # the averaged actor's results above; the online one's here
        summary["actor_average_decay"] = cfg.sac.actor_average_decay
        summary["online_normalized_return"] = online_curve.normalized(online_curve.rows[-1][1])
    # The final policy (and latent space) as weights + JSON, for examples/transfer.py.
    save_snapshot("", frames=frames)
    if online_curve is not None:  # and the online actor it averaged, for comparison
        save_snapshot(
            "online_",
            policy=actor,
            frames=frames,
            return_mean=online_curve.rows[-1][1],
            normalized_return=online_curve.normalized(online_curve.rows[-1][1]),
            selected_by="the online actor at the end (policy.* is its moving average)",
        )
    (run / "summary.json").write_text(json.dumps(summary, indent=2))
    online_csv = run / "eval_online.csv"
    plot_learning_curve(
        run / "eval.csv",
        run / "learning_curve.png",
        title=name,
        online_csv=online_csv if online_csv.is_file() else None,
    )
    print(json.dumps(summary, indent=2))
    return summary


def collector_label(collector) -> str:
    """``local`` or ``ray: <workers> workers x <num_envs> envs`` for the summary."""
    if collector.backend == "local":
        return "local"
    where = collector.ray_address or "local runtime"
    return f"ray ({where}): {collector.ray_workers} workers x {collector.num_envs} envs"


def log(logger, metrics: dict, step: int) -> None:
    if logger is not None:
        for key, value in metrics.items():
            logger.log_scalar(key, float(value), step=step)


if __name__ == "__main__":
    hydra_main("lapal_sac", LapalSACConfig, main, __doc__, str(Path(__file__).parent / "configs"))()
