"""The annotations CSV: ground-truth heads, one row per annotated head per frame.

Columns (a header row is required; order does not matter on reading):

========== ======== ====================================================================
column     unit     meaning
========== ======== ====================================================================
frame      index    video frame number (integer >= 0), required
x, y       metres   ground position (world frame, ground ``z = 0``), optional pair
z          metres   head height above the ground, optional (``height`` is read as ``z``)
u, v       pixels   head position in the reference image (column, row), optional pair
person_id  --       identity of the annotated person, optional (integer or empty)
========== ======== ====================================================================

Every row needs ``frame`` and at least one complete position, ``(x, y)`` or ``(u, v)``.
Other columns are kept as they are (so a synthetic scene's ``gt/heads.csv`` loads and
saves without loss).  Files are written atomically (:func:`crowdheads.io.atomic_write_csv`),
and floats are written with the shortest repr that reads back bit for bit.

Examples
--------
>>> import pandas as pd, tempfile, os
>>> df = pd.DataFrame({"frame": [0, 0, 1], "u": [10.5, 20.25, 11.0], "v": [5.0, 6.0, 7.125]})
>>> p = os.path.join(tempfile.mkdtemp(), "annotations.csv")
>>> _ = write_annotations(df, p)
>>> back = read_annotations(p)
>>> back[["frame", "u", "v"]].values.tolist() == df.values.tolist()
True
"""

from __future__ import annotations

import io as _io
from pathlib import Path

import numpy as np
import pandas as pd

from .errors import UserError
from .io import atomic_write_csv

__all__ = ["AnnotationsError", "COLUMNS", "read_annotations", "write_annotations",
           "validate_annotations", "empty_annotations", "autosave_path", "autosave_annotations",
           "fill_positions"]

#: the known columns, in the order they are written (extra columns follow)
COLUMNS = ("frame", "x", "y", "z", "u", "v", "person_id")
_FLOAT = ("x", "y", "z", "u", "v")
_ALIASES = {"height": "z", "person": "person_id", "id": "person_id"}


class AnnotationsError(UserError):
    """An annotations file or table is malformed (the message names file, column and row)."""


def empty_annotations() -> pd.DataFrame:
    """A table with no rows and the columns ``frame, u, v, person_id``."""
    return pd.DataFrame({"frame": pd.Series([], dtype="int64"),
                         "u": pd.Series([], dtype="float64"),
                         "v": pd.Series([], dtype="float64"),
                         "person_id": pd.Series([], dtype="Int64")})


def _numeric(df: pd.DataFrame, col: str, source: str) -> pd.Series:
    s = pd.to_numeric(df[col], errors="coerce")
    bad = s.isna() & df[col].notna() & (df[col].astype(str).str.strip() != "")
    if bad.any():
        i = int(np.flatnonzero(bad.to_numpy())[0])
        raise AnnotationsError(f"{source}: column '{col}', row {i + 1}: {_short(df[col].iloc[i])} "
                               f"is not a number")
    s = s.astype("float64")
    inf = np.isinf(s.to_numpy())
    if inf.any():
        i = int(np.flatnonzero(inf)[0])
        raise AnnotationsError(f"{source}: column '{col}', row {i + 1}: {s.iloc[i]:g} is not a "
                               f"finite number")
    return s


def _short(v) -> str:
    """A cell for a message: its repr, cut to 20 characters (a file that is not a table may
    hold anything, a secret too)."""
    r = repr(v)
    return r if len(r) <= 20 else r[:17] + "..."


def describe_columns(columns) -> str:
    """The column names of a table for a message, or only their count when the first line does
    not look like a header (a file that is not a CSV table: its first line is not echoed)."""
    import re

    names = [str(c) for c in columns]
    if names and len(names) <= 20 and all(re.fullmatch(r"[A-Za-z_][\w .-]{0,30}", n) for n in names):
        return ", ".join(names)
    return f"{len(names)} column(s) whose names are not a header (is it a CSV table?)"


def validate_annotations(df: pd.DataFrame, source: str = "annotations") -> pd.DataFrame:
    """Check and normalise an annotations table; returns a new DataFrame.

    Parameters
    ----------
    df : DataFrame
        Columns as in the module docstring (aliases ``height`` -> ``z``, ``id`` /
        ``person`` -> ``person_id`` are renamed).
    source : str
        Name used in error messages (usually the file path).

    Returns
    -------
    DataFrame
        ``frame`` int64, ``x, y, z, u, v`` float64 (those present), ``person_id`` Int64
        (if present), known columns first in :data:`COLUMNS` order, then the others;
        rows sorted by frame (stable, so the order within a frame is kept); index 0..N-1.

    Raises
    ------
    AnnotationsError
        No ``frame`` column, a non-integer or negative frame, a non-numeric value, half a
        position pair, or a row with no complete position.
    """
    df = pd.DataFrame(df).copy()
    df.columns = [str(c).strip() for c in df.columns]
    df = df.rename(columns={a: c for a, c in _ALIASES.items() if a in df.columns and c not in df.columns})
    if "frame" not in df.columns:
        raise AnnotationsError(f"{source}: no column 'frame' (expected columns frame, x, y "
                               f"and/or u, v; found {describe_columns(df.columns)})")
    for col in _FLOAT:
        if col in df.columns:
            df[col] = _numeric(df, col, source)
    for a, b in (("x", "y"), ("u", "v")):
        if (a in df.columns) != (b in df.columns):
            have, miss = (a, b) if a in df.columns else (b, a)
            raise AnnotationsError(f"{source}: column '{have}' without column '{miss}' "
                                   f"(positions are pairs: x, y in metres or u, v in pixels)")
    pairs = [p for p in (("x", "y"), ("u", "v")) if p[0] in df.columns]
    if not pairs and len(df.columns):
        raise AnnotationsError(f"{source}: no position columns (expected x, y in metres "
                               f"and/or u, v in reference pixels)")
    frame = _numeric(df, "frame", source)
    bad = frame.isna() | (frame < 0) | (frame != np.round(frame))
    if bad.any():
        i = int(np.flatnonzero(bad.to_numpy())[0])
        raise AnnotationsError(f"{source}: column 'frame', row {i + 1}: {df['frame'].iloc[i]!r} "
                               f"is not a frame number (an integer >= 0)")
    df["frame"] = frame.astype("int64")
    ok = np.zeros(len(df), bool)
    for a, b in pairs:
        fa, fb = df[a].notna().to_numpy(), df[b].notna().to_numpy()
        half = fa != fb
        if half.any():
            i = int(np.flatnonzero(half)[0])
            have, miss = (a, b) if fa[i] else (b, a)
            raise AnnotationsError(f"{source}: row {i + 1} has only one of '{a}', '{b}': '{miss}' "
                                   f"is empty or NaN but '{have}' is {df[have].iloc[i]:g}; give "
                                   f"both or neither")
        ok |= fa & fb
    if len(df) and not ok.all():
        i = int(np.flatnonzero(~ok)[0])
        raise AnnotationsError(f"{source}: row {i + 1} (frame {df['frame'].iloc[i]}) has no "
                               f"position: give x, y (metres) or u, v (pixels)")
    if "person_id" in df.columns:
        pid = _numeric(df, "person_id", source)
        if (pid.notna() & (pid != np.round(pid))).any():
            raise AnnotationsError(f"{source}: column 'person_id' must hold integers")
        df["person_id"] = pid.round().astype("Int64")
    known = [c for c in COLUMNS if c in df.columns]
    df = df[known + [c for c in df.columns if c not in known]]
    df = df.sort_values("frame", kind="stable").reset_index(drop=True)
    return df


def read_annotations(path) -> pd.DataFrame:
    """Read an annotations CSV (see the module docstring); raises :class:`AnnotationsError`.

    Returns
    -------
    DataFrame
        As :func:`validate_annotations`.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise AnnotationsError(f"{path}: annotations file not found") from None
    except IsADirectoryError:
        raise AnnotationsError(f"{path}: is a folder; expected an annotations CSV file") from None
    except OSError as e:
        raise AnnotationsError(f"{path}: cannot read ({e.strerror})") from None
    try:
        if b"\0" in data:
            raise UnicodeError
        text = data.decode("utf-8-sig")     # a byte-order mark is fine
    except UnicodeError:
        raise AnnotationsError(f"{path}: is a binary file, not a CSV text table (expected a header "
                               f"row 'frame,x,y' or 'frame,u,v')") from None
    if not text.strip():
        raise AnnotationsError(f"{path}: the file is empty (expected a header row "
                               f"'frame,x,y' or 'frame,u,v')")
    try:
        df = pd.read_csv(_io.StringIO(text), skipinitialspace=True)
    except (pd.errors.ParserError, ValueError) as e:
        raise AnnotationsError(f"{path}: not a valid CSV table ({e})") from None
    return validate_annotations(df, str(path))


def write_annotations(df: pd.DataFrame, path) -> Path:
    """Validate and write an annotations table atomically; returns the path.

    The previous file at ``path`` is replaced only once the new one is complete on disk;
    if anything fails (validation, a full disk, a read-only folder) it is left untouched.
    """
    path = Path(path)
    df = validate_annotations(df, str(path))
    return atomic_write_csv(path, df)


def autosave_path(path) -> Path:
    """The autosave sibling of an annotations file: ``annotations.csv`` -> ``annotations.autosave.csv``."""
    path = Path(path)
    suffix = path.suffix or ".csv"
    return path.with_name(f"{path.stem}.autosave{suffix}")


def autosave_annotations(df: pd.DataFrame, path) -> Path:
    """Write ``df`` atomically to :func:`autosave_path` of ``path`` (never touches ``path``)."""
    return write_annotations(df, autosave_path(path))


def fill_positions(df: pd.DataFrame, camera, default_height: float) -> pd.DataFrame:
    """Fill missing image or ground positions of annotations from the reference camera.

    Rows with ``x, y`` but no ``u, v`` get ``u, v = camera.project(x, y, z)``; rows with
    ``u, v`` but no ``x, y`` get the ground point below the head,
    :func:`crowdheads.camera.ground_point_below` at height ``z``.  Where ``z`` is missing,
    ``default_height`` is used (and ``z`` stays missing).

    Parameters
    ----------
    df : DataFrame
        Annotations (validated or not).
    camera : crowdheads.camera.Camera
        The reference camera (world to reference pixels).
    default_height : float
        Head height, metres, for rows without ``z`` (e.g. the middle of ``[h_min, h_max]``).

    Returns
    -------
    DataFrame
        A validated copy with all of ``x, y, u, v`` present.
    """
    from .camera import ground_point_below

    df = validate_annotations(df)
    for c in ("x", "y", "u", "v"):
        if c not in df.columns:
            df[c] = np.nan
    z = df["z"].to_numpy(float) if "z" in df.columns else np.full(len(df), np.nan)
    h = np.where(np.isfinite(z), z, float(default_height))
    need_uv = df["u"].isna().to_numpy() & df["x"].notna().to_numpy()
    if need_uv.any():
        X = np.column_stack([df["x"].to_numpy(float), df["y"].to_numpy(float), h])[need_uv]
        uv = camera.project(X)
        front = camera.depth(X) > 0
        uv[~front] = np.nan
        df.loc[need_uv, "u"] = uv[:, 0]
        df.loc[need_uv, "v"] = uv[:, 1]
    need_xy = df["x"].isna().to_numpy() & df["u"].notna().to_numpy()
    if need_xy.any():
        uv = df[["u", "v"]].to_numpy(float)[need_xy]
        xy = ground_point_below(camera, uv, h[need_xy])
        behind = ~(camera.depth(np.column_stack([xy, h[need_xy]])) > 0)  # ray above the horizon
        xy[behind] = np.nan
        df.loc[need_xy, "x"] = xy[:, 0]
        df.loc[need_xy, "y"] = xy[:, 1]
    known = [c for c in COLUMNS if c in df.columns]
    return df[known + [c for c in df.columns if c not in known]]
