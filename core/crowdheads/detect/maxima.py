"""Local height maxima on the ground plane and clusters (temporal filtering steps 2-3).

The ground points of a height map (:mod:`crowdheads.detect.ground`) are rasterised on a
ground grid of ``cell`` metres keeping the highest point per cell.  A *local maximum* is a
cell with no higher cell within ``radius`` metres (default 0.25 m, about a head's width).
Two maxima are therefore at least ``radius`` apart: the centres of two heads are never
closer than a head's width, while a person's own shoulders and back (about 0.2 m from the
axis of the head, 0.2-0.3 m lower, and visible behind the head from an elevated camera)
are suppressed by the head top.  Height maps are quantised in steps of ``dh``, so a maximum can be a plateau
of several equal cells: 8-connected maximal cells form one maximum, at the plateau's cell
nearest to its mean position.

Every ground point is then assigned to the closest maximum (a Voronoi partition of the
ground, step 3 of the paper); each cluster gives one detection:

* ``height``: the ``height_quantile`` (0.95) quantile of its point heights (m), a head-top
  estimate robust to a few stray pixels;
* ``x, y``: centroid of its *head points*, those within ``head_depth`` (0.10 m) of
  ``height`` (m).  The plain centroid of all the cluster's points (the paper's step 3,
  ``head_depth = inf``) is pulled towards the camera by the visible chest and shoulders,
  which are within ``[h_min, h_max]`` too: on rendered crowds its mean distance to the
  head is about 0.10 m, against 0.065 m for the head points;
* ``support``: number of pixels;
* ``score``: in (0, 1), ``a / (a + score_area)`` with ``a = support (depth / f)^2`` the
  cluster's frontal area in m^2 at its depth from the reference camera (independent of the
  distance and the image resolution); ``score_area`` = 0.05 m^2 gives 0.5;
* ``u, v``: reference-image position of the point ``height`` above ``(x, y)``.

Two filters drop clusters (both from the geometry of the reference camera, never from
ground truth; measured on the synthetic dense scene, seed 0, see benchmarks/bench_quality.py):

* ``min_head_px`` (default 5): a head of ``head_diameter`` (0.2 m) at the detection's depth
  would be narrower than this many pixels of a 960-pixel-wide reference image (scaled with
  the image width, like the DAISY radius of
  :func:`crowdheads.heightmap.daisy.default_radius`).  The descriptors (radius 4 px at 960,
  two rings) cannot match such a head, and the far ground near the horizon gives many
  phantom blobs (at 960x540 with f = 840 px the limit is about 34 m).  On estimated height
  maps of the dense scene it removes a third of the false detections and no true one;
* ``min_score`` (default 0: off): a score of 0.386 is the frontal area of a 0.2 m head disc
  (0.0314 m^2).  On estimated maps a threshold of 0.2 - 0.4 adds only 1 - 2 points of F1,
  while on true height maps of dense crowds (partly occluded heads) it costs 4 - 35 points
  of recall, so it is left to the user.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np
import pandas as pd
from numba import njit
from scipy import ndimage
from scipy.spatial import cKDTree

from .body import body_evidence, ground_seen_fraction
from .ground import GroundPoints, head_pixels, project_heightmap

__all__ = ["DetectParams", "DETECTION_COLUMNS", "rasterize_max", "local_maxima", "cluster_points",
           "detect_heads", "empty_detections"]

DETECTION_COLUMNS = ["frame", "x", "y", "height", "support", "score", "u", "v"]


@dataclass(frozen=True)
class DetectParams:
    """Parameters of the per-frame head detector (not in the paper; defaults documented).

    Attributes
    ----------
    cell : float
        Ground grid cell for the local maxima, metres.
    radius : float
        A local maximum is the highest point within this distance, metres (about a
        head's width).
    height_quantile : float
        Quantile of a cluster's point heights reported as its height.
    score_area : float
        Frontal area (m^2) at which the score is 0.5.
    head_depth : float
        Points within this height below the cluster's height give its position, metres
        (``inf``: all of them).
    min_support : int
        Clusters with fewer pixels are dropped.
    min_score : float
        Clusters with a lower score are dropped (0 keeps all; 0.386 is the score of a
        cluster with the frontal area of a 0.2 m disc).
    head_diameter : float
        Diameter of a head, metres (for ``min_head_px``).
    min_head_px : float
        Detections where a head of ``head_diameter`` would be narrower than this many
        pixels of a 960-pixel-wide reference image (scaled with the image width) are
        dropped (0 keeps all).
    max_ground_seen : float
        Body check (:mod:`.body`, needs the frame's ground evidence): detections whose
        body segment shows the ground on more than this fraction of its samples are
        dropped (1 or more keeps all).  Default 0.1, for ``body_evidence = "split"`` (0.3
        suits the mean everywhere).
    body_top : float
        Top of the body segment of the body check, metres.
    ground_G : float
        Ground evidence below this means the ground is seen (body check).
    body_evidence : str
        Ground evidence of the body check (:mod:`.body`) when the frame's evidence comes as
        the ``(mean, min)`` pair over the neighbours: ``"split"`` (default), the minimum (the
        reference and *at least one* neighbour see the ground) above ``legs_top`` and the
        mean below it; ``"min"`` or ``"mean"`` (the unknown label's ``G_p``) everywhere.
    legs_top : float
        Metres; below it ``"split"`` reads the mean (between a person's legs one side
        camera may see the ground).
    max_tall_fraction : float
        Clusters in which more than this fraction of the points lie above ``h_max`` (the
        guard band of :class:`crowdheads.config.HeightmapParams`) are something taller than
        a pedestrian and dropped (needs ``h_max`` in :func:`detect_heads`; 1 keeps all).
    references : str
        ``"all"`` (the default; an extension, :mod:`.fuse`): one height map per camera as the
        reference, detections merged on the ground plane (three times the work on a 3-camera
        rig).  ``"reference"`` (the paper): one height map per frame, on the rig's reference
        view.  On held-out dense scenes every reference keeps about the same precision and
        raises recall by about 9 points, since a head the reference sees badly is often clear
        from another camera (``docs/method.md``).
    fuse_radius : float
        Merge radius of ``references = "all"``, metres.
    free_space : str
        With ``references = "all"``: the free-space check of :mod:`.freespace` before the
        fusion, ``"any"`` (drop a detection that another camera sees through and none
        confirms), ``"all"`` (drop it only if every other camera sees through it) or
        ``"off"``.
    free_space_window : float
        Half-size of the window read in the other cameras' height maps, pixels of a
        960-pixel-wide image (scaled with each image's width, at least 1).
    free_space_tol : float
        Height tolerance of a confirmation in another camera, metres.
    dense_density : float
        Crowd-density switch (an extension, :mod:`.frame`; on by default, 0 turns it off): a
        frame whose detections with these parameters number at least ``dense_density``
        people per square metre of the evaluation region
        (:func:`crowdheads.evaluate.evaluation_region`) is detected again with
        ``ground_G = dense_ground_G`` and ``free_space_window = dense_free_space_window`` (:meth:`dense`):
        in a dense crowd phantoms are many and a stricter body check pays, in a sparse one
        it drops people (``docs/method.md``).  The synthetic dense scenes have 0.29-0.33
        detections per m^2, the sparse ones 0.015-0.021.
    dense_ground_G, dense_free_space_window : float
        The body-check threshold and free-space window of a dense frame.
    """

    cell: float = 0.05
    radius: float = 0.25
    height_quantile: float = 0.95
    score_area: float = 0.05
    head_depth: float = 0.10
    min_support: int = 1
    min_score: float = 0.0
    head_diameter: float = 0.20
    min_head_px: float = 5.0
    max_ground_seen: float = 0.1
    body_top: float = 1.2
    ground_G: float = 0.25
    body_evidence: str = "split"
    legs_top: float = 0.4
    max_tall_fraction: float = 0.1
    references: str = "all"
    fuse_radius: float = 0.3
    free_space: str = "any"
    free_space_window: float = 3.0
    free_space_tol: float = 0.1
    dense_density: float = 0.1
    dense_ground_G: float = 0.35
    dense_free_space_window: float = 4.0

    def __post_init__(self):
        if self.free_space not in ("any", "all", "off"):
            raise ValueError(f"free_space must be 'any', 'all' or 'off', got {self.free_space!r}")
        if not self.free_space_window >= 0:
            raise ValueError(f"free_space_window must be >= 0 px, got {self.free_space_window}")
        if not self.free_space_tol > 0:
            raise ValueError(f"free_space_tol must be > 0 m, got {self.free_space_tol}")
        if self.references not in ("reference", "all"):
            raise ValueError(f"references must be 'reference' or 'all', got {self.references!r}")
        if not self.fuse_radius > 0:
            raise ValueError(f"fuse_radius must be > 0 m, got {self.fuse_radius}")
        if not self.cell > 0:
            raise ValueError(f"cell must be > 0 m, got {self.cell}")
        if not self.radius > 0:
            raise ValueError(f"radius must be > 0 m, got {self.radius}")
        if not 0.0 <= self.height_quantile <= 1.0:
            raise ValueError(f"height_quantile must be in [0, 1], got {self.height_quantile}")
        if not self.head_depth >= 0:
            raise ValueError(f"head_depth must be >= 0 m, got {self.head_depth}")
        if not self.score_area > 0:
            raise ValueError(f"score_area must be > 0 m^2, got {self.score_area}")
        if not self.head_diameter > 0:
            raise ValueError(f"head_diameter must be > 0 m, got {self.head_diameter}")
        if not self.min_head_px >= 0:
            raise ValueError(f"min_head_px must be >= 0 px, got {self.min_head_px}")
        if not self.max_ground_seen >= 0:
            raise ValueError(f"max_ground_seen must be >= 0 (a fraction; >= 1 keeps all), "
                             f"got {self.max_ground_seen}")
        if not self.max_tall_fraction >= 0:
            raise ValueError(f"max_tall_fraction must be >= 0 (a fraction; >= 1 keeps all), "
                             f"got {self.max_tall_fraction}")
        if self.body_evidence not in ("split", "min", "mean"):
            raise ValueError(f"body_evidence must be 'split', 'min' or 'mean', got "
                             f"{self.body_evidence!r}")
        if not self.legs_top >= 0:
            raise ValueError(f"legs_top must be >= 0 m, got {self.legs_top}")
        if not self.body_top > 0:
            raise ValueError(f"body_top must be > 0 m, got {self.body_top}")
        if not self.dense_density >= 0:
            raise ValueError(f"dense_density must be >= 0 people / m^2 (0: off), got {self.dense_density}")
        if not self.dense_ground_G > 0:
            raise ValueError(f"dense_ground_G must be > 0, got {self.dense_ground_G}")
        if not self.dense_free_space_window >= 0:
            raise ValueError(f"dense_free_space_window must be >= 0 px, got {self.dense_free_space_window}")

    def to_dict(self) -> dict:
        return asdict(self)

    def dense(self) -> DetectParams:
        """The parameters of a frame the density switch calls dense (``dense_density``):
        ``ground_G`` and ``free_space_window`` from their ``dense_`` fields, the switch off."""
        return replace(self, ground_G=self.dense_ground_G,
                       free_space_window=self.dense_free_space_window, dense_density=0.0)


@njit(cache=True)
def _raster_max(ix, iy, h, nx, ny):
    grid = np.full((ny, nx), -np.inf, dtype=np.float32)
    for k in range(ix.shape[0]):
        if h[k] > grid[iy[k], ix[k]]:
            grid[iy[k], ix[k]] = h[k]
    return grid


def rasterize_max(xy: np.ndarray, h: np.ndarray, cell: float, pad: int = 1):
    """Highest point per ground cell.

    Parameters
    ----------
    xy : (N, 2) array
        Ground points, metres.
    h : (N,) array
        Heights, metres.
    cell : float
        Cell size, metres.
    pad : int
        Empty cells added on each side.

    Returns
    -------
    grid : (ny, nx) float32
        Max height per cell, ``-inf`` where empty; cell ``(i, j)`` covers
        ``x in origin_x + [j, j+1) cell``, ``y in origin_y + [i, i+1) cell``.
    origin : (2,) float64
        Ground coordinates of the corner of cell ``(0, 0)``.
    ij : (N, 2) int64
        ``(column, row)`` cell of each point.
    """
    xy = np.asarray(xy, dtype=np.float64)
    if len(xy) == 0:
        return np.full((1, 1), -np.inf, np.float32), np.zeros(2), np.zeros((0, 2), np.int64)
    lo = np.floor(xy.min(axis=0) / cell) - pad
    origin = lo * cell
    ij = np.floor((xy - origin) / cell).astype(np.int64)
    nx, ny = int(ij[:, 0].max()) + 1 + pad, int(ij[:, 1].max()) + 1 + pad
    if nx * ny > 50_000_000:
        raise ValueError(f"ground points span {nx * cell:.0f} x {ny * cell:.0f} m: too large a grid at "
                         f"cell {cell} m (points near the horizon?)")
    grid = _raster_max(ij[:, 0].copy(), ij[:, 1].copy(), np.asarray(h, np.float32), nx, ny)
    return grid, origin, ij


def _disc(radius_cells: float) -> np.ndarray:
    r = int(np.floor(radius_cells))
    yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
    return (xx * xx + yy * yy) <= radius_cells * radius_cells + 1e-9


@njit(cache=True)
def _peak_mask(grid, dy, dx):
    """Cells (finite) with no strictly higher cell at the offsets ``(dy, dx)`` (a disc)."""
    ny, nx = grid.shape
    out = np.zeros((ny, nx), dtype=np.bool_)
    for i in range(ny):
        for j in range(nx):
            g = grid[i, j]
            if not np.isfinite(g):
                continue
            ok = True
            for k in range(dy.shape[0]):
                ii = i + dy[k]
                jj = j + dx[k]
                if 0 <= ii < ny and 0 <= jj < nx and grid[ii, jj] > g:
                    ok = False
                    break
            out[i, j] = ok
    return out


def local_maxima(xy: np.ndarray, h: np.ndarray, cell: float = 0.05, radius: float = 0.25):
    """Local maxima of height on the ground plane (temporal filtering step 2).

    Parameters
    ----------
    xy : (N, 2) array
        Ground points, metres.
    h : (N,) array
        Their heights, metres.
    cell : float
        Ground grid cell, metres.
    radius : float
        Radius of the disc over which a maximum must be the highest, metres.

    Returns
    -------
    peaks : (M, 2) float64
        Ground position of each maximum (centre of the cell of an equal-height plateau
        nearest to the plateau's mean position), m.
    peak_h : (M,) float64
        Height of each maximum, m.
    """
    xy = np.asarray(xy, dtype=np.float64)
    if len(xy) == 0:
        return np.zeros((0, 2)), np.zeros(0)
    grid, origin, _ = rasterize_max(xy, h, cell)
    dy, dx = np.nonzero(_disc(radius / cell))
    r = int(np.floor(radius / cell))
    # nearest offsets first: a higher neighbour is usually close, so the scan stops early
    order = np.argsort((dy - r) ** 2 + (dx - r) ** 2, kind="stable")
    peak = _peak_mask(grid, (dy[order] - r).astype(np.int64), (dx[order] - r).astype(np.int64))
    lab, n = ndimage.label(peak, structure=np.ones((3, 3), bool))
    if n == 0:
        return np.zeros((0, 2)), np.zeros(0)
    rows, cols = np.nonzero(lab)
    ids = lab[rows, cols] - 1
    cnt = np.bincount(ids, minlength=n).astype(np.float64)
    cx = np.bincount(ids, weights=cols + 0.5, minlength=n) / cnt
    cy = np.bincount(ids, weights=rows + 0.5, minlength=n) / cnt
    # a plateau may be non-convex (a ring): take its cell nearest to its mean position
    d2 = (cols + 0.5 - cx[ids]) ** 2 + (rows + 0.5 - cy[ids]) ** 2
    order = np.lexsort((d2, ids))
    first = order[np.searchsorted(ids[order], np.arange(n), side="left")]
    peaks = origin[None, :] + cell * np.column_stack([cols[first] + 0.5, rows[first] + 0.5])
    ph = grid[rows[first], cols[first]].astype(np.float64)
    return peaks, ph


def cluster_points(xy: np.ndarray, peaks: np.ndarray) -> np.ndarray:
    """Index (N,) of the closest peak of each ground point (temporal filtering step 3)."""
    if len(peaks) == 0:
        return np.full(len(xy), -1, dtype=np.int64)
    _, idx = cKDTree(peaks).query(np.asarray(xy, dtype=np.float64), k=1, workers=-1)
    return np.asarray(idx, dtype=np.int64)


def empty_detections() -> pd.DataFrame:
    """An empty detections table with the right columns and dtypes."""
    return pd.DataFrame({"frame": pd.Series([], dtype=np.int64),
                         **{c: pd.Series([], dtype=np.float64) for c in ("x", "y", "height")},
                         "support": pd.Series([], dtype=np.int64),
                         **{c: pd.Series([], dtype=np.float64) for c in ("score", "u", "v")}})


def _quantile_per_group(values: np.ndarray, groups: np.ndarray, n: int, q: float) -> np.ndarray:
    order = np.lexsort((values, groups))
    g, v = groups[order], values[order]
    start = np.searchsorted(g, np.arange(n), side="left")
    stop = np.searchsorted(g, np.arange(n), side="right")
    cnt = stop - start
    pos = start + q * (cnt - 1)
    lo = np.floor(pos).astype(np.int64)
    hi = np.minimum(lo + 1, stop - 1)
    lo = np.minimum(lo, stop - 1)
    frac = pos - lo
    return v[lo] * (1 - frac) + v[hi] * frac


def detect_heads(heights: np.ndarray, geom, params: DetectParams | None = None, frame: int = 0,
                 points: GroundPoints | None = None,
                 ground_evidence: np.ndarray | None = None,
                 h_max: float | None = None, h_min: float | None = None) -> pd.DataFrame:
    """Head detections of one frame from its height map (temporal filtering steps 1-3).

    Parameters
    ----------
    heights : (H, W) float array
        Height map of the reference view, metres, NaN = unknown.
    geom : crowdheads.rig.CameraGeometry
        Reference camera of the rig (``rig.ref``).
    params : DetectParams, optional
    frame : int
        Frame index written in the ``frame`` column.
    points : GroundPoints, optional
        Already projected pixels (skips step 1).
    ground_evidence : (H, W) float array or pair of them, optional
        Ground evidence of the frame (:func:`crowdheads.heightmap.ground_cost`): one map, or
        the ``(mean, min)`` pair over the neighbours that ``params.body_evidence`` chooses
        from; with it the body check of :mod:`.body` runs (``params.max_ground_seen``),
        without it it does not.
    h_max : float, optional
        Top of the pedestrian height range (``HeightmapParams.h_max``); heights above it
        come from the guard band, and clusters with more than ``params.max_tall_fraction``
        of such points are dropped.  None: no such check.
    h_min : float, optional
        Bottom of the pedestrian height range (``HeightmapParams.h_min``); pixels labelled
        below it come from the body band (bodies, not heads) and are not projected.  None:
        every labelled pixel is (also applied to ``points`` when they are given).

    Returns
    -------
    pandas.DataFrame
        Columns ``frame, x, y, height, support, score, u, v`` (see the module docstring),
        one row per cluster, sorted by ``x`` then ``y``.
    """
    params = params or DetectParams()
    pts = points if points is not None else project_heightmap(heights, geom)
    if h_min is not None:       # body band: not heads (float32 labels at h_min stay)
        keep = pts.h >= h_min - 1e-5
        pts = GroundPoints(pts.xy[keep], pts.h[keep], pts.pixels[keep])
    if len(pts) == 0:
        return empty_detections()
    peaks, _ = local_maxima(pts.xy, pts.h, params.cell, params.radius)
    lab = cluster_points(pts.xy, peaks)
    n = len(peaks)
    support = np.bincount(lab, minlength=n)
    keep = support > 0
    if h_max is not None and params.max_tall_fraction < 1.0:
        # guard-band points (above h_max): a cluster made of them is taller than a pedestrian
        tall = np.bincount(lab, weights=(pts.h > h_max + 1e-4).astype(np.float64), minlength=n)
        keep &= ~(tall > params.max_tall_fraction * support)
    hq = _quantile_per_group(pts.h, lab, n, params.height_quantile) if n else np.zeros(0)
    head = pts.h >= hq[lab] - params.head_depth  # always holds for the cluster's highest point
    nh = np.bincount(lab[head], minlength=n)
    sx = np.bincount(lab[head], weights=pts.xy[head, 0], minlength=n)
    sy = np.bincount(lab[head], weights=pts.xy[head, 1], minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        cx, cy = sx / nh, sy / nh
    cx, cy, hq, support = cx[keep], cy[keep], hq[keep], support[keep]
    cam = geom.camera
    X = np.column_stack([cx, cy, hq])
    depth = cam.depth(X)
    f = float(np.sqrt(abs(np.linalg.det(cam.K[:2, :2]))))
    area = support * (np.maximum(depth, 1e-6) / f) ** 2
    score = area / (area + params.score_area)
    uv = head_pixels(geom, np.column_stack([cx, cy]), hq)
    df = pd.DataFrame({"frame": np.full(len(cx), int(frame), dtype=np.int64), "x": cx, "y": cy,
                       "height": hq, "support": support.astype(np.int64), "score": score,
                       "u": uv[:, 0], "v": uv[:, 1]})
    width = np.asarray(heights).shape[1] if np.ndim(heights) == 2 else (cam.width or 960)
    head_px = params.head_diameter * f / np.maximum(depth, 1e-6)
    big = head_px >= params.min_head_px * width / 960.0
    keep = ((df["support"].to_numpy() >= params.min_support)
            & (df["score"].to_numpy() >= params.min_score) & big)
    if ground_evidence is not None and params.max_ground_seen < 1.0 and len(df):
        G, G_low, legs = body_evidence(ground_evidence, params.body_evidence, params.legs_top)
        f = ground_seen_fraction(geom, np.column_stack([cx, cy]), G, params.body_top,
                                 params.ground_G, low_evidence=G_low, legs_top=legs)
        keep &= ~(f > params.max_ground_seen)   # NaN (nothing to check) keeps
    df = df[keep]
    return df.sort_values(["x", "y"], kind="stable").reset_index(drop=True)
