"""SAC updates/s: the LAPAL loop vs a plain TorchRL SAC loop on the same task, in one run.

Both loops sample a batch of 256 from a filled replay buffer and take one SAC step
with TorchRL's ``SACLoss`` (paper sizes: actor 3x256, twin critics 2x256) through
:class:`~torchrl_lapal.trainers.SACUpdater`. The LAPAL loop additionally runs the
:class:`~torchrl_lapal.trainers.AdversarialRewardUpdater` on every batch: re-encoding
the env actions with the frozen CVAE encoder, relabelling rewards with the current
discriminator, and discriminator updates on the configured schedule (at UTD 1, one
per ``disc_every_frames`` SAC updates). Loops are timed alternately, ``--repeats``
times each, and the median is reported.

Usage::

    python benchmarks/update_throughput.py --joints 10 --repeats 3 --updates 300
"""

from __future__ import annotations

import argparse
import csv
import statistics
import time
from pathlib import Path

import torch
from tensordict import TensorDict
from torchrl.data import Bounded, LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import Compose
from torchrl.objectives import SACLoss

from torchrl_lapal import (
    ActionCVAE,
    Discriminator,
    DiscriminatorLoss,
    DiscriminatorReward,
    LatentActionTransform,
)
from torchrl_lapal.modules.sac import make_sac_actor, make_sac_critic
from torchrl_lapal.trainers import AdversarialRewardUpdater, SACUpdater

ROOT = Path(__file__).resolve().parents[1]


def filled_buffer(
    n: int, obs: int, act: int, env_act: int | None, batch: int
) -> TensorDictReplayBuffer:
    data = {
        "observation": torch.randn(n, obs),
        "action": torch.rand(n, act) * 2 - 1,
        ("next", "observation"): torch.randn(n, obs),
        ("next", "reward"): torch.randn(n, 1),
        ("next", "done"): torch.zeros(n, 1, dtype=torch.bool),
        ("next", "terminated"): torch.zeros(n, 1, dtype=torch.bool),
    }
    if env_act is not None:
        data["next", "env_action"] = torch.rand(n, env_act) * 2 - 1
    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(n), batch_size=batch)
    rb.extend(TensorDict(data, batch_size=[n]))
    return rb


def sac_step(obs: int, act: int) -> SACUpdater:
    spec = Bounded(-1, 1, shape=(act,))
    loss = SACLoss(make_sac_actor(obs, spec), make_sac_critic(obs, act), action_spec=spec)
    loss.make_value_estimator(gamma=0.99)
    return SACUpdater(loss)


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--joints", type=int, default=10)
    p.add_argument("--latent-dim", type=int, default=4)
    p.add_argument("--updates", type=int, default=300)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--disc-every", type=int, nargs="+", default=[16, 256])
    p.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "throughput_arm_reach")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    n_act, n_obs, n_lat, batch = args.joints, 2 * args.joints + 6, args.latent_dim, 256

    plain_rb = filled_buffer(100_000, n_obs, n_act, None, batch)
    plain = sac_step(n_obs, n_act)

    def plain_loop(k: int) -> None:
        for _ in range(k):
            plain(plain_rb.sample())

    lapal_rb = filled_buffer(100_000, n_obs, n_lat, n_act, batch)
    lapal = sac_step(n_obs, n_lat)
    cvae = ActionCVAE(n_obs, n_act, latent_dim=n_lat).requires_grad_(False)
    disc = Discriminator(n_obs, n_lat)
    expert_rb = TensorDictReplayBuffer(storage=LazyTensorStorage(3200), batch_size=batch)
    expert_rb.extend(
        TensorDict(
            observation=torch.randn(3200, n_obs), action=torch.rand(3200, n_act), batch_size=[3200]
        )
    )
    loops = {"plain TorchRL SAC": plain_loop}
    for every in args.disc_every:
        updater = AdversarialRewardUpdater(
            DiscriminatorLoss(disc, action_encoder=cvae),
            torch.optim.Adam(disc.parameters(), 3e-4),
            expert_rb,
            Compose(
                LatentActionTransform(cvae, decode=False),
                DiscriminatorReward(disc, action_key="latent_action"),
            ),
            update_every_frames=every,
            agent_action_key=("next", "env_action"),
        )

        def lapal_loop(k: int, updater=updater) -> None:
            frames = updater.num_updates * updater.update_every_frames
            for _ in range(k):
                frames += 1  # UTD 1: one env frame per SAC update
                lapal(updater(lapal_rb.sample(), frames))

        loops[f"LAPAL (disc every {every} frames)"] = lapal_loop

    for loop in loops.values():
        loop(20)  # warm-up
    times: dict[str, list[float]] = {k: [] for k in loops}
    for _ in range(args.repeats):
        for name, loop in loops.items():
            t0 = time.perf_counter()
            loop(args.updates)
            times[name].append(args.updates / (time.perf_counter() - t0))
    base = statistics.median(times["plain TorchRL SAC"])
    args.out.mkdir(parents=True, exist_ok=True)
    rows = [
        {
            "loop": k,
            "updates_per_s_median": round(statistics.median(v), 1),
            "runs": " ".join(f"{x:.1f}" for x in v),
            "ratio_vs_plain": round(statistics.median(v) / base, 3),
        }
        for k, v in times.items()
    ]
    with open(args.out / "results.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    lines = [
        f"SAC updates/s on ArmReach-{args.joints} dims (obs {n_obs}, action {n_act}, latent {n_lat}), batch {batch}, "
        f"{args.threads} torch threads, torch {torch.__version__}, median of {args.repeats} x {args.updates} updates.",
        "",
        "| loop | updates/s (median) | runs | ratio vs plain |",
        "|---|---|---|---|",
        *[
            f"| {r['loop']} | {r['updates_per_s_median']} | {r['runs']} | {r['ratio_vs_plain']} |"
            for r in rows
        ],
        "",
        f"Command: `python benchmarks/update_throughput.py --joints {args.joints} --repeats {args.repeats} "
        f"--updates {args.updates} --threads {args.threads} --disc-every {' '.join(map(str, args.disc_every))}`",
    ]
    (args.out / "table.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
