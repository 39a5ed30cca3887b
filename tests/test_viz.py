"""``torchrl_lapal.viz.render_episodes``: headless MuJoCo frames and a GIF, side by side."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# In a fresh process: MuJoCo picks its GL backend at import, and EGL must be chosen first.
SCRIPT = """
import sys
import torch
from PIL import Image
from torchrl.data import Bounded
from torchrl_lapal.envs import make_base_env
from torchrl_lapal.modules.sac import make_sac_actor
from torchrl_lapal.viz import render_episodes

env = lambda: make_base_env("HalfCheetah-v5", env_kwargs={"render_mode": "rgb_array"})
torch.manual_seed(0)
a, b = (make_sac_actor(17, Bounded(-1, 1, shape=(6,)), num_cells=(8,)) for _ in range(2))
grid, gif = render_episodes(
    {"a": (env(), a), "b": (env(), b)}, sys.argv[1], max_steps=12, snapshot_steps=(0, 5, 10),
    gif_every=4, gif_size=32,
)
print(Image.open(grid).size, Image.open(gif).n_frames)
"""


def test_render_episodes_writes_a_frame_grid_and_a_gif(tmp_path):
    pytest.importorskip("mujoco")
    env = {**os.environ, "MUJOCO_GL": "egl"}
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (tmp_path / "frames.png").stat().st_size > 1000
    size, frames = proc.stdout.split(")")
    width, height = (int(v) for v in size.strip("( ").split(","))
    assert width > height  # one row per policy, three snapshot columns
    assert int(frames) >= 3  # an animation: every 4th of the episode's 12-13 frames
