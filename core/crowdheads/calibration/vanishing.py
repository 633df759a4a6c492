"""Step 5 of paper section 2: vertical vanishing point ``v`` and ground vanishing line ``l``.

Method (documented substitute for Lezama et al. 2014, which the paper uses):

1. Line segments of the static scene: OpenCV's LSD (``cv2.createLineSegmentDetector``,
   which OpenCV 5 ships and which returns ``(N, 1, 4)`` end points) on the temporal median
   of a few frames (:func:`static_background`: the moving crowd disappears, the facades
   stay); segments shorter than ``min_length`` pixels are dropped.
2. Manhattan frame with the known intrinsics ``K``: three orthogonal directions
   ``d_1, d_2, d_3`` (camera frame).  RANSAC on minimal sets: two segments give a first
   direction (the intersection of their interpretation planes), a third segment gives a
   second, orthogonal one, the cross product the third.  The consistency of a segment with
   a direction is the distance (pixels) of its end points to the line joining its midpoint
   to the vanishing point ``K d`` (works for finite and infinite vanishing points).
   Hypotheses are scored MSAC-style: the sum over segments of length times
   ``max(0, 1 - (r / threshold)^2)`` with ``r`` the residual to the closest direction.
3. The best few hypotheses are refined by least squares on the rotation (3 parameters): each
   segment assigned to its closest direction, a redescending (Cauchy) loss with half the
   threshold as scale, a direction with too little support left out, 4 rounds of
   re-assignment; the refined frame of highest score is kept.
4. The vertical is the frame direction closest to the image "up" (``up_hint``, default the
   camera's ``-y`` axis: cameras with a pitch below 45 degrees and small roll), with the sign
   of up: ``v ~ K d_up``.  The horizon is the line through the two horizontal vanishing points
   ``K d_2 x K d_3``; with a known ``K`` it equals the polar of ``v``, ``l ~ K^-T K^-1 v``.
5. Once the relative rotations are known (bundle adjustment), :func:`fuse_vertical` refines
   one Manhattan frame on the segments of all views together: the vertical of each view is
   then the common one rotated into it, its error averaged over the views.

Signs follow :mod:`crowdheads.camera`: ``v`` unit, the image of up; ``l`` unit with
``l . x > 0`` for the image of visible ground (``l ~ -K^-T d_up``).

A scene without buildings may give ``v`` and/or ``l`` by hand (:func:`manual_vanishing`):
with a known ``K`` either one determines the other.

Examples
--------
>>> import numpy as np
>>> K = np.array([[800.0, 0, 480], [0, 800, 270], [0, 0, 1]])
>>> g = manual_vanishing(K, vertical_vp=(480.0, 5000.0))
>>> bool(g.l[2] != 0 and g.l @ np.array([480, 539, 1]) > 0)
True
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from ..errors import UserError
from .matches import to_gray

__all__ = ["VanishingGeometry", "static_background", "detect_segments", "segment_residuals",
           "manhattan_frame", "vanishing_geometry", "fuse_vertical", "refine_vertical", "from_up",
           "manual_vanishing",
           "orient_v", "orient_l"]


@dataclass(frozen=True, eq=False)
class VanishingGeometry:
    """``v`` (3,) and ``l`` (3,) of one view, with diagnostics.

    Attributes
    ----------
    v, l : (3,) arrays
        Vertical vanishing point and ground vanishing line (unit, signs of crowdheads.camera).
    up : (3,) array
        Up direction in the camera frame, unit (``K^-1 v`` normalised).
    directions : (3, 3) array or None
        Rows: the Manhattan directions (vertical first) in the camera frame.
    n_segments : (3,) int
        Consistent segments per direction.
    residual_px : (3,) float
        RMS end-point residual per direction, pixels.
    source : str
        ``"segments"`` or ``"manual"``.
    """

    v: np.ndarray
    l: np.ndarray
    up: np.ndarray
    directions: np.ndarray | None = None
    n_segments: np.ndarray | None = None
    residual_px: np.ndarray | None = None
    source: str = "segments"


def static_background(images) -> np.ndarray:
    """Per-pixel temporal median (uint8 gray (H, W)) of a few frames: the static scene."""
    g = np.stack([to_gray(im) for im in images])
    return np.median(g, axis=0).astype(np.uint8)


def detect_segments(image: np.ndarray, min_length: float = 25.0) -> np.ndarray:
    """LSD line segments (N, 4) ``[x1, y1, x2, y2]`` (pixels) of length >= ``min_length``."""
    lsd = cv2.createLineSegmentDetector(cv2.LSD_REFINE_STD)
    lines = lsd.detect(to_gray(image))[0]
    if lines is None:
        return np.zeros((0, 4))
    s = lines.reshape(-1, 4).astype(np.float64)
    L = np.hypot(s[:, 2] - s[:, 0], s[:, 3] - s[:, 1])
    return s[L >= min_length]


def _normals(seg, Kinv):
    a = np.column_stack([seg[:, 0:2], np.ones(len(seg))]) @ Kinv.T
    b = np.column_stack([seg[:, 2:4], np.ones(len(seg))]) @ Kinv.T
    n = np.cross(a, b)
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def segment_residuals(seg: np.ndarray, vps: np.ndarray) -> np.ndarray:
    """Distance (N, M) in pixels of each segment's end points to the line midpoint -> vanishing point.

    Parameters
    ----------
    seg : (N, 4) array
    vps : (M, 3) array
        Homogeneous vanishing points (any scale, third coordinate may be 0).
    """
    m = np.column_stack([(seg[:, 0:2] + seg[:, 2:4]) / 2.0, np.ones(len(seg))])
    e = np.column_stack([seg[:, 0:2], np.ones(len(seg))])
    L = np.cross(m[:, None, :], vps[None, :, :])                          # (N, M, 3)
    nrm = np.hypot(L[..., 0], L[..., 1])
    return np.abs(np.einsum("nmk,nk->nm", L, e)) / np.maximum(nrm, 1e-12)


def _orthonormal(D):
    U, _, Vt = np.linalg.svd(D)
    R = U @ Vt
    if np.linalg.det(R) < 0:
        R[2] = -R[2]
    return R


def _refine_frame(seg, length, K, R, threshold_px, refine_rounds, min_support):
    """Least-squares refinement of a Manhattan frame (rows of ``R``) on consistent segments."""
    N = len(seg)
    # refinement: every segment is assigned to its closest direction each round; a redescending
    # (Cauchy) loss with a scale of half the threshold makes segments far from every direction
    # irrelevant; a direction supported by too few segments does not take part (its few
    # segments would only pull the others through the orthogonality)
    for rnd in range(refine_rounds):
        r = segment_residuals(seg, R @ K.T)
        assign = np.argmin(r, axis=1)
        inl = r[np.arange(N), assign] < 3.0 * threshold_px
        support = np.array([length[inl & (assign == k) & (r[np.arange(N), assign] < threshold_px)].sum()
                            for k in range(3)])
        inl &= support[assign] >= min_support * support.max()
        if inl.sum() < 4:
            break
        sg, asg = seg[inl], assign[inl]

        def fun(w, sg=sg, asg=asg, R0=R):
            Rw = R0 @ Rotation.from_rotvec(w).as_matrix().T      # rows rotated by exp(w)
            return segment_residuals(sg, Rw @ K.T)[np.arange(len(sg)), asg]

        sol = least_squares(fun, np.zeros(3), loss="cauchy", f_scale=0.5 * threshold_px, method="trf")
        R = _orthonormal(R @ Rotation.from_rotvec(sol.x).as_matrix().T)
    return R


def manhattan_frame(segments: np.ndarray, K: np.ndarray, threshold_px: float = 1.0,
                    n_hypotheses: int = 3000, refine_rounds: int = 4, min_support: float = 0.1,
                    n_refine: int = 4, seed: int = 0):
    """Three orthogonal directions (rows of a (3, 3) rotation) explaining most segments.

    Returns
    -------
    D : (3, 3) array
        Rows are unit directions in the camera frame.
    assign : (N,) int
        Direction index of each segment, -1 for segments consistent with none.
    resid : (N,) float
        Residual (px) of each segment to its assigned direction (inf if none).
    """
    seg = np.asarray(segments, np.float64).reshape(-1, 4)
    N = len(seg)
    if N < 3:
        raise ValueError("fewer than 3 segments")
    Kinv = np.linalg.inv(K)
    n = _normals(seg, Kinv)
    length = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
    p = length / length.sum()
    rng = np.random.default_rng(seed)
    idx = rng.choice(N, size=(n_hypotheses, 3), p=p)
    d1 = np.cross(n[idx[:, 0]], n[idx[:, 1]])
    d2 = np.cross(n[idx[:, 2]], d1)
    ok = (np.linalg.norm(d1, axis=1) > 1e-6) & (np.linalg.norm(d2, axis=1) > 1e-6)
    d1, d2 = d1[ok], d2[ok]
    d1 /= np.linalg.norm(d1, axis=1, keepdims=True)
    d2 /= np.linalg.norm(d2, axis=1, keepdims=True)
    d3 = np.cross(d1, d2)
    cands = []
    for s in range(0, len(d1), 250):
        hyp = np.stack([d1[s:s + 250], d2[s:s + 250], d3[s:s + 250]], axis=1)   # (B, 3, 3)
        vps = (hyp @ K.T).reshape(-1, 3)
        r = segment_residuals(seg, vps).reshape(N, -1, 3).min(axis=2)        # (N, B)
        score = (length[:, None] * np.maximum(1.0 - (r / threshold_px) ** 2, 0.0)).sum(axis=0)   # MSAC
        b = int(np.argmax(score))
        cands.append((float(score[b]), hyp[b]))
    cands.sort(key=lambda c: -c[0])
    best_R, best_score = None, -1.0
    for _, hyp in cands[:n_refine]:
        R = _refine_frame(seg, length, K, _orthonormal(hyp), threshold_px, refine_rounds, min_support)
        r = segment_residuals(seg, R @ K.T).min(axis=1)
        score = float((length * np.maximum(1.0 - (r / threshold_px) ** 2, 0.0)).sum())
        if score > best_score:
            best_R, best_score = R, score
    R = best_R
    r = segment_residuals(seg, R @ K.T)
    assign = np.argmin(r, axis=1)
    resid = r[np.arange(N), assign]
    assign = np.where(resid < threshold_px, assign, -1)
    resid = np.where(assign >= 0, resid, np.inf)
    return R, assign, resid


def orient_v(v: np.ndarray, K: np.ndarray, up_hint=(0.0, -1.0, 0.0)) -> np.ndarray:
    """Unit ``v`` with the sign that makes ``K^-1 v`` point up (towards ``up_hint``)."""
    v = np.asarray(v, np.float64).reshape(3)
    d = np.linalg.solve(K, v)
    if d @ np.asarray(up_hint, float) < 0:
        v = -v
    return v / np.linalg.norm(v)


def orient_l(l: np.ndarray, K: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Unit ``l`` with the sign of ``-K^-T up`` (so ``l . x > 0`` on the image of visible ground)."""
    l = np.asarray(l, np.float64).reshape(3)
    ref = -np.linalg.solve(K.T, np.asarray(up, float))
    if l @ ref < 0:
        l = -l
    return l / np.linalg.norm(l)


def vanishing_geometry(segments: np.ndarray, K: np.ndarray, threshold_px: float = 1.0,
                       min_vertical: int = 8, up_hint=(0.0, -1.0, 0.0), camera: str = "",
                       seed: int = 0) -> VanishingGeometry:
    """``v`` and ``l`` of one view from its line segments under the Manhattan assumption.

    Parameters
    ----------
    segments : (N, 4) array
        Line segments (pixels), e.g. from :func:`detect_segments`.
    K : (3, 3) array
        Intrinsics of the view.
    min_vertical : int
        Fewer segments consistent with the vertical raise :class:`UserError`.

    Raises
    ------
    UserError
        No vertical vanishing point (too few segments): the message says to give one by hand.
    """
    seg = np.asarray(segments, np.float64).reshape(-1, 4)
    hint = ("give it by hand in the scene file: `vertical_vp = [x, y]` (pixels, the image of the "
            "vertical direction) and/or `horizon = [a, b, c]` (line a x + b y + c = 0) in that [[camera]]")
    if len(seg) < max(3, min_vertical):
        raise UserError(f"calibration: camera {camera!r}: only {len(seg)} straight line segments found, "
                        f"no vertical vanishing point can be estimated; {hint}")
    D, assign, resid = manhattan_frame(seg, K, threshold_px, seed=seed)
    uh = np.asarray(up_hint, float)
    k = int(np.argmax(np.abs(D @ uh)))
    up = D[k] * np.sign(D[k] @ uh)
    others = [i for i in range(3) if i != k]
    order = [k] + others
    counts = np.array([int(np.sum(assign == i)) for i in order])
    rms = np.array([float(np.sqrt(np.mean(resid[assign == i] ** 2))) if np.any(assign == i) else float("nan")
                    for i in order])
    if counts[0] < min_vertical:
        raise UserError(f"calibration: camera {camera!r}: only {counts[0]} line segments agree with a "
                        f"vertical direction (need {min_vertical}): no vertical vanishing point; {hint}")
    v = K @ up
    v /= np.linalg.norm(v)
    h1, h2 = K @ D[others[0]], K @ D[others[1]]
    l = orient_l(np.cross(h1, h2), K, up)
    dirs = np.vstack([up, D[others[0]], D[others[1]]])
    return VanishingGeometry(v, l, up, dirs, counts, rms, "segments")


def fuse_vertical(views: list, D0: np.ndarray, threshold_px: float = 1.0, rounds: int = 3,
                  min_support: float = 0.1) -> tuple[np.ndarray, dict]:
    """One Manhattan frame for all views, given their rotations relative to the reference.

    The directions are the same in the world for every view; with the relative rotations
    ``R_c`` (reference camera frame -> camera ``c``, from the bundle adjustment) the frame
    ``D`` (rows, reference frame) is refined on the segments of all views at once (the same
    residual and robust loss as :func:`manhattan_frame`).  Each view's vertical is then
    ``R_c d_up``: its error averages over the views instead of being that of one view.

    Parameters
    ----------
    views : list of (segments (N, 4), K (3, 3), R_c (3, 3))
    D0 : (3, 3) array
        Initial frame, rows in the reference frame (vertical first), e.g. the reference view's
        :attr:`VanishingGeometry.directions`.

    Returns
    -------
    D : (3, 3) array
        Refined rows (vertical first, sign of ``D0``).
    info : dict
        ``"views"``: per view index ``n_segments`` and ``residual_px``; ``"up_cov"``: (3, 3) covariance of
        the vertical (rank 2, from the Jacobian of the consistent segments' residuals and
        their robust spread).
    """
    D = _orthonormal(np.asarray(D0, float))
    segs = [np.asarray(s, float).reshape(-1, 4) for s, _, _ in views]
    lengths = [np.hypot(s[:, 2] - s[:, 0], s[:, 3] - s[:, 1]) for s in segs]
    for rnd in range(rounds):
        data = []
        for (s, K, Rc), L in zip(views, lengths):
            r = segment_residuals(segs[len(data)], (D @ Rc.T) @ K.T)
            a = np.argmin(r, axis=1)
            ra = r[np.arange(len(a)), a]
            inl = ra < 3.0 * threshold_px
            sup = np.array([L[inl & (a == k) & (ra < threshold_px)].sum() for k in range(3)])
            inl &= sup[a] >= min_support * max(sup.max(), 1e-9)
            data.append((segs[len(data)][inl], a[inl], K, Rc))

        def fun(w, data=data, D0=D):
            Dw = D0 @ Rotation.from_rotvec(w).as_matrix().T
            out = [segment_residuals(sg, (Dw @ Rc.T) @ K.T)[np.arange(len(sg)), asg]
                   for sg, asg, K, Rc in data if len(sg)]
            return np.concatenate(out) if out else np.zeros(1)

        sol = least_squares(fun, np.zeros(3), loss="cauchy", f_scale=0.5 * threshold_px, method="trf")
        Dn = _orthonormal(D @ Rotation.from_rotvec(sol.x).as_matrix().T)
        Dn = Dn * np.sign(np.sum(Dn * D, axis=1))[:, None]
        D = Dn
    # covariance of the vertical from the Jacobian of the consistent segments' residuals
    sel = []
    for k, (s, K, Rc) in enumerate(views):
        r = segment_residuals(segs[k], (D @ Rc.T) @ K.T)
        a = np.argmin(r, axis=1)
        ok = r[np.arange(len(a)), a] < threshold_px
        sel.append((segs[k][ok], a[ok], K, Rc))

    def res(w):
        Dw = D @ Rotation.from_rotvec(w).as_matrix().T
        out = [segment_residuals(sg, (Dw @ Rc.T) @ K.T)[np.arange(len(sg)), asg] for sg, asg, K, Rc in sel if len(sg)]
        return np.concatenate(out) if out else np.zeros(0)

    r0 = res(np.zeros(3))
    cov_up = np.full((3, 3), np.nan)
    if r0.size > 6:
        h = 1e-6
        J = np.column_stack([(res(h * e) - res(-h * e)) / (2 * h) for e in np.eye(3)])
        s2 = (1.4826 * np.median(np.abs(r0))) ** 2
        try:
            cov_w = s2 * np.linalg.inv(J.T @ J)
            dx = np.array([[0, -D[0, 2], D[0, 1]], [D[0, 2], 0, -D[0, 0]], [-D[0, 1], D[0, 0], 0]])
            cov_up = dx @ cov_w @ dx.T
        except np.linalg.LinAlgError:
            pass
    info = {"up_cov": cov_up, "views": {}}
    for k, (s, K, Rc) in enumerate(views):
        r = segment_residuals(segs[k], (D @ Rc.T) @ K.T)
        a = np.argmin(r, axis=1)
        ra = r[np.arange(len(a)), a]
        ok = ra < threshold_px
        info["views"][k] = {"n_segments": [int(np.sum(ok & (a == i))) for i in range(3)],
                   "residual_px": [float(np.sqrt(np.mean(ra[ok & (a == i)] ** 2))) if np.any(ok & (a == i))
                                   else float("nan") for i in range(3)]}
    return D, info


def from_up(K: np.ndarray, up: np.ndarray, source: str = "segments", directions=None,
            n_segments=None, residual_px=None) -> VanishingGeometry:
    """``v ~ K up`` and ``l ~ -K^-T up`` (unit, signs of crowdheads.camera) of an up direction."""
    up = np.asarray(up, float) / np.linalg.norm(up)
    v = K @ up
    v /= np.linalg.norm(v)
    l = orient_l(np.linalg.solve(K.T, up), K, up)
    return VanishingGeometry(v, l, up, directions, None if n_segments is None else np.asarray(n_segments),
                             None if residual_px is None else np.asarray(residual_px), source)


def manual_vanishing(K: np.ndarray, vertical_vp=None, horizon=None,
                     up_hint=(0.0, -1.0, 0.0)) -> VanishingGeometry:
    """``v`` and ``l`` given by hand (scene file); the missing one is derived with ``K``.

    Parameters
    ----------
    K : (3, 3) array
    vertical_vp : (2,) pixels or (3,) homogeneous, optional
        The vertical vanishing point (either sign; oriented here to the image of up).
    horizon : (3,) array, optional
        The ground vanishing line ``a x + b y + c = 0``.
    """
    if vertical_vp is None and horizon is None:
        raise ValueError("need vertical_vp or horizon")
    Kinv = np.linalg.inv(K)
    if vertical_vp is not None:
        v = np.asarray(vertical_vp, np.float64).ravel()
        if v.size == 2:
            v = np.append(v, 1.0)
        v = orient_v(v, K, up_hint)
        up = Kinv @ v
        up /= np.linalg.norm(up)
    if horizon is not None:
        l = np.asarray(horizon, np.float64).ravel()
        if vertical_vp is None:
            up = K.T @ l                       # l ~ K^-T up  (up to sign)
            up /= np.linalg.norm(up)
            if up @ np.asarray(up_hint, float) < 0:
                up = -up
            v = K @ up
            v /= np.linalg.norm(v)
        l = orient_l(l, K, up)
    else:
        l = orient_l(Kinv.T @ Kinv @ v, K, up)
    return VanishingGeometry(v, l, up, None, None, None, "manual")


def refine_vertical(views: list, up0: np.ndarray, threshold_px: float = 1.0, gate_px: float = 3.0,
                    rounds: int = 3) -> tuple[np.ndarray, dict]:
    """One vertical direction refined on the segments of all views that point at its vanishing point.

    No Manhattan frame is needed: a segment takes part when its residual to the vanishing
    point ``K_c R_c up`` of its view is below ``gate_px`` (first round) then ``3 x threshold_px``;
    ``up`` minimises the residuals (Cauchy loss, scale ``threshold_px / 2``).  Used with the
    vertical of the ground plane as ``up0`` when no view gives a Manhattan frame of its own
    (poles, tree trunks, door frames, a single facade edge).

    Parameters
    ----------
    views : list of (segments (N, 4), K (3, 3), R_c (3, 3))
        ``R_c``: reference camera frame -> camera ``c``.
    up0 : (3,) array
        Initial up direction, reference frame.

    Returns
    -------
    up : (3,) array
        Unit, reference frame (sign of ``up0``).
    info : dict
        ``"up_cov"`` (3, 3) covariance (rank 2), ``"n_segments"`` (per view), ``"residual_px"``
        (per view RMS).
    """
    up = np.asarray(up0, float) / np.linalg.norm(up0)
    segs = [np.asarray(s, float).reshape(-1, 4) for s, _, _ in views]

    def tangent(u):
        a = np.cross(u, [1.0, 0.0, 0.0] if abs(u[0]) < 0.9 else [0.0, 1.0, 0.0])
        a /= np.linalg.norm(a)
        return a, np.cross(u, a)

    def select(u, gate):
        out = []
        for s, (_, K, Rc) in zip(segs, views):
            if len(s) == 0:
                out.append(s)
                continue
            r = segment_residuals(s, (K @ Rc @ u)[None, :])[:, 0]
            out.append(s[r < gate])
        return out

    def resid(u, sel):
        out = [segment_residuals(s, (K @ Rc @ u)[None, :])[:, 0] for s, (_, K, Rc) in zip(sel, views) if len(s)]
        return np.concatenate(out) if out else np.zeros(0)

    for rnd in range(rounds):
        sel = select(up, gate_px if rnd == 0 else 3.0 * threshold_px)
        if sum(len(s) for s in sel) < 3:
            break
        a, b = tangent(up)

        def fun(w, a=a, b=b, u0=up, sel=sel):
            u = u0 + w[0] * a + w[1] * b
            return resid(u / np.linalg.norm(u), sel)

        sol = least_squares(fun, np.zeros(2), loss="cauchy", f_scale=0.5 * threshold_px, method="trf")
        u = up + sol.x[0] * a + sol.x[1] * b
        up = u / np.linalg.norm(u)
    sel = select(up, threshold_px)
    r0 = resid(up, sel)
    cov = np.full((3, 3), np.nan)
    if r0.size > 4:
        a, b = tangent(up)
        h = 1e-6

        def g(w):
            u = up + w[0] * a + w[1] * b
            return resid(u / np.linalg.norm(u), sel)

        J = np.column_stack([(g(h * e) - g(-h * e)) / (2 * h) for e in np.eye(2)])
        s2 = (1.4826 * np.median(np.abs(r0))) ** 2
        try:
            cw = s2 * np.linalg.inv(J.T @ J)
            T = np.column_stack([a, b])
            cov = T @ cw @ T.T
        except np.linalg.LinAlgError:
            pass
    info = {"up_cov": cov, "n_segments": [int(len(s)) for s in sel],
            "residual_px": [float(np.sqrt(np.mean(segment_residuals(s, (K @ Rc @ up)[None, :])[:, 0] ** 2)))
                            if len(s) else float("nan") for s, (_, K, Rc) in zip(sel, views)]}
    return up, info
