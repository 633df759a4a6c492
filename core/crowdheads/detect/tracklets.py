"""Tracklets: the paper's temporal filtering, steps 4-5 and the length threshold.

Frames are taken in increasing order of their index (the processed frames; a processed
frame without detections is a frame where every tracklet is missed).  For each frame:

4. every centroid may extend an *active* tracklet (one extended in the previous processed
   frame) when it is **closer than** ``theta_d`` (m, on the ground) to the tracklet's
   linearly predicted position and its height is **closer than** ``theta_h`` (m) to the
   tracklet's mean height; otherwise it starts a new tracklet.  The linear prediction
   (see *Linear prediction* below) is the least-squares line through the tracklet's last
   ``predict_window`` detections, and ``p_k`` for a tracklet of length 1.  A tracklet takes
   at most one centroid and a centroid
   extends at most one tracklet: among the admissible pairs the assignment minimising the
   summed distance to the predictions is chosen (Hungarian algorithm,
   ``scipy.optimize.linear_sum_assignment``), which maximises the number of extensions first.
5. a tracklet that is not extended is terminated.

At the end, tracklets of length (number of detections) ``<= theta_l`` are dropped;
``theta_l = 0`` keeps everything.  Paper defaults ``theta_d = 0.20``, ``theta_h = 0.15``;
the project's default ``theta_l = 1``.  With gap bridging over more than one frame
(``max_gap = g > 1``, below) the length a tracklet must exceed grows with the gaps it may
bridge: ``theta_l + g - 1`` (:func:`length_threshold`; the paper's ``theta_l`` for
``g <= 1``).

Linear prediction (``predict_window``)
    The paper predicts the tracklet "linearly" without saying from what.  With
    ``predict_window = n >= 3`` (the default of :class:`crowdheads.config.TrackingParams`: 5)
    the prediction is the least-squares line ``p(t) = a + b t`` fitted to the last ``n``
    detections of the tracklet (fewer while it is shorter), ``t`` the index of their
    processed frames, evaluated at the current frame.  ``n = 2`` is the line through the last
    two detections, ``p_k + (p_k - p_{k-1})`` for consecutive frames (:func:`link_tracklets`'
    default); ``n = 1`` predicts ``p_k`` (no velocity).  The two-point rule amplifies the
    detector's position noise (``2 e_k - e_{k-1}``), the fit averages it: on held-out
    synthetic dense scenes (every reference, 60 frames each) ``n = 5`` against ``n = 2``
    raises F1 on every scene and lowers precision on none (``docs/method.md``).

Gap bridging (``max_gap``, an extension; ``max_gap = 0`` is exactly the paper)
    A head missed by the detector in one frame cuts its tracklet in two short ones, which
    ``theta_l`` then drops.  With ``max_gap = g`` step 5 waits: a tracklet not extended stays
    *open* for ``g`` more processed frames.  After step 4 (the active tracklets first, as in
    the paper), the centroids left over may extend an open tracklet under the same two tests,
    its prediction carried over the gap (the fitted line at the current frame; with
    ``predict_window = 2``, ``p_k + a (p_k - p_{k-1}) / dt`` for a tracklet last seen ``a``
    processed frames ago, ``dt`` processed frames between its last two detections; ``p_k``
    for a tracklet of length 1), again by a Hungarian assignment.  The
    length tested by ``theta_l`` still counts detections only.  :func:`fill_gaps` then adds,
    in each processed frame a kept tracklet missed, a detection interpolated linearly between
    the two around the gap (``support = 0`` marks it).

Length threshold with gaps (:func:`length_threshold`)
    Bridging lets a tracklet collect its detections from ``g + 1`` frames instead of one, so
    scattered phantoms (a second peak on a shoulder, a mismatch) chain into tracklets more
    easily: with ``g = 3`` and the paper's rule ``length > theta_l = 1`` precision is 0.822
    against 0.872 with ``g = 1`` on the dense tuning scene (recall 0.923 against 0.902).  A
    tracklet that may bridge gaps of ``g`` frames must hold more than ``theta_l + g - 1``
    detections (``theta_l > 0``; ``theta_l = 0`` still keeps everything), which is the paper's
    rule for ``g <= 1``.  It lets the tracker follow people seen intermittently (short people
    behind taller ones) without admitting the phantoms: measured on the dense tuning scene
    (seed 0, frames 0-19, every reference, the defaults otherwise) ``g = 1, 2, 3, 4`` gave F1
    0.887, 0.894, 0.897, 0.896 (precision / recall 0.872 / 0.902 for ``g = 1``, 0.911 / 0.884
    for ``g = 3``, the default; ``docs/method.md``).

Track ids are ``1, 2, ...`` in order of creation (first frame, then the row order of the
detections table), so they do not change when only ``theta_l`` changes.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment

__all__ = ["link_tracklets", "length_threshold", "filter_tracklets", "filter_refs", "fill_gaps",
           "select_tracklets", "tracklets_table", "track", "TRACKLET_COLUMNS"]

TRACKLET_COLUMNS = ["track_id", "frame", "x", "y", "height"]


def _param(params, name, default):
    if params is None:
        return default
    if isinstance(params, dict):
        return params.get(name, default)
    return getattr(params, name, default)


def link_tracklets(detections: pd.DataFrame, theta_d: float = 0.20, theta_h: float = 0.15,
                   frames=None, max_gap: int = 0, predict_window: int = 2) -> np.ndarray:
    """Tracklet id of every detection (steps 4-5, and the gap bridging of ``max_gap``).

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
        listed here but absent from ``detections`` is a frame where nothing was detected.
    max_gap : int
        0 (default): the paper's step 5, a tracklet not extended in a processed frame ends.
        ``g > 0``: it stays open for ``g`` more processed frames (module docstring).
    predict_window : int
        Detections the linear prediction is fitted to (module docstring, *Linear
        prediction*): 2 (default) the last two, ``n >= 3`` the least-squares line through the
        last ``n``, 1 the last position.

    Returns
    -------
    track_id : (N,) int64
        Aligned with the rows of ``detections``; ids start at 1.

    Examples
    --------
    >>> d = pd.DataFrame({"frame": [0, 1, 3], "x": [0.0, 0.1, 0.3], "y": 0.0, "height": 1.7})
    >>> link_tracklets(d, frames=range(4)).tolist()            # frame 2 missed: two tracklets
    [1, 1, 2]
    >>> link_tracklets(d, frames=range(4), max_gap=1).tolist()  # bridged: one
    [1, 1, 1]

    A walker at 0.1 m per frame detected 0.12 m too far in frame 4: the line through the last
    two detections overshoots in frame 5 (prediction 0.74 m for a detection at 0.50 m, 0.24 m
    off: a new tracklet), the least-squares line through the last five does not (0.596 m):

    >>> w = pd.DataFrame({"frame": range(6), "x": [0.0, 0.1, 0.2, 0.3, 0.52, 0.5],
    ...                   "y": 0.0, "height": 1.7})
    >>> link_tracklets(w).tolist(), link_tracklets(w, predict_window=5).tolist()
    ([1, 1, 1, 1, 1, 2], [1, 1, 1, 1, 1, 1])
    """
    n = len(detections)
    ids = np.zeros(n, dtype=np.int64)
    if n == 0:
        return ids
    max_gap = int(max_gap)
    if max_gap < 0:
        raise ValueError(f"max_gap must be >= 0, got {max_gap}")
    nw = int(predict_window)
    if nw < 1:
        raise ValueError(f"predict_window must be >= 1, got {predict_window}")
    nh = max(nw, 2)     # history kept per tracklet (positions and their processed frames)
    fr = detections["frame"].to_numpy(dtype=np.int64)
    x = detections["x"].to_numpy(dtype=np.float64)
    y = detections["y"].to_numpy(dtype=np.float64)
    h = detections["height"].to_numpy(dtype=np.float64)
    all_frames = np.unique(fr) if frames is None else np.unique(np.concatenate(
        [np.asarray(list(frames), dtype=np.int64), fr]))
    order = np.argsort(fr, kind="stable")
    starts = np.searchsorted(fr[order], all_frames, side="left")
    stops = np.searchsorted(fr[order], all_frames, side="right")

    # open tracklets (parallel arrays): id, length, summed height, and the positions of their
    # last nh detections with the processed-frame positions of these (oldest first; a new
    # tracklet fills every slot with its first detection, so its "previous" one is itself)
    t_id = np.zeros(0, np.int64)
    t_len = np.zeros(0, np.int64)
    t_hsum = np.zeros(0)
    t_hp = np.zeros((0, nh, 2))
    t_ht = np.zeros((0, nh), np.int64)
    next_id = 1
    for pos, (a, b) in enumerate(zip(starts, stops)):
        rows = order[a:b]
        m = len(rows)
        # tracklets whose last detection is more than max_gap + 1 processed frames back end
        keep = pos - t_ht[:, -1] <= max_gap + 1
        t_id, t_len, t_hsum, t_hp, t_ht = t_id[keep], t_len[keep], t_hsum[keep], t_hp[keep], t_ht[keep]
        if m == 0:
            continue
        c = np.column_stack([x[rows], y[rows]])
        ch = h[rows]
        assigned = np.full(m, -1, dtype=np.int64)  # index into the open tracklets
        if len(t_id):
            t_last = t_hp[:, -1]
            age = pos - t_ht[:, -1]  # 1: extended in the previous processed frame (the paper's active set)
            if nw == 1:
                pred = t_last
            elif nw == 2:
                # a tracklet of length 1 has t_prev == t_last, so its prediction is t_last; the
                # paper's p_k + (p_k - p_{k-1}) is written as such for age 1 (bit for bit that formula)
                t_prev = t_hp[:, -2]
                t_dt = np.maximum(t_ht[:, -1] - t_ht[:, -2], 1)
                step = (t_last - t_prev) / t_dt[:, None]
                pred = np.where(((age == 1) & (t_dt == 1))[:, None], 2 * t_last - t_prev,
                                t_last + step * age[:, None])
            else:
                pred = _fitted_prediction(t_hp, t_ht, np.minimum(t_len, nw), float(pos))
            d = np.linalg.norm(pred[:, None, :] - c[None, :, :], axis=2)  # (T, m)
            mean_h = t_hsum / t_len
            ok = (d < theta_d) & (np.abs(mean_h[:, None] - ch[None, :]) < theta_h)
            # step 4 among the active tracklets first, then the open ones for what is left
            for stage in ((age == 1), (age > 1)):
                okk = ok & stage[:, None] & (assigned < 0)[None, :]
                if not okk.any():
                    continue
                big = theta_d * (min(d.shape) + 1) + 1.0
                ti, ci = linear_sum_assignment(np.where(okk, d, big))
                good = okk[ti, ci]
                assigned[ci[good]] = ti[good]
        ext = assigned >= 0
        t = assigned[ext]
        new_id = np.empty(m, np.int64)
        new_id[ext] = t_id[t]
        k = int((~ext).sum())
        new_id[~ext] = np.arange(next_id, next_id + k)
        next_id += k
        ids[rows] = new_id
        new_len = np.ones(m, np.int64)
        new_len[ext] = t_len[t] + 1
        new_hsum = ch.copy()
        new_hsum[ext] = t_hsum[t] + ch[ext]
        new_hp = np.repeat(c[:, None, :], nh, axis=1)
        new_ht = np.full((m, nh), pos, np.int64)
        new_hp[ext, :-1] = t_hp[t, 1:]
        new_ht[ext, :-1] = t_ht[t, 1:]
        # the open set of the next frame: tracklets extended here, then those not extended
        # (step 5 ends these at the next frame unless max_gap > 0)
        rest = np.ones(len(t_id), bool)
        rest[t] = False
        t_id = np.concatenate([new_id, t_id[rest]])
        t_len = np.concatenate([new_len, t_len[rest]])
        t_hsum = np.concatenate([new_hsum, t_hsum[rest]])
        t_hp = np.concatenate([new_hp, t_hp[rest]])
        t_ht = np.concatenate([new_ht, t_ht[rest]])
    return ids


def _fitted_prediction(hp: np.ndarray, ht: np.ndarray, n: np.ndarray, t: float) -> np.ndarray:
    """Least-squares lines through the last ``n`` positions of each tracklet, at time ``t``.

    Parameters
    ----------
    hp : (T, M, 2) array
        Positions, metres, oldest first, right-aligned (the last ``n[i]`` rows of ``hp[i]``
        are valid).
    ht : (T, M) array
        Their processed-frame positions.
    n : (T,) int array
        Valid positions per tracklet, ``1 <= n <= M``.
    t : float
        Processed-frame position to predict.

    Returns
    -------
    (T, 2) array
        ``a + b t`` of the line fitted to each tracklet's positions against ``ht`` (per
        coordinate); the last position where ``n = 1``.

    Examples
    --------
    Three positions on a line and a noisy pair (the line of the pair):

    >>> hp = np.array([[[0.0, 0.0], [0.1, 0.0], [0.2, 0.0]], [[0.0, 0.0], [0.0, 0.0], [0.3, 0.1]]])
    >>> ht = np.array([[0.0, 1.0, 2.0], [0.0, 0.0, 5.0]])
    >>> _fitted_prediction(hp, ht, np.array([3, 1]), 3.0).round(3).tolist()
    [[0.3, 0.0], [0.3, 0.1]]
    """
    M = hp.shape[1]
    w = (np.arange(M)[None, :] >= (M - n)[:, None]).astype(np.float64)      # (T, M)
    cnt = w.sum(axis=1)
    tm = (w * ht).sum(axis=1) / cnt
    pm = (w[:, :, None] * hp).sum(axis=1) / cnt[:, None]
    dt = (ht - tm[:, None]) * w
    stt = (dt * dt).sum(axis=1)
    stp = (dt[:, :, None] * (hp - pm[:, None, :])).sum(axis=1)
    slope = np.divide(stp, stt[:, None], out=np.zeros_like(stp), where=stt[:, None] > 0)
    return np.where((n > 1)[:, None], pm + slope * (t - tm)[:, None], hp[:, -1])


def length_threshold(theta_l: int = 1, max_gap: int = 0) -> int:
    """The length (detections) a tracklet must exceed to be kept.

    ``theta_l`` for ``max_gap <= 1`` (the paper's rule), ``theta_l + max_gap - 1`` when the
    tracklets may bridge longer gaps (module docstring, *Length threshold with gaps*); 0 for
    ``theta_l = 0``, which keeps every tracklet.

    Examples
    --------
    >>> length_threshold(1, 0), length_threshold(1, 1), length_threshold(1, 3), length_threshold(2, 3)
    (1, 1, 3, 4)
    >>> length_threshold(0, 3)
    0
    """
    theta_l, max_gap = int(theta_l), int(max_gap)
    if theta_l < 0 or max_gap < 0:
        raise ValueError(f"theta_l and max_gap must be >= 0, got {theta_l} and {max_gap}")
    return 0 if theta_l == 0 else theta_l + max(max_gap - 1, 0)


def filter_tracklets(track_id: np.ndarray, theta_l: int = 1, max_gap: int = 0) -> np.ndarray:
    """Boolean mask (N,) of the detections whose tracklet is longer than
    :func:`length_threshold` ``(theta_l, max_gap)``: ``theta_l`` detections for
    ``max_gap <= 1`` (the paper), ``theta_l + max_gap - 1`` for longer gaps.  Pass the
    ``max_gap`` the tracklets were linked with (:func:`link_tracklets`); the default 0 is the
    paper's rule, not ``TrackingParams``' default.

    Examples
    --------
    >>> filter_tracklets(np.array([1, 1, 2, 3, 3, 3]), theta_l=1).tolist()
    [True, True, False, True, True, True]
    >>> filter_tracklets(np.array([1, 1, 2, 3, 3, 3]), theta_l=1, max_gap=3).tolist()
    [False, False, False, False, False, False]
    >>> bool(filter_tracklets(np.array([4]), theta_l=0)[0])
    True
    """
    track_id = np.asarray(track_id, dtype=np.int64)
    n_min = length_threshold(theta_l, max_gap)
    if len(track_id) == 0:
        return np.zeros(0, dtype=bool)
    _, inv, cnt = np.unique(track_id, return_inverse=True, return_counts=True)
    return cnt[inv] > n_min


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


def fill_gaps(kept: pd.DataFrame, frames=None) -> pd.DataFrame:
    """Interpolated detections in the gaps of the tracklets (``max_gap > 0``).

    For every tracklet of ``kept`` (a ``track_id`` column) and every processed frame between
    its first and last detection where it has none, one row is added, linearly interpolated
    in the frame index between the two detections around the gap: ``x, y, height, u, v`` and
    ``score``; ``support`` (and ``n_refs`` if present) is 0, which marks the row as
    interpolated (a detection has ``support >= 1``).

    Parameters
    ----------
    kept : pandas.DataFrame
        Detections with ``frame, x, y, height, track_id`` (other columns kept).
    frames : sequence of int, optional
        The processed frames; default: the frames of ``kept``.

    Returns
    -------
    pandas.DataFrame
        ``kept`` followed by the interpolated rows, sorted by frame (stable: within a frame the
        detections first, then the interpolated rows by track id).

    Examples
    --------
    >>> d = pd.DataFrame({"frame": [0, 2], "x": [0.0, 0.4], "y": 0.0, "height": [1.7, 1.8],
    ...                   "support": [30, 20], "track_id": 1})
    >>> f = fill_gaps(d, frames=[0, 1, 2])
    >>> f[["frame", "x", "height", "support"]].round(3).values.tolist()
    [[0.0, 0.0, 1.7, 30.0], [1.0, 0.2, 1.75, 0.0], [2.0, 0.4, 1.8, 20.0]]
    """
    if len(kept) == 0:
        return kept.reset_index(drop=True)
    fr_all = np.unique(np.asarray(list(frames), np.int64) if frames is not None
                       else kept["frame"].to_numpy(np.int64))
    k = kept.sort_values(["track_id", "frame"], kind="stable")
    tid = k["track_id"].to_numpy(np.int64)
    f = k["frame"].to_numpy(np.int64)
    same = tid[1:] == tid[:-1]
    # processed frames strictly between consecutive detections of a tracklet
    pa = np.searchsorted(fr_all, f[:-1], side="right")
    pb = np.searchsorted(fr_all, f[1:], side="left")
    n_miss = np.where(same, np.maximum(pb - pa, 0), 0)
    if n_miss.sum() == 0:
        return kept.sort_values("frame", kind="stable").reset_index(drop=True)
    seg = np.repeat(np.arange(len(n_miss)), n_miss)                 # gap -> its left detection
    off = np.arange(len(seg)) - np.repeat(np.cumsum(n_miss) - n_miss, n_miss)
    mf = fr_all[pa[seg] + off]
    w = (mf - f[seg]) / (f[seg + 1] - f[seg]).astype(np.float64)
    rows = {}
    for col in kept.columns:
        if col == "frame":
            rows[col] = mf
        elif col == "track_id":
            rows[col] = tid[seg]
        elif col in ("support", "n_refs"):
            rows[col] = np.zeros(len(seg), kept[col].dtype)
        elif col in ("x", "y", "height", "u", "v", "score"):
            v = k[col].to_numpy(np.float64)
            rows[col] = (1 - w) * v[seg] + w * v[seg + 1]
        else:
            rows[col] = np.full(len(seg), np.nan) if kept[col].dtype.kind == "f" else \
                k[col].to_numpy()[seg]
    filled = pd.DataFrame(rows, columns=kept.columns).astype(kept.dtypes.to_dict())
    filled = filled.sort_values(["frame", "track_id"], kind="stable")
    out = pd.concat([kept, filled], ignore_index=True)
    return out.sort_values("frame", kind="stable").reset_index(drop=True)


def select_tracklets(det: pd.DataFrame, track_id: np.ndarray, theta_l: int = 1, min_refs: int = 2,
                     fill: bool = False, frames=None, max_gap: int = 0) -> pd.DataFrame:
    """The detections of the tracklets kept (``theta_l``, ``min_refs``), with ``track_id``, and
    the interpolated gaps if ``fill`` (:func:`fill_gaps`); sorted by frame.

    ``max_gap`` is the one the tracklets were linked with (:func:`link_tracklets`); it sets
    the length threshold with ``theta_l`` (:func:`length_threshold`).  ``theta_l = 0`` keeps
    every detection: the ``min_refs`` rule is part of the tracklet filter and is off with it."""
    d = det.copy()
    d["track_id"] = np.asarray(track_id, np.int64)
    ids = d["track_id"].to_numpy()
    keep = filter_tracklets(ids, theta_l, max_gap)
    if int(theta_l) > 0:
        keep &= filter_refs(d, ids, min_refs)
    kept = d[keep]
    kept = kept.sort_values("frame", kind="stable").reset_index(drop=True)
    return fill_gaps(kept, frames) if fill else kept


def tracklets_table(detections: pd.DataFrame) -> pd.DataFrame:
    """``track_id, frame, x, y, height`` sorted by track then frame (detections with ``track_id``)."""
    t = detections[TRACKLET_COLUMNS].sort_values(["track_id", "frame"], kind="stable")
    return t.reset_index(drop=True)


def track(detections: pd.DataFrame, params=None, frames=None, theta_d=None, theta_h=None,
          theta_l=None, min_refs=None, max_gap=None, fill=None, predict_window=None
          ) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Link, filter and tabulate tracklets.

    Parameters
    ----------
    detections : pandas.DataFrame
        Per-frame detections (columns ``frame, x, y, height``, others kept).
    params : object or dict, optional
        Anything with ``theta_d``, ``theta_h``, ``theta_l`` (and ``min_refs``, ``max_gap``,
        ``fill_gaps``; e.g. the scene's ``TrackingParams``); the keyword arguments override it.
    frames : sequence of int, optional
        The processed frames (see :func:`link_tracklets`).
    min_refs : int, optional
        Multi-reference detections (an ``n_refs`` column, :mod:`.fuse`): a tracklet is kept
        only if at least one of its detections was seen by ``min_refs`` references
        (default 2; 1 keeps all).  Ignored without an ``n_refs`` column, and with
        ``theta_l = 0`` (which keeps every detection).
    max_gap : int, optional
        Processed frames a tracklet may miss and still be extended (default 3, as
        ``TrackingParams``; 0 is the paper); above 1 it also raises the length threshold to
        ``theta_l + max_gap - 1`` (:func:`length_threshold`).
    fill : bool, optional
        Add the interpolated detections of the gaps (:func:`fill_gaps`; default True, which
        changes nothing when ``max_gap = 0``).
    predict_window : int, optional
        Detections the linear prediction is fitted to (default 5, as ``TrackingParams``; 2 is
        the line through the last two, :func:`link_tracklets`).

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
    mg = int(_param(params, "max_gap", 3) if max_gap is None else max_gap)
    fl = bool(_param(params, "fill_gaps", True) if fill is None else fill)
    mr = int(_param(params, "min_refs", 2) if min_refs is None else min_refs)
    pw = int(_param(params, "predict_window", 5) if predict_window is None else predict_window)
    det = detections.sort_values("frame", kind="stable").reset_index(drop=True)
    ids = link_tracklets(det, td, th, frames, max_gap=mg, predict_window=pw)
    kept = select_tracklets(det, ids, tl, mr, fill=fl and mg > 0, frames=frames, max_gap=mg)
    return kept, tracklets_table(kept)
