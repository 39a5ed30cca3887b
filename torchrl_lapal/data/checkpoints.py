"""Run checkpoints: ``torch.save`` written atomically, read back with ``weights_only=True``."""

from __future__ import annotations

import errno
import pickle
import shutil
import zipfile
from pathlib import Path

import torch

__all__ = ["CheckpointError", "load_checkpoint", "save_checkpoint"]


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be read (truncated, empty, not a checkpoint) or written."""


def _disk_full(err: BaseException) -> bool:
    if isinstance(err, OSError) and err.errno == errno.ENOSPC:
        return True
    text = str(err).lower()
    return "no space left" in text or "enforce fail" in text or "file write failed" in text


def save_checkpoint(path: str | Path, state: dict) -> None:
    """Writes ``state`` (tensors, numbers, state dicts) atomically: a crash never leaves half a file.

    The state goes to ``<path>.tmp`` first and replaces ``path`` only once complete, so
    the previous checkpoint survives any failure. A full disk raises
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
    tmp.replace(path)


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
