"""The ground plane of the metric reconstruction, and the vertical it gives without any line.

Once the relative poses are metric (laser baselines, bundle adjustment), every match is a 3D
point in the reference camera frame.  The ground is the plane ``n . X + h = 0`` (``n`` the
unit normal pointing up, ``h > 0`` the height of the reference camera above it) that explains
most matches by its homography

    ``H_j = K_j (R_j - t_j n^T / h) K_i^-1``     (reference ``i`` -> neighbour ``j``)

i.e. whose transfer errors ``|H_j x_i - x_j|`` (pixels) are small, summed over all pairs.
Its normal is the vertical direction (a level ground), so it gives each camera's vertical
vanishing point ``v ~ K_c R_c n`` and vanishing line ``l ~ K_c^-T R_c n``, and ``h`` the
camera height: no line segment is needed (:func:`ground_plane`).

Only planes a ground can be are hypotheses (:func:`plausible`):

* every camera is above the plane (``h_c > min_height``);
* every camera looks down on it: the angle between the normal and the camera's image "up"
  (its ``-y`` axis) is below ``max_tilt_deg`` (85 degrees: the camera pitch, from nearly
  horizontal to nearly straight down).  A facade never passes: the side of a vertical plane
  that a camera sees has a normal with a non-negative ``y`` component in that camera (the
  image "down" side), at 90 degrees or more from its ``-y`` axis.

RANSAC draws planes through three triangulated matches, scores them by MSAC on the transfer
errors (threshold ``threshold_px``), and the best is refined by least squares on its inliers
(robust Cauchy loss, three parameters: two for the normal, one for ``h``), with the
covariance of the normal from the Jacobian and the residual spread.

Examples
--------
>>> import numpy as np
>>> n = np.array([0.0, -0.8, -0.6])       # camera pitched 36.9 degrees down, ground 5 m below
>>> bool(plausible(n, 5.0, [np.eye(3)], [np.zeros(3)]))
True
>>> bool(plausible(np.array([0.0, 0.6, -0.8]), 5.0, [np.eye(3)], [np.zeros(3)]))   # a facade
False
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from .pose import triangulate_pair

__all__ = ["GroundPlane", "plausible", "plane_homography", "transfer_errors", "ground_plane"]


@dataclass(frozen=True, eq=False)
class GroundPlane:
    """Ground plane ``n . X + h = 0`` in the reference camera frame.

    Attributes
    ----------
    normal : (3,) array
        Unit normal pointing up (the vertical direction), reference camera frame.
    height : float
        Height of the reference camera above the plane, metres.
    cov : (3, 3) array
        Covariance of ``normal`` (rank 2).
    sigma_deg : float
        Standard deviation of the direction of ``normal``, degrees
        (``sqrt(trace(cov) / 2)``).
    inliers : dict of str -> (N_j,) bool
        Per neighbour, which of the matches given to :func:`ground_plane` are on the plane.
    n_inliers : int
        Inlier matches over all pairs.
    rms_px : float
        RMS transfer error of the inliers, pixels.
    spread_m : float
        Square root of the smaller in-plane eigenvalue of the inlier points' scatter,
        metres (a plane known over a thin strip only is poorly constrained across it).
    """

    normal: np.ndarray
    height: float
    cov: np.ndarray
    sigma_deg: float
    inliers: dict
    n_inliers: int
    rms_px: float
    spread_m: float


def plausible(n: np.ndarray, h: float, R: list, C: list, min_height: float = 0.3,
              max_tilt_deg: float = 85.0) -> bool:
    """Whether ``n . X + h = 0`` (reference frame) can be the ground for cameras ``R, C``.

    Parameters
    ----------
    n : (3,) array
        Unit normal, pointing to the reference camera's side.
    h : float
        Height of the reference camera, metres.
    R : list of (3, 3)
        Rotation of each camera (reference frame -> camera frame), the reference included.
    C : list of (3,)
        Centre of each camera in the reference frame, metres.
    """
    if not h > min_height:
        return False
    cmax = np.cos(np.radians(max_tilt_deg))
    for Rc, Cc in zip(R, C):
        if not n @ Cc + h > min_height:
            return False
        if not -(Rc @ n)[1] > cmax:
            return False
    return True


def plane_homography(K_i, K_j, R, t, n, h) -> np.ndarray:
    """``H = K_j (R - t n^T / h) K_i^-1`` (3, 3): the plane ``n . X + h = 0`` from camera i to j."""
    return K_j @ (R - np.outer(t, n) / h) @ np.linalg.inv(K_i)


def transfer_errors(x_i: np.ndarray, x_j: np.ndarray, K_i, K_j, R, t, n: np.ndarray,
                    h: np.ndarray) -> np.ndarray:
    """Transfer errors ``|H x_i - x_j|`` (N, B) in pixels of matches (N, 2) for B planes.

    Parameters
    ----------
    n : (B, 3) array
        Plane normals.
    h : (B,) array
        Reference camera heights, metres.
    """
    xi = np.column_stack([x_i, np.ones(len(x_i))])
    w = xi @ np.linalg.inv(K_i).T                       # (N, 3) rays
    A = w @ (K_j @ R).T                                 # (N, 3)
    b = K_j @ np.asarray(t, float)                      # (3,)
    s = (w @ np.atleast_2d(n).T) / np.atleast_1d(h)     # (N, B)
    p = A[:, None, :] - s[..., None] * b                # (N, B, 3)
    with np.errstate(divide="ignore", invalid="ignore"):
        q = p[..., :2] / p[..., 2:3]
        e = np.linalg.norm(q - x_j[:, None, :], axis=2)
    e[~np.isfinite(e)] = np.inf
    e[p[..., 2] <= 0] = np.inf
    return e


def _tangent(n):
    a = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    return a, np.cross(n, a)


def ground_plane(x_ref: dict, x_nb: dict, K: dict, poses: dict, reference: str,
                 threshold_px: float = 1.5, n_hypotheses: int = 3000, min_inliers: int = 20,
                 min_height: float = 0.3, max_tilt_deg: float = 85.0,
                 seed: int = 0) -> GroundPlane | None:
    """The ground plane of the metric reconstruction (module doc), or None if none is found.

    Parameters
    ----------
    x_ref, x_nb : dict of str -> (N_j, 2) arrays
        Per neighbour ``j``, the matches reference -> ``j`` (pixels; inliers of ``F_ij``).
    K : dict of str -> (3, 3)
    poses : dict of str -> (R (3, 3), t (3,))
        Metric poses reference -> neighbour (``X_j = R X_i + t``, metres).
    reference : str
    threshold_px : float
        Inlier threshold of the transfer error, pixels.
    min_inliers : int
        Fewer inliers (over all pairs) return None.
    min_height, max_tilt_deg : float
        See :func:`plausible`.

    Returns
    -------
    GroundPlane or None
    """
    nbs = [j for j in x_ref if j in poses and len(x_ref[j])]
    if not nbs:
        return None
    Ki = K[reference]
    Rs = [np.eye(3)] + [np.asarray(poses[j][0], float) for j in nbs]
    Cs = [np.zeros(3)] + [-np.asarray(poses[j][0]).T @ np.asarray(poses[j][1], float) for j in nbs]
    X, owner = [], []
    for k, j in enumerate(nbs):
        R, t = poses[j]
        P = triangulate_pair(Ki, K[j], R, t, x_ref[j], x_nb[j])
        ok = np.all(np.isfinite(P), axis=1) & (P[:, 2] > 0) & ((P @ np.asarray(R).T + t)[:, 2] > 0)
        X.append(P[ok])
        owner.append(np.full(int(ok.sum()), k))
    X = np.vstack(X)
    if len(X) < max(3, min_inliers):
        return None
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(X), size=(n_hypotheses, 3))
    n = np.cross(X[idx[:, 1]] - X[idx[:, 0]], X[idx[:, 2]] - X[idx[:, 0]])
    nn = np.linalg.norm(n, axis=1)
    good = nn > 1e-9
    n, idx = n[good] / nn[good, None], idx[good]
    h = -np.sum(n * X[idx[:, 0]], axis=1)
    flip = h < 0                                           # the reference camera on the + side
    n[flip], h[flip] = -n[flip], -h[flip]
    keep = np.array([plausible(n[b], h[b], Rs, Cs, min_height, max_tilt_deg) for b in range(len(n))], bool)
    n, h = n[keep], h[keep]
    if len(n) == 0:
        return None
    tau2 = threshold_px ** 2
    score = np.zeros(len(n))
    for j in nbs:
        R, t = poses[j]
        for s in range(0, len(n), 200):
            e = transfer_errors(x_ref[j], x_nb[j], Ki, K[j], R, t, n[s:s + 200], h[s:s + 200])
            score[s:s + 200] += np.sum(np.minimum(e ** 2, tau2), axis=0)
    order = np.argsort(score)
    best = None
    for b in order[:5]:                                    # refine the best few, keep the best
        cand = _refine(n[b], h[b], x_ref, x_nb, K, poses, reference, nbs, threshold_px)
        if cand is None or not plausible(cand[0], cand[1], Rs, Cs, min_height, max_tilt_deg):
            continue
        if best is None or cand[2] > best[2]:
            best = cand
    if best is None:
        return None
    n0, h0, cnt, inl, res = best
    if cnt < min_inliers:
        return None
    # covariance of the normal from the Jacobian of the inliers' residuals
    a, b = _tangent(n0)

    def fun(p):
        m = n0 + p[0] * a + p[1] * b
        m = m / np.linalg.norm(m)
        hh = h0 * np.exp(p[2])
        out = []
        for j in nbs:
            R, t = poses[j]
            xi, xj = x_ref[j][inl[j]], x_nb[j][inl[j]]
            if len(xi):
                out.append(_residual_vectors(xi, xj, Ki, K[j], R, t, m, hh))
        return np.concatenate(out)

    r0 = fun(np.zeros(3))
    eps = 1e-6
    J = np.column_stack([(fun(eps * e) - fun(-eps * e)) / (2 * eps) for e in np.eye(3)])
    s2 = (1.4826 * np.median(np.abs(r0))) ** 2
    try:
        cp = s2 * np.linalg.inv(J.T @ J)
        T = np.column_stack([a, b])
        cov = T @ cp[:2, :2] @ T.T
    except np.linalg.LinAlgError:
        cov = np.full((3, 3), np.nan)
    sig = float(np.degrees(np.sqrt(max(np.trace(cov), 0.0) / 2))) if np.all(np.isfinite(cov)) else float("nan")
    # in-plane spread of the inlier points
    P = []
    for j in nbs:
        R, t = poses[j]
        if inl[j].any():
            P.append(triangulate_pair(Ki, K[j], R, t, x_ref[j][inl[j]], x_nb[j][inl[j]]))
    P = np.vstack(P)
    P = P[np.all(np.isfinite(P), axis=1)]
    Q = P - P.mean(axis=0)
    Q = Q - np.outer(Q @ n0, n0)
    ev = np.linalg.eigvalsh(Q.T @ Q / max(len(Q), 1))
    spread = float(np.sqrt(max(ev[1], 0.0)))
    return GroundPlane(n0, float(h0), cov, sig, {j: inl[j] for j in x_ref if j in inl} |
                       {j: np.zeros(len(x_ref[j]), bool) for j in x_ref if j not in inl},
                       int(cnt), float(res), spread)


def _residual_vectors(xi, xj, K_i, K_j, R, t, n, h):
    H = plane_homography(K_i, K_j, R, t, n, h)
    p = np.column_stack([xi, np.ones(len(xi))]) @ H.T
    return (p[:, :2] / p[:, 2:3] - xj).ravel()


def _refine(n0, h0, x_ref, x_nb, K, poses, reference, nbs, threshold_px, rounds: int = 3):
    """Least squares on the inliers of ``(n0, h0)``; returns ``(n, h, count, inliers, rms)``."""
    Ki = K[reference]
    n, h = np.asarray(n0, float), float(h0)
    inl = {}
    for _ in range(rounds):
        inl = {}
        for j in nbs:
            R, t = poses[j]
            e = transfer_errors(x_ref[j], x_nb[j], Ki, K[j], R, t, n[None], np.array([h]))[:, 0]
            inl[j] = e < threshold_px
        if sum(int(m.sum()) for m in inl.values()) < 4:
            return None
        a, b = _tangent(n)

        def fun(p, n=n, h=h, a=a, b=b, inl=inl):
            m = n + p[0] * a + p[1] * b
            m = m / np.linalg.norm(m)
            hh = h * np.exp(p[2])
            out = []
            for j in nbs:
                R, t = poses[j]
                if inl[j].any():
                    out.append(_residual_vectors(x_ref[j][inl[j]], x_nb[j][inl[j]], Ki, K[j], R, t, m, hh))
            return np.concatenate(out)

        sol = least_squares(fun, np.zeros(3), loss="cauchy", f_scale=0.5 * threshold_px, method="trf")
        m = n + sol.x[0] * a + sol.x[1] * b
        n, h = m / np.linalg.norm(m), h * float(np.exp(sol.x[2]))
    inl = {}
    err = []
    for j in nbs:
        R, t = poses[j]
        e = transfer_errors(x_ref[j], x_nb[j], Ki, K[j], R, t, n[None], np.array([h]))[:, 0]
        inl[j] = e < threshold_px
        err.append(e[inl[j]])
    err = np.concatenate(err)
    cnt = int(err.size)
    return n, h, cnt, inl, float(np.sqrt(np.mean(err ** 2))) if cnt else float("nan")
