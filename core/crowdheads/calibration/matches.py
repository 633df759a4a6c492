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

The features of every frame are kept (:func:`frame_features`, descriptors as uint8) so that
the frames can be matched again once a first geometry is known (:func:`match_frames` with a
``guide``, :func:`match_guided`): only the features near the epipolar line, in front of both
cameras and not below the ground are candidates, and the ratio test is made among them.  On
wide baselines the unguided ratio test keeps a small fraction of the right matches (the
nearest descriptor over the whole image is often a wrong one, and the same wrong match of the
static background comes back every frame); the guided one keeps most of them.  Descriptors
are compared as RootSIFT (:func:`root_sift`).

The ground is seen at a grazing angle from cameras about 30 degrees apart: its texture
differs between the views by a strong affine distortion that SIFT does not absorb.  So the
static ground is matched once more in bird's-eye views (:func:`match_ground_views`): each
view's static background (the temporal median of a few frames) is warped by the homography
of a virtual camera looking straight down (:func:`ground_rectifier`, from ``K`` and the
view's vertical, no matching needed), where the ground differs between views by a
similarity only; the key points are mapped back to the original pixels.  With the current
ground homography as a guide, a periodic pavement is matched too.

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
from typing import Callable, Iterable

import cv2
import numpy as np
from numba import njit

__all__ = ["Tracks", "to_gray", "detect_features", "root_sift", "match_descriptors", "match_guided",
           "accumulate_matches", "FrameFeatures", "frame_features", "match_frames", "merge_duplicates",
           "ground_rectifier", "match_ground_views", "concat_tracks"]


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
    ratio : dict of str -> (T,) float64, optional
        Per neighbour, Lowe's ratio of the match (best / second-best descriptor distance,
        lower is more distinctive; NaN where the neighbour has no match); orders the matches
        for the PROSAC sampler of :func:`crowdheads.calibration.fundamental.estimate_fundamental`.
    """

    reference: str
    ids: tuple
    x: dict
    frame: np.ndarray
    support: np.ndarray
    n_frames: int
    ratio: dict | None = None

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

    def pair_ratio(self, j: str) -> np.ndarray:
        """(N,) ratio of the matches of :meth:`pair` (0.5 for every match when unknown)."""
        rows = np.flatnonzero(self.has(j))
        if self.ratio is None or j not in self.ratio:
            return np.full(rows.size, 0.5)
        r = self.ratio[j][rows]
        return np.where(np.isfinite(r), r, 0.5)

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


def root_sift(desc: np.ndarray) -> np.ndarray:
    """RootSIFT (Arandjelovic & Zisserman 2012): L1-normalised, square-rooted descriptors (N, 128).

    The Euclidean distance of RootSIFT descriptors is the Hellinger kernel of the SIFT
    histograms, less dominated by a few large bins (specular highlights, strong edges).
    """
    d = np.asarray(desc, np.float32)
    return np.sqrt(d / np.maximum(d.sum(axis=1, keepdims=True), 1e-9)).astype(np.float32)


def match_descriptors(d1: np.ndarray, d2: np.ndarray, ratio: float = 0.8, mutual: bool = True,
                      matcher=None, return_ratio: bool = False):
    """Nearest-neighbour matching with Lowe's ratio test and a mutual check.

    Returns
    -------
    i1, i2 : (M,) int arrays
        Indices into ``d1`` and ``d2`` of the accepted matches.
    r : (M,) float array
        Only with ``return_ratio``: the ratio of each accepted match.
    """
    if len(d1) < 2 or len(d2) < 2:
        e = (np.zeros(0, int), np.zeros(0, int))
        return e + (np.zeros(0),) if return_ratio else e
    d1 = np.asarray(d1, np.float32)
    d2 = np.asarray(d2, np.float32)
    bf = matcher if matcher is not None else cv2.BFMatcher(cv2.NORM_L2)
    knn = bf.knnMatch(d1, d2, k=2)
    i1, i2, rr = [], [], []
    for m in knn:
        if len(m) == 2 and m[0].distance < ratio * m[1].distance:
            i1.append(m[0].queryIdx)
            i2.append(m[0].trainIdx)
            rr.append(m[0].distance / max(m[1].distance, 1e-12))
    i1 = np.asarray(i1, int)
    i2 = np.asarray(i2, int)
    rr = np.asarray(rr, float)
    if mutual and i1.size:
        back = bf.match(d2, d1)
        best = np.full(len(d2), -1, int)
        for m in back:
            best[m.queryIdx] = m.trainIdx
        keep = best[i2] == i1
        i1, i2, rr = i1[keep], i2[keep], rr[keep]
    return (i1, i2, rr) if return_ratio else (i1, i2)


@njit(cache=True)
def _guided_kernel(G, mode, p2, d1, d2, tol, r1, r2, C2, use_pose, nrm, hgt, use_plane, below, rival):
    """Best candidate (within ``tol``) and best rival (within ``rival x tol``) of every row of ``d1``.

    ``mode`` 0: ``G`` (N1, 3) unit epipolar lines; 1: ``G`` (N1, 2) transferred points.
    Returns ``(best (N1,), d_best (N1,), d_second (N1,), col_best (N2,))``, ``-1`` / ``inf``
    where no candidate.
    """
    n1, n2, nd = d1.shape[0], p2.shape[0], d1.shape[1]
    best = np.full(n1, -1, np.int64)
    db = np.full(n1, np.inf)
    ds = np.full(n1, np.inf)
    cbest = np.full(n2, -1, np.int64)
    cd = np.full(n2, np.inf)
    for i in range(n1):
        for j in range(n2):
            if mode == 0:
                g = abs(G[i, 0] * p2[j, 0] + G[i, 1] * p2[j, 1] + G[i, 2])
            else:
                g = np.sqrt((G[i, 0] - p2[j, 0]) ** 2 + (G[i, 1] - p2[j, 1]) ** 2)
            if not g < rival * tol:
                continue
            inband = g < tol
            if use_pose:
                a11 = r1[i, 0] * r1[i, 0] + r1[i, 1] * r1[i, 1] + r1[i, 2] * r1[i, 2]
                a12 = -(r1[i, 0] * r2[j, 0] + r1[i, 1] * r2[j, 1] + r1[i, 2] * r2[j, 2])
                a22 = r2[j, 0] * r2[j, 0] + r2[j, 1] * r2[j, 1] + r2[j, 2] * r2[j, 2]
                b1 = r1[i, 0] * C2[0] + r1[i, 1] * C2[1] + r1[i, 2] * C2[2]
                b2 = -(r2[j, 0] * C2[0] + r2[j, 1] * C2[1] + r2[j, 2] * C2[2])
                det = a11 * a22 - a12 * a12
                if det <= 0.0:
                    continue
                l1 = (a22 * b1 - a12 * b2) / det
                l2 = (a11 * b2 - a12 * b1) / det
                if l1 <= 0.0 or l2 <= 0.0:
                    continue
                if use_plane:
                    z = 0.0
                    for k in range(3):
                        z += 0.5 * (l1 * r1[i, k] + C2[k] + l2 * r2[j, k]) * nrm[k]
                    if z + hgt < -below:
                        continue
            s = 0.0
            for k in range(nd):
                e = d1[i, k] - d2[j, k]
                s += e * e
            s = np.sqrt(s)
            if not inband:                        # only a rival for the ratio test
                if s < ds[i]:
                    ds[i] = s
                continue
            if s < db[i]:
                ds[i] = min(ds[i], db[i])
                db[i] = s
                best[i] = j
            elif s < ds[i]:
                ds[i] = s
            if s < cd[j]:
                cd[j] = s
                cbest[j] = i
    return best, db, ds, cbest


def match_guided(p1: np.ndarray, d1: np.ndarray, p2: np.ndarray, d2: np.ndarray, F=None, H=None,
                 tol_px: float = 3.0, ratio: float = 0.8, mutual: bool = True, pose=None, plane=None,
                 below_ground_m: float = 0.3, rival_factor: float = 1.0):
    """Matching restricted to the current geometry: epipolar lines ``F`` or a homography ``H``.

    A feature of image 2 is a candidate for feature ``k`` of image 1 when it lies within
    ``tol_px`` of the epipolar line ``F p1_k`` (or of the transferred point ``H p1_k``); the
    ratio test and the mutual check are made among the candidates only, so that a repeated
    pattern elsewhere in the image, or the same wrong match of the static background in every
    frame, no longer hides the right match.  The rivals of the ratio test are the candidates
    within ``rival_factor x tol_px``; a lone candidate (no rival) is not accepted.  The
    candidates are searched by a numba loop (no dense distance matrix).

    Parameters
    ----------
    p1, p2 : (N1, 2), (N2, 2) arrays
        Key points (pixels).
    d1, d2 : (N1, D), (N2, D) arrays
        Descriptors (already transformed, e.g. :func:`root_sift`).
    F : (3, 3) array, optional
        ``x_2^T F x_1 = 0``.
    H : (3, 3) array, optional
        ``x_2 ~ H x_1`` (used when ``F`` is None).
    pose : (K_1, K_2, R, t), optional
        Metric pose ``X_2 = R X_1 + t``: candidates whose triangulated point is behind either
        camera are left out (an epipolar line also passes through points behind the cameras).
    plane : (n (3,), h), optional
        Ground plane ``n . X + h = 0`` in camera 1's frame (``n`` up): candidates more than
        ``below_ground_m`` below it are left out (needs ``pose``).

    Returns
    -------
    i1, i2 : (M,) int arrays
    r : (M,) float array
        Ratio of each match.
    """
    e = (np.zeros(0, int), np.zeros(0, int), np.zeros(0))
    if len(p1) == 0 or len(p2) == 0:
        return e
    p1 = np.ascontiguousarray(p1, np.float64)
    p2 = np.ascontiguousarray(p2, np.float64)
    h1 = np.column_stack([p1, np.ones(len(p1))])
    if F is not None:
        G = h1 @ np.asarray(F, float).T
        G /= np.maximum(np.hypot(G[:, 0], G[:, 1]), 1e-12)[:, None]
        mode = 0
    else:
        q = h1 @ np.asarray(H, float).T
        with np.errstate(divide="ignore", invalid="ignore"):
            G = q[:, :2] / q[:, 2:3]
        G[~np.isfinite(G)] = 1e12
        mode = 1
    z3 = np.zeros((1, 3))
    r1, r2, C2, nrm, hgt = z3, z3, np.zeros(3), np.zeros(3), 0.0
    if pose is not None:
        K1, K2, R, t = (np.asarray(q, float) for q in pose)
        r1 = h1 @ np.linalg.inv(K1).T
        r2 = np.column_stack([p2, np.ones(len(p2))]) @ np.linalg.inv(K2).T @ R      # camera-1 frame
        C2 = -R.T @ t
        if plane is not None:
            nrm, hgt = np.asarray(plane[0], float), float(plane[1])
    best, db, ds, cbest = _guided_kernel(np.ascontiguousarray(G), mode, p2,
                                         np.ascontiguousarray(d1, np.float32), np.ascontiguousarray(d2, np.float32),
                                         float(tol_px), np.ascontiguousarray(r1), np.ascontiguousarray(r2),
                                         np.ascontiguousarray(C2), pose is not None, nrm, hgt,
                                         pose is not None and plane is not None, float(below_ground_m),
                                         float(max(rival_factor, 1.0)))
    ok = best >= 0
    with np.errstate(divide="ignore", invalid="ignore"):
        rr = np.where(np.isfinite(ds), db / ds, 1.0)
    ok &= rr < ratio
    if mutual:
        ok &= cbest[np.maximum(best, 0)] == np.arange(len(p1))
    i1 = np.flatnonzero(ok)
    return i1, best[i1], rr[i1]


def merge_duplicates(x: dict, frame: np.ndarray, ids: tuple, dedupe_px: float = 1.0, ratio: dict | None = None):
    """Merge rows whose pixels agree to ``dedupe_px`` in every view (NaN patterns equal).

    Returns ``(x, frame, support)`` with merged pixels the mean of the repeats, and with
    ``ratio`` (per neighbour (T,)) also the merged ratios (the smallest of the repeats).
    """
    n = frame.shape[0]
    if n == 0 or dedupe_px <= 0:
        out = (x, frame, np.ones(n, np.int64))
        return out + (ratio,) if ratio is not None else out
    keys = []
    for c in ids:
        q = np.where(np.isfinite(x[c]), np.round(np.nan_to_num(x[c], nan=0.0) / dedupe_px), -(2 ** 40))
        keys.append(q.astype(np.int64))
    keys = np.hstack(keys)
    _, first, inv, counts = np.unique(keys, axis=0, return_index=True, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    out = {}
    for c in ids:
        s = np.zeros((first.size, 2))
        np.add.at(s, inv, np.nan_to_num(x[c], nan=0.0))
        m = s / counts[:, None]
        m[~np.isfinite(x[c][first, 0])] = np.nan
        out[c] = m
    order = np.argsort(first)
    res = ({c: out[c][order] for c in ids}, frame[first][order], counts[order].astype(np.int64))
    if ratio is None:
        return res
    rat = {}
    for c, r in ratio.items():
        m = np.full(first.size, np.inf)
        np.minimum.at(m, inv, np.where(np.isfinite(r), r, np.inf))
        m[~np.isfinite(m)] = np.nan
        rat[c] = m[order]
    return res + (rat,)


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
                       max_distance_ratio: float = 4.0, max_side: int = 1600, root: bool = False,
                       guide: dict | None = None, guide_px: float = 4.0) -> Tracks:
    """Matches of the static ground in bird's-eye views (see :func:`ground_rectifier`).

    Parameters
    ----------
    images : dict of str -> image
        One image per camera, preferably the static background (:func:`crowdheads.calibration
        .vanishing.static_background`, no crowd).
    K : dict of str -> (3, 3)
    up : dict of str -> (3,)
        Up direction of each camera (camera frame), from its vertical vanishing point or the
        ground plane.
    root : bool
        Match RootSIFT descriptors (:func:`root_sift`).
    guide : dict of str -> (3, 3), optional
        Per neighbour, the current ground homography (reference pixels -> neighbour pixels):
        matching is then restricted to ``guide_px`` pixels of the transferred point
        (:func:`match_guided`), which resolves periodic ground patterns (tiles).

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
        ph = np.column_stack([p, np.ones(len(p))]) @ np.linalg.inv(H).T
        desc = desc.astype(np.float32)
        feats[c] = (ph[:, :2] / ph[:, 2:3], root_sift(desc) if root else desc)
    pr, dr = feats[reference]
    blk = {c: np.full((len(pr), 2), np.nan) for c in ids}
    rat = {c: np.full(len(pr), np.nan) for c in ids if c != reference}
    blk[reference] = pr
    hit = np.zeros(len(pr), bool)
    bf = cv2.BFMatcher(cv2.NORM_L2)
    for c in ids[1:]:
        if guide is not None and c in guide:
            i1, i2, r = match_guided(pr, dr, feats[c][0], feats[c][1], H=guide[c], tol_px=guide_px,
                                     ratio=ratio, mutual=mutual)
        else:
            i1, i2, r = match_descriptors(dr, feats[c][1], ratio, mutual, bf, return_ratio=True)
        blk[c][i1] = feats[c][0][i2]
        rat[c][i1] = r
        hit[i1] = True
    x = {c: blk[c][hit] for c in ids}
    n = int(hit.sum())
    return Tracks(reference, tuple(ids), x, np.full(n, -1, np.int64), np.ones(n, np.int64), 1,
                  {c: r[hit] for c, r in rat.items()})


def concat_tracks(a: Tracks, b: Tracks) -> Tracks:
    """Rows of ``a`` then rows of ``b`` (same reference and cameras)."""
    if a.reference != b.reference or set(a.ids) != set(b.ids):
        raise ValueError("tracks of different rigs")
    x = {c: np.vstack([a.x[c], b.x[c]]) for c in a.ids}
    ratio = None
    if a.ratio is not None or b.ratio is not None:
        ratio = {c: np.concatenate([a.ratio[c] if a.ratio is not None else np.full(len(a), np.nan),
                                    b.ratio[c] if b.ratio is not None else np.full(len(b), np.nan)])
                 for c in a.neighbours}
    return Tracks(a.reference, a.ids, x, np.concatenate([a.frame, b.frame]),
                  np.concatenate([a.support, b.support]), a.n_frames, ratio)


@dataclass(frozen=True, eq=False)
class FrameFeatures:
    """SIFT key points and descriptors of one synchronized frame, every view.

    Attributes
    ----------
    frame : int
        Frame index.
    pts : dict of str -> (N_c, 2) float64
        Key point pixels per camera.
    desc : dict of str -> (N_c, 128) uint8
        SIFT descriptors (OpenCV's are integers in 0..255: stored as uint8, a quarter of the
        memory).
    """

    frame: int
    pts: dict
    desc: dict


def frame_features(frames: Iterable, ids: Iterable[str] | None = None, max_features: int = 2000,
                   undistort: Callable | None = None, progress: Callable | None = None,
                   n_total: int | None = None, contrast: float = 0.04) -> list:
    """SIFT features of every view of every synchronized frame.

    Parameters
    ----------
    frames : iterable of (int, dict of str -> image)
    ids : iterable of str, optional
        Camera ids (default: the keys of the first frame).
    undistort : callable, optional
        ``undistort(camera_id, pts (N, 2)) -> (N, 2)`` applied to key points.
    contrast : float
        SIFT's contrast threshold (OpenCV's default 0.04 keeps few features in dim, blurred or
        low-contrast views; ``max_features`` still keeps the strongest).

    Returns
    -------
    list of FrameFeatures
    """
    sift = cv2.SIFT_create(nfeatures=int(max_features), contrastThreshold=float(contrast))
    order = list(ids) if ids is not None else None
    out = []
    for fi, views in frames:
        if order is None:
            order = list(views)
        pts, desc = {}, {}
        for c in order:
            if c not in views:
                raise KeyError(f"frame {fi}: no image for camera {c!r}")
            p, d = detect_features(views[c], max_features, sift)
            if undistort is not None and len(p):
                p = undistort(c, p)
            pts[c] = p
            desc[c] = np.clip(np.rint(d), 0, 255).astype(np.uint8)
        out.append(FrameFeatures(int(fi), pts, desc))
        if progress is not None:
            progress(len(out) / n_total if n_total else 0.0)
    return out


def match_frames(features: list, reference: str, ids: Iterable[str] | None = None, ratio: float = 0.8,
                 mutual: bool = True, root: bool = True, dedupe_px: float = 1.0,
                 guide: dict | None = None, guide_px: float = 3.0,
                 guide_ratio: float | None = None, guide_pose: dict | None = None,
                 guide_plane=None) -> Tracks:
    """Reference -> neighbour matches of every frame, accumulated into :class:`Tracks`.

    Parameters
    ----------
    features : list of FrameFeatures
    reference : str
    ids : iterable of str, optional
        Camera order (default: that of the first frame's features).
    ratio : float
        Lowe's ratio test (unguided matching).
    root : bool
        Match RootSIFT descriptors (:func:`root_sift`).
    guide : dict of str -> (3, 3), optional
        Per neighbour ``F_ij``: matching along the epipolar lines (:func:`match_guided`,
        ``guide_px`` pixels, ratio ``guide_ratio``, default ``ratio``).
    guide_pose : dict of str -> (K_i, K_j, R, t), optional
        Per neighbour, the metric pose: guided candidates behind a camera are left out.
    guide_plane : (n (3,), h), optional
        The ground plane (reference frame): guided candidates below it are left out.

    Returns
    -------
    Tracks
        With the ratio of every match (:attr:`Tracks.ratio`).
    """
    order = list(ids) if ids is not None else (list(features[0].pts) if features else [reference])
    ids_t = tuple([reference] + [c for c in order if c != reference])
    nbs = ids_t[1:]
    if not features:
        x = {c: np.zeros((0, 2)) for c in ids_t}
        return Tracks(reference, ids_t, x, np.zeros(0, np.int64), np.zeros(0, np.int64), 0,
                      {c: np.zeros(0) for c in nbs})
    bf = cv2.BFMatcher(cv2.NORM_L2)
    gr = ratio if guide_ratio is None else guide_ratio
    rows_x = {c: [] for c in ids_t}
    rows_r = {c: [] for c in nbs}
    rows_f = []
    for ff in features:
        if reference not in ff.pts:
            raise KeyError(f"frame {ff.frame}: no image for the reference camera {reference!r}")
        tr = (lambda d: root_sift(d)) if root else (lambda d: np.asarray(d, np.float32))
        dr = tr(ff.desc[reference])
        pr = ff.pts[reference]
        blk = {c: np.full((len(pr), 2), np.nan) for c in ids_t}
        rat = {c: np.full(len(pr), np.nan) for c in nbs}
        blk[reference] = pr
        hit = np.zeros(len(pr), bool)
        for c in nbs:
            dc = tr(ff.desc[c])
            if guide is not None and c in guide:
                i1, i2, r = match_guided(pr, dr, ff.pts[c], dc, F=guide[c], tol_px=guide_px, ratio=gr,
                                         mutual=mutual, pose=None if guide_pose is None else guide_pose.get(c),
                                         plane=guide_plane)
            else:
                i1, i2, r = match_descriptors(dr, dc, ratio, mutual, bf, return_ratio=True)
            blk[c][i1] = ff.pts[c][i2]
            rat[c][i1] = r
            hit[i1] = True
        for c in ids_t:
            rows_x[c].append(blk[c][hit])
        for c in nbs:
            rows_r[c].append(rat[c][hit])
        rows_f.append(np.full(int(hit.sum()), ff.frame, np.int64))
    x = {c: np.vstack(rows_x[c]) for c in ids_t}
    rr = {c: np.concatenate(rows_r[c]) for c in nbs}
    frame = np.concatenate(rows_f)
    x, frame, support, rr = merge_duplicates(x, frame, ids_t, dedupe_px, rr)
    return Tracks(reference, ids_t, x, frame, support, len(features), rr)


def accumulate_matches(frames: Iterable, reference: str, ids: Iterable[str] | None = None,
                       max_features: int = 2000, ratio: float = 0.8, mutual: bool = True,
                       dedupe_px: float = 1.0, undistort: Callable | None = None,
                       progress: Callable | None = None, n_total: int | None = None,
                       root: bool = False) -> Tracks:
    """Accumulate reference -> neighbour matches over synchronized frames (paper section 2).

    :func:`frame_features` then :func:`match_frames` (unguided).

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
    root : bool
        Match RootSIFT descriptors.

    Returns
    -------
    Tracks
    """
    def checked():
        for fi, views in frames:
            if reference not in views:
                raise KeyError(f"frame {fi}: no image for the reference camera {reference!r}")
            yield fi, views

    feats = frame_features(checked(), ids, max_features, undistort, progress, n_total)
    return match_frames(feats, reference, ids, ratio, mutual, root, dedupe_px)
