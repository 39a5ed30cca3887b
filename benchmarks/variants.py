"""Variants of a run's settings, each judged against a convergence goal: which settings converge.

Usage::

    # each variant: benchmarks/imitation.py run into <suite folder>/<variant>/
    python benchmarks/variants.py run --variants every16 every4 --seeds 0 1 2 --algos lapal gail
    python benchmarks/variants.py report        # table.md and curves.png over every variant run
    # the Humanoid-v5 preset's start (one shared CVAE, 300k frames)
    python benchmarks/variants.py run --suite humanoid_start --variants preset actor_delay100k --seeds 0
    python benchmarks/variants.py report --suite humanoid_start

A suite (:data:`SUITES`) is an env, a frame budget, an evaluation interval, a folder and
its named variants, each a list of ``examples/lapal_sac.py`` overrides on top of that
env's preset: ``default_job`` (the default job, task-agnostic LAPAL on ArmReach-10, 30k
frames; :data:`VARIANTS`) and ``humanoid_start`` (the ``Humanoid-v5`` preset to 300k
frames, every variant on the same committed CVAE so that only the named change differs;
:data:`HUMANOID_VARIANTS`). ``run`` hands each variant to the imitation harness
(``benchmarks/imitation.py run --env <env> ...``), one run at a time unless ``--jobs``
says otherwise, so each variant folder has the harness's ``results.csv`` and
``curves.csv`` and reruns skip finished runs. ``report`` judges every variant against
the goal: a final normalized return of at least ``--goal`` (0.9) on each seed and no
fall of more than ``--max-drop`` (0.1) below the running best after a seed first
reaches ``--level`` (the suite's: 0.8 for the default job, 0.5 for Humanoid).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from imitation import (
    at_budget,
    drop_after_reaching,
    read_csv,
)

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "default_job"

#: name -> (overrides of examples/lapal_sac.py on top of its defaults, what the variant changes).
VARIANTS: dict[str, tuple[list[str], str]] = {
    "every16": (["discriminator.every_frames=16"], "the default job: a D update every 16 frames"),
    "every4": (["discriminator.every_frames=4"], "a D update every 4 frames"),
    "every4_demos256": (
        ["discriminator.every_frames=4", "demos.num=256"],
        "every 4 frames, 256 demonstrations instead of 64",
    ),
    "gp10": (["discriminator.gradient_penalty=10"], "every 16 frames, gradient penalty 10"),
    "lr_decay": (
        ["discriminator.lr_decay=true"],
        "every 16 frames, D learning rate decayed linearly to 0 at the last frame",
    ),
    "disc_lr1e-4": (["discriminator.lr=1e-4"], "every 16 frames, D learning rate 1e-4"),
    "airl": (["discriminator.reward_form=airl"], "every 16 frames, reward = D's logit"),
    "demos256": (["demos.num=256"], "every 16 frames, 256 demonstrations"),
    "frames60k": (["collector.total_frames=60000"], "every 16 frames, 60k env frames"),
}

#: The CVAE every Humanoid variant shares: the 100k-iteration one of the preset's seed-0
#: run at 1M frames (benchmarks/mujoco/humanoid_1m), trained on the demonstrations that a
#: seed-0 run collects again (the same expert, seed and noise give the same episodes; other
#: seeds collect other demonstrations than the CVAE was trained on).
HUMANOID_CVAE = "cvae.path=benchmarks/humanoid_start/cvae"

#: The Humanoid-v5 preset's variants, aimed at its start: the untrained latent policy scores
#: 0.64 behind its CVAE, and SAC's first 50k frames took the preset's run down to 0.10.
HUMANOID_VARIANTS: dict[str, tuple[list[str], str]] = {
    "preset": ([HUMANOID_CVAE], "the preset (control), on the shared CVAE"),
    "actor_delay100k": (
        [HUMANOID_CVAE, "sac.actor_delay_frames=100000"],
        "actor and temperature held for the first 100k frames (critic and D learn)",
    ),
    "gp10": ([HUMANOID_CVAE, "discriminator.gradient_penalty=10"], "D gradient penalty 10"),
    "actor_lr3e-5": (
        [HUMANOID_CVAE, "sac.actor_lr=3e-5"],
        "the actor's learning rate 3e-5 (critic and temperature 3e-4)",
    ),
    "authors_disc": (
        [HUMANOID_CVAE, "discriminator.lr=3e-5", "discriminator.every_frames=256"],
        "the authors' discriminator: learning rate 3e-5, an update every 256 frames",
    ),
    "no_random_start": (
        [HUMANOID_CVAE, "collector.init_random_frames=0"],
        "no uniform random latent actions before the first update",
    ),
    "preset_amd": (
        [HUMANOID_CVAE],
        "the control again, on the machine the prior variants ran on (AMD EPYC, no AVX-512)",
    ),
    "prior0.05": (
        [HUMANOID_CVAE, "sac.latent_prior_weight=0.05"],
        "the actor pulled towards the CVAE's prior, weight 0.05 of the mean absolute Q",
    ),
    "prior0.2": (
        [HUMANOID_CVAE, "sac.latent_prior_weight=0.2"],
        "the actor pulled towards the CVAE's prior, weight 0.2 of the mean absolute Q",
    ),
}


@dataclass(frozen=True)
class Suite:
    """What a suite's variants share: the env (its preset), budget, evaluations and folder."""

    env: str
    frames: int
    eval_every: int
    level: float
    out: Path
    variants: dict[str, tuple[list[str], str]]


SUITES = {
    "default_job": Suite("ArmReach-10", 30_000, 5_000, 0.8, OUT, VARIANTS),
    "humanoid_start": Suite(
        "Humanoid-v5",
        300_000,
        25_000,
        0.5,
        ROOT / "benchmarks" / "humanoid_start",
        HUMANOID_VARIANTS,
    ),
}


def overrides(name: str, suite: Suite = SUITES["default_job"]) -> list[str]:
    if name not in suite.variants:
        raise SystemExit(f"unknown variant {name!r}; known: {', '.join(suite.variants)}")
    return suite.variants[name][0]


def frames_of(name: str, suite: Suite = SUITES["default_job"]) -> int:
    """The variant's ``collector.total_frames`` (the suite's budget unless it sets one)."""
    for o in overrides(name, suite):
        if o.startswith("collector.total_frames="):
            return int(o.split("=", 1)[1])
    return suite.frames


def cmd_run(args) -> None:
    suite = SUITES[args.suite]
    out = args.out or suite.out
    for name in args.variants:  # every name checked before anything runs
        overrides(name, suite)
    for name in args.variants:
        cmd = [
            sys.executable,
            str(ROOT / "benchmarks" / "imitation.py"),
            "run",
            "--env",
            suite.env,
            "--algos",
            *args.algos,
            "--seeds",
            *map(str, args.seeds),
            "--frames",
            str(frames_of(name, suite)),
            "--eval-every",
            str(suite.eval_every),
            "--jobs",
            str(args.jobs),
            "--threads",
            str(args.threads),
            "--out",
            str(out / name),
            *overrides(name, suite),
        ]
        print("$", " ".join(cmd[1:]), flush=True)
        subprocess.run(cmd, check=True, cwd=ROOT)


def judge(curves: list[dict], budget: int, args) -> dict[str, dict]:
    """Per algo: finals per seed, drops after reaching ``args.level`` and the verdict."""
    out = {}
    finals = at_budget(curves, budget)
    for algo, pairs in drop_after_reaching(curves, budget, args.level).items():
        f = finals.get(algo, [])
        drops = [d for _, d in pairs]
        meets = (
            len(f) > 0
            and min(f) >= args.goal
            and all(d is not None and d <= args.max_drop for d in drops)
        )
        out[algo] = {"finals": f, "drops": drops, "meets": meets}
    return out


def _cell(values: list[float | None]) -> str:
    return ", ".join("never" if v is None else f"{v:.3f}" for v in values)


def cmd_report(args) -> None:
    suite = SUITES[args.suite]
    out = args.out or suite.out
    if args.level is None:
        args.level = suite.level
    rows, plotted = [], []
    for name, (_, change) in suite.variants.items():
        folder = out / name
        if not (folder / "curves.csv").is_file():
            continue
        curves = read_csv(folder / "curves.csv")
        results = read_csv(folder / "results.csv")
        walls = {r["algo"]: [] for r in results}
        for r in results:
            walls[r["algo"]].append(float(r["wall_s"]))
        last = max(int(c["env_frames"]) for c in curves)  # the runs' final evaluation
        for algo, j in sorted(judge(curves, last, args).items(), reverse=True):
            f = j["finals"]
            mean = f"{statistics.mean(f):.3f} ± {statistics.pstdev(f):.3f}" if f else "-"
            w = walls.get(algo, [])
            early = "".join(f"{_cell(at_budget(curves, b).get(algo, []))} | " for b in args.budgets)
            rows.append(
                f"| {name} | {change} | {algo} | {len(f)} | {early}{_cell(f)} | {mean} "
                f"| {_cell(j['drops'])} | {min(w):.0f}-{max(w):.0f} | "
                + ("yes" if j["meets"] and len(f) >= 3 else "no" if not j["meets"] else "so far")
                + " |"
            )
        plotted.append((name, curves))
    if not rows:
        raise SystemExit(f"no variant has run yet under {out}")
    early_head = "".join(f"at {b:,} frames | " for b in args.budgets)
    lines = [
        f"| variant | change | algo | seeds | {early_head}final normalized return per seed "
        "| mean ± std "
        f"| drop after first reaching {args.level}, per seed | wall time per run (s) "
        f"| meets the goal |",
        "|---|---|---|---|" + "---|" * len(args.budgets) + "---|---|---|---|---|",
        *rows,
        "",
        f"Goal: final normalized return >= {args.goal} on every seed (3 seeds) and no fall of "
        f"more than {args.max_drop} below the running best after the seed first reaches "
        f"{args.level}; 'never': the seed did not reach {args.level}; 'so far': met by fewer "
        "than 3 seeds.",
        "",
    ]
    (out / "table.md").write_text("\n".join(lines))
    print("\n".join(lines))
    plot(out / "curves.png", plotted)


def plot(path: Path, plotted: list[tuple[str, list[dict]]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = min(4, len(plotted))
    nrows = -(-len(plotted) // cols)
    fig, axes = plt.subplots(
        nrows, cols, figsize=(3.2 * cols, 2.6 * nrows), dpi=100, squeeze=False, sharey=True
    )
    for ax, (name, curves) in zip(axes.flat, plotted):
        for algo in sorted({c["algo"] for c in curves}, reverse=True):
            seeds = sorted({c["seed"] for c in curves if c["algo"] == algo})
            for i, seed in enumerate(seeds):
                pts = sorted(
                    (int(c["env_frames"]), float(c["normalized_return"]))
                    for c in curves
                    if c["algo"] == algo and c["seed"] == seed
                )
                ax.plot(
                    [p[0] for p in pts],
                    [p[1] for p in pts],
                    color="C0" if algo == "lapal" else "C1",
                    alpha=0.8,
                    lw=1,
                    label=algo if i == 0 else None,
                )
        ax.axhline(0.9, color="k", ls=":", lw=0.8)
        ax.axhline(1.0, color="k", ls="--", lw=0.8)
        ax.set_title(name, fontsize=9)
        ax.xaxis.set_major_formatter(lambda x, _: f"{x / 1000:.0f}k")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    for ax in list(axes.flat)[len(plotted) :]:
        ax.set_visible(False)
    for ax in axes[:, 0]:
        ax.set_ylabel("normalized return")
    fig.supxlabel("env frames (one line per seed; dotted: 0.9, dashed: expert)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run variants with the imitation harness")
    r.add_argument("--suite", choices=sorted(SUITES), default="default_job")
    r.add_argument("--variants", nargs="+", required=True)
    r.add_argument("--algos", nargs="+", default=["lapal"])
    r.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    r.add_argument("--jobs", type=int, default=1)
    r.add_argument("--threads", type=int, default=1)
    r.add_argument("--out", type=Path, default=None, help="default: the suite's folder")
    q = sub.add_parser("report", help="table.md and curves.png over the variants run")
    q.add_argument("--suite", choices=sorted(SUITES), default="default_job")
    q.add_argument("--out", type=Path, default=None, help="default: the suite's folder")
    q.add_argument("--goal", type=float, default=0.9)
    q.add_argument("--level", type=float, default=None, help="default: the suite's level")
    q.add_argument(
        "--budgets",
        type=int,
        nargs="*",
        default=[],
        help="env frames of extra columns: each seed's last evaluation at or before them",
    )
    q.add_argument("--max-drop", type=float, default=0.1)
    return p


def main(argv=None) -> None:
    args = parser().parse_args(argv)
    {"run": cmd_run, "report": cmd_report}[args.cmd](args)


if __name__ == "__main__":
    main()
