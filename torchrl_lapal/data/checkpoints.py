"""Run checkpoints: ``torch.save`` written atomically, read back with ``weights_only=True``."""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import pickle
import shutil
import zipfile
from pathlib import Path

import torch

__all__ = [
    "CheckpointError",
    "load_checkpoint",
    "read_verified_text",
    "save_checkpoint",
    "write_verified_text",
]


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be read (truncated, empty, not a checkpoint) or written."""


def _disk_full(err: BaseException) -> bool:
    if isinstance(err, OSError) and err.errno == errno.ENOSPC:
        return True
    text = str(err).lower()
    return "no space left" in text or "enforce fail" in text or "file write failed" in text


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _digest_file(path: Path) -> Path:
    return path.with_name(path.name + ".sha256")


def _write_digests(path: Path, digests: list[str]) -> None:
    side = _digest_file(path)
    tmp = side.with_name(side.name + ".tmp")
    tmp.write_text(json.dumps({"sha256": digests}))
    tmp.replace(side)


def _swap_in(tmp: Path, path: Path) -> None:
    """Renames ``tmp`` onto ``path`` with the digest file listing both copies during the swap."""
    new = _sha256(tmp)
    previous = [_sha256(path)] if path.is_file() else []
    _write_digests(path, [new, *previous])
    tmp.replace(path)
    _write_digests(path, [new])


def _verified(path: Path) -> bool:
    """Whether ``path`` matches its digest file (``True`` when it has none)."""
    digests = None
    with contextlib.suppress(OSError, ValueError, KeyError, TypeError):  # none: not checked
        digests = json.loads(_digest_file(path).read_text())["sha256"]
    return digests is None or _sha256(path) in digests


def write_verified_text(path: str | Path, text: str) -> None:
    r"""Writes ``text`` to ``path`` atomically, with a SHA-256 digest file beside it.

    Examples:
        >>> import tempfile
        >>> with tempfile.TemporaryDirectory() as d:
        ...     write_verified_text(Path(d) / "eval.csv", "a,b\n1,2\n")
        ...     read_verified_text(Path(d) / "eval.csv")
        'a,b\n1,2\n'
    """
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    _swap_in(tmp, path)


def read_verified_text(path: str | Path) -> str:
    """The text of ``path``, checked against its digest file (:func:`write_verified_text`).

    Raises ``ValueError`` naming the file when it does not match (modified or damaged).
    """
    path = Path(path)
    if not _verified(path):
        raise ValueError(
            f"{path} does not match its checksum in {_digest_file(path).name}: the file was "
            "modified or damaged; restore it or start the run over"
        )
    return path.read_text()


def save_checkpoint(path: str | Path, state: dict) -> None:
    """Writes ``state`` (tensors, numbers, state dicts) atomically: a crash never leaves half a file.

    The state goes to ``<path>.tmp`` first and replaces ``path`` only once complete, so
    the previous checkpoint survives any failure. Its SHA-256 goes to
    ``<path>.sha256`` (listing the previous file's too while the swap is under way, so
    a kill between the two renames leaves both verifiable), and
    :func:`load_checkpoint` checks it. A full disk raises
    :class:`CheckpointError` saying so (with the free space left), not torch's
    ``enforce fail`` message.
    """
    path = Path(path)
    tmp = path.with_suffix(".tmp")
    try:
        torch.save(state, tmp)
    except (OSError, RuntimeError) as err:
        tmp.unlink(missing_ok=True)
        if _disk_full(err):
            free = shutil.disk_usage(path.parent).free
            raise CheckpointError(
                f"disk full: could not write {path} ({free / 2**20:.0f} MiB free on its "
                f"disk); the previous checkpoint is kept. Free some space and resume."
            ) from err
        raise
    _swap_in(tmp, path)


def load_checkpoint(path: str | Path, *, what: str = "checkpoint") -> dict:
    """Reads a checkpoint written by :func:`save_checkpoint` with ``weights_only=True``.

    ``what`` names the file's content in errors (the policy and CVAE loaders read their
    weights through here too).

    Raises :class:`CheckpointError` naming the file when it is missing, empty,
    truncated or not a checkpoint (``weights_only`` refuses any pickled object that is
    not plain tensors and containers, so reading one never runs code).

    Examples:
        >>> import tempfile
        >>> with tempfile.TemporaryDirectory() as d:
        ...     _ = (Path(d) / "checkpoint.pt").write_bytes(b"")
        ...     try:
        ...         load_checkpoint(Path(d) / "checkpoint.pt")
        ...     except CheckpointError as err:
        ...         print(str(err).split(": it is")[0].endswith("cannot be read (empty file)"))
        True
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"no {what} at {path}")
    if path.stat().st_size == 0:
        reason = "empty file"
    elif not _verified(path):
        reason = f"it does not match its checksum in {_digest_file(path).name}"
    else:
        try:
            return torch.load(path, map_location="cpu", weights_only=True)
        except (
            RuntimeError,
            EOFError,
            pickle.UnpicklingError,
            zipfile.BadZipFile,
            ValueError,
        ) as err:
            reason = f"{type(err).__name__}: {str(err).splitlines()[0][:200]}"
    if what != "checkpoint":
        raise CheckpointError(
            f"{path} cannot be read as {what} ({reason}): only plain tensors are read "
            "(weights_only), and the file is truncated, damaged or holds other objects"
        )
    raise CheckpointError(
        f"{path} cannot be read ({reason}): it is truncated, damaged or not a checkpoint "
        "(only plain tensors and containers are read, weights_only). Restore a copy, or "
        "start the run over (run.overwrite=true)."
    )
