"""Where LAPAL's overhead over the compiled SAC step goes: in-step reward vs discriminator updates.

Usage::

    python benchmarks/relabel_overhead.py [--env HalfCheetah-v5] [--repeats 20] [--updates 50]

Times in turn (round robin, one process) four steps built as in ``benchmarks/throughput.py``:
``full`` (the ``lapal`` step: in-step discriminator reward and one compiled discriminator
update per 32 SAC updates), ``eager_disc_updates`` (the same with the discriminator
updates run eagerly, uncompiled), ``no_disc_updates`` (the ``full``
step called with frames=0, so no discriminator update is ever due: the in-step reward
only) and ``fast_sac`` (the compiled SAC step on the batch's own reward). Prints each
one's median updates/s and the median over repeats of the extra time per update
relative to ``fast_sac``, and appends them to ``--csv``. The default block of 64
updates holds exactly two discriminator updates.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
import throughput as T


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    parser.add_argument("--env", default="HalfCheetah-v5", choices=list(T.DIMS))
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--updates", type=int, default=64, help="updates per timed block")
    parser.add_argument("--stored", type=int, default=50_000)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument(
        "--csv", type=Path, default=Path(__file__).parent / "throughput" / "relabel_overhead.csv"
    )
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    obs_dim, act_dim = T.DIMS[args.env]
    data = T.random_transitions(args.stored, obs_dim, T.LATENT_DIM, act_dim)
    step, _, _ = T.imitation_step(
        "lapal", obs_dim, act_dim, compile=True, cells=(256, 256), buffer_data=data
    )
    full = T.on_schedule(step)
    eager_step, _, _ = T.imitation_step(
        "lapal",
        obs_dim,
        act_dim,
        compile=True,
        cells=(256, 256),
        buffer_data=data,
        compile_discriminator=False,
    )

    def no_disc_updates(n: int) -> None:
        for _ in range(n):
            step(0)  # frames=0: no discriminator update is due

    runs = {
        "full": full,
        "eager_disc_updates": T.on_schedule(eager_step),
        "no_disc_updates": no_disc_updates,
        "fast_sac": T.update_fn("fast_sac", obs_dim, act_dim, (256, 256), args.stored),
    }
    for fn in runs.values():
        fn(30)  # compile and warm up
    rates: dict[str, list[float]] = {k: [] for k in runs}
    for _ in range(args.repeats):
        for name, fn in runs.items():
            t0 = time.perf_counter()
            fn(args.updates)
            rates[name].append(args.updates / (time.perf_counter() - t0))
    print(f"{args.env} dims, {args.repeats} x {args.updates} updates, round robin:")
    rows = T.read_csv(args.csv)
    stamp = time.strftime("%Y-%m-%dT%H:%M:%S")
    for name, values in rates.items():
        extra = statistics.median(b / a - 1 for a, b in zip(values, rates["fast_sac"], strict=True))
        print(
            f"  {name}: {statistics.median(values):.1f} updates/s, "
            f"{100 * extra:+.1f}% time per update vs fast_sac"
        )
        rows.append(
            {
                "time": stamp,
                "env_dims": args.env,
                "config": name,
                "repeats": args.repeats,
                "updates": args.updates,
                "updates_per_s": round(statistics.median(values), 2),
                "extra_time_vs_fast_sac": round(extra, 4),
            }
        )
    args.csv.parent.mkdir(parents=True, exist_ok=True)
    T.write_csv(args.csv, rows)


if __name__ == "__main__":
    main()
