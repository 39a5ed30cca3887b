"""The cost of OffPolicyLoop's non-finite guard on the hot loop.

Times, in one process and interleaved, (a) the guard on one collected batch
(``check_finite`` over ``OffPolicyLoop``'s keys, plus the check of the last update's
losses) and (b) what the loop spends per collected batch without it: collecting 64
frames (8 envs x 8 steps) and running the batch's SAC updates with the compiled LAPAL
step of ``examples/lapal_sac.py`` (ArmReach-10, UTD 1: 64 updates per batch). Writes
``<out>/results.csv`` and ``<out>/table.md``.

Usage::

    python benchmarks/finite_guard.py --out benchmarks/finite_guard
"""

from __future__ import annotations

import argparse
import csv
import statistics
import sys
import time
import warnings
from pathlib import Path

warnings.filterwarnings("ignore")

import torch

from torchrl_lapal import ArmReachEnv, ArmReachExpert
from torchrl_lapal.data import check_finite, collect_demonstrations
from torchrl_lapal.trainers import build_imitation, get_algorithm, make_collector
from torchrl_lapal.trainers.loop import COLLECTED_KEYS

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--batches", type=int, default=30, help="collected batches timed")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "finite_guard")
    args = p.parse_args()
    torch.manual_seed(0)
    torch.set_num_threads(args.threads)
    from tensordict.nn import TensorDictModule

    demo_env = ArmReachEnv(10, batch_size=[32], seed=1)
    expert = TensorDictModule(
        ArmReachExpert(demo_env.link_lengths, noise_std=0.03), ["observation"], ["action"]
    )
    demos = collect_demonstrations(demo_env, expert, 32, max_steps=50)
    run = build_imitation(
        get_algorithm("lapal", "task_agnostic"),
        demos,
        demo_env.action_spec,
        cvae_iterations=200,
        compile="auto",
        progress=False,
    )
    collector = make_collector(
        run.wrap_env(ArmReachEnv(10, batch_size=[8], seed=2)),
        run.actor,
        frames=0,
        total_frames=64 * (args.batches + 40),
        frames_per_batch=64,
        init_random_frames=0,
        resumed=False,
    )
    guard_s, loop_s = [], []
    frames = 0
    t_batch = time.perf_counter()
    for i, data in enumerate(collector):
        run.store(data)
        frames += data.numel()
        losses = None
        if len(run.replay) >= 256:
            for _ in range(data.numel()):
                losses = run.step(frames)
        now = time.perf_counter()
        batch_s, t_batch = now - t_batch, now
        t0 = time.perf_counter()
        check_finite(data, COLLECTED_KEYS, where="bench")
        if losses is not None:
            check_finite(losses, where="bench")
        guard = time.perf_counter() - t0
        t_batch += guard  # the guard's own time is not the loop's
        if i >= 40:  # past the random warm-up, the first updates and compilation
            guard_s.append(guard)
            loop_s.append(batch_s)
    collector.shutdown()
    guard_us = statistics.median(guard_s) * 1e6
    loop_ms = statistics.median(loop_s) * 1e3
    share = guard_us / 1e3 / loop_ms * 100
    row = {
        "env": "ArmReach-10",
        "batch": "8 envs x 8 steps",
        "updates_per_batch": 64,
        "compiled": run.sac_step.compiled,
        "guard_us_median": round(guard_us, 1),
        "loop_ms_per_batch_median": round(loop_ms, 2),
        "guard_share_percent": round(share, 3),
        "batches": len(loop_s),
        "threads": args.threads,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "results.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(row))
        writer.writeheader()
        writer.writerow(row)
    table = [
        "| env | batch | updates/batch | guard (µs, median) | loop per batch (ms, median) | guard share |",
        "|---|---|---|---|---|---|",
        f"| {row['env']} | {row['batch']} | 64 | {guard_us:.1f} | {loop_ms:.2f} | {share:.3f}% |",
        "",
        "Command: `python benchmarks/finite_guard.py " + " ".join(sys.argv[1:]) + "`",
        "",
    ]
    (args.out / "table.md").write_text("\n".join(table))
    print("\n".join(table))


if __name__ == "__main__":
    main()
