"""Fault injection: bad values from the env, the demos and a restored replay buffer."""

from __future__ import annotations

import shutil

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import Transform, TransformedEnv

from torchrl_lapal import ArmReachEnv, ArmReachExpert
from torchrl_lapal.data import (
    DemonstrationError,
    NonFiniteError,
    load_demonstrations,
    load_replay_buffer,
    restore_replay,
    save_demonstrations,
    save_replay_buffer,
)
from torchrl_lapal.trainers import OffPolicyLoop, make_collector


class _Poison(Transform):
    """Writes ``value`` into one sub-env's observation at one step (counted per env step)."""

    def __init__(self, env_index: int, at_step: int, value: float) -> None:
        super().__init__(in_keys=["observation"], out_keys=["observation"])
        self.env_index, self.at_step, self.value, self.steps = env_index, at_step, value, 0

    def _step(self, tensordict, next_tensordict):
        self.steps += 1
        if self.steps == self.at_step:
            obs = next_tensordict["observation"].clone()
            obs[self.env_index, 0] = self.value
            next_tensordict["observation"] = obs
        return next_tensordict

    def _reset(self, tensordict, tensordict_reset):
        return tensordict_reset


def _random_actor(env):
    class Uniform(torch.nn.Module):
        def forward(self, obs):
            return torch.rand(*obs.shape[:-1], env.action_spec.shape[-1]) * 2 - 1

    return TensorDictModule(Uniform(), in_keys=["observation"], out_keys=["action"])


@pytest.mark.parametrize("value", [float("nan"), float("inf"), 1e30])
def test_a_bad_observation_from_one_sub_env_stops_the_loop_before_any_checkpoint(value):
    env = TransformedEnv(
        ArmReachEnv(3, batch_size=[4], seed=0), _Poison(2, at_step=21, value=value)
    )
    collector = make_collector(
        env,
        _random_actor(env),
        frames=0,
        total_frames=512,
        frames_per_batch=64,
        init_random_frames=0,
        resumed=False,
    )
    checkpoints = []
    loop = OffPolicyLoop(
        collector,
        lambda data: None,
        lambda frames: TensorDict({"loss": torch.tensor(0.0)}),
        lambda loop: checkpoints.append(loop.frames),
        frames=0,
        total_frames=512,
        utd=1.0,
        eval_every_frames=64,
        progress=False,
    )
    with pytest.raises(NonFiniteError) as err:
        loop.run()
    # 16 steps per batch of 4 envs: env step 21 is the 5th step of the second batch, and the
    # poisoned next-observation is also the observation of the step after it.
    message = str(err.value)
    assert (
        "after 64 env frames" in message and "'next.observation' at batch index (2, 4)" in message
    )
    assert checkpoints == [64]  # the first batch was fine; nothing after the bad one


def test_non_finite_losses_stop_the_loop():
    env = ArmReachEnv(3, batch_size=[4], seed=0)
    collector = make_collector(
        env,
        _random_actor(env),
        frames=0,
        total_frames=256,
        frames_per_batch=64,
        init_random_frames=0,
        resumed=False,
    )
    loop = OffPolicyLoop(
        collector,
        lambda data: None,
        lambda frames: TensorDict({"loss_qvalue": torch.tensor(float("nan"))}),
        lambda loop: pytest.fail("evaluated after a NaN loss"),
        frames=0,
        total_frames=256,
        utd=1.0,
        eval_every_frames=64,
        progress=False,
    )
    with pytest.raises(NonFiniteError, match=r"update at 64 env frames: 'loss_qvalue'"):
        loop.run()


def test_huge_values_in_demonstrations_are_refused(tmp_path, arm_demos):
    bad = arm_demos.clone()
    bad["next", "reward"][7, 0] = 1e30
    with pytest.raises(DemonstrationError, match=r"1e\+30"):  # never written
        save_demonstrations(bad, tmp_path / "refused")
    save_demonstrations(arm_demos, tmp_path / "demos")
    shutil.rmtree(tmp_path / "demos" / "data")  # the tensors replaced behind the metadata
    bad.memmap(tmp_path / "demos" / "data")
    with pytest.raises(
        DemonstrationError, match=r"'next.reward' at batch index \(7,\) holds 1e\+30"
    ):
        load_demonstrations(tmp_path / "demos")


def test_a_restored_replay_segment_with_nan_stops_the_resume(tmp_path):
    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(32))
    rb.extend(TensorDict({"observation": torch.randn(8, 3)}, [8]))
    save_replay_buffer(rb, tmp_path / "replay", frames=8)
    rb.extend(TensorDict({"observation": torch.randn(8, 3)}, [8]))
    save_replay_buffer(rb, tmp_path / "replay", frames=16)  # the second write is a segment
    segment = sorted((tmp_path / "replay").glob("seg*"))[-1]
    from tensordict import TensorDict as TD

    rows = TD.load_memmap(segment).to_tensordict()
    rows["observation"][3, 1] = float("nan")
    rows.memmap(segment, num_threads=0, existsok=True)
    # saved that way (its checksum agrees): only the value check can catch it
    import json

    from torchrl_lapal.data.replay_io import _tensors_digest

    meta = json.loads((tmp_path / "replay" / "meta.json").read_text())
    meta["segments"][-1]["sha256"] = _tensors_digest(TD.load_memmap(segment))
    (tmp_path / "replay" / "meta.json").write_text(json.dumps(meta))
    fresh = TensorDictReplayBuffer(storage=LazyTensorStorage(32))
    with pytest.raises(NonFiniteError, match=r"'observation' at batch index \(3,\) holds nan"):
        restore_replay(fresh, tmp_path / "replay", frames=16)
    assert len(fresh) == 0  # nothing half-loaded is trained on
    with pytest.raises(NonFiniteError):
        load_replay_buffer(fresh, tmp_path / "replay", frames=16)


def test_malformed_demonstration_metadata_is_a_demonstration_error(tmp_path, arm_demos):
    save_demonstrations(arm_demos, tmp_path / "demos")
    meta_file = tmp_path / "demos" / "demonstrations.json"
    good = meta_file.read_text()
    for content, message in (
        (b"[1, 2]", "must be a JSON object, got a list"),
        (b"\xff\xfe{}", "not UTF-8"),
        (b"{", "not valid JSON"),
    ):
        meta_file.write_bytes(content)
        with pytest.raises(DemonstrationError, match=message):
            load_demonstrations(tmp_path / "demos")
    import json

    meta = json.loads(good)
    del meta["sha256"]["action"]  # a file without its checksums cannot be verified
    meta_file.write_text(json.dumps(meta))
    with pytest.raises(DemonstrationError, match=r"no SHA-256 checksum for \['action'\]"):
        load_demonstrations(tmp_path / "demos")


def test_cached_demonstrations_must_fit_the_env_before_any_training(tmp_path, arm_demos):
    from torchrl_lapal.data import load_or_collect_demonstrations

    save_demonstrations(arm_demos, tmp_path / "demos")  # 10-joint arm demos
    with pytest.raises(DemonstrationError, match="'observation' has dimension 26, expected 14"):
        load_or_collect_demonstrations(tmp_path / "demos", ArmReachEnv(4), None, 1, max_steps=5)
    wild = arm_demos.clone()
    wild["action"][17, 2] = 3.5  # beyond the arm's joint-speed bound
    save_demonstrations(wild, tmp_path / "wild")
    env = ArmReachEnv(10)
    with pytest.raises(DemonstrationError, match=r"action 2 of transition 17 is 3\.5, outside"):
        load_or_collect_demonstrations(tmp_path / "wild", env, None, 1, max_steps=5)


def test_a_run_draws_the_same_numbers_whether_its_demos_were_cached(tmp_path):
    from torchrl_lapal.data import load_or_collect_demonstrations

    env = ArmReachEnv(3, batch_size=[4], seed=0)
    expert = TensorDictModule(
        ArmReachExpert(env.link_lengths, noise_std=0.05), ["observation"], ["action"]
    )
    draws = []
    for _ in range(2):  # first collected, then loaded from the cache
        torch.manual_seed(7)
        load_or_collect_demonstrations(tmp_path / "demos", env, expert, 4, max_steps=10)
        draws.append(torch.rand(3))
    assert torch.equal(draws[0], draws[1])


def test_an_unused_expert_path_is_refused():
    from torchrl_lapal.trainers.configs import EnvConfig

    with pytest.raises(ValueError, match=r"env\.expert_path='x' is not used on ArmReach"):
        EnvConfig(name="ArmReach", expert_path="x")


def test_an_expert_trained_on_another_env_or_gain_is_refused(tmp_path):
    """The expert's recorded env and env keywords must be the run's (horizon may differ)."""
    from torchrl.data import Bounded

    from torchrl_lapal.data import save_policy
    from torchrl_lapal.modules.sac import make_sac_actor
    from torchrl_lapal.trainers import make_expert_policy

    actor = make_sac_actor(46, Bounded(-1, 1, shape=(8,)), num_cells=(8,))
    meta = {"env": "Door-Sawyer-v0", "env_kwargs": {"arm_kp": 3.0}}
    save_policy(actor, tmp_path / "expert", observation_dim=46, num_cells=(8,), metadata=meta)
    path = str(tmp_path / "expert")
    ok = make_expert_policy("Door-Sawyer-v0", None, path, env_kwargs={"arm_kp": 3.0, "horizon": 20})
    assert type(ok).__name__ == "ProbabilisticActor"  # loaded: same env, same gain
    with pytest.raises(ValueError, match=r"env\.kwargs\.arm_kp=3\.0, this run has it unset"):
        make_expert_policy("Door-Sawyer-v0", None, path, env_kwargs={"horizon": 20})
    with pytest.raises(ValueError, match=r"arm_kp=3\.0, this run has it=0\.03"):
        make_expert_policy("Door-Sawyer-v0", None, path, env_kwargs={"arm_kp": 0.03})
    with pytest.raises(ValueError, match=r"trained on 'Door-Sawyer-v0', not on 'Door-Panda-v0'"):
        make_expert_policy("Door-Panda-v0", None, path, env_kwargs={"arm_kp": 3.0})
    # A policy saved without env metadata (older files, hand-made experts) still loads.
    save_policy(actor, tmp_path / "bare", observation_dim=46, num_cells=(8,))
    make_expert_policy("Door-Panda-v0", None, str(tmp_path / "bare"), env_kwargs={})


# ---- kills at chosen points, then resume ------------------------------------------------------


def test_a_kill_during_a_checkpoint_write_keeps_the_previous_checkpoint(tmp_path, monkeypatch):
    from torchrl_lapal.data import load_checkpoint, save_checkpoint

    save_checkpoint(tmp_path / "checkpoint.pt", {"frames": 64, "w": torch.ones(3)})

    def killed(state, f, *args, **kwargs):  # half a file, then the process dies
        with open(f, "wb") as out:
            out.write(b"PK\x03\x04 partial")
        raise KeyboardInterrupt

    monkeypatch.setattr(torch, "save", killed)
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(tmp_path / "checkpoint.pt", {"frames": 128, "w": torch.zeros(3)})
    monkeypatch.undo()
    assert load_checkpoint(tmp_path / "checkpoint.pt")["frames"] == 64


def test_a_truncated_checkpoint_is_named_with_what_to_do(tmp_path):
    from torchrl_lapal.data import CheckpointError, load_checkpoint, save_checkpoint

    path = tmp_path / "checkpoint.pt"
    save_checkpoint(path, {"frames": 64, "w": torch.ones(1000)})
    path.write_bytes(path.read_bytes()[:300])
    with pytest.raises(CheckpointError, match=r"checkpoint\.pt cannot be read .*run\.overwrite"):
        load_checkpoint(path)


def test_a_full_disk_says_so_and_keeps_the_previous_checkpoint(tmp_path, monkeypatch):
    import errno

    from torchrl_lapal.data import CheckpointError, load_checkpoint, save_checkpoint

    save_checkpoint(tmp_path / "checkpoint.pt", {"frames": 64})

    def full(*args, **kwargs):
        raise RuntimeError("[enforce fail at inline_container.cc:626] . unexpected pos 123")

    monkeypatch.setattr(torch, "save", full)
    with pytest.raises(CheckpointError, match="disk full: could not write"):
        save_checkpoint(tmp_path / "checkpoint.pt", {"frames": 128})
    monkeypatch.setattr(
        torch,
        "save",
        lambda *a, **k: (_ for _ in ()).throw(OSError(errno.ENOSPC, "No space left on device")),
    )
    with pytest.raises(CheckpointError, match="disk full"):
        save_checkpoint(tmp_path / "checkpoint.pt", {"frames": 128})
    monkeypatch.undo()
    assert load_checkpoint(tmp_path / "checkpoint.pt")["frames"] == 64
    assert not (tmp_path / "checkpoint.tmp").exists()


def test_a_kill_during_a_curve_write_keeps_the_curve(tmp_path, monkeypatch):
    from pathlib import Path

    from torchrl_lapal.trainers import EvalCurve

    curve = EvalCurve(tmp_path / "eval.csv", expert_return=1.0, random_return=0.0)
    curve.add(0, 0.1, 0.0)
    before = (tmp_path / "eval.csv").read_text()

    def killed(self, *args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(Path, "replace", killed)  # dies after the temporary file is written
    with pytest.raises(KeyboardInterrupt):
        curve.add(64, 0.5, 0.0)
    monkeypatch.undo()
    assert (tmp_path / "eval.csv").read_text() == before


def test_a_kill_during_a_replay_segment_write_keeps_the_saved_segments(tmp_path, monkeypatch):
    from tensordict import TensorDictBase

    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(64))
    rb.extend(TensorDict({"x": torch.arange(8.0)}, [8]))
    save_replay_buffer(rb, tmp_path / "replay", frames=8)
    rb.extend(TensorDict({"x": torch.arange(8.0, 12.0)}, [4]))
    save_replay_buffer(rb, tmp_path / "replay", frames=12)
    rb.extend(TensorDict({"x": torch.arange(12.0, 16.0)}, [4]))
    memmap = TensorDictBase.memmap

    def killed(self, prefix=None, **kwargs):  # part of the segment's files, then death
        memmap(self[:1], prefix, **kwargs)
        raise KeyboardInterrupt

    monkeypatch.setattr(TensorDictBase, "memmap", killed)
    with pytest.raises(KeyboardInterrupt):
        save_replay_buffer(rb, tmp_path / "replay", frames=16)
    monkeypatch.undo()
    back = TensorDictReplayBuffer(storage=LazyTensorStorage(64))
    # the checkpoint at 16 frames was written before the replay copy: the copy of 12 loads
    with pytest.warns(UserWarning, match="save at 16 was interrupted"):
        assert restore_replay(back, tmp_path / "replay", frames=16) == 12
    assert back[:12]["x"].tolist() == list(range(12))


def test_a_kill_during_demo_creation_leaves_no_half_demonstrations(
    tmp_path, arm_demos, monkeypatch
):
    from tensordict import TensorDictBase

    from torchrl_lapal.data import load_or_collect_demonstrations

    memmap = TensorDictBase.memmap

    def killed(self, prefix=None, **kwargs):
        memmap(self[:3], prefix, **kwargs)
        raise KeyboardInterrupt

    monkeypatch.setattr(TensorDictBase, "memmap", killed)
    with pytest.raises(KeyboardInterrupt):
        save_demonstrations(arm_demos, tmp_path / "demos")
    monkeypatch.undo()
    assert not (tmp_path / "demos" / "demonstrations.json").exists()
    env = ArmReachEnv(10, batch_size=[4], seed=0)
    expert = TensorDictModule(
        ArmReachExpert(env.link_lengths, noise_std=0.0), ["observation"], ["action"]
    )
    demos, loaded = load_or_collect_demonstrations(tmp_path / "demos", env, expert, 4, max_steps=5)
    assert not loaded and demos.shape[0] == 4 * 5  # collected anew over the leftovers
    again, loaded = load_or_collect_demonstrations(tmp_path / "demos", env, expert, 4, max_steps=5)
    assert loaded and torch.equal(again["action"], demos["action"])


@pytest.mark.parametrize(
    "when",
    ["after_first_checkpoint", pytest.param("during_cvae_pretraining", marks=pytest.mark.slow)],
)
def test_a_killed_run_resumes_or_restarts_with_nothing_lost(tmp_path, when):
    """SIGKILL at a real moment of examples/lapal_sac.py, then the documented way on."""
    import json
    import signal
    import subprocess
    import sys
    import time

    from test_examples import ROOT, TINY

    args = [sys.executable, str(ROOT / "examples" / "lapal_sac.py"), *TINY]
    args += [f"run.dir={tmp_path}", "run.name=run", "eval.every_frames=128"]
    run = tmp_path / "run"
    if when == "during_cvae_pretraining":
        args += ["cvae.iterations=100000"]  # long enough to be killed inside
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, cwd=ROOT)
    deadline = time.time() + 240
    ready = (
        (run / "checkpoint.pt")
        if when == "after_first_checkpoint"
        else (run / "demos" / "demonstrations.json")
    )
    while not ready.is_file() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    assert ready.is_file(), (
        proc.stdout.read().decode()[-2000:] if proc.poll() is not None else "timeout"
    )
    if when == "during_cvae_pretraining":
        time.sleep(1.0)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert (run / ".lock").is_file()  # left by the dead process, taken over below
    if when == "after_first_checkpoint":
        saved = torch.load(run / "checkpoint.pt", weights_only=True)["frames"]
        resume = subprocess.run(
            [*args, "run.resume=true"], capture_output=True, text=True, timeout=600, cwd=ROOT
        )
        assert resume.returncode == 0, resume.stderr[-3000:]
        assert f"resumed at {saved} env frames" in resume.stdout
    else:  # nothing but the demos was written: the same command simply runs again
        again = [a for a in args if not a.startswith("cvae.iterations=1000")]
        resume = subprocess.run(again, capture_output=True, text=True, timeout=600, cwd=ROOT)
        assert resume.returncode == 0, resume.stderr[-3000:]
    summary = json.loads((run / "summary.json").read_text())
    assert summary["env_frames"] >= 512 and not (run / ".lock").exists()


def test_a_custom_reward_key_on_an_env_is_declared_and_written():
    from torchrl.envs.utils import check_env_specs

    from torchrl_lapal import Discriminator, DiscriminatorReward

    env = TransformedEnv(
        ArmReachEnv(3, batch_size=[4], seed=0),
        DiscriminatorReward(
            Discriminator(12, 3, num_cells=(8,)), reward_key=("next", "learned_reward")
        ),
    )
    check_env_specs(env)  # the new key is in the specs, at reset and at every step
    rollout = env.rollout(5)
    assert rollout["next", "learned_reward"].shape == rollout["next", "reward"].shape
    assert (rollout["next", "learned_reward"] <= 0).all()  # log D
    assert ("next", "env_reward") not in rollout.keys(True)  # the env's reward stayed put
    default = TransformedEnv(
        ArmReachEnv(3, batch_size=[4], seed=0),
        DiscriminatorReward(Discriminator(12, 3, num_cells=(8,))),
    )
    check_env_specs(default)
    assert ("next", "env_reward") in default.rollout(2).keys(True)


class _Payload:
    """Pickling this records a call that would run on unpickling (the attack)."""

    def __reduce__(self):
        import os

        return (os.system, ("touch PWNED_BY_PICKLE",))


def test_malicious_checkpoints_and_policies_are_refused_unrun(tmp_path, monkeypatch):
    import pickle

    from torchrl.data import Bounded

    from torchrl_lapal.data import CheckpointError, load_checkpoint, load_policy, save_policy
    from torchrl_lapal.modules.sac import make_sac_actor

    monkeypatch.chdir(tmp_path)
    torch.save({"frames": 1, "evil": _Payload()}, tmp_path / "checkpoint.pt", pickle_module=pickle)
    with pytest.raises(CheckpointError, match=r"checkpoint\.pt cannot be read"):
        load_checkpoint(tmp_path / "checkpoint.pt")
    actor = make_sac_actor(4, Bounded(-1, 1, shape=(2,)), num_cells=(8,))
    save_policy(actor, tmp_path / "expert", observation_dim=4, num_cells=(8,))
    torch.save({"evil": _Payload()}, tmp_path / "expert.pt")
    with pytest.raises(CheckpointError, match=r"expert\.pt cannot be read as policy weights"):
        load_policy(tmp_path / "expert")
    assert not (tmp_path / "PWNED_BY_PICKLE").exists()


# ---- Minari datasets: bring your own demonstrations -----------------------------------------


def test_demonstrations_round_trip_through_a_local_minari_dataset(tmp_path, monkeypatch, arm_demos):
    pytest.importorskip("minari")
    from torchrl_lapal.data import load_or_collect_demonstrations
    from torchrl_lapal.data.minari_io import export_minari, import_minari

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    export_minari(arm_demos, "lapal/armreach10-expert-v0", description="ArmReach-10 expert")
    back = import_minari("lapal/armreach10-expert-v0")
    for key in ("observation", "action", ("next", "observation"), ("next", "reward"), "episode"):
        torch.testing.assert_close(back[key], arm_demos[key])
    assert torch.equal(back["next", "done"], arm_demos["next", "done"])
    # the run's loader takes it as demos.path=minari:<id>, checked against the env
    env = ArmReachEnv(10, batch_size=[2], seed=0)
    demos, loaded = load_or_collect_demonstrations(
        "minari:lapal/armreach10-expert-v0", env, None, 1, max_steps=5
    )
    assert loaded and demos.shape == arm_demos.shape
    with pytest.raises(DemonstrationError, match="'observation' has dimension 26, expected 12"):
        load_or_collect_demonstrations(
            "minari:lapal/armreach10-expert-v0", ArmReachEnv(3), None, 1, max_steps=5
        )
    with pytest.raises(DemonstrationError, match="no local Minari dataset 'lapal/other-v0'"):
        import_minari("lapal/other-v0")
    bad = arm_demos.clone()
    bad["action"][4, 1] = float("nan")
    with pytest.raises(DemonstrationError, match="non-finite"):
        export_minari(bad, "lapal/bad-v0")


def test_a_modified_checkpoint_fails_its_checksum(tmp_path):
    from torchrl_lapal.data import CheckpointError, load_checkpoint, save_checkpoint

    path = tmp_path / "checkpoint.pt"
    save_checkpoint(path, {"w": torch.zeros(4096)})
    save_checkpoint(path, {"w": torch.ones(4096)})  # the digest file follows the newest copy
    assert load_checkpoint(path)["w"].sum() == 4096
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF  # one flipped byte inside the tensor data
    path.write_bytes(bytes(data))
    with pytest.raises(
        CheckpointError, match=r"does not match its checksum in checkpoint\.pt\.sha256"
    ):
        load_checkpoint(path)


def test_a_damaged_curve_is_named_on_resume(tmp_path):
    from torchrl_lapal.trainers import EvalCurve

    curve = EvalCurve(tmp_path / "eval.csv", expert_return=1.0, random_return=0.0)
    for frames in (0, 64, 128):
        curve.add(frames, 0.5, 0.1, wall_s=1.0)
    lines = (tmp_path / "eval.csv").read_text().splitlines()
    lines[2] = "64,0.5,garbage"
    (tmp_path / "eval.csv").write_text("\n".join(lines) + "\n")
    fresh = EvalCurve(tmp_path / "eval.csv", expert_return=1.0, random_return=0.0)
    with pytest.raises(ValueError, match=r"eval\.csv does not match its checksum"):
        fresh.restore(128)
    (tmp_path / "eval.csv.sha256").unlink()  # without its digest file, the row is still named
    with pytest.raises(ValueError, match=r"eval\.csv, line 3: cannot read the row"):
        fresh.restore(128)


def test_a_full_disk_while_saving_the_replay_buffer_says_so(tmp_path, monkeypatch):
    import errno

    from tensordict import TensorDictBase

    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(16))
    rb.extend(TensorDict({"x": torch.arange(4.0)}, [4]))

    def full(self, *args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(TensorDictBase, "memmap", full)
    with pytest.raises(OSError, match="disk full: the replay buffer could not be written"):
        save_replay_buffer(rb, tmp_path / "replay", frames=4)
