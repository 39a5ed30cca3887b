"""Expert demonstrations for LAPAL/GAIL: deterministic episodes of a trained expert, cached on disk.

Usage::

    python examples/make_demos.py env=HalfCheetah-v5        # experts/halfcheetah/expert -> demos/halfcheetah
    python examples/make_demos.py env=Walker2d-v5 seed=3 num=64
    python examples/make_demos.py env=Door-Panda-v0         # experts/door-panda/expert, 500 steps
    python examples/make_demos.py --help

The configuration is ``examples/configs/make_demos.yaml`` (the expert is
``env.expert_path``, which the env presets set), checked against
:class:`torchrl_lapal.trainers.configs.DemosScriptConfig`.

Writes ``<out_dir>`` (default ``demos/<env folder>``) with :func:`torchrl_lapal.data.save_demonstrations`
(memory-mapped tensors, ``demonstrations.json`` with dtypes, SHA-256 checksums and the
metadata below); ``examples/lapal_sac.py demos.path=<out_dir>`` loads and validates it.
The same seed gives the same episodes (the expert acts deterministically; the envs'
initial states come from the seed).

Horizons follow the authors: every MuJoCo episode lasts the env's 1000 steps (Door:
``env.max_episode_steps``, 500 in its presets). Walker2d, Ant
and Humanoid are made with ``terminate_when_unhealthy=False`` (added to ``env.kwargs``
unless it sets the key), so an expert that falls keeps its episode instead of ending it
early; that removes absorbing states from the data, and with them the reward bias a
discriminator reward has at variable-length episode ends. HalfCheetah never
terminates. The imitation runs use the same kwargs (``+env.kwargs.terminate_when_unhealthy=false``).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import torch

from torchrl_lapal.data import (
    collect_demonstrations,
    episode_returns,
    load_policy,
    policy_metadata,
    save_demonstrations,
)
from torchrl_lapal.envs import env_folder_name, make_base_env, make_success_fn
from torchrl_lapal.trainers import check_policy_env
from torchrl_lapal.trainers.configs import DemosScriptConfig, hydra_main, to_dict

FIXED_HORIZON_KWARGS = {"terminate_when_unhealthy": False}
TERMINATING_ENVS = ("Walker2d", "Ant", "Humanoid", "Hopper")


def default_env_kwargs(env: str) -> dict:
    """The authors' fixed 1000-step horizons: no termination for the envs that have it."""
    return dict(FIXED_HORIZON_KWARGS) if env.split("-")[0] in TERMINATING_ENVS else {}


def demo_success_rate(demos, success_fn) -> float | None:
    """Share of demonstration episodes with a success at some step (``None``: no success test)."""
    if success_fn is None:
        return None
    hit = success_fn(demos["next", "observation"]).long()
    per_episode = torch.zeros(int(demos["episode"].max()) + 1, dtype=torch.long)
    per_episode.index_add_(0, demos["episode"].reshape(-1), hit.reshape(-1))
    return float((per_episode > 0).double().mean())


def main(cfg: DemosScriptConfig) -> dict:
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.threads)
    t0 = time.time()
    name = cfg.env.name
    short = env_folder_name(name)
    expert_path = Path(cfg.env.expert_path or Path("experts") / short / "expert")
    out = Path(cfg.out_dir or Path("demos") / short)
    if (out / "demonstrations.json").is_file():
        raise FileExistsError(f"{out} already holds demonstrations; pass another out_dir")
    env_kwargs = {**default_env_kwargs(name), **cfg.env.kwargs}
    expert_info = policy_metadata(expert_path)
    check_policy_env(expert_info, name, env_kwargs, what=str(expert_path))
    expert = load_policy(expert_path, info=expert_info)
    env = make_base_env(name, num_envs=cfg.num_envs, seed=cfg.seed, env_kwargs=env_kwargs)
    demos = collect_demonstrations(env, expert, cfg.num, max_steps=cfg.env.max_episode_steps)
    returns = episode_returns(demos)
    lengths = torch.bincount(demos["episode"].reshape(-1))
    metadata = {
        "env": name,
        "env_kwargs": env_kwargs,
        "expert": str(expert_path),
        "expert_metadata": expert_info,
        "seed": cfg.seed,
        "num_episodes": cfg.num,
        "episode_length_min": int(lengths.min()),
        "episode_length_max": int(lengths.max()),
        "return_mean": float(returns.mean()),
        "return_std": float(returns.std(unbiased=False)),
        "success_rate": demo_success_rate(demos, make_success_fn(name)),
        "deterministic": True,
        "config": to_dict(cfg),
        "wall_s": round(time.time() - t0, 1),
    }
    save_demonstrations(demos, out, metadata=metadata)
    summary = {k: v for k, v in metadata.items() if k not in ("expert_metadata", "config")}
    print(json.dumps(summary, indent=2))
    return metadata


if __name__ == "__main__":
    hydra_main(
        "make_demos", DemosScriptConfig, main, __doc__, str(Path(__file__).parent / "configs")
    )()
