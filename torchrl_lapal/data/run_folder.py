"""Run folders: one writer at a time, no silent reuse of a finished or started run."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

__all__ = ["RunFolderError", "RunLock", "claim_run_folder"]

#: Files whose presence means a run already wrote the folder.
RUN_MARKERS = ("checkpoint.pt", "summary.json", "eval.csv", "expert.json")


class RunFolderError(RuntimeError):
    """A run folder is in use by another process, or holds a run that would be overwritten."""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


class RunLock:
    """An exclusive claim on a run folder: ``<folder>/.lock`` holds the writer's process id.

    A second process that tries to write the same folder gets a :class:`RunFolderError`
    naming the first one's pid. A lock left by a process that no longer exists (killed)
    or by this very process (an earlier run of a sweep that raised) is taken over.

    Examples:
        >>> import tempfile
        >>> with tempfile.TemporaryDirectory() as d:
        ...     lock = RunLock(d).acquire()
        ...     held = (Path(d) / ".lock").read_text()
        ...     lock.release()
        ...     held == str(os.getpid()), (Path(d) / ".lock").exists()
        (True, False)
    """

    def __init__(self, folder: str | Path) -> None:
        self.path = Path(folder) / ".lock"
        self.held = False

    def acquire(self) -> RunLock:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                try:
                    pid = int(self.path.read_text().strip() or 0)
                except (OSError, ValueError):
                    pid = 0
                if pid and pid != os.getpid() and _alive(pid):
                    raise RunFolderError(
                        f"{self.path.parent} is being written by process {pid}; wait for it "
                        f"to end or choose another run folder (a lock of a process that no "
                        f"longer runs is taken over: {self.path})"
                    ) from None
                self.path.unlink(missing_ok=True)  # stale: its writer is gone
                continue
            with os.fdopen(fd, "w") as f:
                f.write(str(os.getpid()))
            self.held = True
            return self
        raise RunFolderError(f"could not lock {self.path.parent}: {self.path} keeps reappearing")

    def release(self) -> None:
        if self.held:
            try:
                if self.path.read_text().strip() == str(os.getpid()):
                    self.path.unlink()
            except OSError:
                pass
            self.held = False

    def __enter__(self) -> RunLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def claim_run_folder(
    folder: str | Path, *, resume: bool, overwrite: bool = False, resume_option: str = "run.resume"
) -> RunLock:
    """Locks ``folder`` for this run after checking that the run may write it.

    A folder that already holds a run (a checkpoint, a curve, a summary) is refused
    unless ``resume`` (continue it) or ``overwrite`` (delete it and start over); a
    ``resume`` needs a checkpoint. Returns the held :class:`RunLock` (release it when the
    run ends; a killed run's lock is taken over by the next one).

    Raises:
        RunFolderError: the folder is another process's, or would be overwritten.
        FileNotFoundError: ``resume`` without a checkpoint to resume from.
    """
    folder = Path(folder)
    lock = RunLock(folder).acquire()
    try:
        used = [name for name in RUN_MARKERS if (folder / name).exists()]
        if resume:
            if not (folder / "checkpoint.pt").is_file():
                raise FileNotFoundError(
                    f"{resume_option}=true but there is no {folder / 'checkpoint.pt'} to resume from"
                )
        elif used and overwrite:
            for entry in folder.iterdir():
                if entry.name != ".lock":
                    shutil.rmtree(
                        entry
                    ) if entry.is_dir() and not entry.is_symlink() else entry.unlink()
        elif used:
            raise RunFolderError(
                f"{folder} already holds a run ({', '.join(used)}): pass {resume_option}=true "
                "to continue it, run.overwrite=true to delete it and start over, or choose "
                "another folder"
            )
    except BaseException:
        lock.release()
        raise
    return lock
