"""Transfer a LAPAL latent policy to another robot by training only a new action decoder.

Usage::

    # Panda -> Sawyer on robosuite Door (the paper's transfer table)
    python examples/transfer.py source_run=runs/door-panda-lapal target_env=Door-Sawyer-v0
    # Panda -> IIWA, demos written to demos/door-iiwa from experts/door-iiwa/expert if absent
    python examples/transfer.py source_run=runs/door-panda-lapal target_env=Door-IIWA-v0
    # a small ArmReach version: same joint count, other link lengths (the built-in expert)
    python examples/transfer.py source_run=runs/armreach target_env=ArmReach-6 \\
        'target_env_kwargs={"link_lengths": [0.35, 0.25, 0.18, 0.12, 0.06, 0.04]}'
    python examples/transfer.py --help

``source_run`` is a finished ``examples/lapal_sac.py`` run folder (it holds
``policy.pt/json``, the latent policy, and ``cvae.pt/json``, the source latent space).
The target demonstrations (default ``demos/<target>``) are loaded if they exist, else
collected from the target expert (default ``experts/<target>/expert``) and saved. A new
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

import dataclasses
import json
import shlex
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import torch
from torchrl.envs import TransformedEnv

from torchrl_lapal.data import (
    collect_demonstrations,
    episode_returns,
    load_cvae,
    load_demonstrations,
    load_policy,
    save_cvae,
    save_demonstrations,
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
from torchrl_lapal.utils import option, run_cli
from torchrl_lapal.viz import render_episodes


@dataclass
class Config:
    source_run: str = option("", "finished examples/lapal_sac.py run folder (policy.*, cvae.*)")
    target_env: str = option("Door-Sawyer-v0", "target robot's env id")
    target_env_kwargs: str = option("{}", "JSON dict of target env constructor arguments")
    target_expert: str | None = option(
        None, "target expert policy file (default experts/<target>/expert; ArmReach: built in)"
    )
    target_demos: str | None = option(
        None, "target demonstrations folder, loaded if it exists, else written (demos/<target>)"
    )
    num_demos: int = option(64, "target demonstration episodes (paper: 64)")
    cvae_iterations: int | None = option(
        None, "target CVAE (and behaviour cloning) steps (default: the source run's)"
    )
    cvae_beta: float | None = option(None, "target CVAE KL weight (default: the source CVAE's)")
    cvae_lr: float = option(3e-4, "target CVAE and behaviour-cloning learning rate")
    batch_size: int = option(256, "target CVAE and behaviour-cloning batch size")
    episodes: int = option(16, "deterministic evaluation episodes per row (paper: 16)")
    max_episode_steps: int = option(1000, "episode cap of demos and evaluation")
    seed: int = option(0, "seed of the trainings, the target env and the demos")
    threads: int = option(2, "torch CPU threads")
    out_dir: str | None = option(None, "output folder (default <source_run>/transfer/<target>)")
    render: bool = option(False, "robosuite: also write frames.png and episodes.gif")
    progress: bool = option(True, "progress bars")


def main(cfg: Config) -> dict:
    if not cfg.source_run:
        raise ValueError("source_run=<folder of a finished examples/lapal_sac.py run> is required")
    source = Path(cfg.source_run)
    for name in ("policy.json", "cvae.json"):
        if not (source / name).is_file():
            raise FileNotFoundError(
                f"{source / name} not found: source_run must be a finished LAPAL run "
                "(GAIL runs have no latent space to transfer)"
            )
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.threads)
    t0 = time.time()
    target = env_folder_name(cfg.target_env)
    out = Path(cfg.out_dir or source / "transfer" / target)
    latent_policy = load_policy(source / "policy")
    source_cvae = load_cvae(source / "cvae").requires_grad_(False)
    source_meta = json.loads((source / "cvae.json").read_text())
    source_config = json.loads((source / "config.json").read_text())
    env_kwargs = json.loads(cfg.target_env_kwargs)
    batched = is_arm_reach(cfg.target_env)  # ArmReach runs its episodes as one batch

    def target_env(num_envs: int, seed: int, **extra):
        return make_base_env(
            cfg.target_env, num_envs=num_envs, seed=seed, env_kwargs={**env_kwargs, **extra}
        )

    # ---- target demonstrations (collected from the target expert if absent) -----------
    demo_env = target_env(cfg.num_demos if batched else 1, cfg.seed + 1000)
    expert = make_expert_policy(cfg.target_env, demo_env, cfg.target_expert or _expert(target))
    demos_dir = Path(cfg.target_demos or Path("demos") / target)
    action_dim = demo_env.action_spec.shape[-1]
    if (demos_dir / "demonstrations.json").is_file():
        demos = load_demonstrations(demos_dir, action_dim=action_dim)
    else:
        demos = collect_demonstrations(
            demo_env, expert, cfg.num_demos, max_steps=cfg.max_episode_steps
        )
        save_demonstrations(
            demos,
            demos_dir,
            metadata={
                "env": cfg.target_env,
                "env_kwargs": env_kwargs,
                "seed": cfg.seed + 1000,
                "expert": cfg.target_expert or "built-in",
                "mean_return": float(episode_returns(demos).mean()),
            },
        )
    print(f"[transfer] {demos.shape[0]} target transitions from {demos_dir}")

    # ---- target CVAE, controls and the evaluation of every row --------------------------
    iterations = cfg.cvae_iterations or int(source_config.get("cvae_iterations", 100_000))
    beta = cfg.cvae_beta if cfg.cvae_beta is not None else float(source_meta.get("cvae_beta", 1e-3))
    eval_seed = cfg.seed + 2000
    result = transfer_latent_policy(
        latent_policy,
        source_cvae,
        demos,
        lambda: target_env(cfg.episodes if batched else 1, eval_seed),
        expert,
        episodes=cfg.episodes,
        max_steps=cfg.max_episode_steps,
        success_fn=make_success_fn(cfg.target_env),
        cvae_iterations=iterations,
        cvae_beta=beta,
        cvae_lr=cfg.cvae_lr,
        batch_size=cfg.batch_size,
        seed=cfg.seed,
        progress=cfg.progress,
    )
    result.settings.update(
        {
            "source_run": str(source),
            "source_env": source_meta.get("env"),
            "target_env": cfg.target_env,
            "target_env_kwargs": env_kwargs,
            "target_demos": str(demos_dir),
            "command": "python examples/transfer.py " + " ".join(map(shlex.quote, sys.argv[1:])),
            "config": dataclasses.asdict(cfg),
            "machine": f"{torch.get_num_threads()} torch threads, cpu",
        }
    )
    title = f"{source_meta.get('env')} latent policy -> {cfg.target_env}, {cfg.episodes} episodes"
    save_cvae(result.target_cvae, out / "target_cvae", metadata={"env": cfg.target_env})
    if cfg.render and is_door(cfg.target_env):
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
        render_episodes(policies, out, max_steps=cfg.max_episode_steps)
    result.settings["wall_s"] = round(time.time() - t0, 1)
    result.write(out, title=title)
    print(result.table())
    print(json.dumps(result.verdicts(), indent=2))
    return result.summary()


def _expert(target: str) -> str:
    return str(Path("experts") / target / "expert")


if __name__ == "__main__":
    run_cli(Config(), main, __doc__, sys.argv[1:])
