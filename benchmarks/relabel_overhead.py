"""Where LAPAL's overhead over the compiled SAC step goes: in-step reward vs discriminator updates.

Usage::

    python benchmarks/relabel_overhead.py [--env HalfCheetah-v5] [--repeats 20] [--updates 50]

Times in turn (round robin, one process) three steps built as in ``benchmarks/throughput.py``:
``full`` (the ``lapal`` step: in-step discriminator reward and one discriminator update per
32 SAC updates), ``no_disc_updates`` (the same step called with frames=0, so no
discriminator update is ever due: the in-step reward only) and ``fast_sac`` (the
compiled SAC step on the batch's own reward). Prints each one's median updates/s and
the median over repeats of the extra time per update relative to ``fast_sac``.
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
    parser.add_argument("--updates", type=int, default=50)
    parser.add_argument("--stored", type=int, default=50_000)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    obs_dim, act_dim = T.DIMS[args.env]
    data = T.random_transitions(args.stored, obs_dim, T.LATENT_DIM, act_dim)
    step, _, _ = T.imitation_step(
        "lapal", obs_dim, act_dim, compile=True, cells=(256, 256), buffer_data=data
    )
    frames = [0]

    def full(n: int) -> None:
        for _ in range(n):
            frames[0] += T.NUM_ENVS
            step(frames[0])

    def no_disc_updates(n: int) -> None:
        for _ in range(n):
            step(0)  # frames=0: no discriminator update is due

    runs = {
        "full": full,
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
    for name, values in rates.items():
        extra = statistics.median(b / a - 1 for a, b in zip(values, rates["fast_sac"], strict=True))
        print(
            f"  {name}: {statistics.median(values):.1f} updates/s, "
            f"{100 * extra:+.1f}% time per update vs fast_sac"
        )


if __name__ == "__main__":
    main()
