"""Step 1 of paper section 2: matches accumulated over synchronized frames.

For each synchronized frame, SIFT features (OpenCV) are detected in every view and the
reference's features are matched to each neighbour's with Lowe's ratio test and a mutual
(left-right) check.  Matches are accumulated over the frames, in the spirit of the paper's
reference [19]: the static scene gives the same matches every frame, the moving crowd gives
new ones, so that over the video the matches fill the view.  A reference feature matched
in two or more neighbours in the same frame forms a *triple match* (a track seen in three
views), used later to propagate the metric scale over the triplet.

Repeated matches of the static scene (same pixels, to ``dedupe_px``, in every view of the
track) are merged into one track whose pixels are the mean of the repeats.

The ground is seen at a grazing angle from cameras about 30 degrees apart: its texture
differs between the views by a strong affine distortion that SIFT does not absorb.  So the
static ground is matched once more in bird's-eye views (:func:`match_ground_views`): each
view's static background (the temporal median of a few frames) is warped by the homography
of a virtual camera looking straight down (:func:`ground_rectifier`, from ``K`` and the
view's own vertical vanishing point, no matching needed), where the ground differs between
views by a similarity only; the key points are mapped back to the original pixels.

Examples
--------
>>> import numpy as np
>>> t = Tracks("c", ("c", "l"), {"c": np.zeros((2, 2)), "l": np.array([[1.0, 2], [np.nan, np.nan]])},
...            np.array([0, 1]), np.array([1, 1]), 2)
>>> t.n_pair("l")
1
"""

from __future__ import annotations

from dataclasses import dataclass
from collections.abc import Callable, Iterable

import cv2
import numpy as np

from ..camera import to_homogeneous

__all__ = ["Tracks", "to_gray", "detect_features", "match_descriptors", "accumulate_matches",
           "merge_duplicates", "ground_rectifier", "match_ground_views", "concat_tracks"]


@dataclass(frozen=True, eq=False)
class Tracks:
    """Accumulated matches, one row per reference feature matched in at least one neighbour.

    Attributes
    ----------
    reference : str
        Reference camera id.
    ids : tuple of str
        Camera ids, reference first.
    x : dict of str -> (T, 2) float64
        Pixels per camera (reference always finite; NaN where the neighbour has no match).
    frame : (T,) int64
        Frame index (first frame for merged static matches).
    support : (T,) int64
        Number of frames in which this track was found (after merging repeats).
    n_frames : int
        Number of frames that were matched.
    """

    reference: str
    ids: tuple
    x: dict
    frame: np.ndarray
    support: np.ndarray
    n_frames: int

    @property
    def neighbours(self) -> list[str]:
        return [c for c in self.ids if c != self.reference]

    def __len__(self) -> int:
        return int(self.frame.shape[0])

    def has(self, j: str) -> np.ndarray:
        """(T,) bool: rows matched in camera ``j``."""
        return np.isfinite(self.x[j][:, 0])

    def pair(self, j: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Matches reference -> ``j``: ``(x_i (N, 2), x_j (N, 2), rows (N,))``."""
        rows = np.flatnonzero(self.has(j))
        return self.x[self.reference][rows], self.x[j][rows], rows

    def n_pair(self, j: str) -> int:
        return int(self.has(j).sum())

    def triple_rows(self, j: str | None = None, k: str | None = None) -> np.ndarray:
        """Rows seen in the reference and in ``j`` and ``k`` (default: in >= 2 neighbours)."""
        if j is not None and k is not None:
            return np.flatnonzero(self.has(j) & self.has(k))
        n = sum(self.has(c).astype(int) for c in self.neighbours)
        return np.flatnonzero(n >= 2)

    @property
    def n_triple(self) -> int:
        return int(self.triple_rows().size)


def to_gray(image: np.ndarray) -> np.ndarray:
    """RGB (H, W, 3) or gray (H, W) image -> uint8 gray (H, W)."""
    im = np.asarray(image)
    if im.ndim == 3:
        im = cv2.cvtColor(np.ascontiguousarray(im[..., :3]), cv2.COLOR_RGB2GRAY)
    if im.dtype != np.uint8:
        im = np.clip(im, 0, 255).astype(np.uint8)
    return im


def detect_features(gray: np.ndarray, max_features: int = 2000, sift=None) -> tuple[np.ndarray, np.ndarray]:
    """SIFT key points and descriptors of one gray image.

    Returns
    -------
    pts : (N, 2) float64
        Key point pixels ``(x, y)``.
    desc : (N, 128) float32
    """
    sift = sift if sift is not None else cv2.SIFT_create(nfeatures=int(max_features))
    kps, desc = sift.detectAndCompute(to_gray(gray), None)
    if desc is None or len(kps) == 0:
        return np.zeros((0, 2)), np.zeros((0, 128), np.float32)
    pts = np.array([k.pt for k in kps], dtype=np.float64)
    return pts, desc.astype(np.float32, copy=False)


def match_descriptors(d1: np.ndarray, d2: np.ndarray, ratio: float = 0.8, mutual: bool = True,
                      matcher=None) -> tuple[np.ndarray, np.ndarray]:
    """Nearest-neighbour matching with Lowe's ratio test and a mutual check.

    Returns
    -------
    i1, i2 : (M,) int arrays
        Indices into ``d1`` and ``d2`` of the accepted matches.
    """
    if len(d1) < 2 or len(d2) < 2:
        return np.zeros(0, int), np.zeros(0, int)
    bf = matcher if matcher is not None else cv2.BFMatcher(cv2.NORM_L2)
    knn = bf.knnMatch(d1, d2, k=2)
    i1, i2 = [], []
    for m in knn:
        if len(m) == 2 and m[0].distance < ratio * m[1].distance:
            i1.append(m[0].queryIdx)
            i2.append(m[0].trainIdx)
    i1 = np.asarray(i1, int)
    i2 = np.asarray(i2, int)
    if mutual and i1.size:
        back = bf.match(d2, d1)
        best = np.full(len(d2), -1, int)
        for m in back:
            best[m.queryIdx] = m.trainIdx
        keep = best[i2] == i1
        i1, i2 = i1[keep], i2[keep]
    return i1, i2


def merge_duplicates(x: dict, frame: np.ndarray, ids: tuple, dedupe_px: float = 1.0):
    """Merge rows whose pixels agree to ``dedupe_px`` in every view (NaN patterns equal).

    Returns ``(x, frame, support)`` with merged pixels the mean of the repeats.
    """
    n = frame.shape[0]
    if n == 0 or dedupe_px <= 0:
        return x, frame, np.ones(n, np.int64)
    keys = []
    for c in ids:
        q = np.where(np.isfinite(x[c]), np.round(np.nan_to_num(x[c], nan=0.0) / dedupe_px), -(2 ** 40))
        keys.append(q.astype(np.int64))
    keys = np.hstack(keys)
    _, first, inv, counts = np.unique(keys, axis=0, return_index=True, return_inverse=True,
                                      return_counts=True)
    inv = inv.ravel()
    out = {}
    for c in ids:
        s = np.zeros((first.size, 2))
        np.add.at(s, inv, np.nan_to_num(x[c], nan=0.0))
        m = s / counts[:, None]
        m[~np.isfinite(x[c][first, 0])] = np.nan
        out[c] = m
    order = np.argsort(first)
    return {c: out[c][order] for c in ids}, frame[first][order], counts[order].astype(np.int64)


def ground_rectifier(K: np.ndarray, up: np.ndarray, size, max_distance_ratio: float = 4.0,
                     max_side: int = 1600) -> tuple[np.ndarray, tuple[int, int]]:
    """Homography (3, 3) of a bird's-eye view of the ground and the output size ``(w, h)``.

    The view is that of a virtual camera at the same centre looking straight down (its
    optical axis ``-up``, its x axis the camera's x axis on the ground): the ground appears
    up to a similarity, the same for every camera up to rotation and scale, so SIFT matches it
    across wide baselines.  The region kept is the visible ground up to
    ``max_distance_ratio`` times the distance of the nearest visible ground point (the bottom
    of the image); the longer side of the output is ``max_side`` pixels.

    Parameters
    ----------
    K : (3, 3) array
    up : (3,) array
        Up direction in the camera frame (``K^-1 v`` normalised).
    size : (int, int)
        Image ``(width, height)``.
    """
    W, Hh = int(size[0]), int(size[1])
    up = np.asarray(up, float) / np.linalg.norm(up)
    z = -up
    ex = np.array([1.0, 0.0, 0.0])
    x = ex - (ex @ z) * z
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    Rvc = np.vstack([x, y, z])
    Kinv = np.linalg.inv(K)
    xs, ys = np.meshgrid(np.linspace(0, W - 1, 97), np.linspace(0, Hh - 1, 55))
    d = np.column_stack([xs.ravel(), ys.ravel(), np.ones(xs.size)]) @ Kinv.T
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    s = -(d @ up)                               # sine of the depression angle
    if not np.any(s > 1e-3):
        return np.eye(3), (0, 0)
    t_near = np.tan(np.arcsin(np.clip(s.max(), 0, 1)))
    t_min = t_near / max_distance_ratio
    ok = (s > 0) & (np.tan(np.arcsin(np.clip(s, 0, 1))) >= t_min)
    dv = d[ok] @ Rvc.T
    q = dv[:, :2] / dv[:, 2:3]
    lo, hi = q.min(axis=0), q.max(axis=0)
    f = max_side / max((hi - lo).max(), 1e-9)
    A = np.array([[f, 0.0, -f * lo[0]], [0.0, f, -f * lo[1]], [0.0, 0.0, 1.0]])
    out = (int(np.ceil(f * (hi[0] - lo[0]))) + 1, int(np.ceil(f * (hi[1] - lo[1]))) + 1)
    return A @ Rvc @ Kinv, out


def match_ground_views(images: dict, K: dict, up: dict, reference: str, max_features: int = 8000,
                       ratio: float = 0.8, mutual: bool = True,
                       max_distance_ratio: float = 4.0, max_side: int = 1600) -> Tracks:
    """Matches of the static ground in bird's-eye views (see :func:`ground_rectifier`).

    Parameters
    ----------
    images : dict of str -> image
        One image per camera, preferably the static background (:func:`crowdheads.calibration
        .vanishing.static_background`, no crowd).
    K : dict of str -> (3, 3)
    up : dict of str -> (3,)
        Up direction of each camera (camera frame), from its vertical vanishing point.

    Returns
    -------
    Tracks
        Pixels in the *original* images; ``frame = -1``.
    """
    ids = [reference] + [c for c in images if c != reference]
    sift = cv2.SIFT_create(nfeatures=int(max_features))
    feats = {}
    for c in ids:
        g = to_gray(images[c])
        H, out = ground_rectifier(K[c], up[c], (g.shape[1], g.shape[0]), max_distance_ratio, max_side)
        if out[0] < 16 or out[1] < 16:
            feats[c] = (np.zeros((0, 2)), np.zeros((0, 128), np.float32))
            continue
        warped = cv2.warpPerspective(g, H, out, flags=cv2.INTER_LINEAR)
        mask = cv2.warpPerspective(np.full(g.shape, 255, np.uint8), H, out, flags=cv2.INTER_NEAREST)
        mask = cv2.erode(mask, np.ones((9, 9), np.uint8))
        kps, desc = sift.detectAndCompute(warped, mask)
        if desc is None or not kps:
            feats[c] = (np.zeros((0, 2)), np.zeros((0, 128), np.float32))
            continue
        p = np.array([k.pt for k in kps], dtype=np.float64)
        ph = to_homogeneous(p) @ np.linalg.inv(H).T
        feats[c] = (ph[:, :2] / ph[:, 2:3], desc.astype(np.float32))
    pr, dr = feats[reference]
    blk = {c: np.full((len(pr), 2), np.nan) for c in ids}
    blk[reference] = pr
    hit = np.zeros(len(pr), bool)
    bf = cv2.BFMatcher(cv2.NORM_L2)
    for c in ids[1:]:
        i1, i2 = match_descriptors(dr, feats[c][1], ratio, mutual, bf)
        blk[c][i1] = feats[c][0][i2]
        hit[i1] = True
    x = {c: blk[c][hit] for c in ids}
    n = int(hit.sum())
    return Tracks(reference, tuple(ids), x, np.full(n, -1, np.int64), np.ones(n, np.int64), 1)


def concat_tracks(a: Tracks, b: Tracks) -> Tracks:
    """Rows of ``a`` then rows of ``b`` (same reference and cameras)."""
    if a.reference != b.reference or set(a.ids) != set(b.ids):
        raise ValueError("tracks of different rigs")
    x = {c: np.vstack([a.x[c], b.x[c]]) for c in a.ids}
    return Tracks(a.reference, a.ids, x, np.concatenate([a.frame, b.frame]),
                  np.concatenate([a.support, b.support]), a.n_frames)


def accumulate_matches(frames: Iterable, reference: str, ids: Iterable[str] | None = None,
                       max_features: int = 2000, ratio: float = 0.8, mutual: bool = True,
                       dedupe_px: float = 1.0, undistort: Callable | None = None,
                       progress: Callable | None = None, n_total: int | None = None) -> Tracks:
    """Accumulate reference -> neighbour matches over synchronized frames (paper section 2).

    Parameters
    ----------
    frames : iterable of (int, dict of str -> image)
        ``(frame_index, {camera_id: RGB (H, W, 3) uint8 or gray (H, W)})`` per synchronized frame.
    reference : str
        Reference camera id.
    ids : iterable of str, optional
        Camera ids in scene order (default: the keys of the first frame).
    max_features : int
        SIFT features per image and frame.
    ratio : float
        Lowe's ratio test threshold.
    mutual : bool
        Keep only mutual nearest neighbours.
    dedupe_px : float
        Merge repeated matches closer than this in every view (0 disables).
    undistort : callable, optional
        ``undistort(camera_id, pts (N, 2)) -> (N, 2)`` applied to key points.
    progress : callable, optional
        ``progress(fraction)`` after each frame.
    n_total : int, optional
        Number of frames expected (for ``progress``).

    Returns
    -------
    Tracks
    """
    sift = cv2.SIFT_create(nfeatures=int(max_features))
    bf = cv2.BFMatcher(cv2.NORM_L2)
    rows_x: dict = {}
    rows_f = []
    order = list(ids) if ids is not None else None
    n_frames = 0
    for fi, views in frames:
        if order is None:
            order = list(views)
        if reference not in views:
            raise KeyError(f"frame {fi}: no image for the reference camera {reference!r}")
        feats = {}
        for c in order:
            p, d = detect_features(views[c], max_features, sift)
            if undistort is not None and len(p):
                p = undistort(c, p)
            feats[c] = (p, d)
        pr, dr = feats[reference]
        blk = {c: np.full((len(pr), 2), np.nan) for c in order}
        blk[reference] = pr
        hit = np.zeros(len(pr), bool)
        for c in order:
            if c == reference:
                continue
            i1, i2 = match_descriptors(dr, feats[c][1], ratio, mutual, bf)
            blk[c][i1] = feats[c][0][i2]
            hit[i1] = True
        for c in order:
            rows_x.setdefault(c, []).append(blk[c][hit])
        rows_f.append(np.full(int(hit.sum()), fi, np.int64))
        n_frames += 1
        if progress is not None:
            progress(n_frames / n_total if n_total else 0.0)
    order = order or [reference]
    ids_t = tuple([reference] + [c for c in order if c != reference])
    if n_frames == 0:
        x = {c: np.zeros((0, 2)) for c in ids_t}
        return Tracks(reference, ids_t, x, np.zeros(0, np.int64), np.zeros(0, np.int64), 0)
    x = {c: np.vstack(rows_x[c]) for c in ids_t}
    frame = np.concatenate(rows_f)
    x, frame, support = merge_duplicates(x, frame, ids_t, dedupe_px)
    return Tracks(reference, ids_t, x, frame, support, n_frames)
