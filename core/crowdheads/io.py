"""Input and output: frames in; tables, arrays and JSON out, written atomically.

Every writer here writes to a temporary file in the destination folder and renames it
over the target (``os.replace``), so a crash or a full disk never leaves a half-written
file and never destroys the previous version.  An operating-system error (a read-only
folder, a full disk, a file where a folder is expected) becomes an
:class:`~crowdheads.errors.OutputPathError` naming the destination, not the temporary file.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np

from .errors import OutputPathError

__all__ = ["atomic_write_bytes", "atomic_write_text", "atomic_write_json", "atomic_save_npy",
           "atomic_write_csv", "ensure_folder", "folder_lock", "LOCK_NAME"]


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temporary file + rename).

    Raises
    ------
    OutputPathError
        ``path`` is a folder, or the folder cannot be made or written (the message names
        ``path`` and what to try); nothing is left behind and a previous file is untouched.
    """
    path = Path(path)
    if path.is_dir():
        raise OutputPathError(path, message=f"{path}: is a folder; give a file name")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputPathError(path, e, _parent_problem(path, e)) from None
    try:
        fd, tmp = tempfile.mkstemp(prefix="." + path.name + ".", suffix=".tmp", dir=path.parent)
    except OSError as e:
        raise OutputPathError(path, e) from None
    try:
        # mkstemp makes the file 0600: give it the replaced file's mode, else rw-r--r--
        try:
            mode = path.stat().st_mode & 0o7777
        except OSError:
            mode = 0o644
        os.chmod(tmp, mode)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as e:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(e, OSError) and not isinstance(e, OutputPathError):
            raise OutputPathError(path, e) from None
        raise
    return path


def _parent_problem(path: Path, err: OSError) -> str | None:
    """The message for a folder of ``path`` that cannot be made: a file in the way, by name."""
    for p in path.parents:
        if p.exists():
            if not p.is_dir():
                return f"{path}: {p} is a file, not a folder; choose another path"
            break
    return None


def ensure_folder(path: str | os.PathLike, option: str = "-o") -> Path:
    """Make the output folder ``path`` (and its parents); a clear error if that cannot be.

    Parameters
    ----------
    path : path-like
        The folder; an empty string is refused (it would mean the current folder).
    option : str
        The command-line option that gave it, for the message.

    Raises
    ------
    OutputPathError
        ``path`` is empty, an existing file, under a file, or cannot be made.
    """
    if os.fspath(path) == "":
        raise OutputPathError("", message=f"{option} '': expected a folder name")
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputPathError(path, message=f"{option} {path}: exists and is not a folder; give "
                                            f"a folder name")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputPathError(path, e, _parent_problem(path, e)) from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise OutputPathError(path, message=f"{option} {path}: the folder is not writable; check "
                                            f"its permissions or choose another folder")
    return path


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write a UTF-8 text file atomically."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | os.PathLike, obj) -> Path:
    """Write ``obj`` as indented JSON atomically."""
    return atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=False) + "\n")


def atomic_save_npy(path: str | os.PathLike, array: np.ndarray) -> Path:
    """Save one array in ``.npy`` format atomically."""
    import io as _io

    buf = _io.BytesIO()
    np.save(buf, np.asarray(array), allow_pickle=False)
    return atomic_write_bytes(path, buf.getvalue())


def atomic_write_csv(path: str | os.PathLike, df) -> Path:
    """Write a pandas DataFrame as CSV (no index) atomically."""
    return atomic_write_text(path, df.to_csv(index=False))


#: the lock file of an output folder (see :func:`folder_lock`)
LOCK_NAME = ".crowdheads.lock"


class folder_lock:
    """Hold the output folder ``folder`` for one run: a second run into it stops with a message.

    The lock is an ``flock`` on ``folder/.crowdheads.lock``, which holds the process id, the
    host, the command and the start time of the run that has it.  The operating system
    releases it when the process ends, however it ends, so the lock of a killed run is
    taken over by the next one.  Where ``fcntl`` is missing (Windows), nothing is locked.

    Parameters
    ----------
    folder : path
        An existing folder.
    command : str
        What holds the lock, for the message of the run that finds it held.

    Raises
    ------
    OutputPathError
        The folder is held by another running process (the message names its pid, command
        and start time).
    """

    def __init__(self, folder, command: str = "crowdheads"):
        self.path = Path(folder) / LOCK_NAME
        self.command = command
        self._fd = None

    def __enter__(self) -> folder_lock:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX
            return self
        import datetime
        import socket

        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as e:
            raise OutputPathError(self.path, e) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            try:
                held = json.loads(os.read(fd, 4096).decode("utf-8") or "{}")
            except (OSError, ValueError):
                held = {}
            os.close(fd)
            who = (f"pid {held.get('pid', '?')} on {held.get('host', '?')}, "
                   f"{held.get('command', 'crowdheads')}, started {held.get('started', '?')}")
            raise OutputPathError(self.path.parent, message=(
                f"{self.path.parent}: another run is writing into this folder ({who}); wait for it "
                f"to end, or use another output folder")) from None
        info = {"pid": os.getpid(), "host": socket.gethostname(), "command": self.command,
                "started": datetime.datetime.now().astimezone().isoformat(timespec="seconds")}
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(info).encode("utf-8"), 0)
        self._fd = fd
        return self

    def __exit__(self, *exc) -> None:
        if self._fd is not None:
            try:
                os.ftruncate(self._fd, 0)
            finally:
                os.close(self._fd)   # closing releases the flock
                self._fd = None
