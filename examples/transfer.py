"""Transfer a LAPAL latent policy to another robot by training only a new action decoder.

Usage::

    # Panda -> Sawyer on robosuite Door (the paper's transfer table)
    python examples/transfer.py source_run=runs/door-panda-lapal env=Door-Sawyer-v0
    # Panda -> IIWA, demos written to demos/door-iiwa from experts/door-iiwa/expert if absent
    python examples/transfer.py source_run=runs/door-panda-lapal env=Door-IIWA-v0
    # a small ArmReach version: same joint count, other link lengths (the built-in expert)
    python examples/transfer.py source_run=runs/armreach env=ArmReach-6 \\
        '+env.kwargs.link_lengths=[0.35,0.25,0.18,0.12,0.06,0.04]'
    python examples/transfer.py --help

The configuration is ``examples/configs/transfer.yaml``: ``env`` is the target robot's
env (a preset, whose ``env.expert_path`` is the target expert), ``cvae`` the target
CVAE's training; checked against :class:`torchrl_lapal.trainers.configs.TransferConfig`.

``source_run`` is a finished ``examples/lapal_sac.py`` run folder (it holds
``policy.pt/json``, the latent policy, and ``cvae.pt/json``, the source latent space).
``source_policy=best`` takes the run's best-evaluated policy instead
(``best_policy.*``, ``best_cvae.*``): it was chosen with the source env's own reward,
which the imitation itself never sees, so say so when reporting it. ``source_policy=online``
takes the online actor of a run with ``sac.actor_average_decay`` (``online_policy.*``, whose
``policy.*`` is the moving average, and ``online_cvae.*``, the run's final latent space).
The target demonstrations (``demos_path``, default ``demos/<target>``) are loaded if they exist, else
collected from the target expert (``env.expert_path``, default
``experts/<target>/expert``) and saved. A new
CVAE of the source CVAE's architecture is trained on them (no env interaction), and
every row of :data:`torchrl_lapal.trainers.TRANSFER_ROWS` is evaluated over
``episodes`` deterministic episodes on the target env, from the same initial states:
source policy applied directly, transferred policy, target expert, and the controls
(target decoder with a zero or prior latent, behaviour cloning with the CVAE's budget).

Writes ``<out_dir>`` (default ``<source_run>/transfer/<target>``): ``table.md``,
``summary.json`` (rows with return mean/std, success rate, fraction of the expert,
verdicts, settings), ``transfer.png`` (bar chart), ``target_cvae.pt/json`` and, with
``render=true`` on a robosuite env, ``frames.png`` and ``episodes.gif`` (source direct,
transferred and expert on the target arm, rendered headless: set ``MUJOCO_GL=egl``).
"""

from __future__ import annotations

import json
import shlex
import sys
import time
from pathlib import Path

import torch
from torchrl.envs import TransformedEnv

from torchrl_lapal.data import (
    load_cvae,
    load_or_collect_demonstrations,
    load_policy,
    policy_metadata,
    save_cvae,
)
from torchrl_lapal.envs import (
    LatentActionTransform,
    env_folder_name,
    is_arm_reach,
    is_door,
    make_base_env,
    make_success_fn,
)
from torchrl_lapal.trainers import make_expert_policy, transfer_latent_policy
from torchrl_lapal.trainers.configs import TransferConfig, flat_config, hydra_main, to_dict
from torchrl_lapal.viz import render_episodes

#: ``source_policy`` -> the prefix of the source run's ``<prefix>policy.*`` and ``<prefix>cvae.*``.
SOURCE_PREFIX = {"final": "", "best": "best_", "online": "online_"}


def main(cfg: TransferConfig) -> dict:
    source = Path(cfg.source_run)
    prefix = SOURCE_PREFIX[cfg.source_policy]
    policy_file, cvae_file = f"{prefix}policy", f"{prefix}cvae"
    for name in (f"{policy_file}.json", f"{cvae_file}.json"):
        if not (source / name).is_file():
            hint = (
                "source_policy=online needs a run with sac.actor_average_decay"
                if name.startswith("online_") and (source / "cvae.json").is_file()
                else "source_run must be a finished LAPAL run "
                "(GAIL runs have no latent space to transfer)"
            )
            raise FileNotFoundError(f"{source / name} not found: {hint}")
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.threads)
    t0 = time.time()
    target_name = cfg.env.name
    target = env_folder_name(target_name)
    out = Path(cfg.out_dir or source / "transfer" / target)
    source_policy_meta = policy_metadata(source / policy_file)
    latent_policy = load_policy(source / policy_file, info=source_policy_meta)
    source_cvae = load_cvae(source / cvae_file).requires_grad_(False)
    source_meta = json.loads((source / f"{cvae_file}.json").read_text())
    source_config = flat_config(json.loads((source / "config.json").read_text()))
    env_kwargs = dict(cfg.env.kwargs)
    batched = is_arm_reach(target_name)  # ArmReach runs its episodes as one batch
    max_steps = cfg.env.max_episode_steps

    def target_env(num_envs: int, seed: int, **extra):
        return make_base_env(
            target_name,
            num_envs=num_envs,
            seed=seed,
            num_joints=cfg.env.num_joints,
            env_kwargs={**env_kwargs, **extra},
        )

    # ---- target demonstrations (collected from the target expert if absent) -----------
    demo_env = target_env(cfg.num_demos if batched else 1, cfg.seed + 1000)
    expert_path = cfg.env.expert_path or _expert(target)
    expert = make_expert_policy(target_name, demo_env, expert_path, env_kwargs=env_kwargs)
    demos_dir = Path(cfg.demos_path or Path("demos") / target)
    demos, _ = load_or_collect_demonstrations(
        demos_dir,
        demo_env,
        expert,
        cfg.num_demos,
        max_steps=max_steps,
        metadata={
            "env": target_name,
            "env_kwargs": env_kwargs,
            "seed": cfg.seed + 1000,
            "expert": cfg.env.expert_path or "built-in",
        },
    )
    print(f"[transfer] {demos.shape[0]} target transitions from {demos_dir}")

    # ---- target CVAE, controls and the evaluation of every row --------------------------
    iterations = cfg.cvae.iterations or int(source_config.get("cvae_iterations", 100_000))
    beta = cfg.cvae.beta if cfg.cvae.beta is not None else float(source_meta.get("cvae_beta", 1e-3))
    eval_seed = cfg.seed + 2000
    result = transfer_latent_policy(
        latent_policy,
        source_cvae,
        demos,
        lambda: target_env(cfg.episodes if batched else 1, eval_seed),
        expert,
        episodes=cfg.episodes,
        max_steps=max_steps,
        success_fn=make_success_fn(target_name),
        cvae_iterations=iterations,
        cvae_beta=beta,
        cvae_lr=cfg.cvae.lr,
        batch_size=cfg.cvae.batch_size,
        seed=cfg.seed,
        target_init=cfg.target_init,
        progress=cfg.progress,
    )
    result.settings.update(
        {
            "source_run": str(source),
            "source_policy": cfg.source_policy,
            "source_files": [policy_file, cvae_file],
            "target_init": cfg.target_init,
            "source_policy_at_frames": source_policy_meta.get("frames"),
            "source_env": source_meta.get("env"),
            "target_env": target_name,
            "target_env_kwargs": env_kwargs,
            "target_demos": str(demos_dir),
            "command": "python examples/transfer.py " + " ".join(map(shlex.quote, sys.argv[1:])),
            "config": to_dict(cfg),
            "machine": f"{torch.get_num_threads()} torch threads, cpu",
        }
    )
    title = f"{source_meta.get('env')} latent policy -> {target_name}, {cfg.episodes} episodes"
    save_cvae(result.target_cvae, out / "target_cvae", metadata={"env": target_name})
    if cfg.render and is_door(target_name):
        render_env = target_env(1, eval_seed, render_mode="rgb_array")
        policies = {
            "source policy, source decoder": (
                TransformedEnv(render_env, LatentActionTransform(source_cvae)),
                latent_policy,
            ),
            "source policy, target decoder": (
                TransformedEnv(
                    target_env(1, eval_seed, render_mode="rgb_array"),
                    LatentActionTransform(result.target_cvae),
                ),
                latent_policy,
            ),
            "target expert": (target_env(1, eval_seed, render_mode="rgb_array"), expert),
        }
        render_episodes(policies, out, max_steps=max_steps)
    result.settings["wall_s"] = round(time.time() - t0, 1)
    result.write(out, title=title)
    print(result.table())
    print(json.dumps(result.verdicts(), indent=2))
    return result.summary()


def _expert(target: str) -> str:
    return str(Path("experts") / target / "expert")


if __name__ == "__main__":
    hydra_main("transfer", TransferConfig, main, __doc__, str(Path(__file__).parent / "configs"))()
