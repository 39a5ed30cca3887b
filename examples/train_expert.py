"""SAC expert on a gymnasium MuJoCo env's true reward, resumable, for LAPAL's demonstrations.

Usage::

    python examples/train_expert.py env=HalfCheetah-v5                 # 3M frames at most
    python examples/train_expert.py env=Walker2d-v5 collector.total_frames=1000000 seed=1
    python examples/train_expert.py env=HalfCheetah-v5 run.resume=true # continue run.out_dir's run
    python examples/train_expert.py env=Door-Panda-v0 eval.target_success=0.9375
    python examples/train_expert.py env=Door-Panda-v0 collector.backend=ray collector.ray_workers=4
    python examples/train_expert.py --help                             # every option

The configuration is ``examples/configs/train_expert.yaml`` (groups ``env``,
``collector``, ``sac``, ``eval``, ``compute``, ``run``), checked against
:class:`torchrl_lapal.trainers.configs.ExpertConfig`.

Everything lands in ``<run.out_dir>`` (default ``experts/<env folder>``): ``checkpoint.pt``
(networks, optimiser, frame count, RNG; written atomically at every evaluation),
``eval.csv`` and ``learning_curve.png`` (deterministic evaluations),
``best.pt``/``best.json`` (the best-evaluated policy, weights only, loadable with
``torchrl_lapal.data.load_policy``), and at the end ``expert.pt``/``expert.json``: the
best policy re-evaluated over ``eval.final_episodes`` deterministic episodes, with its
env id and kwargs, training frames, wall time, seed, return mean/std and the
command. With ``run.save_replay=true`` (default) the filled part of the replay buffer is
written next to the checkpoint (``replay/``: one snapshot, then only the transitions
written since each checkpoint; crash-safe), so a resumed run
continues on the same data; without it a resumed run refills its buffer with
``collector.init_random_frames`` frames of the current policy before updating again (as
``examples/lapal_sac.py`` does: both run :class:`~torchrl_lapal.trainers.OffPolicyLoop`).

SAC follows the usual MuJoCo setup (SB3/CleanRL defaults): one env, one update per
env frame, 256x256 networks, lr 3e-4, batch 256, 10k random frames, automatic
entropy tuning from alpha 1, squared TD error for the critics (``sac.loss_function=l2``;
TorchRL's ``SACLoss`` defaults to ``smooth_l1``, which caps the critic's gradient for
TD errors above 1, and MuJoCo returns make those common; the HalfCheetah expert was
trained with ``smooth_l1``, before this option existed). The update is the compiled
:class:`FastSACLoss` step of ``examples/lapal_sac.py`` with the env's reward.
"""

from __future__ import annotations

import json
import shlex
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import torch
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from torchrl_lapal.data import (
    TRANSITION_KEYS,
    UniformStorageSampler,
    claim_run_folder,
    load_checkpoint,
    load_policy,
    restore_replay,
    save_checkpoint,
    save_policy,
    save_replay_buffer,
)
from torchrl_lapal.envs import env_folder_name, make_base_env, make_success_fn
from torchrl_lapal.modules.sac import make_sac_actor, make_sac_critic
from torchrl_lapal.objectives import FastSACLoss
from torchrl_lapal.trainers import (
    EvalCurve,
    ImitationStep,
    OffPolicyLoop,
    SACUpdater,
    collector_from_config,
    evaluate_episodes,
)
from torchrl_lapal.trainers.configs import (
    HOW_IT_COMPUTES,
    ExpertConfig,
    hydra_main,
    resumed_config,
    save_run_config,
)
from torchrl_lapal.utils import set_matmul_precision
from torchrl_lapal.viz import plot_learning_curve


def success_note(stats) -> str:
    """``", success 4/5"``-style text for a log line; empty without a success test."""
    if stats.successes is None:
        return ""
    return f", success {int(stats.successes.sum())}/{stats.successes.numel()}"


#: What a resumed run may change; every other option comes from its saved config.json.
RESUME_SAFE = (
    "collector.total_frames",
    "collector.max_wall_s",
    "eval.every_frames",
    "eval.target_return",
    "eval.target_success",
    *HOW_IT_COMPUTES,
    "run.out_dir",
    "run.resume",
    "run.overwrite",
    "run.save_replay",
    "run.progress",
)


def main(cfg: ExpertConfig) -> dict:
    t_start = time.time()
    out = Path(cfg.run.out_dir or Path("experts") / env_folder_name(cfg.env.name))
    cfg = resumed_config(ExpertConfig, out, cfg, safe=RESUME_SAFE)  # run.resume=true
    lock = claim_run_folder(out, resume=cfg.run.resume, overwrite=cfg.run.overwrite)
    try:
        return train(cfg, out, t_start)
    finally:
        lock.release()


def train(cfg: ExpertConfig, out: Path, t_start: float) -> dict:
    """The training itself, in its claimed folder ``out``."""
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.compute.threads)
    set_matmul_precision(cfg.compute.matmul_precision)
    env_name, sac, ev = cfg.env.name, cfg.sac, cfg.eval
    ckpt_path = out / "checkpoint.pt"
    ckpt = load_checkpoint(ckpt_path) if cfg.run.resume else None
    frames = ckpt["frames"] if ckpt is not None else 0
    save_run_config(out, cfg, resumed_at=frames if ckpt is not None else None)
    env_kwargs = dict(cfg.env.kwargs)
    kw = {"device": cfg.device, "env_kwargs": env_kwargs}
    eval_env = make_base_env(env_name, seed=cfg.seed + 10_000, **kw)
    obs_dim = eval_env.observation_spec["observation"].shape[-1]
    spec = eval_env.action_spec
    actor = make_sac_actor(obs_dim, spec, num_cells=tuple(sac.cells)).to(cfg.device)
    critic = make_sac_critic(obs_dim, spec.shape[-1], num_cells=tuple(sac.cells)).to(cfg.device)
    loss = FastSACLoss(
        actor,
        critic,
        alpha_init=sac.alpha_init,
        action_spec=spec,
        loss_function=sac.loss_function,
    )
    loss.make_value_estimator(gamma=sac.gamma)
    sac_step = SACUpdater(
        loss,
        lr=sac.lr,
        tau=sac.tau,
        compile=cfg.compute.compile_flag,
        compile_mode=cfg.compute.compile_mode,
    )
    # Raw returns: there are no expert/random references to normalise with here.
    curve = EvalCurve(out / "eval.csv", expert_return=None, random_return=None)
    best, wall_before = -float("inf"), 0.0
    if ckpt is not None:
        wall_before = ckpt["wall_s"]
        loss.load_state_dict(ckpt["loss"])
        sac_step.load_state_dict(ckpt["sac_step"])
        torch.set_rng_state(ckpt["torch_rng"])
        curve.restore(frames)
        best = ckpt["best_return"]
        # The final evaluation of the best policy (more episodes) supersedes its first estimate.
        if (out / "expert.json").is_file() and (out / "best.json").is_file():
            final_meta = json.loads((out / "expert.json").read_text())
            if (
                final_meta["best_policy_at_frames"]
                == json.loads((out / "best.json").read_text())["frames"]
            ):
                best = min(best, final_meta["return_mean"])
        print(f"[{env_name}] resumed at {frames} env frames, best return {best:.1f}")
    replay = TensorDictReplayBuffer(
        storage=LazyTensorStorage(sac.buffer_size, device=cfg.device), batch_size=sac.batch_size
    )
    step = ImitationStep(sac_step, UniformStorageSampler(replay, sac.batch_size).sample)
    restored = restore_replay(replay, out / "replay", frames, env_name) if ckpt is not None else 0
    # Local envs or Ray workers; a resumed run's envs are seeded past the first run's.
    collector = collector_from_config(
        cfg.collector,
        env_name,
        actor,
        seed=cfg.seed + frames,
        frames=frames,
        resumed=ckpt is not None,
        **kw,
    )
    updates_at_start = sac_step.num_updates
    success_fn = make_success_fn(env_name)
    eval_kw = {
        "num_episodes": ev.episodes,
        "max_steps": cfg.env.max_episode_steps,
        "success_fn": success_fn,
    }
    if ev.target_success is not None and success_fn is None:
        raise ValueError(f"eval.target_success is set but {env_name} has no success test")

    def target_met(stats) -> bool:
        """Whether an evaluation reaches every target that is set (none set: never)."""
        if ev.target_return is None and ev.target_success is None:
            return False
        return (ev.target_return is None or stats.mean >= ev.target_return) and (
            ev.target_success is None or stats.success_rate >= ev.target_success
        )

    def on_evaluate(loop: OffPolicyLoop) -> bool:
        """Evaluates, keeps the best policy, checkpoints; ``True`` once the targets are met."""
        nonlocal best
        stats = evaluate_episodes(eval_env, actor, **eval_kw)
        mean, std, success = stats.mean, stats.std, stats.success_rate
        curve.add(loop.frames, mean, std, success_rate=success)
        score, score_std, episodes = mean, std, ev.episodes
        if target_met(stats):
            # A few episodes can reach the target by luck: confirm over final_episodes.
            confirm = evaluate_episodes(
                eval_env, actor, **{**eval_kw, "num_episodes": ev.final_episodes}
            )
            score, score_std, episodes = confirm.mean, confirm.std, ev.final_episodes
            print(
                f"[{env_name}] {loop.frames} frames: target check over {episodes} episodes: "
                f"{score:.1f} ± {score_std:.1f}{success_note(confirm)}",
                flush=True,
            )
            stats = confirm
        met = episodes == ev.final_episodes and target_met(stats)
        if score > best or met:  # the policy that met the targets is the one kept
            best = max(best, score)
            meta = {"env": env_name, "env_kwargs": env_kwargs, "frames": loop.frames}
            meta["return_mean"], meta["return_std"] = score, score_std
            meta["episodes"] = episodes
            meta["success_rate"] = stats.success_rate
            save_policy(
                actor,
                out / "best",
                observation_dim=obs_dim,
                num_cells=tuple(sac.cells),
                metadata=meta,
            )
        loop.bar.set_postfix(ret=f"{mean:.0f}", best=f"{best:.0f}")
        ups = (sac_step.num_updates - updates_at_start) / max(time.time() - loop.started_at, 1e-9)
        print(
            f"[{env_name}] {loop.frames} frames: return {mean:.1f} ± {std:.1f} (best {best:.1f})"
            f"{success_note(stats)}, "
            f"alpha {float(loop.losses['alpha']) if loop.losses is not None else float('nan'):.3f}, "
            f"{ups:.0f} updates/s in this session",
            flush=True,
        )
        save_checkpoint(
            ckpt_path,
            {
                "frames": loop.frames,
                "loss": loss.state_dict(),
                "sac_step": sac_step.state_dict(),
                "torch_rng": torch.get_rng_state(),
                "best_return": best,
                "wall_s": wall_before + time.time() - t_start,
            },
        )
        if cfg.run.save_replay:
            save_replay_buffer(replay, out / "replay", frames=loop.frames)
        plot_learning_curve(
            out / "eval.csv", out / "learning_curve.png", title=f"SAC expert, {env_name}"
        )
        return met

    # A run killed after its targets were met (before its final evaluation) only finishes.
    kept = json.loads((out / "best.json").read_text()) if (out / "best.json").is_file() else {}
    already_met = (
        ckpt is not None
        and kept.get("episodes") == ev.final_episodes
        and target_met(SimpleNamespace(mean=kept["return_mean"], success_rate=kept["success_rate"]))
    )
    if already_met:
        print(
            f"[{env_name}] the policy kept at {kept['frames']} frames met the targets over "
            f"{ev.final_episodes} episodes: finishing without more training",
            flush=True,
        )
        collector.shutdown()
        frames, reached, stopped_by_time = ckpt["frames"], True, False
    else:
        loop = OffPolicyLoop(
            collector,
            lambda data: replay.extend(data.reshape(-1).select(*TRANSITION_KEYS)),
            step,
            on_evaluate,
            frames=frames,
            total_frames=cfg.collector.total_frames,
            init_random_frames=cfg.collector.init_random_frames,
            resumed=ckpt is not None,
            restored_rows=restored,
            utd=sac.utd,
            eval_every_frames=ev.every_frames,
            max_wall_s=cfg.collector.max_wall_s,
            run_seconds=lambda: wall_before + time.time() - t_start,
            progress=cfg.run.progress,
            desc=env_name,
        ).run()
        frames, reached, stopped_by_time = loop.frames, loop.stopped_early, loop.stopped_by_time

    # ---- final: the best policy over final_episodes deterministic episodes -------------------
    if not (out / "best.pt").is_file():
        raise RuntimeError(
            "no evaluation ran: raise collector.total_frames above eval.every_frames"
        )
    policy = load_policy(out / "best").to(cfg.device)
    final = evaluate_episodes(eval_env, policy, **{**eval_kw, "num_episodes": ev.final_episodes})
    mean, std = final.mean, final.std
    best_meta = json.loads((out / "best.json").read_text())
    metadata = {
        "env": env_name,
        "env_kwargs": env_kwargs,
        "training_frames": frames,
        "best_policy_at_frames": best_meta["frames"],
        "wall_s": round(wall_before + time.time() - t_start, 1),  # all runs of this folder
        "seed": cfg.seed,
        "return_mean": mean,
        "return_std": std,
        "success_rate": final.success_rate,
        "episodes": ev.final_episodes,
        "deterministic": True,
        "stopped_at_target": reached,
        "stopped_by_max_wall_s": stopped_by_time,
        "command": "python examples/train_expert.py " + " ".join(map(shlex.quote, sys.argv[1:])),
        "machine": f"{torch.get_num_threads()} torch threads, {cfg.device}, "
        f"{cfg.compute.matmul_precision} matmuls",
    }
    save_policy(
        policy,
        out / "expert",
        observation_dim=obs_dim,
        num_cells=tuple(sac.cells),
        metadata=metadata,
    )
    print(json.dumps(metadata, indent=2))
    return metadata


if __name__ == "__main__":
    hydra_main(
        "train_expert", ExpertConfig, main, __doc__, str(Path(__file__).parent / "configs")
    )()
