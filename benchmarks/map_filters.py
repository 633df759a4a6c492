"""Post-filters of a height map, a study (not part of the method; benchmarks only).

Two ways of changing BP's output after the fact, to see how the head-top accuracy (the share
of head-top pixels within 5 cm of the true height) and the detector react
(``bench_map_filters.py`` scores the first, ``bench_detect_params.py --map-filter`` the
second):

* ``fill:N`` -- N passes of a one-pixel *foreground fill* of the unknown label: an unknown
  pixel with a labelled 4-neighbour takes the highest of its neighbours' heights (for a camera
  above the heads, the higher of two adjacent surfaces is the nearer one).  It closes the
  one-pixel unknown "moat" BP leaves between a head and whatever it touches
  (``docs/method.md``, "Contrast-sensitive truncation");
* ``speckle:S:D`` -- OpenCV's stereo speckle filter (``cv2.filterSpeckles``): 4-connected
  regions of labels that differ by at most ``D`` steps of ``dh`` between neighbours, smaller
  than ``S`` pixels, become unknown.

Both work on the float32 height map (metres, NaN = unknown) alone.
"""

from __future__ import annotations

import numpy as np

__all__ = ["fill_unknown", "speckle", "parse_filter", "apply_filter"]


def fill_unknown(heights: np.ndarray, passes: int = 1) -> np.ndarray:
    """Fill unknown pixels next to labelled ones with the highest 4-neighbour height.

    Parameters
    ----------
    heights : (H, W) float32 array
        Height map, metres, NaN = unknown.
    passes : int
        How many one-pixel rings are filled.

    Returns
    -------
    (H, W) float32 array
        The filled copy (the input is not changed).

    Examples
    --------
    >>> h = np.array([[1.5, np.nan, 1.7, np.nan]], np.float32)
    >>> fill_unknown(h).tolist()
    [[1.5, 1.7000000476837158, 1.7000000476837158, 1.7000000476837158]]
    """
    h = np.array(heights, np.float32, copy=True)
    for _ in range(int(passes)):
        p = np.pad(h, 1, constant_values=np.nan)
        nb = np.stack([p[1:-1, 2:], p[1:-1, :-2], p[2:, 1:-1], p[:-2, 1:-1]])
        m = np.where(np.isfinite(nb), nb, -np.inf).max(axis=0)
        do = np.isnan(h) & np.isfinite(m)
        h[do] = m[do]
    return h


def speckle(heights: np.ndarray, dh: float, size: int, diff: int = 1) -> np.ndarray:
    """Small regions of a height map set to unknown (``cv2.filterSpeckles`` on the labels).

    Parameters
    ----------
    heights : (H, W) float32 array
        Height map, metres, NaN = unknown.
    dh : float
        Label step, metres.
    size : int
        Regions of fewer pixels are removed (``maxSpeckleSize``).
    diff : int
        Neighbours whose labels differ by at most this many steps are one region.

    Returns
    -------
    (H, W) float32 array
        A copy with the speckles unknown (NaN).

    Examples
    --------
    >>> h = np.full((4, 4), 1.5, np.float32); h[0, 0] = 1.9
    >>> r = speckle(h, 0.025, 2)
    >>> bool(np.isnan(r[0, 0])), int(np.isnan(r).sum())
    (True, 1)
    """
    import cv2

    h = np.asarray(heights, np.float32)
    if size <= 0:
        return h.copy()
    lab = np.where(np.isfinite(h), np.rint(np.nan_to_num(h) / dh), -1).astype(np.int16)
    out, _ = cv2.filterSpeckles(lab, -1, int(size), int(diff))
    r = h.copy()
    r[(out == -1) & np.isfinite(h)] = np.nan
    return r


def parse_filter(text: str) -> tuple:
    """``"none"``, ``"fill:N"`` or ``"speckle:S:D"`` -> ``(kind, args)``.

    >>> parse_filter("fill:2"), parse_filter("speckle:20:2"), parse_filter("none")
    (('fill', (2,)), ('speckle', (20, 2)), ('none', ()))
    """
    parts = text.split(":")
    kind, args = parts[0], tuple(int(x) for x in parts[1:])
    if (kind, len(args)) not in (("none", 0), ("fill", 1), ("speckle", 2)):
        raise ValueError(f"map filter {text!r}: expected none, fill:N or speckle:S:D")
    return kind, args


def apply_filter(heights: np.ndarray, spec: str, dh: float) -> np.ndarray:
    """The filter ``spec`` (:func:`parse_filter`) applied to a height map."""
    kind, args = parse_filter(spec)
    if kind == "fill":
        return fill_unknown(heights, *args)
    if kind == "speckle":
        return speckle(heights, dh, *args)
    return np.asarray(heights, np.float32)
