"""Free-space check of multi-reference detections (an extension of the paper).

With every camera as the reference (``DetectParams.references = "all"``, :mod:`.fuse`) each
frame has one height map per camera.  A detection made from reference ``r`` claims a head
top at the 3D point ``X = (x, y, height)``.  Each *other* camera ``o`` either

* does not see ``X`` (behind the camera or outside its image): ``NOT_SEEN``;
* sees a surface at that height there -- within ``tol`` of ``height`` in a window of
  ``(2 w + 1)^2`` pixels of its height map around the projection of ``X``: ``CONFIRMED``;
* sees something higher there, i.e. *in front of* ``X`` on its viewing ray (along a ray
  going down from a camera above the heads, height decreases with distance): an occluder,
  no evidence either way: ``OCCLUDED``;
* sees only lower surfaces or nothing labelled (ground, unknown): its ray passes through
  ``X`` and goes on, so ``X`` is free space in that view: ``CONTRADICTED``.

A detection is dropped before the fusion when ``rule = "any"``: at least one camera
contradicts it and none confirms it; ``rule = "all"``: every other camera contradicts it.
Phantoms of the height map (a wrong match of one reference) are seen through by the other
cameras, while a head hidden from them is occluded, not contradicted, so the check removes
phantoms and keeps occluded heads; a head that another camera's height map missed (labelled
unknown there) reads as a contradiction, which is why a confirmation overrides it.

Measured on the synthetic dense tuning scenes (seeds 0 and 1, 20 frames each, 960x540,
calibration from the videos, ``crowdheads detect --references all``): see
:class:`crowdheads.detect.DetectParams` ``free_space``.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

__all__ = ["NOT_SEEN", "CONFIRMED", "OCCLUDED", "CONTRADICTED", "view_status", "free_space_keep",
           "free_space_filter"]

NOT_SEEN, CONFIRMED, OCCLUDED, CONTRADICTED = 0, 1, 2, 3


def view_status(detections: pd.DataFrame, heights: np.ndarray, camera, window: int = 3,
                tol: float = 0.1) -> np.ndarray:
    """What another camera's height map says about each detection's head top (module docstring).

    Parameters
    ----------
    detections : pandas.DataFrame
        ``x, y, height`` (metres, world frame of the calibration), N rows.
    heights : (H, W) array
        The other camera's height map, metres, NaN = unknown.
    camera : crowdheads.camera.Camera
        The other camera (``project``, ``depth``).
    window : int
        Half-size ``w`` of the window read around the projection, pixels.
    tol : float
        Height tolerance of a confirmation, metres.

    Returns
    -------
    status : (N,) int8
        :data:`NOT_SEEN`, :data:`CONFIRMED`, :data:`OCCLUDED` or :data:`CONTRADICTED`.

    Examples
    --------
    A camera 6 m high looking at a head top at (0, 0, 1.7): the pixel there shows 1.70 m
    (confirmed), 1.00 m (the ray goes on to a lower surface behind: contradicted), 2.00 m
    (something in front: occluded), unknown (contradicted); a point behind the camera is
    not seen.

    >>> from crowdheads.camera import intrinsics, look_at
    >>> cam = look_at(intrinsics(300, 300, 159.5, 119.5), eye=(0, -10, 6), target=(0, 0, 1.7),
    ...               width=320, height=240)
    >>> det = pd.DataFrame({"x": [0.0, 0.0], "y": [0.0, -20.0], "height": [1.7, 1.7]})
    >>> [int(view_status(det, np.full((240, 320), h, np.float32), cam)[0])
    ...  for h in (1.70, 1.00, 2.00, np.nan)] == [CONFIRMED, CONTRADICTED, OCCLUDED, CONTRADICTED]
    True
    >>> int(view_status(det, np.full((240, 320), 1.7, np.float32), cam)[1]) == NOT_SEEN
    True
    """
    n = len(detections)
    out = np.zeros(n, np.int8)
    if n == 0:
        return out
    X = np.column_stack([detections["x"].to_numpy(np.float64), detections["y"].to_numpy(np.float64),
                         detections["height"].to_numpy(np.float64)])
    h = X[:, 2]
    H, W = heights.shape
    depth = camera.depth(X)
    q = camera.project(X)
    ui = np.rint(q[:, 0])
    vi = np.rint(q[:, 1])
    seen = (depth > 0) & np.isfinite(ui) & np.isfinite(vi) & (ui >= 0) & (ui <= W - 1) \
        & (vi >= 0) & (vi <= H - 1)
    if not seen.any():
        return out
    w = int(window)
    d = np.arange(-w, w + 1)
    uu = np.clip(ui[seen].astype(np.int64)[:, None, None] + d[None, None, :], 0, W - 1)
    vv = np.clip(vi[seen].astype(np.int64)[:, None, None] + d[None, :, None], 0, H - 1)
    win = np.asarray(heights, np.float32)[vv, uu].reshape(int(seen.sum()), -1)   # (n_seen, (2w+1)^2)
    hs = h[seen][:, None]
    with np.errstate(invalid="ignore"):
        confirm = (np.abs(win - hs) < tol).any(axis=1)
        front = (win > hs + tol).any(axis=1)
    st = np.where(confirm, CONFIRMED, np.where(front, OCCLUDED, CONTRADICTED)).astype(np.int8)
    out[seen] = st
    return out


def free_space_keep(status: np.ndarray, rule: str = "any") -> np.ndarray:
    """Mask (N,) of the detections kept, from their status in each other camera (N, J).

    ``"any"``: dropped if some camera contradicts and none confirms; ``"all"``: dropped if
    every camera contradicts; ``"off"``: all kept.

    Examples
    --------
    >>> s = np.array([[CONTRADICTED, NOT_SEEN], [CONTRADICTED, CONFIRMED],
    ...               [CONTRADICTED, CONTRADICTED], [OCCLUDED, OCCLUDED]])
    >>> free_space_keep(s, "any").tolist()
    [False, True, False, True]
    >>> free_space_keep(s, "all").tolist()
    [True, True, False, True]
    """
    status = np.asarray(status)
    if status.ndim != 2:
        raise ValueError(f"status must be (N, J), got shape {status.shape}")
    if rule == "off" or status.shape[1] == 0:
        return np.ones(status.shape[0], bool)
    contra = status == CONTRADICTED
    if rule == "any":
        return ~(contra.any(axis=1) & ~(status == CONFIRMED).any(axis=1))
    if rule == "all":
        return ~contra.all(axis=1)
    raise ValueError(f"free-space rule must be 'any', 'all' or 'off', got {rule!r}")


def free_space_filter(tables: list, height_maps: list, cameras: list, rule: str = "any",
                      window: int = 3, tol: float = 0.1) -> list:
    """The per-reference detection tables with the detections the other views see through removed.

    Parameters
    ----------
    tables : list of pandas.DataFrame
        One detection table per reference camera (one frame).
    height_maps : list of (H, W) arrays
        The height map of each reference, same order.
    cameras : list of crowdheads.camera.Camera
        Each reference's camera, same order.
    rule, tol
        See :func:`free_space_keep` and :func:`view_status`.
    window : int or list of int
        Window half-size in pixels (:func:`view_status`), one for all views or one per view.

    Returns
    -------
    list of pandas.DataFrame
        The tables, filtered (index reset).
    """
    if not (len(tables) == len(height_maps) == len(cameras)):
        raise ValueError("free_space_filter: one table, height map and camera per reference")
    if rule == "off":
        return list(tables)
    wins = list(window) if np.ndim(window) else [int(window)] * len(tables)
    out = []
    for r, t in enumerate(tables):
        others = [o for o in range(len(tables)) if o != r]
        st = np.stack([view_status(t, height_maps[o], cameras[o], wins[o], tol) for o in others], axis=1) \
            if others else np.zeros((len(t), 0), np.int8)
        out.append(t[free_space_keep(st, rule)].reset_index(drop=True))
    return out
