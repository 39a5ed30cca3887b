"""Re-evaluates the saved policies of a benchmark folder's runs over many fresh episodes.

Usage::

    python benchmarks/reevaluate.py --out benchmarks/mujoco/humanoid_bc --episodes 30

A run's in-training evaluations average a few deterministic episodes (``eval.episodes``,
5 by default) and its best snapshot is the highest of them, so on an env whose returns
vary much between episodes (Humanoid-v5 falls in some and not in others) the final number
carries a standard error of a sizeable share of the expert's return and the best one is
biased upwards. This script loads each finished run's final policy (``policy.*``, and
``cvae.*`` for LAPAL: the decoder it acted through) and its best snapshot
(``best_policy.*``, ``best_cvae.*``), runs ``--episodes`` deterministic episodes on env
seeds none of the run's evaluations used (the run's seed + 3000; ``--seed-offset 2000``
replays the run's own evaluation episodes), normalizes them with the
run's own expert and random references (``summary.json``) and writes
``<out>/reevaluate.csv`` and ``<out>/reevaluate.md``: per run and snapshot, the
in-training number beside the re-evaluated mean ± its standard error.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import shlex
import sys
import time
from pathlib import Path

import torch
from torchrl.envs import TransformedEnv

from torchrl_lapal.data import load_cvae, load_policy
from torchrl_lapal.envs import LatentActionTransform, is_arm_reach, make_base_env, make_success_fn
from torchrl_lapal.trainers import evaluate_episodes

SNAPSHOTS = {"final": "", "best": "best_"}
FIELDS = [
    "run",
    "snapshot",
    "frames",
    "in_training",
    "episodes",
    "return_mean",
    "return_se",
    "normalized_return",
    "normalized_se",
    "success_rate",
    "wall_s",
]


def _snapshot_frames(run: Path, prefix: str, summary: dict) -> tuple[int, float]:
    """The frames a snapshot was saved at and its in-training normalized return."""
    if prefix:  # the best snapshot records where it came from
        meta = json.loads((run / f"{prefix}policy.json").read_text())
        return int(meta["frames"]), float(meta["normalized_return"])
    return int(summary["env_frames"]), float(summary["normalized_return"])


def reevaluate_run(run: Path, snapshot: str, episodes: int, seed_offset: int = 3000) -> dict:
    """One snapshot of one finished run, ``episodes`` deterministic episodes.

    The env is seeded with the run's seed + ``seed_offset``: 3000 draws episodes none of
    the run's evaluations saw; 2000 replays its own evaluation episodes (those of a run
    with ``eval.same_episodes=true``), which reproduces its in-training numbers.
    """
    summary = json.loads((run / "summary.json").read_text())
    config = json.loads((run / "config.json").read_text())
    prefix = SNAPSHOTS[snapshot]
    if not (run / f"{prefix}policy.pt").is_file():
        raise FileNotFoundError(f"{run} has no {prefix}policy.pt to re-evaluate")
    env_name, seed = config["env"]["name"], int(config["seed"])
    batched = is_arm_reach(env_name)
    env = make_base_env(
        env_name,
        num_envs=episodes if batched else 1,
        seed=seed + seed_offset,
        num_joints=config["env"].get("num_joints"),
        env_kwargs=dict(config["env"].get("kwargs") or {}),
    )
    cvae_file = run / f"{prefix}cvae.pt"
    if cvae_file.is_file():  # LAPAL: the policy acts in the latent space of this CVAE
        env = TransformedEnv(env, LatentActionTransform(load_cvae(cvae_file)))
    policy = load_policy(run / f"{prefix}policy")
    t0 = time.time()
    stats = evaluate_episodes(
        env,
        policy,
        num_episodes=episodes,
        max_steps=int(config["env"]["max_episode_steps"]),
        success_fn=make_success_fn(env_name),
        seed=seed + seed_offset,
    )
    expert, rand = float(summary["expert_return"]), float(summary["random_return"])
    scale = expert - rand
    se = stats.std / math.sqrt(episodes - 1)  # the sample std over sqrt(n): std is over n
    frames, in_training = _snapshot_frames(run, prefix, summary)
    return {
        "run": run.name,
        "snapshot": snapshot,
        "frames": frames,
        "in_training": round(in_training, 4),
        "episodes": episodes,
        "return_mean": round(stats.mean, 2),
        "return_se": round(se, 2),
        "normalized_return": round((stats.mean - rand) / scale, 4),
        "normalized_se": round(se / abs(scale), 4),
        "success_rate": stats.success_rate,
        "wall_s": round(time.time() - t0, 1),
    }


def write_table(out: Path, rows: list[dict], command: str, seed_offset: int = 3000) -> str:
    seed_note = (
        "none of the runs' evaluations used"
        if seed_offset != 2000
        else "of the runs' own evaluations"
    )
    lines = [
        f"Command: `{command}`",
        "",
        "Normalized return (expert = 1, random = 0, the run's own references), each run's "
        "saved snapshots: in training (the run's evaluation that saved it) and re-evaluated "
        f"over {rows[0]['episodes']} deterministic episodes (mean ± standard error) on env "
        f"seeds {seed_note}.",
        "",
        "| run | snapshot | frames | in training | re-evaluated |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['run']} | {r['snapshot']} | {r['frames']:,} | {r['in_training']:.3f} | "
            f"{r['normalized_return']:.3f} ± {r['normalized_se']:.3f} |"
        )
    finals = [r["normalized_return"] for r in rows if r["snapshot"] == "final"]
    if len(finals) > 1:
        mean = sum(finals) / len(finals)
        std = math.sqrt(sum((f - mean) ** 2 for f in finals) / len(finals))
        lines += [
            "",
            f"Final snapshots, re-evaluated: {mean:.3f} ± {std:.3f} over {len(finals)} runs (mean ± std).",
        ]
    text = "\n".join(lines) + "\n"
    (out / "reevaluate.md").write_text(text)
    with open(out / "reevaluate.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=FIELDS)
        writer.writeheader()
        writer.writerows(rows)
    return text


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, required=True, help="a benchmark folder (with runs/)")
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--snapshots", nargs="+", choices=list(SNAPSHOTS), default=list(SNAPSHOTS))
    parser.add_argument(
        "--seed-offset",
        type=int,
        default=3000,
        help="env seed = run seed + this; 2000 replays the run's own evaluation episodes",
    )
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args(argv)
    if args.episodes < 2:
        parser.error("--episodes must be >= 2 (a standard error needs two episodes)")
    runs = sorted(s.parent for s in (args.out / "runs").glob("*/summary.json"))
    if not runs:
        sys.exit(f"no finished runs (runs/*/summary.json) under {args.out}")
    torch.set_num_threads(args.threads)
    rows = []
    for run in runs:
        for snapshot in args.snapshots:
            try:
                row = reevaluate_run(run, snapshot, args.episodes, args.seed_offset)
            except FileNotFoundError as err:  # weights not kept (only the CSVs committed)
                print(f"skipped: {err}", file=sys.stderr)
                continue
            print(
                f"{run.name} {snapshot} ({row['frames']} frames): in training "
                f"{row['in_training']:.3f}, re-evaluated {row['normalized_return']:.3f} ± "
                f"{row['normalized_se']:.3f} over {args.episodes} episodes, {row['wall_s']} s",
                flush=True,
            )
            rows.append(row)
    if not rows:
        sys.exit(f"no saved policies to re-evaluate under {args.out}/runs")
    argv_text = shlex.join(argv if argv is not None else sys.argv[1:])
    print(
        write_table(
            args.out, rows, f"python benchmarks/reevaluate.py {argv_text}", args.seed_offset
        )
    )


if __name__ == "__main__":
    main()
