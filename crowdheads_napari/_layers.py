"""Core results -> napari layer data (plain numpy / pandas; no algorithm, no Qt).

Layout of the viewer
--------------------
The camera views are placed side by side in scene order, left to right, with a small gap:
view ``k`` is translated by ``(0, offset_k)`` in (row, column) world coordinates.  Layers that
live on the time axis (frames, annotations, detections, tracks) have 3 dimensions
``(t, row, col)``; their time axis is scaled and translated so that the world time coordinate
*is the video frame number* (``t_world = start + step * index``), and the data coordinate is
the index into the scene's frame range.  Overlays drawn once for all frames (height map,
epipolar segments, vanishing lines) are 2D layers, broadcast over time by napari.

Every layer the plugin makes carries ``metadata["crowdheads"]`` (:func:`layer_meta`): the scene
file, the role of the layer and the camera it belongs to, so widgets find their layers.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

__all__ = ["Layout", "ViewPlacement", "layer_meta", "lazy_frames", "annotations_to_points",
           "points_to_annotations", "detections_to_points", "detections_to_tracks",
           "epipolar_shapes", "line_in_rect", "vertical_poles", "status_colors", "STATUS_COLORS",
           "META"]

META = "crowdheads"
GAP_FRACTION = 0.03

#: colours of evaluation statuses (TP green, FP red, FN orange, unevaluated white/cyan)
STATUS_COLORS = {"TP": "#33dd55", "FP": "#ff3333", "FN": "#ffaa00", "": "#ffffff",
                 "annotation": "#00ffff", "detection": "#ff00ff"}


@dataclass(frozen=True)
class ViewPlacement:
    """Where one camera view sits: ``offset`` (row, col) world pixels, ``size`` (w, h)."""

    camera: str
    offset: tuple[float, float]
    size: tuple[int, int]

    def contains(self, world_rc) -> bool:
        """True if the world point ``(row, col)`` falls on this view."""
        r, c = float(world_rc[0]) - self.offset[0], float(world_rc[1]) - self.offset[1]
        return -0.5 <= r < self.size[1] - 0.5 and -0.5 <= c < self.size[0] - 0.5


@dataclass(frozen=True)
class Layout:
    """The placement of all views and the time axis of a scene in the viewer.

    Attributes
    ----------
    views : dict of str -> ViewPlacement
        In scene order.
    reference : str
    start, step : int
        World time ``t = start + step * index``.
    n_frames : int
        Number of frames in the scene's range.
    """

    views: dict
    reference: str
    start: int = 0
    step: int = 1
    n_frames: int = 1
    extra: dict = field(default_factory=dict)

    @classmethod
    def side_by_side(cls, sizes: dict, reference: str, start: int = 0, step: int = 1,
                     n_frames: int = 1, gap: float | None = None) -> Layout:
        """Views left to right in the order of ``sizes`` (camera id -> (w, h))."""
        gap = GAP_FRACTION * max(w for w, _ in sizes.values()) if gap is None else gap
        views, x = {}, 0.0
        for cid, (w, h) in sizes.items():
            views[cid] = ViewPlacement(cid, (0.0, float(x)), (int(w), int(h)))
            x += w + gap
        return cls(views, reference, int(start), int(step), int(n_frames))

    @property
    def ref(self) -> ViewPlacement:
        return self.views[self.reference]

    @property
    def neighbours(self) -> list[str]:
        return [c for c in self.views if c != self.reference]

    def time_scale(self, cid: str) -> tuple[float, float, float]:
        return (float(self.step), 1.0, 1.0)

    def time_translate(self, cid: str) -> tuple[float, float, float]:
        o = self.views[cid].offset
        return (float(self.start), o[0], o[1])

    def translate2d(self, cid: str) -> tuple[float, float]:
        return tuple(self.views[cid].offset)

    def index_of(self, frame) -> np.ndarray:
        """Data time coordinate (index into the range) of video frame numbers."""
        return (np.asarray(frame, dtype=np.float64) - self.start) / self.step

    def frame_of(self, index) -> np.ndarray:
        """Video frame numbers of data time coordinates (rounded to the nearest frame)."""
        return np.rint(self.start + self.step * np.asarray(index, dtype=np.float64)).astype(np.int64)

    def view_at(self, world_rc):
        """Camera id of the view under a world point ``(row, col)``, or None."""
        for cid, v in self.views.items():
            if v.contains(world_rc):
                return cid
        return None

    def to_dict(self) -> dict:
        return {"reference": self.reference, "start": self.start, "step": self.step,
                "n_frames": self.n_frames,
                "views": {c: {"offset": list(v.offset), "size": list(v.size)}
                          for c, v in self.views.items()}}

    @classmethod
    def from_dict(cls, d: dict) -> Layout:
        views = {c: ViewPlacement(c, tuple(v["offset"]), tuple(v["size"]))
                 for c, v in d["views"].items()}
        return cls(views, d["reference"], d["start"], d["step"], d["n_frames"])


def layer_meta(scene_path, layout: Layout, role: str, camera: str | None = None, **extra) -> dict:
    """``metadata`` dict of a plugin layer (``{"crowdheads": {...}}``)."""
    d = {"scene": str(scene_path), "role": role, "camera": camera, "layout": layout.to_dict()}
    d.update(extra)
    return {META: d}


def _read_one(read, i: int) -> np.ndarray:
    return np.asarray(read(int(i)))[None]


def lazy_frames(read, indices, size: tuple[int, int]):
    """A dask array ``(n, H, W, 3) uint8`` whose frame ``k`` is ``read(indices[k])`` on demand.

    The graph is written directly (one task per frame, no tokenising of the source), so
    building it for a long video costs microseconds per frame and reads nothing.

    Parameters
    ----------
    read : callable
        ``read(i) -> (H, W, 3) uint8`` (a FrameSource's ``read``).
    indices : sequence of int
        Video frame numbers.
    size : (w, h)
    """
    import uuid

    import dask.array as da

    w, h = size
    indices = [int(i) for i in indices]
    name = f"crowdheads-frames-{uuid.uuid4().hex}"
    dsk = {(name, k, 0, 0, 0): (_read_one, read, i) for k, i in enumerate(indices)}
    chunks = ((1,) * len(indices), (int(h),), (int(w),), (3,))
    return da.Array(dsk, name, chunks, dtype=np.uint8)


# ------------------------------------------------------------------ points

_ANN_FEATURES = ("person_id", "x", "y", "z", "u0", "v0")


def annotations_to_points(df: pd.DataFrame, layout: Layout):
    """Annotations (with ``u, v``) -> Points ``data`` (N, 3) ``(index, v, u)`` and ``features``.

    Rows without ``u, v`` are returned separately (they cannot be shown on the image, and
    must not be lost on saving).

    Returns
    -------
    data : (N, 3) float64 array
    features : DataFrame
        ``person_id`` (float, NaN = none), ``x, y, z`` (NaN if absent) and the image
        position as loaded ``u0, v0`` (to tell moved points from untouched ones).
    hidden : DataFrame
        The rows that have no image position.
    """
    df = df.reset_index(drop=True)
    has_uv = ("u" in df.columns) and ("v" in df.columns)
    show = df["u"].notna().to_numpy() & df["v"].notna().to_numpy() if has_uv else np.zeros(len(df), bool)
    vis = df[show]
    data = np.column_stack([layout.index_of(vis["frame"].to_numpy()),
                            vis["v"].to_numpy(float), vis["u"].to_numpy(float)]) if len(vis) \
        else np.zeros((0, 3))
    feats = pd.DataFrame({
        "person_id": (pd.to_numeric(vis["person_id"], errors="coerce").astype(float).to_numpy()
                      if "person_id" in vis.columns else np.full(len(vis), np.nan)),
        **{c: (vis[c].to_numpy(float) if c in vis.columns else np.full(len(vis), np.nan))
           for c in ("x", "y", "z")},
        "u0": vis["u"].to_numpy(float) if len(vis) else np.zeros(0),
        "v0": vis["v"].to_numpy(float) if len(vis) else np.zeros(0),
        "status": np.array([""] * len(vis), dtype=object),
    })
    return data, feats, df[~show].reset_index(drop=True)


def points_to_annotations(data: np.ndarray, features: pd.DataFrame | None, layout: Layout,
                          hidden: pd.DataFrame | None = None, tol: float = 1e-6) -> pd.DataFrame:
    """Points layer of annotations -> annotations table (frame, x, y, z, u, v, person_id).

    A point whose ``(u, v)`` still equals the loaded ``(u0, v0)`` keeps its ground position
    ``x, y``; a moved or added point gets NaN there (fill it with
    :func:`crowdheads.annotations.fill_positions` when a rig is known).  ``hidden`` rows (no
    image position) are appended unchanged.
    """
    data = np.asarray(data, dtype=np.float64).reshape(-1, 3)
    n = len(data)
    feats = pd.DataFrame(index=range(n)) if features is None else features.reset_index(drop=True)

    def col(name):
        if name in feats.columns and len(feats) == n:
            return np.array(pd.to_numeric(feats[name], errors="coerce"), dtype=float)
        return np.full(n, np.nan)

    u, v = data[:, 2], data[:, 1]
    moved = ~((np.abs(u - col("u0")) <= tol) & (np.abs(v - col("v0")) <= tol))
    x, y = col("x"), col("y")
    x[moved], y[moved] = np.nan, np.nan
    out = pd.DataFrame({"frame": layout.frame_of(data[:, 0]), "x": x, "y": y, "z": col("z"),
                        "u": u, "v": v,
                        "person_id": pd.array(np.where(np.isfinite(col("person_id")),
                                                       col("person_id"), np.nan),
                                              dtype="Float64").round().astype("Int64")})
    if hidden is not None and len(hidden):
        out = pd.concat([out, hidden], ignore_index=True)
    for c in ("x", "z", "person_id"):  # drop optional columns nobody filled
        if c in out.columns and out[c].isna().all():
            out = out.drop(columns=[c] + (["y"] if c == "x" else []))
    return out


def detections_to_points(det: pd.DataFrame, layout: Layout):
    """Detections (``frame, u, v, height, ...``) -> Points data (N, 3) and features."""
    det = det.reset_index(drop=True)
    data = np.column_stack([layout.index_of(det["frame"].to_numpy()), det["v"].to_numpy(float),
                            det["u"].to_numpy(float)]) if len(det) else np.zeros((0, 3))
    feats = pd.DataFrame({c: det[c].to_numpy() for c in det.columns if c not in ("u", "v")})
    feats["status"] = np.array(["detection"] * len(det), dtype=object)
    return data, feats


def detections_to_tracks(det: pd.DataFrame, layout: Layout) -> np.ndarray:
    """Detections with ``track_id`` -> Tracks data (N, 4) ``(track_id, index, v, u)``.

    Sorted by track then time, as napari's Tracks layer wants.
    """
    if len(det) == 0 or "track_id" not in det.columns:
        return np.zeros((0, 4))
    d = det[det["track_id"].notna() & (det["track_id"] >= 0)]
    d = d.sort_values(["track_id", "frame"], kind="stable")
    return np.column_stack([d["track_id"].to_numpy(float), layout.index_of(d["frame"].to_numpy()),
                            d["v"].to_numpy(float), d["u"].to_numpy(float)])


def status_colors(status) -> np.ndarray:
    """RGBA (N, 4) colours of evaluation statuses (see :data:`STATUS_COLORS`)."""
    from napari.utils.colormaps.standardize_color import transform_color

    return np.array([transform_color(STATUS_COLORS.get(str(s), "#ffffff"))[0] for s in status]).reshape(-1, 4)


# ------------------------------------------------------------------ shapes

def epipolar_shapes(p_min: np.ndarray, p_max: np.ndarray, ticks: dict, tick_len: float = 6.0):
    """Epipolar segment and tick marks of one reference pixel in one neighbour view.

    Parameters
    ----------
    p_min, p_max : (2,) arrays
        End points ``(x, y)`` in neighbour pixels (from ``rig.epipolar_segment``).
    ticks : dict of float -> (2,) array
        Height (m) -> point ``(x, y)`` on the segment.
    tick_len : float
        Half length of a tick, pixels.

    Returns
    -------
    lines : list of (2, 2) arrays
        ``[(row, col), (row, col)]`` per line: the segment first, then one tick per height.
    labels : list of str
        ``"segment"`` then the tick heights in increasing order, e.g. ``"1.40 m"``.
    """
    p_min, p_max = np.asarray(p_min, float).ravel(), np.asarray(p_max, float).ravel()
    d = p_max - p_min
    nrm = np.hypot(*d)
    n = np.array([-d[1], d[0]]) / nrm if nrm > 1e-9 else np.array([1.0, 0.0])
    lines = [np.array([[p_min[1], p_min[0]], [p_max[1], p_max[0]]])]
    labels = ["segment"]
    hs = sorted(ticks)
    for h in hs:
        p = np.asarray(ticks[h], float).ravel()
        a, b = p - tick_len * n, p + tick_len * n
        lines.append(np.array([[a[1], a[0]], [b[1], b[0]]]))
        labels.append(f"{h:.2f} m")
    return lines, labels


def line_in_rect(l, width: float, height: float, margin: float = 0.0):
    """The part of the image line ``l . (x, y, 1) = 0`` inside a rectangle, as (2, 2) (row, col).

    The rectangle is ``[-margin, width - 1 + margin] x [-margin, height - 1 + margin]``; returns
    None if the line misses it (e.g. a vanishing line far above the image).
    """
    a, b, c = (float(t) for t in np.asarray(l, float).ravel())
    x0, x1, y0, y1 = -margin, width - 1 + margin, -margin, height - 1 + margin
    pts = []
    if abs(b) > 1e-12:
        for x in (x0, x1):
            y = -(a * x + c) / b
            if y0 - 1e-9 <= y <= y1 + 1e-9:
                pts.append((x, y))
    if abs(a) > 1e-12:
        for y in (y0, y1):
            x = -(b * y + c) / a
            if x0 - 1e-9 <= x <= x1 + 1e-9:
                pts.append((x, y))
    uniq = []
    for p in pts:
        if all(np.hypot(p[0] - q[0], p[1] - q[1]) > 1e-6 for q in uniq):
            uniq.append(p)
    if len(uniq) < 2:
        return None
    (xa, ya), (xb, yb) = uniq[0], uniq[1]
    return np.array([[ya, xa], [yb, xb]])


def vertical_poles(homology, l, width: int, height: int, pole: float = 1.8, n: int = 6):
    """Vertical directions: poles of ``pole`` metres standing on the ground at grid points.

    Parameters
    ----------
    homology : callable
        ``h -> B^h`` (3, 3) of the view (``CameraGeometry.homology``).
    l : (3,) array
        Ground vanishing line of the view (grid points above it are skipped).
    width, height : int
        Image size, pixels.
    pole : float
        Height of a pole, metres.
    n : int
        Grid points per image axis.

    Returns
    -------
    list of (2, 2) arrays
        ``[(row, col) foot, (row, col) top]`` per pole.
    """
    B = homology(pole)
    l = np.asarray(l, float).ravel()
    xs = np.linspace(0.1 * width, 0.9 * width, n)
    ys = np.linspace(0.15 * height, 0.95 * height, n)
    out = []
    for y in ys:
        for x in xs:
            p = np.array([x, y, 1.0])
            if l @ p <= 0:  # above the horizon: not a ground point
                continue
            q = B @ p
            if abs(q[2]) < 1e-12:
                continue
            out.append(np.array([[y, x], [q[1] / q[2], q[0] / q[2]]]))
    return out
