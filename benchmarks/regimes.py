"""Which collection regime gets further per hour of this machine: 8 envs x 1 update per vector step, or 1 env x UTD 1.

Usage::

    python benchmarks/regimes.py run --env HalfCheetah-v5 --minutes 20 --out benchmarks/regimes \\
        demos.path=demos/halfcheetah
    python benchmarks/regimes.py report --out benchmarks/regimes

``run`` starts both regimes of ``examples/lapal_sac.py`` at the same time, one torch
thread each (the machine's two cores, one per run), each stopped by
``collector.max_wall_s``; the regimes differ only in ``collector.num_envs`` and ``sac.utd``:

* ``8envs_utd0.125``: the authors' regime, 8 envs and one SAC update per vector step;
* ``1env_utd1``: one env, one SAC update per env frame.

``report`` reads each run's ``eval.csv`` (its ``wall_s`` column counts the whole run,
CVAE pre-training included) and writes ``table.md`` (normalized return reached by
fixed wall-clock times) and ``curves.png`` (normalized return against wall-clock
minutes and against env frames).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from imitation import env_overrides

REGIMES = {
    "8envs_utd0.125": ["collector.num_envs=8", "sac.utd=0.125"],
    "1env_utd1": ["collector.num_envs=1", "sac.utd=1"],
}


def cmd_run(args) -> None:
    procs = []
    for regime, options in REGIMES.items():
        name = f"{args.env}__{args.algo}__{regime}"
        cmd = [
            sys.executable,
            str(ROOT / "examples" / "lapal_sac.py"),
            *env_overrides(args.env),
            f"algo={args.algo}",
            f"seed={args.seed}",
            "compute.threads=1",
            "collector.total_frames=100000000",
            f"collector.max_wall_s={args.minutes * 60}",
            "collector.frames_per_batch=64",
            "run.progress=false",
            f"run.dir={args.out / 'runs'}",
            f"run.name={name}",
            *options,
            *args.overrides,
        ]
        (args.out / "runs").mkdir(parents=True, exist_ok=True)
        log = open(args.out / "runs" / f"{name}.log", "w")  # noqa: SIM115 - closed with the process
        procs.append(subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT))
    codes = [p.wait() for p in procs]
    if any(codes):
        sys.exit(f"a run failed (exit codes {codes}); see {args.out / 'runs'}/*.log")
    cmd_report(args)


def _runs(out: Path) -> dict[str, tuple[dict, dict[str, list[float]]]]:
    from torchrl_lapal.viz import read_eval_csv

    runs = {}
    for summary in sorted((out / "runs").glob("*/summary.json")):
        regime = summary.parent.name.rsplit("__", 1)[-1]
        runs[regime] = (json.loads(summary.read_text()), read_eval_csv(summary.parent / "eval.csv"))
    if not runs:
        raise SystemExit(f"no finished runs under {out / 'runs'}")
    return runs


def cmd_report(args) -> None:
    runs = _runs(args.out)
    marks = [5, 10, 15, 20]
    lines = [
        "| regime | env frames | SAC updates | env frames/s | "
        + " | ".join(f"at {m} min" for m in marks)
        + " | final |",
        "|---|---|---|---|" + "---|" * len(marks) + "---|",
    ]
    for regime, (summary, cols) in runs.items():
        walls, norms = cols["wall_s"], cols["normalized_return"]
        best = []
        for m in marks:  # the last evaluation done by minute m
            reached = [n for w, n in zip(walls, norms, strict=True) if w <= m * 60]
            best.append(f"{reached[-1]:.3f}" if reached and walls[-1] >= m * 60 else "-")
        rate = summary["env_frames"] / summary["total_wall_s"]
        lines.append(
            f"| `{regime}` | {summary['env_frames']:,} | {summary['sac_updates']:,} | {rate:.0f} | "
            + " | ".join(best)
            + f" | {summary['normalized_return']:.3f} (best after frame 0: {max(norms[1:]):.3f}) |"
        )
    first = next(iter(runs.values()))[0]
    text = (
        f"{first['algo']} on {first['env']}, seed {first['seed']}, both regimes started together, "
        f"one torch thread each on this 2-core machine, each stopped after its wall budget "
        f"(`max_wall_s`; wall time counts the whole run, CVAE pre-training included). "
        "'at m min': normalized return of the last evaluation done by minute m "
        "(5 deterministic episodes). "
        "One seed: indicative only.\n\n" + "\n".join(lines) + "\n\n"
        "Each run's options are in `runs/<run>/config.json` (committed with its `eval.csv` "
        "and `summary.json`).\n"
    )
    (args.out / "table.md").write_text(text)
    print(text)
    _plot(args.out / "curves.png", runs)


def _plot(path: Path, runs) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), dpi=110)
    for regime, (_, cols) in runs.items():
        axes[0].plot(
            [w / 60 for w in cols["wall_s"]],
            cols["normalized_return"],
            marker="o",
            ms=3,
            label=regime,
        )
        axes[1].plot(cols["env_frames"], cols["normalized_return"], marker="o", ms=3, label=regime)
    axes[1].xaxis.set_major_formatter(lambda x, _: f"{x / 1000:.0f}k")
    axes[0].set_xlabel("wall-clock minutes (whole run)")
    axes[1].set_xlabel("env frames")
    for ax in axes:
        ax.set_ylabel("normalized return")
        ax.axhline(1.0, color="k", ls="--", lw=0.8)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("--env", default="HalfCheetah-v5")
    r.add_argument("--algo", default="lapal")
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--minutes", type=float, default=20)
    r.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "regimes")
    r.add_argument("overrides", nargs="*", help="extra key=value options for lapal_sac.py")
    rep = sub.add_parser("report")
    rep.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "regimes")
    args = p.parse_args()
    (cmd_run if args.cmd == "run" else cmd_report)(args)


if __name__ == "__main__":
    main()
