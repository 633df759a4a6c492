"""Step 4 of paper section 2: a common metric scale over the cameras, then bundle adjustment.

Scale propagation (:func:`propagate_scale`): the first neighbour's pose gets its scale from
its laser distance, ``t^m = D t / |t|``; every other neighbour ``k`` gets its scale from the
triple matches it shares with an already scaled neighbour ``j``: the triple matches are
triangulated in the reference frame once with the pair ``(i, j)`` (metric) and once with
``(i, k)`` (unit baseline), and the median ratio of the two depths is the scale of ``t_ik``.
The ratio of that propagated baseline to ``k``'s own laser distance is reported (it checks
the laser measurements).

Bundle adjustment (:func:`bundle_adjust`): all poses (the reference fixed at ``R = I,
t = 0``) and all points (simple matches and triple matches, as the paper says, to stabilise
the other degrees of freedom) minimise the reprojection error with
``scipy.optimize.least_squares`` (trust-region reflective, sparse Jacobian given by
``jac_sparsity``, robust loss ``soft_l1`` or ``huber`` on the reprojection residuals).  The
metric gauge is fixed by the laser distances, each a non-robust residual
``(|t_j| - D_j) / sigma_baseline``, so that any number of neighbours works.

Examples
--------
>>> import numpy as np
>>> rho = _mixed_loss(1, 1.0, "soft_l1")(np.array([0.0, 3.0, 4.0]))
>>> np.round(rho[0], 4).tolist()                         # soft_l1, soft_l1, linear prior
[0.0, 2.0, 4.0]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.sparse import lil_matrix
from scipy.spatial.transform import Rotation

from ..errors import UserError
from .matches import Tracks
from .pose import RelativePose, triangulate_pair

__all__ = ["propagate_scale", "BundleResult", "triangulate_tracks", "bundle_adjust",
           "ScaleReport"]


@dataclass(frozen=True)
class ScaleReport:
    """How each neighbour got its metric scale."""

    source: dict          # neighbour -> "laser" or "triple:<j>"
    n_triples: dict       # neighbour -> triple matches used (0 for "laser")
    laser_ratio: dict     # neighbour -> propagated baseline / laser distance (nan for "laser")
    spread: dict | None = None   # neighbour -> robust relative spread of the per-match depth ratios


def propagate_scale(tracks: Tracks, inliers: dict, K: dict, poses: dict, baselines: dict,
                    min_triples: int = 10) -> tuple[dict, ScaleReport]:
    """Metric scale of every neighbour pose from one laser distance and the triple matches.

    Parameters
    ----------
    tracks : Tracks
    inliers : dict of str -> (T,) bool
        Per neighbour, rows of ``tracks`` that are inliers of ``F_ij``.
    K : dict of str -> (3, 3)
    poses : dict of str -> RelativePose
        Unit-baseline relative poses, reference -> neighbour.
    baselines : dict of str -> float
        Laser distances reference -> neighbour, metres.

    Returns
    -------
    poses : dict of str -> RelativePose (metric)
    report : ScaleReport
    """
    ref = tracks.reference
    order = [j for j in tracks.neighbours if j in poses]
    first = next((j for j in order if baselines.get(j)), None)
    if first is None:
        raise UserError("calibration: no laser baseline is given; set `baseline = <metres>` (the "
                        "distance to the reference camera) for every non-reference [[camera]]")
    out = {first: RelativePose(poses[first].R, baselines[first] * poses[first].t / np.linalg.norm(poses[first].t),
                               poses[first].n_front, poses[first].n_used, poses[first].parallax_deg)}
    src, ntr, ratio, spr = {first: "laser"}, {first: 0}, {first: float("nan")}, {first: float("nan")}
    todo = [j for j in order if j != first]
    while todo:
        best = None
        for k in todo:
            for j in out:
                rows = np.flatnonzero(inliers[j] & inliers[k])
                if best is None or rows.size > best[0]:
                    best = (rows.size, k, j, rows)
        n, k, j, rows = best
        if n < min_triples:
            break
        xi = tracks.x[ref][rows]
        Xj = triangulate_pair(K[ref], K[j], out[j].R, out[j].t, xi, tracks.x[j][rows])
        tk = poses[k].t / np.linalg.norm(poses[k].t)
        Xk = triangulate_pair(K[ref], K[k], poses[k].R, tk, xi, tracks.x[k][rows])
        ok = (Xj[:, 2] > 0) & (Xk[:, 2] > 0)
        if ok.sum() < min_triples:
            break
        q = Xj[ok, 2] / Xk[ok, 2]
        s = float(np.median(q))
        spr[k] = float(1.4826 * np.median(np.abs(q - s)) / abs(s)) if s else float("inf")
        out[k] = RelativePose(poses[k].R, s * tk, poses[k].n_front, poses[k].n_used, poses[k].parallax_deg)
        src[k], ntr[k] = f"triple:{j}", int(ok.sum())
        ratio[k] = s / baselines[k] if baselines.get(k) else float("nan")
        todo.remove(k)
    for k in todo:   # not connected by triple matches: its own laser distance
        if not baselines.get(k):
            raise UserError(f"calibration: camera {k!r} has no `baseline` and shares too few triple "
                            f"matches with the other cameras to propagate the scale; give its laser "
                            f"distance to the reference camera in the scene file")
        out[k] = RelativePose(poses[k].R, baselines[k] * poses[k].t / np.linalg.norm(poses[k].t),
                              poses[k].n_front, poses[k].n_used, poses[k].parallax_deg)
        src[k], ntr[k], ratio[k], spr[k] = "laser", 0, float("nan"), float("nan")
    return out, ScaleReport(src, ntr, ratio, spr)


def _proj_mats(K: dict, poses: dict, ids) -> list:
    out = []
    for c in ids:
        if c in poses:
            R, t = poses[c]
        else:
            R, t = np.eye(3), np.zeros(3)
        out.append(K[c] @ np.hstack([R, np.reshape(t, (3, 1))]))
    return out


def triangulate_tracks(P: list, x: list) -> np.ndarray:
    """Multi-view DLT of tracks: ``P`` list of (3, 4), ``x`` list of (T, 2) with NaN rows absent -> (T, 3)."""
    T = x[0].shape[0]
    A = np.zeros((T, 2 * len(P), 4))
    for v, (Pv, xv) in enumerate(zip(P, x)):
        ok = np.isfinite(xv[:, 0])
        xv = np.nan_to_num(xv)
        r0 = xv[:, 0:1] * Pv[2] - Pv[0]
        r1 = xv[:, 1:2] * Pv[2] - Pv[1]
        r0 /= np.linalg.norm(r0, axis=1, keepdims=True)
        r1 /= np.linalg.norm(r1, axis=1, keepdims=True)
        A[:, 2 * v] = np.where(ok[:, None], r0, 0.0)
        A[:, 2 * v + 1] = np.where(ok[:, None], r1, 0.0)
    _, _, Vt = np.linalg.svd(A)
    Xh = Vt[:, -1, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        return Xh[:, :3] / Xh[:, 3:4]


def _mixed_loss(n_prior: int, c: float, kind: str):
    """Callable loss for least_squares: robust on all residuals but the last ``n_prior`` (linear)."""
    c2 = float(c) ** 2

    def loss(z):
        out = np.empty((3, z.size))
        m = z.size - n_prior
        zz = z[:m] / c2
        if kind == "soft_l1":
            s = np.sqrt(1.0 + zz)
            out[0, :m] = c2 * 2.0 * (s - 1.0)
            out[1, :m] = 1.0 / s
            out[2, :m] = -0.5 / (c2 * s ** 3)
        elif kind == "huber":
            big = zz > 1.0
            sz = np.sqrt(np.maximum(zz, 1e-300))
            out[0, :m] = np.where(big, c2 * (2.0 * sz - 1.0), z[:m])
            out[1, :m] = np.where(big, 1.0 / sz, 1.0)
            out[2, :m] = np.where(big, -0.5 / (c2 * sz ** 3), 0.0)
        else:  # linear
            out[0, :m] = z[:m]
            out[1, :m] = 1.0
            out[2, :m] = 0.0
        out[0, m:] = z[m:]
        out[1, m:] = 1.0
        out[2, m:] = 0.0
        return out

    return loss


@dataclass(frozen=True, eq=False)
class BundleResult:
    """Bundle-adjusted poses (reference frame, metres) and points.

    Attributes
    ----------
    poses : dict of str -> (R (3, 3), t (3,))
        Reference camera coordinates -> neighbour coordinates.
    points : (P, 3) array
        Points in the reference camera frame, metres.
    rows : (P,) int
        Row of ``tracks`` of each point.
    rms_before, rms_after : float
        Reprojection RMS over all observations, px.
    median_after : float
        Median reprojection error, px.
    n_points, n_observations, n_triples : int
    n_gross : int
        Tracks left out as gross outliers before the adjustment.
    residual : (P,) float
        Largest reprojection error of each point after BA, px.
    """

    poses: dict
    points: np.ndarray
    rows: np.ndarray
    rms_before: float
    rms_after: float
    median_after: float
    n_points: int
    n_observations: int
    n_triples: int
    residual: np.ndarray
    nfev: int
    n_gross: int = 0


def bundle_adjust(tracks: Tracks, inliers: dict, K: dict, poses: dict, baselines: dict,
                  loss: str = "soft_l1", f_scale: float = 1.0, sigma_baseline: float = 0.01,
                  max_points: int = 2000, max_nfev: int = 60, outlier_px: float = 10.0,
                  seed: int = 0) -> BundleResult:
    """Bundle adjustment of all neighbour poses and points (paper section 2).

    Parameters
    ----------
    tracks : Tracks
    inliers : dict of str -> (T,) bool
        Per neighbour, rows that are inliers of ``F_ij`` (an observation is used only there).
    K : dict of str -> (3, 3)
    poses : dict of str -> RelativePose or (R, t)
        Metric initial poses, reference -> neighbour.
    baselines : dict of str -> float
        Laser distances (missing or None: no prior for that neighbour).
    loss : {"soft_l1", "huber", "linear"}
        Robust loss on the reprojection residuals, with scale ``f_scale`` pixels.
    sigma_baseline : float
        Standard deviation of a laser distance (metres) relative to one pixel of reprojection.
    max_points : int
        At most this many tracks (all triple matches first, then an even sample of the rest;
        the triple matches at most half).  The default keeps the residual vector under 10^4
        entries: above that, OpenBLAS threads the level-1 BLAS calls of the LSMR solver, which
        on a busy 2-core machine makes the adjustment ten times slower for no gain in
        accuracy (12 pose parameters; 2000 points give rotations to ~0.02 degree).
    outlier_px : float
        Tracks whose initial reprojection error exceeds ``max(outlier_px, 5 x median)`` in
        some view are left out (counted in ``n_gross``).
    """
    ref = tracks.reference
    nbs = [j for j in tracks.neighbours if j in poses]
    ids = [ref] + nbs
    init = {j: (np.asarray(p.R if isinstance(p, RelativePose) else p[0], float),
                np.asarray(p.t if isinstance(p, RelativePose) else p[1], float)) for j, p in poses.items()}
    use = np.column_stack([inliers[j] for j in nbs])          # (T, n_nb)
    cnt = use.sum(axis=1)
    rows_all = np.flatnonzero(cnt >= 1)
    tri = rows_all[cnt[rows_all] >= 2]
    pair_only = rows_all[cnt[rows_all] == 1]
    rng = np.random.default_rng(seed)
    if tri.size > max_points // 2:
        tri = np.sort(rng.choice(tri, max_points // 2, replace=False))
    rest = max_points - tri.size
    if pair_only.size > rest:
        pair_only = np.sort(rng.choice(pair_only, rest, replace=False))
    rows = np.sort(np.concatenate([tri, pair_only]))
    if rows.size < 10:
        raise UserError(f"calibration: only {rows.size} inlier matches for the bundle adjustment; more "
                        f"frames, or frames with more motion of the crowd, give more matches")
    xs = [tracks.x[ref][rows]] + [np.where(inliers[j][rows][:, None], tracks.x[j][rows], np.nan) for j in nbs]
    Ps = _proj_mats(K, init, ids)
    X0 = triangulate_tracks(Ps, xs)
    good = np.all(np.isfinite(X0), axis=1) & (X0[:, 2] > 0)
    # gross outliers (a wrong match in one view of a triple, typically): initial reprojection
    # error above max(outlier_px, 5 x median) in some view
    e0 = np.zeros(len(rows))
    for Pv, xv in zip(Ps, xs):
        xh = np.column_stack([X0, np.ones(len(X0))]) @ Pv.T
        with np.errstate(divide="ignore", invalid="ignore"):
            ev = np.linalg.norm(xh[:, :2] / xh[:, 2:3] - xv, axis=1)
        e0 = np.fmax(e0, np.where(np.isfinite(xv[:, 0]), ev, 0.0))
    cut = max(outlier_px, 5.0 * float(np.median(e0[good]))) if good.any() else outlier_px
    n_gross = int(np.sum(good & ~(e0 <= cut)))
    good &= e0 <= cut
    rows, X0, xs = rows[good], X0[good], [x[good] for x in xs]
    P = rows.size
    obs_pt, obs_cam, obs_x = [], [], []
    for c, xv in enumerate(xs):
        ok = np.flatnonzero(np.isfinite(xv[:, 0]))
        obs_pt.append(ok)
        obs_cam.append(np.full(ok.size, c))
        obs_x.append(xv[ok])
    obs_pt = np.concatenate(obs_pt)
    obs_cam = np.concatenate(obs_cam)
    obs_x = np.vstack(obs_x)
    M = obs_pt.size
    ncam = len(nbs)
    Ks = np.stack([K[c] for c in ids])
    R0 = np.stack([np.eye(3)] + [init[j][0] for j in nbs])
    prior = [(c, float(baselines[j])) for c, j in enumerate(nbs) if baselines.get(j)]
    n_prior = len(prior)

    def unpack(p):
        w = p[:6 * ncam].reshape(ncam, 6)
        Rs = np.empty((ncam + 1, 3, 3))
        ts = np.zeros((ncam + 1, 3))
        Rs[0] = np.eye(3)
        if ncam:
            Rs[1:] = Rotation.from_rotvec(w[:, :3]).as_matrix() @ R0[1:]
            ts[1:] = w[:, 3:]
        X = p[6 * ncam:].reshape(P, 3)
        return Rs, ts, X

    def fun(p):
        Rs, ts, X = unpack(p)
        Xc = np.einsum("mij,mj->mi", Rs[obs_cam], X[obs_pt]) + ts[obs_cam]
        xh = np.einsum("mij,mj->mi", Ks[obs_cam], Xc)
        r = (xh[:, :2] / xh[:, 2:3] - obs_x).ravel()
        if n_prior:
            pr = np.array([(np.linalg.norm(ts[c + 1]) - D) / sigma_baseline for c, D in prior])
            r = np.concatenate([r, pr])
        return r

    p0 = np.concatenate([np.concatenate([np.zeros(3), init[j][1]]) for j in nbs] + [X0.ravel()])
    A = lil_matrix((2 * M + n_prior, p0.size), dtype=np.int8)
    mr = np.arange(M)
    for k in range(3):
        A[2 * mr, 6 * ncam + 3 * obs_pt + k] = 1
        A[2 * mr + 1, 6 * ncam + 3 * obs_pt + k] = 1
    for c in range(ncam):
        m = np.flatnonzero(obs_cam == c + 1)
        for k in range(6):
            A[2 * m, 6 * c + k] = 1
            A[2 * m + 1, 6 * c + k] = 1
    for q, (c, _) in enumerate(prior):
        for k in range(3, 6):
            A[2 * M + q, 6 * c + k] = 1
    r0 = fun(p0)[:2 * M].reshape(M, 2)
    rms_before = float(np.sqrt(np.mean(np.sum(r0 ** 2, axis=1))))
    # two stages: a robust scale matched to the initial residuals first (a far start converges
    # slowly with a 1 px scale), then the requested scale
    Asp = A.tocsr()
    c0 = max(f_scale, 2.0 * float(np.median(np.linalg.norm(r0, axis=1))))
    nfev = 0
    p = p0
    for c in ([c0] if c0 > 1.5 * f_scale else []) + [f_scale]:
        res = least_squares(fun, p, jac_sparsity=Asp, method="trf", tr_solver="lsmr",
                            loss=_mixed_loss(n_prior, c, loss), f_scale=1.0, x_scale="jac",
                            max_nfev=max_nfev, xtol=1e-10, ftol=1e-10)
        p = res.x
        nfev += int(res.nfev)
    Rs, ts, X = unpack(res.x)
    r1 = res.fun[:2 * M].reshape(M, 2)
    e = np.linalg.norm(r1, axis=1)
    per_pt = np.zeros(P)
    np.maximum.at(per_pt, obs_pt, e)
    out = {j: (Rs[c + 1], ts[c + 1]) for c, j in enumerate(nbs)}
    n_tri = int(np.sum(np.bincount(obs_pt, minlength=P) >= 3))
    return BundleResult(out, X, rows, rms_before, float(np.sqrt(np.mean(e ** 2))), float(np.median(e)),
                        P, M, n_tri, per_pt, nfev, n_gross)
