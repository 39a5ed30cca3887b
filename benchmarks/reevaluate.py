"""Re-evaluates the saved policies of a benchmark folder's runs over many fresh episodes.

Usage::

    python benchmarks/reevaluate.py --out benchmarks/mujoco/humanoid_bc --episodes 30

A run's in-training evaluations average a few deterministic episodes (``eval.episodes``,
5 by default) and its best snapshot is the highest of them, so on an env whose returns
vary much between episodes (Humanoid-v5 falls in some and not in others) the final number
carries a standard error of a sizeable share of the expert's return and the best one is
biased upwards. This script loads each finished run's final policy (``policy.*``, and
``cvae.*`` for LAPAL: the decoder it acted through), its best snapshot
(``best_policy.*``, ``best_cvae.*``) and, for a run with ``sac.actor_average_decay``
(whose ``policy.*`` is the averaged actor), its final online actor (``online_policy.*``), runs ``--episodes`` deterministic episodes on env
seeds none of the run's evaluations used (the run's seed + 3000; ``--seed-offset 2000``
replays the episodes of the run's expert reference, which are also those of all its
evaluations where it ran with ``eval.same_episodes=true``), normalizes them with the
run's own expert and random references (``summary.json``), and also against the run's
expert run on the same episodes (its references come from a few episodes too; skipped
with ``--no-expert``; that expert mean is taken as exact in the standard error, and the
random reference stays the run's), and writes
``<out>/reevaluate.csv`` and ``<out>/reevaluate.md``: per run and snapshot, the
in-training number beside the re-evaluated mean ± its standard error.

"Finished" is the harness's verdict (``imitation.run_state``): a run that
``collector.max_wall_s`` stopped short of its frames is skipped unless ``--runs`` names
it (its snapshots are then those of the frames it reached), and a run without a readable
``summary.json`` (still training, or the file cut off by a crash) is skipped.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import shlex
import statistics
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import torch
from imitation import read_summary, run_algo, run_state  # benchmarks/ is on sys.path
from torchrl.envs import TransformedEnv

from torchrl_lapal.data import load_cvae, load_policy
from torchrl_lapal.envs import LatentActionTransform, is_arm_reach, make_base_env, make_success_fn
from torchrl_lapal.trainers import evaluate_episodes, make_expert_policy

ROOT = Path(__file__).resolve().parents[1]
#: A run's saved policies: ``online`` is the final online actor of a run with
#: ``sac.actor_average_decay`` (its ``policy.*`` is then the moving average).
SNAPSHOTS = {"final": "", "best": "best_", "online": "online_"}
FIELDS = [
    "run",
    "algo",
    "snapshot",
    "frames",
    "in_training",
    "episodes",
    "seed_offset",
    "return_mean",
    "return_se",
    "normalized_return",
    "normalized_se",
    "expert_same_episodes",
    "normalized_same_expert",
    "same_expert_se",
    "success_rate",
    "wall_s",
]


def _snapshot_frames(run: Path, prefix: str, summary: dict) -> tuple[int, float]:
    """The frames a snapshot was saved at and its in-training normalized return."""
    if prefix:  # the best and online snapshots record where they came from
        meta = json.loads((run / f"{prefix}policy.json").read_text())
        return int(meta["frames"]), float(meta["normalized_return"])
    return int(summary["env_frames"]), float(summary["normalized_return"])


def _normalize(mean: float, se: float, expert: float, rand: float) -> tuple[float, float]:
    """A return and its standard error in units of ``expert - rand`` (4 decimals)."""
    scale = expert - rand
    return round((mean - rand) / scale, 4), round(se / abs(scale), 4)


def _base_env(config: dict, episodes: int, seed_offset: int):
    name = config["env"]["name"]
    return make_base_env(
        name,
        num_envs=episodes if is_arm_reach(name) else 1,  # ArmReach: one batched env
        seed=int(config["seed"]) + seed_offset,
        num_joints=config["env"].get("num_joints"),
        env_kwargs=dict(config["env"].get("kwargs") or {}),
    )


def _episodes(env, policy, config: dict, episodes: int, seed_offset: int):
    return evaluate_episodes(
        env,
        policy,
        num_episodes=episodes,
        max_steps=int(config["env"]["max_episode_steps"]),
        success_fn=make_success_fn(config["env"]["name"]),
        seed=int(config["seed"]) + seed_offset,
    )


def expert_on_episodes(run: Path, episodes: int, seed_offset: int = 3000) -> float:
    """The run's expert's mean return over the episodes :func:`reevaluate_run` draws.

    The expert as the run measured its reference: the demonstrator (``demos.noise`` on
    ArmReach; MuJoCo and robosuite experts act deterministically).
    """
    config = json.loads((run / "config.json").read_text())
    env = _base_env(config, episodes, seed_offset)
    torch.manual_seed(int(config["seed"]) + seed_offset)  # the ArmReach demonstrator's noise
    path = config["env"].get("expert_path")
    here = Path(path or "")
    if path and not here.exists() and not here.with_suffix(".json").exists():
        path = str(ROOT / here)  # configs record paths relative to the repository root
    expert = make_expert_policy(
        config["env"]["name"],
        env,
        path,
        noise_std=float(config.get("demos", {}).get("noise", 0.0)),  # ArmReach: the demonstrator
        env_kwargs=dict(config["env"].get("kwargs") or {}),
    )
    return _episodes(env, expert, config, episodes, seed_offset).mean


def reevaluate_run(
    run: Path,
    snapshot: str,
    episodes: int,
    seed_offset: int = 3000,
    expert_return: float | None = None,
) -> dict:
    """One snapshot of one run, ``episodes`` deterministic episodes.

    The run has a summary: it finished, or ``collector.max_wall_s`` stopped it (its
    snapshots are then those of the frames it reached).

    The env is seeded with the run's seed + ``seed_offset``: 3000 draws episodes none of
    the run's evaluations saw; 2000 replays its own evaluation episodes (those of a run
    with ``eval.same_episodes=true``), which reproduces its in-training numbers.
    ``normalized_return`` uses the run's own expert and random references;
    ``expert_return`` (the expert on these same episodes, :func:`expert_on_episodes`),
    where given, also gives ``normalized_same_expert`` against it.
    """
    if episodes < 2:
        raise ValueError(f"episodes must be >= 2 (a standard error needs two), got {episodes}")
    summary = read_summary(run)
    if summary is None:
        raise FileNotFoundError(
            f"{run} has no readable summary.json (unfinished, or cut off mid-write by a crash)"
        )
    config = json.loads((run / "config.json").read_text())
    prefix = SNAPSHOTS[snapshot]
    if not (run / f"{prefix}policy.pt").is_file():
        raise FileNotFoundError(f"{run} has no {prefix}policy.pt to re-evaluate")
    env = _base_env(config, episodes, seed_offset)
    cvae_file = run / f"{prefix}cvae.pt"
    if cvae_file.is_file():  # LAPAL: the policy acts in the latent space of this CVAE
        env = TransformedEnv(env, LatentActionTransform(load_cvae(cvae_file)))
    t0 = time.time()
    stats = _episodes(env, load_policy(run / f"{prefix}policy"), config, episodes, seed_offset)
    rand = float(summary["random_return"])
    se = stats.std / math.sqrt(episodes - 1)  # the sample std over sqrt(n): std is over n
    frames, in_training = _snapshot_frames(run, prefix, summary)
    row = {
        "run": run.name,
        "algo": run_algo(run, str(summary.get("algo", ""))),
        "snapshot": snapshot,
        "frames": frames,
        "in_training": round(in_training, 4),
        "episodes": episodes,
        "seed_offset": seed_offset,
        "return_mean": round(stats.mean, 2),
        "return_se": round(se, 2),
        "success_rate": stats.success_rate,
        "wall_s": round(time.time() - t0, 1),
    }
    row["normalized_return"], row["normalized_se"] = _normalize(
        stats.mean, se, float(summary["expert_return"]), rand
    )
    if expert_return is not None:
        row["expert_same_episodes"] = round(expert_return, 2)
        row["normalized_same_expert"], row["same_expert_se"] = _normalize(
            stats.mean, se, expert_return, rand
        )
    return row


def earlier_rows(out: Path, redo: set[str], episodes: int, seed_offset: int) -> list[dict]:
    """The rows of ``<out>/reevaluate.csv`` for runs not in ``redo``, as :func:`reevaluate_run` gives them.

    Refused (``SystemExit``) where they were measured with other episodes or seeds.
    """
    path = out / "reevaluate.csv"
    if not path.is_file():
        return []
    rows = [r for r in csv.DictReader(path.open()) if r["run"] not in redo]
    for r in rows:
        if (int(r["episodes"]), int(r.get("seed_offset") or -1)) != (episodes, seed_offset):
            sys.exit(
                f"{path}: {r['run']} was re-evaluated over {r['episodes']} episodes at seed "
                f"offset {r.get('seed_offset') or 'unknown'}, not {episodes} at {seed_offset}: "
                "re-evaluate all runs (leave out --runs) or pass the same options"
            )
    text = ("run", "algo", "snapshot")
    return [{k: v if k in text else _number(v) for k, v in r.items() if v} for r in rows]


def _number(text: str) -> int | float:
    try:
        return int(text)
    except ValueError:
        return float(text)


def write_table(
    out: Path,
    rows: list[dict],
    command: str,
    seed_offset: int = 3000,
    kept: Sequence[str] = (),
) -> str:
    rows = sorted(rows, key=lambda r: (r["run"], list(SNAPSHOTS).index(r["snapshot"])))
    seed_note = (
        "none of the runs' evaluations used"
        if seed_offset != 2000
        else "of the runs' expert references (and of all their evaluations where they ran "
        "with eval.same_episodes=true)"
    )
    same = all("normalized_same_expert" in r for r in rows)
    lines = [
        f"Command: `{command}`"
        + (f" (the rows of {', '.join(kept)} kept from an earlier run of it)" if kept else ""),
        "",
        "Normalized return (expert = 1, random = 0), each run's saved snapshots: in training "
        "(the run's evaluation that saved it, against the run's own expert and random "
        "references) and re-evaluated over "
        f"{rows[0]['episodes']} deterministic episodes on env seeds {seed_note} (mean ± "
        "standard error), against the run's references"
        + (", and against the expert's mean return on those same episodes." if same else "."),
        "",
        "| run | algo | snapshot | frames | in training | re-evaluated |"
        + (" expert on these episodes | re-evaluated, against it |" if same else ""),
        "|---|---|---|---|---|---|" + ("---|---|" if same else ""),
    ]
    for r in rows:
        line = (
            f"| {r['run']} | {r['algo']} | {r['snapshot']} | {r['frames']:,} | {r['in_training']:.3f} | "
            f"{r['normalized_return']:.3f} ± {r['normalized_se']:.3f} |"
        )
        if same:
            line += (
                f" {r['expert_same_episodes']:.1f} | "
                f"{r['normalized_same_expert']:.3f} ± {r['same_expert_se']:.3f} |"
            )
        lines.append(line)
    key = "normalized_same_expert" if same else "normalized_return"
    against = "the expert on the same episodes" if same else "the runs' references"
    for algo in sorted({r["algo"] for r in rows}, reverse=True):  # lapal before gail
        final_rows = [r for r in rows if r["snapshot"] == "final" and r["algo"] == algo]
        finals = [r[key] for r in final_rows]
        if len(finals) > 1:
            mean, std = statistics.mean(finals), statistics.pstdev(finals)
            frames = sorted({int(r["frames"]) for r in final_rows})
            lines += [
                "",
                f"{algo}, final snapshots re-evaluated against {against}: {mean:.3f} ± "
                f"{std:.3f} over {len(finals)} runs (mean ± std over runs"
                + (
                    f"; their frames differ: {frames[0]:,} to {frames[-1]:,}"
                    if len(frames) > 1
                    else ""
                )
                + ").",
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
    parser.add_argument(
        "--snapshots",
        nargs="+",
        choices=list(SNAPSHOTS),
        help="the snapshots to re-evaluate (default: each of them a run saved)",
    )
    parser.add_argument(
        "--seed-offset",
        type=int,
        default=3000,
        help="env seed = run seed + this; 2000 replays the run's expert-reference episodes "
        "(and its evaluations', where it ran with eval.same_episodes=true)",
    )
    parser.add_argument(
        "--no-expert",
        action="store_true",
        help="skip running the expert on the same episodes (normalize by the run's references)",
    )
    parser.add_argument(
        "--runs",
        nargs="+",
        help="re-evaluate only these run folders (names under runs/); the other runs' rows "
        "of an earlier reevaluate.csv with the same --episodes and --seed-offset are kept; "
        "a run that collector.max_wall_s stopped short is re-evaluated only where named here",
    )
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args(argv)
    if args.episodes < 2:
        parser.error("--episodes must be >= 2 (a standard error needs two episodes)")
    folders = {f.parent for f in (args.out / "runs").glob("*/summary.json")}
    folders |= {f.parent for f in (args.out / "runs").glob("*/eval.csv")}
    # The harness's own verdict: a summary that collector.max_wall_s stopped short of the
    # frames, or one cut off mid-write, is not a finished run.
    states = {run: run_state(run) for run in sorted(folders)}
    runs = [run for run, (summary, _) in states.items() if summary is not None]
    stopped = {run: s for run, (_, s) in states.items() if s is not None}
    rows, kept = [], []
    if args.runs:
        # A run the clock stopped is re-evaluated where it is named: its policies are those
        # of the frames it reached.
        named = {r.name: r for r in (*runs, *stopped)}
        unknown = sorted(set(args.runs) - set(named))
        if unknown:
            sys.exit(
                f"--runs {unknown}: no such finished run (or run stopped by "
                f"collector.max_wall_s) under {args.out}/runs"
            )
        runs = sorted(named[name] for name in set(args.runs))
        kept = earlier_rows(args.out, set(args.runs), args.episodes, args.seed_offset)
        rows = list(kept)  # the re-evaluated runs' rows join rows, not kept
    kept_runs = {r["run"] for r in kept}
    for run in sorted(set(states) - set(runs)):
        if states[run][0] is not None or run.name in kept_runs:  # finished, or a kept row
            continue
        if run in stopped:
            print(
                f"skipped: {run} was stopped by collector.max_wall_s at "
                f"{stopped[run].get('env_frames')} frames (name it in --runs to re-evaluate "
                "it there)",
                file=sys.stderr,
            )
        else:
            print(f"skipped: {run} is unfinished (no readable summary.json)", file=sys.stderr)
    if not runs:
        sys.exit(
            f"no finished runs under {args.out}/runs"
            + (
                f" ({len(stopped)} stopped by collector.max_wall_s: name them with --runs)"
                if stopped
                else ""
            )
        )
    torch.set_num_threads(args.threads)
    for run in runs:
        if run in stopped:
            print(
                f"note: {run.name} was stopped by collector.max_wall_s at "
                f"{stopped[run].get('env_frames')} frames: its snapshots are of those frames",
                file=sys.stderr,
            )
        config = json.loads((run / "config.json").read_text())
        if args.seed_offset == 2000 and not config.get("eval", {}).get("same_episodes", False):
            print(
                f"note: {run.name} ran with eval.same_episodes=false: seed offset 2000 "
                "replays its expert-reference episodes, not its evaluations",
                file=sys.stderr,
            )
        wanted = args.snapshots or list(SNAPSHOTS)
        todo = [s for s in wanted if (run / f"{SNAPSHOTS[s]}policy.pt").is_file()]
        for snapshot in sorted(set(args.snapshots or ()) - set(todo)):
            print(f"skipped: {run} has no {SNAPSHOTS[snapshot]}policy.pt", file=sys.stderr)
        expert = None
        if todo and not args.no_expert:
            expert = expert_on_episodes(run, args.episodes, args.seed_offset)
            print(f"{run.name} expert: {expert:.1f} over {args.episodes} episodes", flush=True)
        for snapshot in todo:
            row = reevaluate_run(run, snapshot, args.episodes, args.seed_offset, expert)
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
    command = f"python benchmarks/reevaluate.py {argv_text}"
    print(write_table(args.out, rows, command, args.seed_offset, sorted({r["run"] for r in kept})))


if __name__ == "__main__":
    main()
