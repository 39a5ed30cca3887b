"""Replay buffers in checkpoints: a snapshot, then only what was written since.

A training that checkpoints every few thousand frames would otherwise rewrite the
whole filled buffer each time (Humanoid-v5 at 1M transitions: ~2.8 GB per
checkpoint). :func:`save_replay_buffer` writes one full snapshot, then appends a
segment holding only the transitions written since the previous save, read off the
writer's cursor and write count. :func:`load_replay_buffer` replays the snapshot and
the segments, in order, into an empty buffer: the ring buffer's contents and cursor
come back exactly.

Every save survives a crash of the process (not a power loss: nothing is fsynced): a
segment is written under a temporary name and renamed, then ``meta.json`` (which
lists the segments) is replaced atomically; a crash in between leaves an unlisted
segment that the next save removes. Snapshots go to a fresh folder swapped in by two
renames. A segment is appended only after checking that the newest transition of the
previous save is still in the buffer, unchanged, where it was (so a buffer emptied
and refilled since gets a snapshot instead). On disk the folder holds at most about
three capacities' worth of transitions (a snapshot plus twice the capacity in
segments); a load reads all of it.
"""

from __future__ import annotations

import errno
import hashlib
import json
import shutil
import uuid
import warnings
from pathlib import Path

import torch
from tensordict import TensorDictBase

from torchrl_lapal.data.finite import NonFiniteError, check_finite
from torchrl_lapal.data.memmap import load_tensor_folder

_TOKEN = "_lapal_replay_token"  # ties a buffer object to the folder it was saved to or loaded from
_SNAPSHOT = "data"  # the snapshot's folder inside ``path`` (the only one in the first format)


def _old(path: Path) -> Path:
    """Where a snapshot swap parks the copy it replaces."""
    return path.with_name(path.name + ".old")


def _writer_state(replay) -> dict:
    state = replay.writer.state_dict()
    return {"_cursor": int(state["_cursor"]), "_write_count": int(state.get("_write_count", 0))}


def _read_meta(path: Path) -> dict | None:
    try:
        return json.loads((path / "meta.json").read_text())
    except (OSError, ValueError):
        return None


def _write_json(path: Path, obj: dict) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(obj))
    tmp.replace(path)


def _row_digest(replay, index: int) -> str:
    """SHA-1 of the stored transition at storage ``index`` (every entry, in key order)."""
    row = replay.storage[torch.tensor([index])]
    h = hashlib.sha1()
    for key in sorted(row.keys(True, True), key=str):
        h.update(str(key).encode())
        h.update(row.get(key).detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


def _tensors_digest(rows: TensorDictBase) -> str:
    """SHA-256 of every entry of ``rows`` (key order), as read back from disk."""
    h = hashlib.sha256()
    for key in sorted(rows.keys(True, True), key=str):
        h.update(str(key).encode())
        h.update(rows.get(key).detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


def _newest(replay) -> dict | None:
    """Storage index and digest of the most recently written transition (``None``: empty)."""
    if not len(replay):
        return None
    index = (_writer_state(replay)["_cursor"] - 1) % replay.storage.max_size
    return {"index": index, "digest": _row_digest(replay, index)}


def _new_rows(replay, meta: dict | None) -> torch.Tensor | None:
    """Storage indices written since ``meta``'s save, oldest first; ``None``: write a snapshot."""
    if meta is None or meta.get("token") is None or getattr(replay, _TOKEN, None) != meta["token"]:
        return None  # another buffer object, or the first format: start over with a snapshot
    capacity = replay.storage.max_size
    if meta["capacity"] != capacity:
        return None
    now = _writer_state(replay)
    written = now["_write_count"] - meta["writer"]["_write_count"]
    if written < 0 or written >= capacity or len(replay) < meta["length"]:
        return None  # emptied, or a whole capacity overwritten since: a snapshot is no larger
    newest = meta.get("newest")
    if newest is not None and (
        (now["_cursor"] - written - 1) % capacity != newest["index"]
        or _row_digest(replay, newest["index"]) != newest["digest"]
    ):
        return None  # the previous save's newest transition is gone: emptied and refilled
    if sum(s["rows"] for s in meta["segments"]) + written > 2 * capacity:
        return None  # compaction: the segments would outgrow two snapshots
    return (now["_cursor"] - written + torch.arange(written)) % capacity


def save_replay_buffer(
    replay, path: str | Path, *, frames: int | None = None, incremental: bool = True
) -> dict:
    """Saves the filled part of ``replay`` (a TensorDict replay buffer) and its write cursor.

    The first save (and any save into a folder this buffer object did not write or
    load) writes a snapshot of the ``len(replay)`` stored transitions as memory-mapped
    tensors. Later saves with ``incremental=True`` append a segment with only the
    transitions written since, found from the writer's cursor and write count; when
    more than a whole capacity was written since, or when the segments would hold more
    than twice the capacity, a fresh snapshot replaces them.

    ``frames`` (the env frames of the checkpoint it goes with) is stored with it, so
    :func:`load_replay_buffer` can refuse a copy that belongs to another checkpoint.
    Returns ``{"kind": "snapshot" | "segment", "rows": <transitions written>}``.

    Examples:
        >>> import tempfile, torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
        >>> rb = TensorDictReplayBuffer(storage=LazyTensorStorage(8))
        >>> _ = rb.extend(TensorDict({"x": torch.arange(5.0)}, [5]))
        >>> folder = tempfile.mkdtemp()
        >>> save_replay_buffer(rb, f"{folder}/replay")
        {'kind': 'snapshot', 'rows': 5}
        >>> _ = rb.extend(TensorDict({"x": torch.arange(5.0, 7.0)}, [2]))
        >>> save_replay_buffer(rb, f"{folder}/replay")
        {'kind': 'segment', 'rows': 2}
        >>> rb2 = TensorDictReplayBuffer(storage=LazyTensorStorage(8))
        >>> load_replay_buffer(rb2, f"{folder}/replay")
        7
        >>> rb2[:7]["x"].tolist()
        [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    """
    try:
        return _save(replay, Path(path), frames, incremental)
    except OSError as err:
        if err.errno == errno.ENOSPC:
            raise OSError(
                errno.ENOSPC,
                f"disk full: the replay buffer could not be written to {path} "
                f"({shutil.disk_usage(Path(path).parent).free / 2**20:.0f} MiB free); the "
                "copy of the previous checkpoint is kept. Free some space and resume, or "
                "run with run.save_replay=false",
            ) from err
        raise


def _save(replay, path: Path, frames: int | None, incremental: bool) -> dict:
    _recover(path)
    meta = _read_meta(path) if path.exists() else None
    rows = _new_rows(replay, meta) if incremental else None
    writer = _writer_state(replay)
    if rows is None:
        return _save_snapshot(replay, path, frames, writer)
    assert meta is not None
    index = meta["next_segment"]
    name = f"seg{index:06d}"
    seg, tmp = path / name, path / (name + ".tmp")
    for stale in (seg, tmp):  # left by a crash before meta.json listed it
        if stale.exists():
            shutil.rmtree(stale)
    if len(rows):
        data = replay.storage[rows]
        data.memmap(tmp)
        tmp.replace(seg)
        meta["segments"].append({"dir": name, "rows": len(rows), "sha256": _tensors_digest(data)})
    meta.update(
        next_segment=index + 1,
        length=len(replay),
        writer=writer,
        frames=frames,
        newest=_newest(replay),
    )
    _write_json(path / "meta.json", meta)
    return {"kind": "segment", "rows": len(rows)}


def _save_snapshot(replay, path: Path, frames: int | None, writer: dict) -> dict:
    tmp = path.with_name(path.name + ".tmp")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    n = len(replay)
    digest = None
    if n:
        data = replay.storage[:n]
        data.memmap(tmp / _SNAPSHOT)  # raw storage rows, as segments are
        digest = _tensors_digest(data)
    token = uuid.uuid4().hex
    meta = {
        "format": 2,
        "token": token,
        "length": n,
        "capacity": replay.storage.max_size,
        "writer": writer,  # the writer after the last save (snapshot or segment)
        "snapshot_writer": writer,  # the writer when the snapshot was taken
        "snapshot_sha256": digest,
        "segments": [],
        "next_segment": 0,
        "frames": frames,
        "newest": _newest(replay),
    }
    (tmp / "meta.json").write_text(json.dumps(meta))
    old = _old(path)
    if old.exists():  # left by a crash while it was being removed
        shutil.rmtree(old)
    if path.exists():
        path.replace(old)
    tmp.replace(path)
    shutil.rmtree(old, ignore_errors=True)
    setattr(replay, _TOKEN, token)
    return {"kind": "snapshot", "rows": n}


def _recover(path: Path) -> None:
    old = _old(path)
    if not path.exists() and old.exists():  # a crash between a snapshot's two renames
        old.replace(path)
    elif old.exists():  # a crash while the replaced copy was being removed
        shutil.rmtree(old, ignore_errors=True)


def load_replay_buffer(replay, path: str | Path, *, frames: int | None = None) -> int:
    """Refills an empty ``replay`` from :func:`save_replay_buffer`'s folder; returns its length.

    The snapshot is written first, then the writer is put back where it stood at the
    snapshot, then each segment is extended in order, so the ring buffer ends with the
    saved contents and cursor. Every part is checked against the SHA-256 saved with it
    and for non-finite values. Reads the first format (a snapshot without segments) too.

    What is on disk is kept as far as it is sound: a segment that cannot be read
    (truncated, damaged, its checksum wrong) ends the load there with a warning naming
    it, and the buffer holds the snapshot and the segments before it (the transitions
    of the later saves are lost, nothing else). A copy saved with an earlier checkpoint
    than ``frames`` (its last save was interrupted) is loaded with a warning.

    Raises ``ValueError`` when the buffer is not empty, when its capacity differs from
    the saved one (the write cursor would then point elsewhere), when the copy is newer
    than ``frames`` (it belongs to another run's checkpoint), or when the snapshot or
    ``meta.json`` is unreadable; :class:`~torchrl_lapal.data.NonFiniteError` for a NaN,
    inf or huge value. The buffer is then left empty.
    """
    path = Path(path)
    _recover(path)
    meta = _read_meta(path)
    if meta is None:
        raise ValueError(f"{path} holds no readable meta.json")
    if len(replay):
        raise ValueError(f"load_replay_buffer needs an empty buffer, this one holds {len(replay)}")
    saved_frames = meta.get("frames")  # None: a copy written without it, accepted as is
    if frames is not None and saved_frames is not None and saved_frames > frames:
        raise ValueError(
            f"{path} holds the replay buffer of a checkpoint at {saved_frames} env "
            f"frames, newer than the one at {frames}: it belongs to another checkpoint"
        )
    if meta["capacity"] != replay.storage.max_size:
        raise ValueError(
            f"{path} was saved from a buffer of capacity {meta['capacity']}, "
            f"this one holds {replay.storage.max_size}: use the same sac.buffer_size"
        )

    def read(folder: Path, digest: str | None) -> TensorDictBase:
        piece = load_tensor_folder(folder)
        if digest is not None and _tensors_digest(piece) != digest:
            raise ValueError(f"{folder} does not match its checksum (damaged or modified)")
        check_finite(piece, where=f"replay rows in {folder}")
        return piece

    try:
        if (path / _SNAPSHOT).exists():
            replay.extend(read(path / _SNAPSHOT, meta.get("snapshot_sha256")))
        replay.writer.load_state_dict(meta.get("snapshot_writer", meta["writer"]))
    except NonFiniteError:
        replay.empty()  # bad data is never trained on: the run stops (restore_replay)
        raise
    except (OSError, ValueError, KeyError, RuntimeError) as err:
        replay.empty()  # nothing half-loaded is left behind
        raise ValueError(f"{path} could not be read back: {err}") from err
    complete = True
    for seg in meta.get("segments", []):
        try:
            replay.extend(read(path / seg["dir"], seg.get("sha256")))
        except NonFiniteError:
            replay.empty()
            raise
        except (OSError, ValueError, KeyError, RuntimeError) as err:
            warnings.warn(
                f"{path / seg['dir']} cannot be read ({err}); the replay buffer keeps the "
                f"{len(replay)} transitions saved before it and loses the later ones",
                stacklevel=2,
            )
            complete = False
            break
    if complete:
        if len(replay) != meta["length"]:
            replay.empty()
            raise ValueError(
                f"{path} could not be read back: {len(replay)} rows read, {meta['length']} saved"
            )
        replay.writer.load_state_dict(meta["writer"])
        if meta.get("token"):
            setattr(replay, _TOKEN, meta["token"])  # the next save appends to this folder
    # else: the next save writes a fresh snapshot (the folder no longer matches the buffer)
    if frames is not None and saved_frames is not None and saved_frames < frames:
        warnings.warn(
            f"{path} holds the replay buffer of the checkpoint at {saved_frames} env frames "
            f"(the save at {frames} was interrupted): the transitions in between are lost",
            stacklevel=2,
        )
    return len(replay)


def restore_replay(replay, path: str | Path, frames: int, label: str = "") -> int:
    """A resumed run's replay buffer: :func:`load_replay_buffer` if ``path`` holds the copy
    written with the checkpoint at ``frames``; else 0 with a warning (nothing is loaded).
    """
    path = Path(path)
    if not path.exists() and not _old(path).exists():
        return 0
    try:
        n = load_replay_buffer(replay, path, frames=frames)
    except NonFiniteError:
        raise
    except ValueError as err:
        warnings.warn(f"[{label}] replay buffer not restored: {err}", stacklevel=2)
        return 0
    print(f"[{label}] replay buffer restored: {n} transitions", flush=True)
    return n
