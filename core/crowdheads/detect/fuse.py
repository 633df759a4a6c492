"""Fusion of the detections made with each camera as the reference (an extension of the paper).

The paper builds one height map, on the reference view.  A head that the reference sees
badly (small, half hidden, or matched at the wrong height) is often clear from another
camera, so the detector can run once per camera as the reference
(:meth:`crowdheads.rig.Rig.with_reference`) and the per-reference detections of a frame are
merged on the ground plane:

1. all detections of the frame, strongest first (``support``, then the order given);
2. each one not yet taken starts a fused detection and takes, from every *other* reference,
   the nearest detection not yet taken within ``radius`` metres (at most one per reference);
3. the fused detection is at the mean ``x, y`` and mean ``height`` of its members, its
   ``support`` is their sum, its ``score`` their maximum, ``n_refs`` the number of
   references that saw it, and ``u, v`` its position in the main reference image.

A detection seen by one reference only is kept by the fusion; whether it survives is decided
by the tracklet filter (:func:`crowdheads.detect.tracklets.track` ``min_refs``): a tracklet
is kept only when at least one of its detections was seen by ``min_refs`` references.  The
plain union of the references' detections raises recall but also collects every
reference's phantoms; ``min_refs = 2`` (and the free-space check of :mod:`.freespace`) keeps
most of the recall and drops most of those (``docs/method.md``).  It costs one height map
per camera.

With several references the columns of a detection mean: ``support`` the pixels of all its
members (of different images), ``score`` the best member's, ``u, v`` the head top projected into
the main reference image (it may lie outside the image for a head seen only from the others).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from .ground import head_pixels
from .maxima import DETECTION_COLUMNS, empty_detections

__all__ = ["fuse_detections", "empty_fused", "FUSED_COLUMNS"]

#: columns of a fused table: the detection columns and ``n_refs``
FUSED_COLUMNS = DETECTION_COLUMNS + ["n_refs"]


def empty_fused() -> pd.DataFrame:
    """An empty fused table (:data:`FUSED_COLUMNS`, detection dtypes, ``n_refs`` int64)."""
    return empty_detections().assign(n_refs=pd.Series([], dtype=np.int64))[FUSED_COLUMNS]


def fuse_detections(tables, geom, radius: float = 0.3) -> pd.DataFrame:
    """Merge the detections of one frame made from several references (module docstring).

    Parameters
    ----------
    tables : sequence of pandas.DataFrame
        One table per reference camera (columns :data:`DETECTION_COLUMNS`, one frame),
        the main reference first.
    geom : crowdheads.rig.CameraGeometry
        Main reference camera, for ``u, v``.
    radius : float
        Largest ground distance from the first (strongest) member of a fused detection to
        each other member, metres (> 0).

    Returns
    -------
    pandas.DataFrame
        Columns :data:`FUSED_COLUMNS`, one row per fused detection, in the order of their
        first members' support (largest first).

    Examples
    --------
    Two references see the same head 0.2 m apart, the second one also a head of its own:

    >>> import pandas as pd
    >>> from crowdheads import camera as cm
    >>> from crowdheads.rig import rig_from_cameras
    >>> a = pd.DataFrame({"frame": [0], "x": [1.0], "y": [2.0], "height": [1.7], "support": [30],
    ...                   "score": [0.5], "u": [0.0], "v": [0.0]})
    >>> b = pd.DataFrame({"frame": [0, 0], "x": [1.2, 5.0], "y": [2.0, 5.0], "height": [1.8, 1.6],
    ...                   "support": [20, 10], "score": [0.6, 0.2], "u": [0.0, 0.0], "v": [0.0, 0.0]})
    >>> K = cm.intrinsics(800, 800, 479.5, 269.5)
    >>> cams = {c: cm.look_at(K, eye=e, target=(0, 5, 0), width=960, height=540, id=c)
    ...         for c, e in (("c", (0, -6, 5)), ("r", (6, -4, 5)))}
    >>> f = fuse_detections([a, b], rig_from_cameras(cams, "c").ref)
    >>> f[["x", "y", "height", "support", "score", "n_refs"]].round(2).to_numpy().tolist()
    [[1.1, 2.0, 1.75, 50.0, 0.6, 2.0], [5.0, 5.0, 1.6, 10.0, 0.2, 1.0]]
    """
    if not radius > 0:
        raise ValueError(f"radius must be > 0 m, got {radius}")
    parts = [t for t in tables if len(t)]
    if not parts:
        return empty_fused()
    src = np.concatenate([np.full(len(t), i) for i, t in enumerate(tables) if len(t)])
    a = pd.concat(parts, ignore_index=True)
    frames = a["frame"].unique()
    if len(frames) != 1:
        raise ValueError(f"fuse_detections works on one frame, got frames {sorted(frames)[:5]}")
    xy = a[["x", "y"]].to_numpy(np.float64)
    h = a["height"].to_numpy(np.float64)
    sup = a["support"].to_numpy(np.int64)
    score = a["score"].to_numpy(np.float64)
    order = np.argsort(-sup, kind="stable")
    tree = cKDTree(xy)
    used = np.zeros(len(a), bool)
    rows = []
    for i in order:
        if used[i]:
            continue
        used[i] = True
        members = [i]
        near = [j for j in tree.query_ball_point(xy[i], radius) if not used[j] and src[j] != src[i]]
        near.sort(key=lambda j: (np.hypot(*(xy[j] - xy[i])), j))
        seen = {src[i]}
        for j in near:
            if src[j] not in seen:
                seen.add(src[j])
                members.append(j)
                used[j] = True
        m = np.array(members)
        rows.append((xy[m, 0].mean(), xy[m, 1].mean(), h[m].mean(), sup[m].sum(), score[m].max(),
                     len(m)))
    r = np.array(rows, dtype=np.float64)
    uv = head_pixels(geom, r[:, :2], r[:, 2])
    return pd.DataFrame({"frame": np.full(len(r), int(frames[0]), np.int64), "x": r[:, 0],
                         "y": r[:, 1], "height": r[:, 2], "support": r[:, 3].astype(np.int64),
                         "score": r[:, 4], "u": uv[:, 0], "v": uv[:, 1],
                         "n_refs": r[:, 5].astype(np.int64)})


def fuse_references(tables, height_maps, cameras, geom, params) -> pd.DataFrame:
    """One frame's multi-reference detections: the free-space check, then the fusion.

    Parameters
    ----------
    tables : sequence of pandas.DataFrame
        One detection table per reference camera, the main reference first.
    height_maps : sequence of (H, W) arrays
        Each reference's height map (metres, NaN = unknown), same order.
    cameras : sequence of crowdheads.camera.Camera
        Each reference's camera, same order.
    geom : crowdheads.rig.CameraGeometry
        Main reference, for ``u, v``.
    params : crowdheads.detect.DetectParams
        ``free_space``, ``free_space_window`` (px at 960 wide, scaled per image),
        ``free_space_tol`` and ``fuse_radius``.

    Returns
    -------
    pandas.DataFrame
        :data:`FUSED_COLUMNS` (:func:`fuse_detections` of the tables the check kept).
    """
    from .freespace import free_space_filter

    tables = list(tables)
    if params.free_space != "off" and len(tables) > 1:
        tables = free_space_filter(tables, list(height_maps), list(cameras), params.free_space,
                                   window=[max(1, int(round(params.free_space_window * h.shape[1] / 960.0)))
                                           for h in height_maps],
                                   tol=params.free_space_tol)
    return fuse_detections(tables, geom, params.fuse_radius)
