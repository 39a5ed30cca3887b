from __future__ import annotations

import json
import re
import shutil

import pytest
import torch
from tensordict import TensorDict

from torchrl_lapal.data import (
    DemonstrationError,
    episode_returns,
    load_demonstrations,
    save_demonstrations,
)


@pytest.fixture
def saved(tmp_path, arm_demos):
    path = tmp_path / "demos"
    save_demonstrations(arm_demos, path, metadata={"env": "ArmReach-10"})
    return path


def test_round_trip(saved, arm_demos):
    loaded = load_demonstrations(saved, observation_dim=26, action_dim=10)
    assert set(loaded.keys(True, True)) == set(arm_demos.keys(True, True))
    for key in arm_demos.keys(True, True):
        assert torch.equal(loaded[key], arm_demos[key])
    meta = json.loads((saved / "demonstrations.json").read_text())
    assert meta["num_episodes"] == 64 and meta["env"] == "ArmReach-10"
    torch.testing.assert_close(episode_returns(loaded), episode_returns(arm_demos))


def test_collected_demos_have_64_full_episodes(arm_demos):
    assert arm_demos.shape[0] == 64 * 50
    assert torch.equal(torch.bincount(arm_demos["episode"]), torch.full((64,), 50))
    assert arm_demos["next", "done"].sum() == 64


def _rewrite(path, demos):
    shutil.rmtree(path / "data")
    demos.memmap(path / "data")


def test_missing_folder(tmp_path):
    with pytest.raises(DemonstrationError, match="no demonstrations at"):
        load_demonstrations(tmp_path / "nothing")


def test_bad_json(saved):
    (saved / "demonstrations.json").write_text("{not json")
    with pytest.raises(DemonstrationError, match="not valid JSON"):
        load_demonstrations(saved)


def test_unknown_version(saved):
    meta = json.loads((saved / "demonstrations.json").read_text())
    meta["format_version"] = 99
    (saved / "demonstrations.json").write_text(json.dumps(meta))
    with pytest.raises(DemonstrationError, match="unsupported format_version 99"):
        load_demonstrations(saved)


def test_missing_tensor_data(saved):
    shutil.rmtree(saved / "data")
    with pytest.raises(DemonstrationError, match="tensor data could not be read"):
        load_demonstrations(saved)


def test_truncated_tensor_file(saved):
    target = next((saved / "data").rglob("action.memmap"))
    target.write_bytes(target.read_bytes()[:100])
    with pytest.raises(DemonstrationError, match=r"action\.memmap: expected 128000 bytes"):
        load_demonstrations(saved)


def test_missing_key(saved, arm_demos):
    _rewrite(saved, arm_demos.exclude(("next", "reward")))
    with pytest.raises(DemonstrationError, match=re.escape("missing key 'next.reward'")):
        load_demonstrations(saved)


def test_non_finite_values(saved, arm_demos):
    bad = arm_demos.clone()
    bad["action"][10, 3] = float("nan")
    bad["observation"][5, 0] = float("inf")
    _rewrite(saved, bad)
    with pytest.raises(DemonstrationError, match="non-finite"):
        load_demonstrations(saved)


def test_wrong_dtype(saved, arm_demos):
    bad = arm_demos.clone()
    bad["action"] = bad["action"].double()
    _rewrite(saved, bad)
    with pytest.raises(
        DemonstrationError,
        match=re.escape("'action' has dtype torch.float64, metadata says torch.float32"),
    ):
        load_demonstrations(saved)


def test_modified_values_fail_the_checksum(saved):
    target = next((saved / "data").rglob("action.memmap"))
    raw = bytearray(target.read_bytes())
    raw[40:44] = bytes(4)
    target.write_bytes(bytes(raw))
    with pytest.raises(DemonstrationError, match="'action' does not match its checksum"):
        load_demonstrations(saved)


def test_shape_mismatch(saved, arm_demos):
    bad = arm_demos.clone()
    bad["next", "observation"] = bad["next", "observation"][:, :-1]
    _rewrite(saved, bad)
    with pytest.raises(DemonstrationError, match="differ in shape"):
        load_demonstrations(saved)


def test_transition_count_mismatch(saved, arm_demos):
    _rewrite(saved, arm_demos[:-7])
    with pytest.raises(DemonstrationError, match="metadata says 3200 transitions, data holds 3193"):
        load_demonstrations(saved)


def test_expected_dimensions(saved):
    with pytest.raises(DemonstrationError, match="'action' has dimension 10, expected 6"):
        load_demonstrations(saved, action_dim=6)


def test_save_refuses_corrupt_data(tmp_path, arm_demos):
    bad = arm_demos.clone()
    bad["next", "reward"][0] = float("nan")
    with pytest.raises(DemonstrationError, match="non-finite"):
        save_demonstrations(bad, tmp_path / "x")


def test_files_are_raw_tensors_and_json_only(saved):
    """No pickle anywhere: every file is a raw ``.memmap`` tensor or JSON."""
    files = [f for f in saved.rglob("*") if f.is_file()]
    assert any(f.suffix == ".memmap" for f in files)
    for f in files:
        if f.suffix != ".memmap":
            json.loads(f.read_text())  # raises on anything that is not JSON


def test_replay_buffer_round_trip_and_stale_copies(tmp_path):
    """save/load_replay_buffer keep contents and cursor; a newer copy is refused, an older one kept."""
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

    from torchrl_lapal.data import load_replay_buffer, restore_replay, save_replay_buffer

    def buffer():
        return TensorDictReplayBuffer(storage=LazyTensorStorage(10))

    rb = buffer()
    rb.extend(TensorDict({"x": torch.arange(13.0), ("next", "y"): torch.randn(13, 2)}, [13]))
    save_replay_buffer(rb, tmp_path / "replay", frames=13)
    save_replay_buffer(rb, tmp_path / "replay", frames=13)  # replaces the previous copy
    assert not (tmp_path / "replay.tmp").exists() and not (tmp_path / "replay.old").exists()
    back = buffer()
    assert load_replay_buffer(back, tmp_path / "replay", frames=13) == 10
    assert torch.equal(back[:10]["x"], rb[:10]["x"])
    assert back.writer.state_dict() == rb.writer.state_dict()  # next write overwrites the oldest
    with pytest.raises(ValueError, match="empty buffer"):
        load_replay_buffer(back, tmp_path / "replay")
    with pytest.raises(ValueError, match="checkpoint at 13 env frames, newer than the one at 5"):
        load_replay_buffer(buffer(), tmp_path / "replay", frames=5)
    older = buffer()  # the copy of the checkpoint before: its last save was interrupted
    with pytest.warns(UserWarning, match="save at 20 was interrupted"):
        assert load_replay_buffer(older, tmp_path / "replay", frames=20) == 10
    assert torch.equal(older[:10]["x"], rb[:10]["x"])
    with pytest.raises(ValueError, match="capacity 10"):
        load_replay_buffer(
            TensorDictReplayBuffer(storage=LazyTensorStorage(20)), tmp_path / "replay"
        )
    with pytest.warns(UserWarning, match="not restored"):
        assert restore_replay(buffer(), tmp_path / "replay", frames=5) == 0
    assert restore_replay(buffer(), tmp_path / "missing", frames=20) == 0


def test_replay_buffer_saves_only_new_transitions_across_wraps(tmp_path):
    """After a snapshot each save appends only what was written since (read off the writer);
    loading replays snapshot + segments into the same ring contents and cursor."""
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

    from torchrl_lapal.data import load_replay_buffer, save_replay_buffer

    counter = iter(range(10_000))

    def rows(n):
        x = torch.tensor([float(next(counter)) for _ in range(n)])
        return TensorDict({"x": x, ("next", "y"): torch.stack([x, -x], -1)}, [n])

    def buffer():
        return TensorDictReplayBuffer(storage=LazyTensorStorage(10))

    def same(a, b):
        assert len(a) == len(b) and a.writer.state_dict() == b.writer.state_dict()
        assert torch.equal(a[: len(a)]["x"], b[: len(b)]["x"])
        assert torch.equal(a[: len(a)]["next", "y"], b[: len(b)]["next", "y"])

    folder = tmp_path / "replay"
    rb = buffer()
    rb.extend(rows(7))
    assert save_replay_buffer(rb, folder, frames=7) == {"kind": "snapshot", "rows": 7}
    rb.extend(rows(2))
    assert save_replay_buffer(rb, folder, frames=9) == {"kind": "segment", "rows": 2}
    rb.extend(rows(5))  # wraps: overwrites the 4 oldest
    assert save_replay_buffer(rb, folder, frames=14) == {"kind": "segment", "rows": 5}
    assert save_replay_buffer(rb, folder, frames=14) == {"kind": "segment", "rows": 0}
    back = buffer()
    assert load_replay_buffer(back, folder, frames=14) == 10
    same(back, rb)
    assert back[:10]["x"].tolist() == [10, 11, 12, 13, 4, 5, 6, 7, 8, 9]

    # a buffer loaded from the folder appends to it; one that did not write it starts over
    back.extend(rows(3))
    assert save_replay_buffer(back, folder, frames=17)["kind"] == "segment"
    other = buffer()
    other.extend(rows(12))
    assert save_replay_buffer(other, folder, frames=12) == {"kind": "snapshot", "rows": 10}
    other.extend(rows(11))  # more than a capacity since the last save: a snapshot again
    assert save_replay_buffer(other, folder)["kind"] == "snapshot"
    kinds = []
    for _ in range(8):  # 3 rows a save: segments outgrow twice the capacity, then compaction
        other.extend(rows(3))
        kinds.append(save_replay_buffer(other, folder)["kind"])
    assert kinds == ["segment"] * 6 + ["snapshot", "segment"]
    assert len(list(folder.glob("seg*"))) == 1
    again = buffer()
    load_replay_buffer(again, folder)
    same(again, other)

    # a crash after a segment was written but before meta.json listed it: ignored, replaced
    other.extend(rows(4))
    save_replay_buffer(other, folder)
    meta = json.loads((folder / "meta.json").read_text())
    orphan = folder / f"seg{meta['next_segment']:06d}"
    shutil.copytree(folder / meta["segments"][-1]["dir"], orphan)
    crashed = buffer()
    load_replay_buffer(crashed, folder)
    same(crashed, other)
    other.extend(rows(1))
    assert save_replay_buffer(other, folder) == {"kind": "segment", "rows": 1}
    final = buffer()
    load_replay_buffer(final, folder)
    same(final, other)
    assert save_replay_buffer(other, folder, incremental=False)["kind"] == "snapshot"


def test_replay_buffer_survives_refills_and_crash_leftovers(tmp_path):
    """An emptied and refilled buffer gets a snapshot (not a segment on the old base);
    leftovers of a crash (``.old`` beside or instead of the folder) are handled; a segment
    that cannot be read keeps what was saved before it; an unreadable snapshot leaves the
    buffer empty and is reported."""
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

    from torchrl_lapal.data import load_replay_buffer, restore_replay, save_replay_buffer

    def buffer():
        return TensorDictReplayBuffer(storage=LazyTensorStorage(10))

    def filled(values):
        rb = buffer()
        rb.extend(TensorDict({"x": torch.tensor(values, dtype=torch.float32)}, [len(values)]))
        return rb

    folder = tmp_path / "replay"
    rb = filled(range(5))
    save_replay_buffer(rb, folder)
    rb.empty()  # same object, same token: its cursor and write count start over
    rb.extend(TensorDict({"x": torch.arange(100.0, 108.0)}, [8]))
    assert save_replay_buffer(rb, folder)["kind"] == "snapshot"
    back = buffer()
    load_replay_buffer(back, folder)
    assert back[:8]["x"].tolist() == list(range(100, 108))

    # a crash while the replaced copy was being removed: the next snapshot still lands
    old = tmp_path / "replay.old"
    shutil.copytree(folder, old)
    assert save_replay_buffer(filled(range(3)), folder)["kind"] == "snapshot"
    assert not old.exists()
    # a crash between a snapshot's two renames: only ".old" is left, and it is restored
    folder.rename(old)
    back = buffer()
    assert restore_replay(back, folder, frames=0) == 3 and back[:3]["x"].tolist() == [0, 1, 2]

    # a damaged segment (same size, other bytes) and a missing one: the snapshot and the
    # sound segments before them are kept, with a warning naming the bad one
    rb = filled(range(4))
    save_replay_buffer(rb, folder)
    for value in (9.0, 10.0):
        rb.extend(TensorDict({"x": torch.tensor([value])}, [1]))
        assert save_replay_buffer(rb, folder)["kind"] == "segment"
    x_file = next((folder / "seg000001").rglob("x.memmap"))
    x_file.write_bytes(bytes(len(x_file.read_bytes())))  # zeros instead of 10.0
    kept = buffer()
    with pytest.warns(UserWarning, match=r"seg000001 cannot be read .*checksum.*keeps the 5"):
        assert load_replay_buffer(kept, folder) == 5
    assert kept[:5]["x"].tolist() == [0, 1, 2, 3, 9]
    assert save_replay_buffer(kept, folder)["kind"] == "snapshot"  # the folder is made whole
    shutil.rmtree(folder / "data")  # an unreadable snapshot: nothing to keep, reported
    broken = buffer()
    with pytest.raises(ValueError, match="could not be read back"):
        load_replay_buffer(broken, folder)
    assert len(broken) == 0
    with pytest.warns(UserWarning, match="not restored"):
        assert restore_replay(broken, folder, frames=0) == 0
    assert len(broken) == 0


def test_replay_buffer_reads_the_first_format(tmp_path):
    """A folder of the first format (one ``data`` snapshot, no segments) still loads."""
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

    from torchrl_lapal.data import load_replay_buffer, save_replay_buffer

    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(6))
    rb.extend(TensorDict({"x": torch.arange(8.0)}, [8]))
    folder = tmp_path / "replay"
    folder.mkdir()
    rb[:6].memmap(folder / "data")
    meta = {"length": 6, "capacity": 6, "writer": rb.writer.state_dict(), "frames": 8}
    (folder / "meta.json").write_text(json.dumps(meta))
    back = TensorDictReplayBuffer(storage=LazyTensorStorage(6))
    assert load_replay_buffer(back, folder, frames=8) == 6
    assert back[:6]["x"].tolist() == [6, 7, 2, 3, 4, 5]
    assert back.writer.state_dict()["_cursor"] == rb.writer.state_dict()["_cursor"]
    assert save_replay_buffer(back, folder)["kind"] == "snapshot"  # then the new format


class _Payload:
    """Unpickling this object writes a marker file: proof that loading ran code."""

    marker = None

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


def _plant_pickle(folder, marker):
    """Adds a pickled non-tensor entry to a TensorDict memmap folder, as tensordict writes it."""
    from tensordict import NonTensorData

    _Payload.marker = marker
    evil = TensorDict({"a": torch.zeros(2)}, [2])
    evil["payload"] = NonTensorData(_Payload(), batch_size=[2])
    staging = folder.parent / "staging"
    evil.memmap(staging)
    shutil.copytree(staging / "payload", folder / "payload")
    meta = json.loads((folder / "meta.json").read_text())
    meta["payload"] = {"type": "NonTensorData"}
    (folder / "meta.json").write_text(json.dumps(meta))
    shutil.rmtree(staging)
    assert (folder / "payload" / "other.pickle").is_file()


def test_pickled_entries_in_demonstrations_are_refused_unread(saved, tmp_path):
    marker = tmp_path / "code_ran"
    _plant_pickle(saved / "data", marker)
    with pytest.raises(DemonstrationError, match="non-tensor entries are refused"):
        load_demonstrations(saved)
    assert not marker.exists()
    # The same folder through tensordict's own reader runs the payload: the hole is real.
    TensorDict.load_memmap(saved / "data")
    assert marker.exists()


def test_pickled_entries_in_a_replay_segment_are_refused_unread(tmp_path):
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

    from torchrl_lapal.data import load_replay_buffer, restore_replay, save_replay_buffer

    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(10))
    rb.extend(TensorDict({"x": torch.arange(4.0)}, [4]))
    save_replay_buffer(rb, tmp_path / "replay", frames=4)
    rb.extend(TensorDict({"x": torch.arange(3.0)}, [3]))
    save_replay_buffer(rb, tmp_path / "replay", frames=7)  # writes a segment
    meta = json.loads((tmp_path / "replay" / "meta.json").read_text())
    marker = tmp_path / "code_ran"
    for folder in ["data", *(s["dir"] for s in meta["segments"])]:  # snapshot, segments
        _plant_pickle(tmp_path / "replay" / folder, marker)
    fresh = TensorDictReplayBuffer(storage=LazyTensorStorage(10))
    with pytest.raises(ValueError, match="non-tensor entries are refused"):
        load_replay_buffer(fresh, tmp_path / "replay", frames=7)
    assert len(fresh) == 0 and not marker.exists()
    with pytest.warns(UserWarning, match="not restored"):
        assert restore_replay(fresh, tmp_path / "replay", frames=7) == 0
    assert not marker.exists()


def test_tensor_folder_reader_refuses_foreign_types_and_stray_files(tmp_path):
    from torchrl_lapal.data import UnsafeFolderError, load_tensor_folder

    td = TensorDict({"a": torch.arange(6.0).reshape(3, 2)}, [3])
    td.memmap(tmp_path / "td")
    assert torch.equal(load_tensor_folder(tmp_path / "td")["a"], td["a"])
    meta = json.loads((tmp_path / "td" / "meta.json").read_text())
    (tmp_path / "td" / "meta.json").write_text(json.dumps({**meta, "_type": "<class 'os.system'>"}))
    with pytest.raises(UnsafeFolderError, match="not a plain TensorDict"):
        load_tensor_folder(tmp_path / "td")
    (tmp_path / "td" / "meta.json").write_text(json.dumps(meta))
    (tmp_path / "td" / "extra.pickle").write_bytes(b"\x80\x04N.")
    with pytest.raises(UnsafeFolderError, match="unexpected files"):
        load_tensor_folder(tmp_path / "td")
    (tmp_path / "td" / "extra.pickle").unlink()
    with open(tmp_path / "td" / "a.memmap", "r+b") as f:
        f.truncate(8)
    with pytest.raises(UnsafeFolderError, match="expected 24 bytes"):
        load_tensor_folder(tmp_path / "td")


def test_load_policy_accepts_a_folder_holding_one_policy(tmp_path):
    from torchrl.data import Bounded

    from torchrl_lapal.data import load_policy, save_policy
    from torchrl_lapal.modules.sac import make_sac_actor

    actor = make_sac_actor(3, Bounded(-1, 1, shape=(2,)), num_cells=(8,))
    save_policy(actor, tmp_path / "one" / "expert", observation_dim=3, num_cells=(8,))
    again = load_policy(tmp_path / "one")
    for a, b in zip(actor.parameters(), again.parameters()):
        assert torch.equal(a, b)
    save_policy(actor, tmp_path / "two" / "best", observation_dim=3, num_cells=(8,))
    save_policy(actor, tmp_path / "two" / "final", observation_dim=3, num_cells=(8,))
    with pytest.raises(FileNotFoundError, match="found best, final"):
        load_policy(tmp_path / "two")


def test_tensor_folder_reader_stays_inside_its_folder(tmp_path):
    from torchrl_lapal.data import UnsafeFolderError, load_tensor_folder

    td = TensorDict({"a": torch.arange(3.0), "empty": torch.zeros(0, 2)}, [])
    td.memmap(tmp_path / "td")
    back = load_tensor_folder(tmp_path / "td")
    assert back["empty"].shape == (0, 2) and torch.equal(back["a"], td["a"])
    meta = json.loads((tmp_path / "td" / "meta.json").read_text())
    for bad in ("../a", "/etc/passwd", ".", ""):
        (tmp_path / "td" / "meta.json").write_text(json.dumps({**meta, bad: meta["a"]}))
        with pytest.raises(UnsafeFolderError, match="not a plain file name"):
            load_tensor_folder(tmp_path / "td")
    (tmp_path / "td" / "meta.json").write_text(json.dumps(meta))
    outside = tmp_path / "secret.bin"
    outside.write_bytes((tmp_path / "td" / "a.memmap").read_bytes())
    (tmp_path / "td" / "a.memmap").unlink()
    (tmp_path / "td" / "a.memmap").symlink_to(outside)
    with pytest.raises(UnsafeFolderError, match="symbolic link"):
        load_tensor_folder(tmp_path / "td")
