"""Learning curves of the robosuite Door SAC experts (``examples/train_expert.py`` runs).

Usage::

    python benchmarks/door_experts.py --runs experts/door-panda experts/door-sawyer \\
        experts/door-panda-joint-position --out benchmarks/door_experts

Reads each run folder's ``eval.csv`` (deterministic evaluations: env frames, return,
success rate) and ``config.json`` (controller), and writes ``<out>/results.csv`` (every
evaluation of every run), ``<out>/table.md`` (per run: frames so far, last and best
return, best success rate) and ``<out>/curves.png`` (return and success rate against
env frames). Runs still training are read as they stand.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

from torchrl_lapal.trainers.configs import flat_config


def read_run(folder: Path) -> tuple[str, list[dict]]:
    config = flat_config(json.loads((folder / "config.json").read_text()))
    kwargs = config.get("env_kwargs") or {}
    label = f"{config['env']} ({kwargs.get('arm_controller', 'JOINT_VELOCITY')}"
    if "arm_kp" in kwargs:
        label += f", kp {kwargs['arm_kp']:g}"
    label += ")"
    with open(folder / "eval.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    return label, rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", nargs="+", type=Path, required=True)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/door_experts"))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    runs = {}
    for folder in args.runs:
        label, rows = read_run(folder)
        runs[label] = rows
    with open(args.out / "results.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["run", "env_frames", "return_mean", "return_std", "success_rate"])
        for label, rows in runs.items():
            for r in rows:
                writer.writerow(
                    [label, r["env_frames"], r["return_mean"], r["return_std"], r["success_rate"]]
                )
    lines = [
        "| run | env frames | last return | best return | best success rate |",
        "|---|---|---|---|---|",
    ]
    for label, rows in runs.items():
        returns = [float(r["return_mean"]) for r in rows]
        success = [float(r["success_rate"]) for r in rows if r.get("success_rate")]
        best_success = f"{max(success):.2f}" if success else "n/a"
        lines.append(
            f"| {label} | {rows[-1]['env_frames']} | {returns[-1]:.1f} | {max(returns):.1f} | "
            f"{best_success} |"
        )
    (args.out / "table.md").write_text("\n".join(lines) + "\n")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(10, 3.8), dpi=110)
    for label, rows in runs.items():
        x = [int(r["env_frames"]) for r in rows]
        ax.plot(x, [float(r["return_mean"]) for r in rows], marker="o", label=label)
        xs = [int(r["env_frames"]) for r in rows if r.get("success_rate")]
        ax2.plot(xs, [float(r["success_rate"]) for r in rows if r.get("success_rate")], marker="o")
    ax.set_xlabel("env frames")
    ax.set_ylabel("return (5 deterministic episodes, 500 steps)")
    ax2.set_xlabel("env frames")
    ax2.set_ylabel("success rate (door open)")
    ax2.set_ylim(-0.05, 1.05)
    ax.legend(fontsize=7)
    for a in (ax, ax2):
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(args.out / "curves.png")
    print((args.out / "table.md").read_text())


if __name__ == "__main__":
    main()
