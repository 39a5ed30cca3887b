"""Ablation of the compiled LAPAL step: what each of its kernel-level choices is worth.

Usage::

    python benchmarks/step_ablation.py                    # both dims, ~10 min on 2 CPU cores
    python benchmarks/step_ablation.py --envs Humanoid-v5 --repeats 20

Builds the task-agnostic LAPAL step of ``benchmarks/throughput.py`` (``lapal``) several
times in one process, each with one choice undone, and times them in turn (round
robin, ``--repeats`` x ``--updates`` updates each). Variants:

- ``current``: the step as the library runs it;
- ``sleef_tanh``: ``decompose_tanh=False`` (Sleef's vectorised ``tanh``) for the SAC step
  and the discriminator update;
- ``addmm_bias``: the bias inside the GEMMs (``F.linear`` / ``baddbmm``) in the SAC
  networks and the discriminator, instead of ``torchrl_lapal.modules.functional.linear``'s
  matmul plus separate bias add: Inductor then emits ``addmm``, which copies the broadcast
  bias into each output first;
- ``obs_x_weight`` / ``weight_x_obs``: the critics' first-layer GEMM always as
  ``obs @ W^T`` (its weight gradient comes out transposed and Adam reads it across the
  rows) / always as ``W @ obs^T`` (the hidden activations come out transposed);
  ``current`` picks the second when the observation has more features than the batch
  has rows (Humanoid), the first otherwise;
- ``all_undone``: ``sleef_tanh``, ``addmm_bias`` and ``obs_x_weight`` together (the
  discriminator update stays compiled in every variant).

The undone variants swap the alternative formulation in on their own loss/discriminator
instance only (subclasses whose methods see the alternative helper functions), so every
variant compiles its own graph. Prints per-variant medians and, for each variant, the
median over repeats of its rate divided by ``current``'s in the same repeat; writes
``ablation.csv`` and ``ablation.md`` under ``--out``.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
import types
from pathlib import Path

import torch
import torch.nn.functional as F

sys.path.insert(0, str(Path(__file__).resolve().parent))
import throughput as T

import torchrl_lapal.objectives.sac as sac_module

VARIANTS = ("current", "sleef_tanh", "addmm_bias", "obs_x_weight", "weight_x_obs", "all_undone")
# throughput.py's dims, and the default job's env (examples/lapal_sac.py: ArmReach-10)
DIMS = {**T.DIMS, "ArmReach-10": (26, 10)}


# ---- the alternative formulations ------------------------------------------------------------
def _addmm_mlp(params, x, activations):
    n = len(params) // 2
    for i in range(n):
        x = F.linear(x, params[2 * i], params[2 * i + 1])
        if i < n - 1:
            x = activations[i](x)
    return x


def _baddbmm_tail(params, h0, action, action_weight, activations):
    x = h0 + torch.matmul(action, action_weight.transpose(1, 2))
    n = len(params) // 2
    for i in range(1, n):
        x = torch.baddbmm(params[2 * i + 1].unsqueeze(1), activations[i - 1](x), params[2 * i].mT)
    return x.squeeze(-1)


def _obs_x_weight(self, critic_params, obs):
    w0 = critic_params[0][..., : self._obs_dim]
    h = torch.matmul(obs, w0.flatten(0, 1).T)
    return h.unflatten(-1, w0.shape[:2]).transpose(0, 1) + critic_params[1].unsqueeze(1)


def _weight_x_obs(self, critic_params, obs):
    w0 = critic_params[0][..., : self._obs_dim]
    h = torch.matmul(w0.flatten(0, 1), obs.mT)
    return h.unflatten(0, w0.shape[:2]).transpose(1, 2) + critic_params[1].unsqueeze(1)


def _addmm_discriminator_forward(self, observation, action):
    dtype = next(self.parameters()).dtype
    logits = self.net(torch.cat([observation.to(dtype), action.to(dtype)], -1))
    if self.logit_clip is not None:
        logits = self.logit_clip * torch.tanh(logits / self.logit_clip)
    return logits


def _with_globals(cls, names, **replacements):
    """Copies of ``cls``'s methods ``names`` that see ``replacements`` as module globals."""
    scope = dict(sac_module.__dict__, **replacements)
    out = {}
    for name in names:
        f = getattr(cls, name)
        out[name] = types.FunctionType(f.__code__, scope, f.__name__, f.__defaults__, f.__closure__)
        out[name].__kwdefaults__ = f.__kwdefaults__
    return out


def build(variant: str, obs_dim: int, act_dim: int, stored: int):
    data = T.random_transitions(stored, obs_dim, T.LATENT_DIM, act_dim)
    step, _, _ = T.imitation_step(
        "lapal", obs_dim, act_dim, compile=True, cells=(256, 256), buffer_data=data
    )
    updater = step.sac_step
    loss = updater.loss
    methods: dict = {}
    if variant in ("addmm_bias", "all_undone"):
        methods.update(
            _with_globals(
                sac_module.FastSACLoss,
                ("_loc_scale", "_critic_ensemble", "functional_losses"),
                mlp_forward=_addmm_mlp,
                _ensemble_tail=_baddbmm_tail,
            )
        )
        disc = updater.reward_fn.__self__.discriminator
        disc.__class__ = type(
            "AddmmDiscriminator", (type(disc),), {"forward": _addmm_discriminator_forward}
        )
    if variant in ("obs_x_weight", "all_undone"):
        methods["_critic_obs_part"] = _obs_x_weight
    if variant == "weight_x_obs":
        methods["_critic_obs_part"] = _weight_x_obs
    if methods:
        loss.__class__ = type(f"{variant}_loss", (type(loss),), methods)
    if variant in ("sleef_tanh", "all_undone"):
        updater.decompose_tanh = False
        step.adversarial.decompose_tanh = False
    return T.on_schedule(step)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    parser.add_argument("--envs", nargs="+", default=list(T.DIMS), choices=list(DIMS))
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--updates", type=int, default=50, help="updates per timed block")
    parser.add_argument("--stored", type=int, default=50_000)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--out", default="benchmarks/throughput")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    variants = ["current"] + [v for v in args.variants if v != "current"]
    rows = []
    for env_id in args.envs:
        obs_dim, act_dim = DIMS[env_id]
        runs = {}
        for v in variants:
            t0 = time.perf_counter()
            runs[v] = build(v, obs_dim, act_dim, args.stored)
            runs[v](30)  # compile and warm up
            print(f"[{env_id}] {v}: built in {time.perf_counter() - t0:.1f} s", flush=True)
        rates: dict[str, list[float]] = {v: [] for v in variants}
        for _ in range(args.repeats):
            for v in variants:
                t0 = time.perf_counter()
                runs[v](args.updates)
                rates[v].append(args.updates / (time.perf_counter() - t0))
        for v in variants:
            ratio = statistics.median(
                a / b for a, b in zip(rates[v], rates["current"], strict=True)
            )
            rows.append(
                {
                    "env_dims": env_id,
                    "variant": v,
                    "updates_per_s_median": round(statistics.median(rates[v]), 1),
                    "ratio_to_current_median": round(ratio, 3),
                    "repeats": args.repeats,
                    "updates_per_repeat": args.updates,
                }
            )
            print(
                f"[{env_id}] {v}: {rows[-1]['updates_per_s_median']} updates/s, x{ratio:.3f} of current"
            )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    T.write_csv(out / "ablation.csv", rows)
    lines = [
        "# Compiled LAPAL step: ablation\n",
        f"Machine: {platform.machine()}, {os.cpu_count()} CPU cores, {args.threads} torch threads, "
        f"torch {torch.__version__}, device cpu. "
        f"Command: `{' '.join(sys.argv)}`. Median over {args.repeats} round-robin repeats of "
        f"{args.updates} updates; the ratio is the median of each repeat's rate over `current`'s.\n",
        "| variant | " + " | ".join(f"{e} dims" for e in args.envs) + " |",
        "|---|" + "---|" * len(args.envs),
    ]
    for v in variants:
        cells = []
        for e in args.envs:
            r = next(r for r in rows if r["env_dims"] == e and r["variant"] == v)
            cells.append(f"{r['updates_per_s_median']:.0f} (x{r['ratio_to_current_median']:.3f})")
        lines.append(f"| `{v}` | " + " | ".join(cells) + " |")
    (out / "ablation.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
