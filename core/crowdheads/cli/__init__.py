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


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 1
    previous = warnings.formatwarning
    warnings.formatwarning = functools.partial(_format_warning, args.command, previous)
    try:
        return int(args.func(args) or 0)
    except _user_errors() as e:
        print(f"crowdheads {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    finally:
        warnings.formatwarning = previous


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
