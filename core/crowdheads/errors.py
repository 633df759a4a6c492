"""Errors a user can cause.  The CLI prints their message (no traceback) and exits 2."""

from __future__ import annotations

import errno
import os

__all__ = ["UserError", "OutputPathError", "describe_os_error"]


class UserError(Exception):
    """A mistake in the user's input: the message says which file, which field, what to try."""


class OutputPathError(UserError, OSError):
    """An output path that cannot be written: the message names the path and what to try.

    It is an :class:`OSError` too (``errno``, ``filename``), so library callers that catch
    operating-system errors keep working.
    """

    def __init__(self, path, err: OSError | None = None, message: str | None = None):
        code = getattr(err, "errno", None)
        OSError.__init__(self, code, getattr(err, "strerror", None) or message or "", str(path))
        self.message = message or describe_os_error(err, path)

    def __str__(self) -> str:
        return self.message


#: what to try, by ``errno``
_HINTS = {
    errno.EACCES: "check the folder's permissions or choose another path",
    errno.EPERM: "check the folder's permissions or choose another path",
    errno.EROFS: "the file system is read-only: choose another path",
    errno.ENOSPC: "the disk is full: free some space or choose another path",
    errno.EDQUOT: "the disk quota is exceeded: free some space or choose another path",
    errno.EEXIST: "a file is in the way: remove it or choose another path",
    errno.ENOTDIR: "a part of the path is a file, not a folder: choose another path",
    errno.EISDIR: "it is a folder: give a file name",
    errno.ENOENT: "check the path",
    errno.ENAMETOOLONG: "choose a shorter path",
}


def describe_os_error(err: OSError | None, path=None) -> str:
    """One line for an operating-system error on a user's path: ``PATH: REASON; WHAT TO TRY``.

    Parameters
    ----------
    err : OSError or None
        The error (its ``filename`` is used when ``path`` is not given).
    path : path-like, optional
        The path to name: the user's (e.g. the output file), not a temporary file next to it.

    Returns
    -------
    str
    """
    if path is None:
        path = getattr(err, "filename", None)
        other = getattr(err, "filename2", None)
        if path is not None and other is not None:
            path = f"{path} -> {other}"
    code = getattr(err, "errno", None)
    reason = getattr(err, "strerror", None) or (str(err) if err is not None else "cannot write")
    if code is not None and not getattr(err, "strerror", None):
        reason = os.strerror(code)
    hint = _HINTS.get(code)
    text = f"{os.fspath(path)}: {reason}" if path is not None else str(reason)
    return f"{text}; {hint}" if hint else text
