"""Exports of detections and tracklets to other tools' formats.

MOTChallenge text (tracklets), one line per tracklet point::

    frame, id, bb_left, bb_top, bb_width, bb_height, conf, x, y, z

* ``frame`` = crowdheads frame index + 1 (MOTChallenge counts frames from 1);
* ``id`` = ``track_id`` (>= 1);
* ``bb_*`` = the box (pixels, reference image) of the head: a vertical cylinder of radius
  ``head_radius`` (0.12 m) from ``height - head_height`` (0.25 m) to ``height`` above the
  ground point, projected into the reference view;
* ``conf`` = the detection's ``score`` (1 if the table has none);
* ``x, y`` = ground position (metres, world frame), ``z`` = head height (metres).

WILDTRACK-style JSON (detections), one file per frame ``<frame:08d>.json`` like the
dataset's ``annotations_positions``: a list of objects ::

    {"personID": track id (or the row number in the frame when not tracked),
     "positionID": index of the ground grid cell or -1 outside the grid,
     "x": metres, "y": metres, "height": metres, "score": float,
     "views": [{"viewNum": k, "xmin": , "ymin": , "xmax": , "ymax": }, ...]}

``views`` lists every camera of the rig in rig order (``viewNum`` 0, 1, ...), each with the
box of the person's body (a cylinder of radius ``body_radius`` = 0.25 m from the ground to
``height``), ``-1`` everywhere when the box is not inside that image.  The grid is
WILDTRACK's by default (origin (-3.0, -9.0) m, cell 0.025 m, 480 cells per row, 1440 rows):
``positionID = ix + width * iy`` with ``ix = floor((x - origin_x) / cell)``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..io import atomic_write_json, atomic_write_text

__all__ = ["cylinder_boxes", "mot_lines", "write_mot", "wildtrack_frames", "write_wildtrack",
           "WILDTRACK_GRID"]

#: origin_x, origin_y (m), cell (m), cells per row, rows
WILDTRACK_GRID = (-3.0, -9.0, 0.025, 480, 1440)


def cylinder_boxes(camera, xy: np.ndarray, z0: np.ndarray, z1: np.ndarray, radius: float,
                   n: int = 16) -> np.ndarray:
    """Image boxes (N, 4) ``xmin, ymin, xmax, ymax`` of vertical cylinders.

    Parameters
    ----------
    camera : crowdheads.camera.Camera
    xy : (N, 2) array
        Cylinder axes on the ground, metres.
    z0, z1 : (N,) arrays
        Bottom and top heights, metres.
    radius : float
        Radius, metres.
    n : int
        Points sampled on each rim.

    Returns
    -------
    (N, 4) float64; NaN rows where a rim point is behind the camera.
    """
    xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
    N = len(xy)
    if N == 0:
        return np.zeros((0, 4))
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = radius * np.column_stack([np.cos(a), np.sin(a)])
    z0 = np.broadcast_to(np.asarray(z0, dtype=np.float64), (N,))
    z1 = np.broadcast_to(np.asarray(z1, dtype=np.float64), (N,))
    P = []
    for z in (z0, z1):
        XY = xy[:, None, :] + ring[None, :, :]
        P.append(np.concatenate([XY, np.broadcast_to(z[:, None, None], (N, n, 1))], axis=2))
    P = np.concatenate(P, axis=1).reshape(-1, 3)
    uv = camera.project(P).reshape(N, 2 * n, 2)
    front = (camera.depth(P) > 0).reshape(N, 2 * n).all(axis=1)
    box = np.column_stack([uv[..., 0].min(1), uv[..., 1].min(1), uv[..., 0].max(1), uv[..., 1].max(1)])
    box[~front] = np.nan
    return box


def mot_lines(tracklets: pd.DataFrame, camera, head_radius: float = 0.12, head_height: float = 0.25
              ) -> list[str]:
    """MOTChallenge lines of a tracklets table (see the module docstring)."""
    t = tracklets.sort_values(["frame", "track_id"], kind="stable")
    xy = t[["x", "y"]].to_numpy(np.float64)
    h = t["height"].to_numpy(np.float64)
    box = cylinder_boxes(camera, xy, h - head_height, h, head_radius)
    conf = t["score"].to_numpy(np.float64) if "score" in t.columns else np.ones(len(t))
    lines = []
    for f, i, b, c, p, z in zip(t["frame"].to_numpy(), t["track_id"].to_numpy(), box, conf, xy, h):
        lines.append(f"{int(f) + 1},{int(i)},{b[0]:.2f},{b[1]:.2f},{b[2] - b[0]:.2f},{b[3] - b[1]:.2f},"
                     f"{c:.4f},{p[0]:.4f},{p[1]:.4f},{z:.4f}")
    return lines


def write_mot(path, tracklets: pd.DataFrame, camera, **kw) -> Path:
    """Write the MOTChallenge text file atomically."""
    lines = mot_lines(tracklets, camera, **kw)
    return atomic_write_text(path, "\n".join(lines) + ("\n" if lines else ""))


def _position_id(xy: np.ndarray, grid) -> np.ndarray:
    ox, oy, cell, width, rows = grid
    ix = np.floor((xy[:, 0] - ox) / cell).astype(np.int64)
    iy = np.floor((xy[:, 1] - oy) / cell).astype(np.int64)
    ok = (ix >= 0) & (ix < width) & (iy >= 0) & (iy < rows)
    return np.where(ok, ix + width * iy, -1)


def wildtrack_frames(detections: pd.DataFrame, rig, grid=WILDTRACK_GRID, body_radius: float = 0.25
                     ) -> dict[int, list]:
    """WILDTRACK-style records per frame ``{frame: [record, ...]}`` (module docstring)."""
    out: dict[int, list] = {}
    det = detections.sort_values("frame", kind="stable")
    xy = det[["x", "y"]].to_numpy(np.float64)
    h = det["height"].to_numpy(np.float64)
    pos = _position_id(xy, grid)
    boxes = []
    for g in rig.cameras.values():
        cam = g.camera
        b = cylinder_boxes(cam, xy, np.zeros(len(xy)), h, body_radius)
        inside = np.isfinite(b).all(1)
        if cam.width and cam.height:
            W, H = cam.width - 1, cam.height - 1
            inside &= (b[:, 2] >= 0) & (b[:, 3] >= 0) & (b[:, 0] <= W) & (b[:, 1] <= H)
            b = np.column_stack([np.clip(b[:, 0], 0, W), np.clip(b[:, 1], 0, H),
                                 np.clip(b[:, 2], 0, W), np.clip(b[:, 3], 0, H)])
        b = np.where(inside[:, None], np.round(np.nan_to_num(b)), -1).astype(np.int64)
        boxes.append(b)
    frames = det["frame"].to_numpy(np.int64)
    ids = det["track_id"].to_numpy(np.int64) if "track_id" in det.columns else None
    score = det["score"].to_numpy(np.float64) if "score" in det.columns else np.ones(len(det))
    count: dict[int, int] = {}
    for k in range(len(det)):
        f = int(frames[k])
        n = count.get(f, 0)
        count[f] = n + 1
        out.setdefault(f, []).append({
            "personID": int(ids[k]) if ids is not None else n,
            "positionID": int(pos[k]),
            "x": round(float(xy[k, 0]), 4), "y": round(float(xy[k, 1]), 4),
            "height": round(float(h[k]), 4), "score": round(float(score[k]), 4),
            "views": [{"viewNum": v, "xmin": int(b[k, 0]), "ymin": int(b[k, 1]),
                       "xmax": int(b[k, 2]), "ymax": int(b[k, 3])} for v, b in enumerate(boxes)],
        })
    return out


def write_wildtrack(folder, detections: pd.DataFrame, rig, frames=None, **kw) -> Path:
    """Write ``folder/<frame:08d>.json`` for every frame (``frames``: also the empty ones)."""
    folder = Path(folder)
    recs = wildtrack_frames(detections, rig, **kw)
    for f in sorted(set(recs) | set(int(x) for x in (frames or []))):
        atomic_write_json(folder / f"{f:08d}.json", recs.get(f, []))
    return folder
