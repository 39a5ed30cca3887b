"""
Running ``examples/lapal_sac.py``
=================================

``examples/lapal_sac.py`` is the end-to-end job: expert -> demonstrations -> CVAE
pre-training -> adversarial imitation with SAC -> evaluation. This tutorial shows
its configuration (a Hydra config, ``examples/configs/lapal_sac.yaml``), where its outputs go, how to switch on
wandb, and a small GAIL vs LAPAL comparison. Budgets are tiny so that it runs in a
few minutes; the defaults (``python examples/lapal_sac.py``) take about four and a half minutes
on their own.
"""

# %%
# Options
# -------
# The config is grouped (``env``, ``collector``, ``cvae``, ``discriminator``, ``sac``,
# ``eval``, ``compute``, ``logger``, ``run``, ...); every option is a Hydra override
# ``group.key=value`` and ``--help`` lists them with defaults and help. ``env=<preset>``
# picks a file of ``examples/configs/env/``; ``--multirun seed=0,1,2`` sweeps seeds.
# Unknown keys and wrong types are errors, so a typo never silently falls back to a
# default, and values that cannot work (``collector.num_envs=0``) are refused by name.

import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path.cwd()
while not (ROOT / "examples" / "lapal_sac.py").is_file():  # the docs build runs in docs/
    ROOT = ROOT.parent
SCRIPT = ROOT / "examples" / "lapal_sac.py"


def lapal_sac(*args: str) -> subprocess.CompletedProcess:
    """Runs the example script and returns the finished process."""
    proc = subprocess.run(
        [sys.executable, str(SCRIPT), *args], capture_output=True, text=True, cwd=ROOT
    )
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr[-3000:])
    return proc


help_text = lapal_sac("--help").stdout
print(
    "\n".join(
        line
        for line in help_text.splitlines()
        if line.strip().startswith(
            ("algo=", "mode=", "env.name=", "collector.total_frames=", "logger.backend=")
        )
    )
)

# %%
# A small run
# -----------
# A budget small enough for a tutorial: ArmReach with 6 joints, 3,000 env frames,
# small networks and no ``torch.compile`` (compiling pays off only on longer runs).

TINY = [
    "env=ArmReach-6",
    "demos.num=32",
    "collector.total_frames=3000",
    "collector.init_random_frames=1000",
    "cvae.iterations=800",
    "eval.every_frames=1000",
    "eval.episodes=16",
    "sac.actor_cells=[64,64]",
    "sac.critic_cells=[64,64]",
    "compute.compile=false",
    "run.progress=false",
]
runs = Path(tempfile.mkdtemp())
proc = lapal_sac(*TINY, f"run.dir={runs}", "run.name=lapal")
print(proc.stdout[-1200:])

# %%
# Where the outputs go
# --------------------
# Each run writes ``<run.dir>/<run.name>/`` (default name
# ``<env>__<algo>__<seed>__<time>``): the resolved config, the cached
# demonstrations, the evaluation curve, TorchRL's CSV logs, the learning-curve plot,
# an atomic checkpoint written at every evaluation together with the filled part of
# the replay buffer (``replay/``; ``run.resume=true`` continues from both) and
# ``summary.json``.

run = runs / "lapal"
for path in sorted(run.rglob("*")):
    if path.is_file() and "demos" not in path.parts:
        print(path.relative_to(run))

# %%
summary = json.loads((run / "summary.json").read_text())
{
    k: summary[k]
    for k in ("algo", "mode", "env_frames", "sac_updates", "final_return", "normalized_return")
}

# %%
# ``eval.csv`` holds one row per evaluation; ``learning_curve.png`` is drawn from it.

print((run / "eval.csv").read_text())

import matplotlib.pyplot as plt

fig, ax = plt.subplots(figsize=(6, 3.5))
ax.imshow(plt.imread(run / "learning_curve.png"))
ax.axis("off")

# %%
# wandb
# -----
# ``logger.backend=wandb`` logs the same scalars to Weights & Biases; ``logger.wandb_mode=offline``
# writes the run under the run folder, to be synced later with ``wandb sync``.

proc = lapal_sac(
    *TINY,
    "collector.total_frames=1500",
    f"run.dir={runs}",
    "run.name=wandb",
    "logger.backend=wandb",
    "logger.wandb_mode=offline",
)
print(sorted(p.name for p in (runs / "wandb" / "wandb").glob("offline-run-*")))

# %%
# GAIL vs LAPAL
# -------------
# ``algo=gail`` runs the same code without the latent space: the policy, critic and
# discriminator act on the 6 joint velocities directly. ``mode=task_aware`` would
# train the encoder and decoder during imitation (see the concepts page).

lapal_sac(*TINY, f"run.dir={runs}", "run.name=gail", "algo=gail")

from torchrl_lapal.viz import read_eval_csv

fig, ax = plt.subplots(figsize=(6, 3.5))
for name in ("lapal", "gail"):
    rows = read_eval_csv(runs / name / "eval.csv")
    ax.plot(rows["env_frames"], rows["normalized_return"], marker="o", label=name)
ax.set_xlabel("env frames")
ax.set_ylabel("normalized return")
ax.legend()
fig.tight_layout()

# %%
# One seed and 3,000 frames say little about which method is better; the
# benchmarks (``benchmarks/arm_reach_table.py``, ``benchmarks/imitation.py``) run
# several seeds at equal budgets, and the results page shows what they found.
