"""Tracklets: the paper's temporal filtering, steps 4-5 and the length threshold.

Frames are taken in increasing order of their index (the processed frames; a processed
frame without detections terminates every tracklet).  For each frame:

4. every centroid may extend an *active* tracklet (one extended in the previous processed
   frame) when it is **closer than** ``theta_d`` (m, on the ground) to the tracklet's
   linearly predicted position and its height is **closer than** ``theta_h`` (m) to the
   tracklet's mean height; otherwise it starts a new tracklet.  The linear prediction is
   ``p_k + (p_k - p_{k-1})`` (constant velocity over the last two detections) and ``p_k``
   for a tracklet of length 1.  A tracklet takes at most one centroid and a centroid
   extends at most one tracklet: among the admissible pairs the assignment minimising the
   summed distance to the predictions is chosen (Hungarian algorithm,
   ``scipy.optimize.linear_sum_assignment``), which maximises the number of extensions first.
5. a tracklet that is not extended is terminated.

At the end, tracklets of length (number of detections) ``<= theta_l`` are dropped;
``theta_l = 0`` keeps everything.  Paper defaults ``theta_d = 0.20``, ``theta_h = 0.15``;
the project's default ``theta_l = 1``.

Track ids are ``1, 2, ...`` in order of creation (first frame, then the row order of the
detections table), so they do not change when only ``theta_l`` changes.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment

__all__ = ["link_tracklets", "filter_tracklets", "filter_refs", "tracklets_table", "track",
           "TRACKLET_COLUMNS"]

TRACKLET_COLUMNS = ["track_id", "frame", "x", "y", "height"]


def _param(params, name, default):
    if params is None:
        return default
    if isinstance(params, dict):
        return params.get(name, default)
    return getattr(params, name, default)


def link_tracklets(detections: pd.DataFrame, theta_d: float = 0.20, theta_h: float = 0.15,
                   frames=None) -> np.ndarray:
    """Tracklet id of every detection (steps 4-5).

    Parameters
    ----------
    detections : pandas.DataFrame
        Columns ``frame, x, y, height`` (metres), any order of rows.
    theta_d : float
        Maximum distance (exclusive) to the predicted position, metres.
    theta_h : float
        Maximum difference (exclusive) to the tracklet's mean height, metres.
    frames : sequence of int, optional
        The processed frames, in any order.  Default: the frames of ``detections``.  A frame
        listed here but absent from ``detections`` ends every tracklet.

    Returns
    -------
    track_id : (N,) int64
        Aligned with the rows of ``detections``; ids start at 1.
    """
    n = len(detections)
    ids = np.zeros(n, dtype=np.int64)
    if n == 0:
        return ids
    fr = detections["frame"].to_numpy(dtype=np.int64)
    x = detections["x"].to_numpy(dtype=np.float64)
    y = detections["y"].to_numpy(dtype=np.float64)
    h = detections["height"].to_numpy(dtype=np.float64)
    all_frames = np.unique(fr) if frames is None else np.unique(np.concatenate(
        [np.asarray(list(frames), dtype=np.int64), fr]))
    order = np.argsort(fr, kind="stable")
    starts = np.searchsorted(fr[order], all_frames, side="left")
    stops = np.searchsorted(fr[order], all_frames, side="right")

    # state of active tracklets (parallel lists)
    act_id = np.zeros(0, np.int64)
    act_last = np.zeros((0, 2))
    act_prev = np.zeros((0, 2))
    act_len = np.zeros(0, np.int64)
    act_hsum = np.zeros(0)
    next_id = 1
    for a, b in zip(starts, stops):
        rows = order[a:b]
        m = len(rows)
        if m == 0:
            act_id = act_id[:0]
            act_last, act_prev, act_len, act_hsum = act_last[:0], act_prev[:0], act_len[:0], act_hsum[:0]
            continue
        c = np.column_stack([x[rows], y[rows]])
        ch = h[rows]
        assigned = np.full(m, -1, dtype=np.int64)  # index into active tracklets
        if len(act_id):
            pred = np.where((act_len >= 2)[:, None], 2 * act_last - act_prev, act_last)
            d = np.linalg.norm(pred[:, None, :] - c[None, :, :], axis=2)  # (T, m)
            mean_h = act_hsum / act_len
            ok = (d < theta_d) & (np.abs(mean_h[:, None] - ch[None, :]) < theta_h)
            if ok.any():
                big = theta_d * (min(d.shape) + 1) + 1.0
                cost = np.where(ok, d, big)
                ti, ci = linear_sum_assignment(cost)
                good = ok[ti, ci]
                assigned[ci[good]] = ti[good]
        new_id = np.empty(m, np.int64)
        new_last = c.copy()
        new_prev = c.copy()
        new_len = np.ones(m, np.int64)
        new_hsum = ch.copy()
        ext = assigned >= 0
        t = assigned[ext]
        new_id[ext] = act_id[t]
        new_prev[ext] = act_last[t]
        new_len[ext] = act_len[t] + 1
        new_hsum[ext] = act_hsum[t] + ch[ext]
        k = int((~ext).sum())
        new_id[~ext] = np.arange(next_id, next_id + k)
        next_id += k
        ids[rows] = new_id
        # the active set of the next frame: tracklets extended here (others terminate, step 5)
        act_id, act_last, act_prev, act_len, act_hsum = new_id, new_last, new_prev, new_len, new_hsum
    return ids


def filter_tracklets(track_id: np.ndarray, theta_l: int = 1) -> np.ndarray:
    """Boolean mask (N,) of the detections whose tracklet is longer than ``theta_l``.

    Examples
    --------
    >>> filter_tracklets(np.array([1, 1, 2, 3, 3, 3]), theta_l=1).tolist()
    [True, True, False, True, True, True]
    >>> bool(filter_tracklets(np.array([4]), theta_l=0)[0])
    True
    """
    track_id = np.asarray(track_id, dtype=np.int64)
    if len(track_id) == 0:
        return np.zeros(0, dtype=bool)
    _, inv, cnt = np.unique(track_id, return_inverse=True, return_counts=True)
    return cnt[inv] > int(theta_l)


def filter_refs(detections: pd.DataFrame, track_id: np.ndarray, min_refs: int = 2) -> np.ndarray:
    """Mask (N,) of the detections whose tracklet has a detection seen by ``min_refs``
    references (multi-reference detection, :mod:`.fuse`); all True without an ``n_refs``
    column or for ``min_refs <= 1``.

    >>> import pandas as pd
    >>> d = pd.DataFrame({"n_refs": [1, 2, 1, 1]})
    >>> filter_refs(d, np.array([0, 0, 1, 1])).tolist()
    [True, True, False, False]
    """
    track_id = np.asarray(track_id)
    if "n_refs" not in detections.columns or int(min_refs) <= 1 or len(track_id) == 0:
        return np.ones(len(track_id), bool)
    _, inv = np.unique(track_id, return_inverse=True)
    best = np.zeros(inv.max() + 1, np.int64)
    np.maximum.at(best, inv, detections["n_refs"].to_numpy(np.int64))
    return best[inv] >= int(min_refs)


def tracklets_table(detections: pd.DataFrame) -> pd.DataFrame:
    """``track_id, frame, x, y, height`` sorted by track then frame (detections with ``track_id``)."""
    t = detections[TRACKLET_COLUMNS].sort_values(["track_id", "frame"], kind="stable")
    return t.reset_index(drop=True)


def track(detections: pd.DataFrame, params=None, frames=None, theta_d=None, theta_h=None,
          theta_l=None, min_refs=None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Link, filter and tabulate tracklets.

    Parameters
    ----------
    detections : pandas.DataFrame
        Per-frame detections (columns ``frame, x, y, height``, others kept).
    params : object or dict, optional
        Anything with ``theta_d``, ``theta_h``, ``theta_l`` (and ``min_refs``; e.g. the
        scene's ``TrackingParams``); the keyword arguments override it.
    frames : sequence of int, optional
        The processed frames (see :func:`link_tracklets`).
    min_refs : int, optional
        Multi-reference detections (an ``n_refs`` column, :mod:`.fuse`): a tracklet is kept
        only if at least one of its detections was seen by ``min_refs`` references
        (default 2; 1 keeps all).  Ignored without an ``n_refs`` column.

    Returns
    -------
    kept : pandas.DataFrame
        The detections of the tracklets kept, with a ``track_id`` column, sorted by frame.
    tracklets : pandas.DataFrame
        ``track_id, frame, x, y, height`` of the same rows, sorted by track and frame.
    """
    td = _param(params, "theta_d", 0.20) if theta_d is None else theta_d
    th = _param(params, "theta_h", 0.15) if theta_h is None else theta_h
    tl = _param(params, "theta_l", 1) if theta_l is None else theta_l
    det = detections.sort_values("frame", kind="stable").reset_index(drop=True)
    det["track_id"] = link_tracklets(det, td, th, frames)
    mr = int(_param(params, "min_refs", 2) if min_refs is None else min_refs)
    ids = det["track_id"].to_numpy()
    kept = det[filter_tracklets(ids, tl) & filter_refs(det, ids, mr)].reset_index(drop=True)
    return kept, tracklets_table(kept)
