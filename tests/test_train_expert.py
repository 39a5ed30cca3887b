"""``examples/train_expert.py`` and ``examples/make_demos.py`` with tiny budgets."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from torchrl_lapal.data import load_demonstrations

ROOT = Path(__file__).resolve().parents[1]


def _expert_script(tmp_path, *args):
    cmd = [
        sys.executable,
        str(ROOT / "examples" / "train_expert.py"),
        "env=HalfCheetah-v5",
        "collector.init_random_frames=200",
        "collector.frames_per_batch=200",
        "eval.every_frames=400",
        "eval.episodes=1",
        "eval.final_episodes=2",
        "env.max_episode_steps=50",
        "sac.cells=[16,16]",
        "sac.batch_size=32",
        "compute.compile=false",
        "run.progress=false",
        f"run.out_dir={tmp_path / 'expert'}",
        *args,
    ]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=ROOT)


def test_train_expert_writes_a_loadable_expert_and_resumes(tmp_path):
    proc = _expert_script(tmp_path, "collector.total_frames=400")
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = tmp_path / "expert"
    meta = json.loads((out / "expert.json").read_text())
    for key in ("env", "env_kwargs", "training_frames", "wall_s", "seed", "return_mean", "command"):
        assert key in meta
    assert meta["training_frames"] == 400 and meta["episodes"] == 2
    from torchrl_lapal.data import load_policy

    expert = load_policy(out / "expert")  # the saved weights are the best policy's
    best = load_policy(out / "best")
    assert all(torch.equal(a, b) for a, b in zip(expert.parameters(), best.parameters()))
    again = _expert_script(tmp_path, "collector.total_frames=400")  # refuses to overwrite a run
    assert again.returncode != 0 and "run.resume=true" in again.stderr
    resumed = _expert_script(tmp_path, "collector.total_frames=800", "run.resume=true")
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert "resumed at 400 env frames" in resumed.stdout
    # The first run's 400 transitions came back with the checkpoint (nothing re-collected).
    assert "replay buffer restored: 400 transitions" in resumed.stdout
    assert json.loads((out / "replay" / "meta.json").read_text())["length"] == 800
    rows = (out / "eval.csv").read_text().strip().splitlines()
    assert [int(r.split(",")[0]) for r in rows[1:]] == [400, 800]
    assert json.loads((out / "expert.json").read_text())["training_frames"] == 800
    assert (out / "learning_curve.png").stat().st_size > 1000


def _make_demos(expert: Path, out: Path, *args: str):
    cmd = [
        sys.executable,
        str(ROOT / "examples" / "make_demos.py"),
        "env=HalfCheetah-v5",
        f"env.expert_path={expert}",
        "num=3",
        "num_envs=2",
        "env.max_episode_steps=30",
        f"out_dir={out}",
        *args,
    ]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=ROOT)


def test_make_demos_writes_validated_demonstrations(tmp_path, cheetah_expert):
    made = _make_demos(cheetah_expert, tmp_path / "a", "seed=5")
    assert made.returncode == 0, made.stderr[-3000:]
    a = load_demonstrations(tmp_path / "a")
    assert a.batch_size[0] == 3 * 30 and int(a["episode"].max()) == 2
    info = json.loads((tmp_path / "a" / "demonstrations.json").read_text())
    assert info["env_kwargs"] == {} and info["num_episodes"] == 3  # metadata sits at top level
    assert info["expert_metadata"]["env"] == "HalfCheetah-v5"
    again = _make_demos(cheetah_expert, tmp_path / "a", "seed=5")
    assert again.returncode != 0 and "already holds" in again.stderr


def test_demonstrations_are_reproducible_from_the_env_seed():
    """What make_demos.py relies on, in-process: same seed, same tensors; another seed differs."""
    pytest.importorskip("mujoco")
    from torchrl.data import Bounded

    from torchrl_lapal.data import collect_demonstrations
    from torchrl_lapal.envs import make_base_env
    from torchrl_lapal.modules.sac import make_sac_actor

    torch.manual_seed(0)
    actor = make_sac_actor(17, Bounded(-1, 1, shape=(6,)), num_cells=(16,))

    def demos(seed):
        env = make_base_env("HalfCheetah-v5", num_envs=2, seed=seed)
        return collect_demonstrations(env, actor, 2, max_steps=10)

    a, b, c = demos(5), demos(5), demos(6)
    assert a.batch_size[0] == 20
    assert torch.equal(a["observation"], b["observation"]) and torch.equal(a["action"], b["action"])
    assert not torch.equal(a["observation"], c["observation"])


@pytest.mark.slow  # the same through the script: three make_demos processes (about 15 s)
def test_make_demos_is_reproducible_from_its_seed(tmp_path, cheetah_expert):
    for name, seed in (("a", 5), ("b", 5), ("c", 6)):
        made = _make_demos(cheetah_expert, tmp_path / name, f"seed={seed}")
        assert made.returncode == 0, made.stderr[-3000:]
    a, b, c = (load_demonstrations(tmp_path / n) for n in "abc")
    assert torch.equal(a["observation"], b["observation"]) and torch.equal(a["action"], b["action"])
    assert not torch.equal(a["observation"], c["observation"])


def test_fixed_horizon_kwargs_for_terminating_envs():
    sys.path.insert(0, str(ROOT / "examples"))
    from make_demos import default_env_kwargs

    assert default_env_kwargs("Walker2d-v5") == {"terminate_when_unhealthy": False}
    assert default_env_kwargs("Humanoid-v5") == {"terminate_when_unhealthy": False}
    assert default_env_kwargs("HalfCheetah-v5") == {}


def test_train_expert_confirms_the_target_before_stopping(tmp_path):
    """A target reached by the few-episode evaluation is re-checked over final_episodes."""
    proc = _expert_script(tmp_path, "collector.total_frames=800", "eval.target_return=-1e9")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "400 frames: target check over 2 episodes" in proc.stdout
    meta = json.loads((tmp_path / "expert" / "expert.json").read_text())
    assert meta["stopped_at_target"] and meta["training_frames"] == 400
    assert json.loads((tmp_path / "expert" / "best.json").read_text())["episodes"] == 2
    # Killed after the targets were met but before the final evaluation: a resume finishes.
    for name in ("expert.pt", "expert.json"):
        (tmp_path / "expert" / name).unlink()
    resumed = _expert_script(
        tmp_path, "collector.total_frames=800", "eval.target_return=-1e9", "run.resume=true"
    )
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert "met the targets over 2 episodes: finishing without more training" in resumed.stdout
    again = json.loads((tmp_path / "expert" / "expert.json").read_text())
    assert again["training_frames"] == 400 and again["stopped_at_target"]
