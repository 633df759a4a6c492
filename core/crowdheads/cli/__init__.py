"""The ``crowdheads`` command (headless batch mode).

Each subcommand lives in its own module of this package with two functions:
``add_parser(subparsers)`` (registers its arguments) and ``run(args) -> int``.
User mistakes raise :class:`crowdheads.errors.UserError` (or one of the file-format
errors below) and end with a one-line message and exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import functools
import importlib
import sys
import warnings
from pathlib import Path

from .. import __version__
from ..errors import UserError

# subcommand modules, in the order --help lists them
COMMANDS = ["demo", "synth", "validate", "calibrate", "heightmap", "detect", "evaluate", "sweep",
            "import_wildtrack", "export_wildtrack", "gui"]


def _user_errors() -> tuple:
    errs = [UserError]
    for mod, name in (("crowdheads.config", "SceneError"), ("crowdheads.rig", "RigFileError")):
        try:
            errs.append(getattr(importlib.import_module(mod), name))
        except (ImportError, AttributeError):
            pass
    return tuple(errs)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="crowdheads",
        description="Geometry-based head detection in dense crowds from three overlapping cameras.",
    )
    p.add_argument("--version", action="version", version=f"crowdheads {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"{__name__}.{name}").add_parser(sub)
    return p


_PACKAGE = str(Path(__file__).resolve().parents[1])


def _format_warning(command, previous, message, category, filename, lineno, line=None):
    """A crowdheads ``UserWarning`` as ``crowdheads CMD: warning: ...`` (no source line);
    every other warning (numpy's, pandas', a deprecation) as ``previous`` formats it.  Only the
    formatting changes: filters, ``-W error`` and recording (``pytest.warns``) are untouched."""
    if issubclass(category, UserWarning) and str(Path(filename).resolve()).startswith(_PACKAGE):
        return f"crowdheads {command}: warning: {message}\n"
    return previous(message, category, filename, lineno, line)


#: the line printed on Ctrl-C (exit code 130)
INTERRUPTED = "interrupted; run the same command again to resume"


def main(argv: list[str] | None = None) -> int:
    """Run one ``crowdheads`` command; returns the exit code.

    0 on success; 2 with one line ``crowdheads CMD: error: ...`` on a user mistake or an
    operating-system error on a user's path (a read-only folder, a full disk, a file where
    a folder is expected: the line names the path and what to try); 130 with one line on
    Ctrl-C, also during start-up.
    """
    command = "?"
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        command = getattr(args, "command", None) or command
        if not getattr(args, "func", None):
            parser.print_help()
            return 1
        return _run(args)
    except KeyboardInterrupt:
        print(f"crowdheads {command}: {INTERRUPTED}", file=sys.stderr)
        return 130


def _run(args) -> int:
    from ..errors import describe_os_error

    previous = warnings.formatwarning
    warnings.formatwarning = functools.partial(_format_warning, args.command, previous)
    try:
        return int(args.func(args) or 0)
    except _user_errors() as e:
        print(f"crowdheads {args.command}: error: {_one_line(e)}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"crowdheads {args.command}: error: {_one_line(describe_os_error(e))}", file=sys.stderr)
        return 2
    finally:
        warnings.formatwarning = previous


def _one_line(e) -> str:
    """The message of ``e`` on one line (a multi-line message joined with '; ')."""
    return "; ".join(s.strip() for s in str(e).splitlines() if s.strip())


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
