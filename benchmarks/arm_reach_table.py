"""LAPAL vs GAIL on ArmReach with N joints, several seeds, equal env frames.

Runs one Hydra seed sweep of ``examples/lapal_sac.py`` (``--multirun seed=0,1,2``) per
(N, algo) as separate processes (``--jobs`` at a time, each with ``threads`` torch
threads), leaving out finished seeds (so an interrupted sweep resumes; seeds that
``collector.max_wall_s`` stopped short are resumed where the limit leaves room), then writes:

* ``<out>/results.csv``: one row per run (summary fields);
* ``<out>/curves.csv``: every evaluation of every run (tidy);
* ``<out>/table.md``: mean ± std of the final normalized return per (N, algo);
* ``<out>/curves.png``: mean ± std normalized return vs env frames, one panel per N.

Usage::

    python benchmarks/arm_reach_table.py --joints 2 10 30 --seeds 0 1 2 --frames 20000 --jobs 2
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path

from imitation import (  # benchmarks/ is on sys.path
    ALGO_OPTIONS,
    continue_stopped,
    example_command,
    run_state,
    write_tidy,
)

ROOT = Path(__file__).resolve().parents[1]


def sweeps(out: Path, n: int, algo: str, seeds: list[int], args) -> list[tuple[list[str], Path]]:
    """The Hydra ``--multirun`` sweeps of ``examples/lapal_sac.py`` (command, log file) over the
    seeds not finished yet: one that starts them over (a sweep is short; their folders may
    hold a partial run), and one that resumes those ``collector.max_wall_s`` stopped short
    where the command's limit leaves room (as ``imitation.py run`` does)."""
    fresh, resumed = [], []
    for s in seeds:
        run = out / "runs" / f"ArmReach-{n}__{algo}__{s}"
        done, stopped = run_state(run)
        if stopped is not None:
            if continue_stopped(run, stopped, args.overrides):
                resumed.append(s)
        elif done is None:
            fresh.append(s)
    name = f"ArmReach-{n}__{algo}__${{seed}}"  # Hydra fills in each run's seed
    todo = []
    for group, extra, tag in (
        (fresh, "run.overwrite=true", ""),
        (resumed, "run.resume=true", ".resume"),
    ):
        if group:
            cmd = example_command(f"ArmReach-{n}", algo, group, out, name, args, extra)
            todo.append((cmd, out / "runs" / f"ArmReach-{n}__{algo}{tag}.log"))
    return todo


def write_outputs(out: Path, args) -> None:
    rows, curves = write_tidy(out)  # results.csv and curves.csv, as benchmarks/imitation.py
    if not rows:
        return
    groups: dict[tuple[str, str], list[float]] = {}
    for row in rows:
        groups.setdefault((row["env"], row["algo"]), []).append(row["normalized_return"])
    envs = sorted({e for e, _ in groups}, key=lambda e: int(e.split("-")[1]))
    algos = sorted({a for _, a in groups}, reverse=True)
    lines = [
        f"Final normalized return (mean ± std over seeds; n = seeds) at {args.frames} env frames.",
        "",
        "| env | " + " | ".join(algos) + " |",
        "|---|" + "---|" * len(algos),
    ]
    for env in envs:
        cells = []
        for algo in algos:
            v = groups.get((env, algo), [])
            sd = statistics.pstdev(v) if len(v) > 1 else 0.0
            cells.append(f"{statistics.mean(v):.3f} ± {sd:.3f} (n={len(v)})" if v else "-")
        lines.append(f"| {env} | " + " | ".join(cells) + " |")
    cmd = "python benchmarks/arm_reach_table.py " + " ".join(sys.argv[1:])
    lines += ["", f"Command: `{cmd}`", ""]
    (out / "table.md").write_text("\n".join(lines))
    print("\n".join(lines))
    plot(out, curves, envs, algos)


def plot(out: Path, curves: list[dict], envs: list[str], algos: list[str]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(envs), figsize=(4.2 * len(envs), 3.4), dpi=110, squeeze=False)
    for ax, env in zip(axes[0], envs):
        for algo in algos:
            by_frames: dict[int, list[float]] = {}
            for c in curves:
                if c["env"] == env and c["algo"] == algo:
                    by_frames.setdefault(int(c["env_frames"]), []).append(
                        float(c["normalized_return"])
                    )
            xs = sorted(by_frames)
            if not xs:
                continue
            m = [statistics.mean(by_frames[x]) for x in xs]
            s = [statistics.pstdev(by_frames[x]) for x in xs]
            ax.plot(xs, m, label=f"{algo} (n={len(by_frames[xs[0]])})")
            ax.fill_between(
                xs, [a - b for a, b in zip(m, s)], [a + b for a, b in zip(m, s)], alpha=0.2
            )
        ax.axhline(1.0, color="k", ls="--", lw=0.8)
        ax.set_title(env)
        ax.set_xlabel("env frames")
        ax.set_ylim(-0.2, 1.15)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("normalized return")
    axes[0][0].legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(out / "curves.png")
    plt.close(fig)


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--joints", type=int, nargs="+", default=[2, 10, 30])
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--algos", nargs="+", default=["lapal", "gail"], choices=sorted(ALGO_OPTIONS))
    p.add_argument("--frames", type=int, default=20_000)
    p.add_argument("--eval-every", type=int, default=4_000)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "arm_reach")
    p.add_argument("overrides", nargs="*", help="extra group.key=value overrides for lapal_sac.py")
    args = p.parse_args()
    (args.out / "runs").mkdir(parents=True, exist_ok=True)
    todo = [(n, a) for n in args.joints for a in args.algos]
    running: list[subprocess.Popen] = []
    started: list[subprocess.Popen] = []
    t0 = time.time()
    for n, algo in todo:  # each (N, algo) sweeps its seeds in one process, --jobs at a time
        for cmd, log_path in sweeps(args.out, n, algo, args.seeds, args):
            while len(running) >= args.jobs:
                running = [r for r in running if r.poll() is None]
                time.sleep(2)
            log = open(log_path, "w")  # noqa: SIM115 - closed with the process
            proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT)
            seeds = cmd[cmd.index("--multirun") + 1]
            print(f"[{time.time() - t0:7.0f}s] started ArmReach-{n} {algo} {seeds}", flush=True)
            running.append(proc)
            started.append(proc)
    failed = [r for r in started if r.wait() != 0]
    write_outputs(args.out, args)
    if failed:  # a sweep's log is <out>/runs/ArmReach-<N>__<algo>.log
        raise SystemExit(f"{len(failed)} sweep(s) failed; see the logs in {args.out / 'runs'}")


if __name__ == "__main__":
    main()
