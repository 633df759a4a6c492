"""Step 7 of paper section 2: the metric coefficients ``alpha_i, alpha_j`` (votes + LMedS).

Every non-ground match ``(p_i, p_j)`` votes:

1. its ground projection ``(p_i^0, p_j^0)`` solves Eq. (1): ``p_i^0`` on ``r_i = p_i x v_i``,
   ``p_j^0 = (F_ij p_i^0) x r_j``, minimising ``d(H0 p_i^0, p_j^0)^2 + d(H0^-1 p_j^0, p_i^0)^2``,
   a one-variable problem in ``y`` (the row of ``p_i^0``; the column when ``r_i`` is closer to
   horizontal than vertical) solved by Levenberg-Marquardt
   (``scipy.optimize.least_squares(method="lm")``) from ``y_0 = y_i^n`` (:func:`ground_projection`);
2. its metric height ``Z``: the two pairs are triangulated with the metric poses,
   ``Z = (P - P^0) . up`` (``|P - P^0|`` of the paper, signed);
3. ``alpha_k`` from ``x_t = p_k``, ``x_b = p_k^0`` and ``Z`` by Criminisi et al.'s relation
   ``x_t ~ B^Z x_b = x_b + alpha Z (l . x_b) v`` (:func:`alpha_from_points`).

Model selection (:func:`lmeds_alpha`): each vote is a hypothesis ``(alpha_i, alpha_j)``; its
reprojection error on match ``n`` is the symmetric transfer error of
``H_ij^{Z_n} = B_j^{Z_n} H0 (B_i^{Z_n})^-1`` between ``p_i^n`` and ``p_j^n`` (squared pixels,
both directions summed); LMedS keeps the hypothesis of least median error.  As is usual
after LMedS (Rousseeuw & Leroy), the model is then refined by least squares on its inliers
(error below 2.5 robust standard deviations), jointly over all neighbours so that the
reference camera gets one ``alpha`` (:func:`refine_alphas`).

Examples
--------
>>> import numpy as np
>>> v, l = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
>>> xb = np.array([[3.0, 4.0]]); xt = np.array([[3.0, 5.0]])     # B^2 with alpha 0.5 (camera.homology)
>>> float(alpha_from_points(xt, xb, np.array([2.0]), v, l)[0])
0.5
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from ..camera import to_homogeneous
from ..errors import UserError
from .pose import triangulate_pair

__all__ = ["ground_projection", "alpha_from_points", "Votes", "alpha_votes",
           "transfer_errors", "AlphaEstimate", "lmeds_alpha", "refine_alphas"]


def _eq1_point(s, r_i, by_y):
    """Point of line ``r_i`` with row (``by_y``) or column ``s``, homogeneous (3,)."""
    a, b, c = r_i
    if by_y:
        return np.array([-(b * s + c) / a, s, 1.0])
    return np.array([s, -(a * s + c) / b, 1.0])


def _eq1_residuals(s, r_i, r_j, H0, H0inv, F, by_y):
    pi = _eq1_point(s[0], r_i, by_y)
    pj = np.cross(F @ pi, r_j)
    pj = pj / pj[2]
    q = H0 @ pi
    q = q / q[2]
    w = H0inv @ pj
    w = w / w[2]
    return np.array([q[0] - pj[0], q[1] - pj[1], w[0] - pi[0], w[1] - pi[1]])


def ground_projection(xi: np.ndarray, xj: np.ndarray, H0: np.ndarray, F: np.ndarray, v_i, v_j,
                      max_nfev: int = 100) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. (1): image of the ground point below each match, in both views.

    Parameters
    ----------
    xi, xj : (N, 2) arrays
        Matches (reference i, neighbour j).
    H0 : (3, 3) array
        Ground homography ``x_j ~ H0 x_i``.
    F : (3, 3) array
        ``F_ij``.
    v_i, v_j : (3,) arrays
        Vertical vanishing points.

    Returns
    -------
    xi0, xj0 : (N, 2) arrays
        Ground projections ``p_i^{n,0}``, ``p_j^{n,0}`` (NaN where LM failed).
    cost : (N,) array
        RMS of the four residual components at the solution, pixels.
    """
    xi = np.atleast_2d(np.asarray(xi, float))
    xj = np.atleast_2d(np.asarray(xj, float))
    H0 = np.asarray(H0, float)
    H0inv = np.linalg.inv(H0)
    v_i, v_j = np.asarray(v_i, float), np.asarray(v_j, float)
    n = len(xi)
    xi0 = np.full((n, 2), np.nan)
    xj0 = np.full((n, 2), np.nan)
    cost = np.full(n, np.nan)
    for k in range(n):
        r_i = np.cross(np.append(xi[k], 1.0), v_i)
        r_j = np.cross(np.append(xj[k], 1.0), v_j)
        by_y = abs(r_i[0]) >= abs(r_i[1])
        s0 = xi[k, 1] if by_y else xi[k, 0]
        try:
            sol = least_squares(_eq1_residuals, np.array([s0]), method="lm",
                                args=(r_i, r_j, H0, H0inv, F, by_y), max_nfev=max_nfev)
        except (ValueError, np.linalg.LinAlgError):
            continue
        if not np.all(np.isfinite(sol.fun)):
            continue
        pi = _eq1_point(sol.x[0], r_i, by_y)
        pj = np.cross(F @ pi, r_j)
        xi0[k] = pi[:2]
        xj0[k] = pj[:2] / pj[2]
        cost[k] = float(np.sqrt(np.mean(sol.fun ** 2)))
    return xi0, xj0, cost


def alpha_from_points(x_top: np.ndarray, x_bottom: np.ndarray, Z: np.ndarray, v, l) -> np.ndarray:
    """``alpha`` (N,) from image points at height ``Z`` (N,) m and their ground points (N, 2).

    Least-squares solution of ``x_t x (x_b + alpha Z (l . x_b) v) = 0`` (Criminisi et al.):
    ``alpha = -((x_t x x_b) . (x_t x v)) / (Z (l . x_b) |x_t x v|^2)`` with the unit ``v, l``
    of the rig.
    """
    xt, xb = to_homogeneous(x_top), to_homogeneous(x_bottom)
    v, l = np.asarray(v, float), np.asarray(l, float)
    a = np.cross(xt, xb)
    c = np.cross(xt, v[None, :])
    with np.errstate(divide="ignore", invalid="ignore"):
        return -np.sum(a * c, axis=1) / (np.asarray(Z, float) * (xb @ l) * np.sum(c * c, axis=1))


@dataclass(frozen=True, eq=False)
class Votes:
    """Votes ``(alpha_i, alpha_j)`` of the non-ground matches of one pair.

    All arrays have one row per valid vote: ``alpha_i, alpha_j, Z`` (N,), ``xi, xj, xi0,
    xj0`` (N, 2), ``cost`` (N,) Eq. (1) residual RMS in pixels, ``rows`` (N,) index into
    the matches given to :func:`alpha_votes`.
    """

    alpha_i: np.ndarray
    alpha_j: np.ndarray
    Z: np.ndarray
    xi: np.ndarray
    xj: np.ndarray
    xi0: np.ndarray
    xj0: np.ndarray
    cost: np.ndarray
    rows: np.ndarray

    def __len__(self):
        return int(self.Z.size)


def alpha_votes(xi, xj, H0, F, v_i, l_i, v_j, l_j, K_i, K_j, R, t, min_height: float = 0.3,
                max_cost_px: float = 3.0, max_votes: int = 1500, seed: int = 0) -> Votes:
    """Votes of non-ground matches (N, 2) for ``(alpha_i, alpha_j)``; metric pose ``X_j = R X_i + t``.

    Matches whose metric height is below ``min_height`` (m), whose Eq. (1) residual exceeds
    ``max_cost_px``, or whose alphas are not positive, do not vote.  At most ``max_votes``
    matches (random, reproducible) are solved.
    """
    xi = np.atleast_2d(np.asarray(xi, float))
    xj = np.atleast_2d(np.asarray(xj, float))
    rows = np.arange(len(xi))
    if len(rows) > max_votes:
        rows = np.sort(np.random.default_rng(seed).choice(rows, max_votes, replace=False))
    a, b = xi[rows], xj[rows]
    a0, b0, cost = ground_projection(a, b, H0, F, v_i, v_j)
    ok = np.isfinite(cost) & (cost < max_cost_px)
    P = triangulate_pair(K_i, K_j, R, t, a, b)
    P0 = np.full_like(P, np.nan)
    if ok.any():
        P0[ok] = triangulate_pair(K_i, K_j, R, t, a0[ok], b0[ok])
    up = np.linalg.solve(K_i, np.asarray(v_i, float))
    up /= np.linalg.norm(up)
    Z = (P - P0) @ up
    ok &= np.isfinite(Z) & (Z > min_height)
    ai = np.full(len(rows), np.nan)
    aj = np.full(len(rows), np.nan)
    ai[ok] = alpha_from_points(a[ok], a0[ok], Z[ok], v_i, l_i)
    aj[ok] = alpha_from_points(b[ok], b0[ok], Z[ok], v_j, l_j)
    ok &= np.isfinite(ai) & np.isfinite(aj) & (ai > 0) & (aj > 0)
    return Votes(ai[ok], aj[ok], Z[ok], a[ok], b[ok], a0[ok], b0[ok], cost[ok], rows[ok])


def _norm(x):
    return x[..., :2] / x[..., 2:3]


def transfer_errors(alpha_i, alpha_j, Z, xi, xj, H0, v_i, l_i, v_j, l_j, split: bool = False):
    """Symmetric transfer error of ``H^{Z_n} = B_j^{Z_n} H0 (B_i^{Z_n})^-1`` for hypotheses.

    Parameters
    ----------
    alpha_i, alpha_j : (M,) arrays
        Hypotheses.
    Z : (N,) array
        Metric heights of the matches, metres.
    xi, xj : (N, 2) arrays
        Matches.

    Returns
    -------
    e2 : (M, N) array
        ``d(H x_i, x_j)^2 + d(H^-1 x_j, x_i)^2``, squared pixels; with ``split`` the two
        signed 2-vectors ``(M, N, 2)`` each instead.
    """
    ai = np.atleast_1d(np.asarray(alpha_i, float))[:, None, None]
    aj = np.atleast_1d(np.asarray(alpha_j, float))[:, None, None]
    Z = np.asarray(Z, float)[None, :, None]
    a, b = to_homogeneous(xi)[None], to_homogeneous(xj)[None]
    v_i, l_i, v_j, l_j = (np.asarray(q, float) for q in (v_i, l_i, v_j, l_j))
    H0 = np.asarray(H0, float)
    H0inv = np.linalg.inv(H0)
    # forward: x_i -> ground (B_i^-1, Sherman-Morrison) -> H0 -> B_j
    ki = ai * Z
    gi = a - (ki * (a @ l_i)[..., None] / (1.0 + ki * (l_i @ v_i))) * v_i
    gj = gi @ H0.T
    kj = aj * Z
    tj = gj + kj * (gj @ l_j)[..., None] * v_j
    df = _norm(tj) - xj[None]
    # backward: x_j -> ground (B_j^-1) -> H0^-1 -> B_i
    hj = b - (kj * (b @ l_j)[..., None] / (1.0 + kj * (l_j @ v_j))) * v_j
    hi = hj @ H0inv.T
    ti = hi + ki * (hi @ l_i)[..., None] * v_i
    db = _norm(ti) - xi[None]
    if split:
        return df, db
    return np.sum(df ** 2, axis=2) + np.sum(db ** 2, axis=2)


@dataclass(frozen=True, eq=False)
class AlphaEstimate:
    """LMedS choice for one pair.

    Attributes
    ----------
    alpha_i, alpha_j : float
        Selected hypothesis (before :func:`refine_alphas`).
    median_residual_px : float
        sqrt of the least median squared symmetric transfer error, pixels.
    sigma_px : float
        Robust standard deviation of the residuals.
    inliers : (N,) bool
        Votes within 2.5 sigma of the selected model.
    n_votes : int
    """

    alpha_i: float
    alpha_j: float
    median_residual_px: float
    sigma_px: float
    inliers: np.ndarray
    n_votes: int


def lmeds_alpha(votes: Votes, H0, v_i, l_i, v_j, l_j, max_hypotheses: int = 600,
                seed: int = 0, pair: str = "") -> AlphaEstimate:
    """LMedS selection of ``(alpha_i, alpha_j)`` among the votes (paper section 2)."""
    n = len(votes)
    if n < 5:
        raise UserError(f"calibration: cameras {pair}: only {n} matches above the ground vote for the "
                        f"metric scale alpha; more frames with people walking in the common view help")
    hyp = np.arange(n)
    if n > max_hypotheses:
        hyp = np.random.default_rng(seed).choice(n, max_hypotheses, replace=False)
    med = np.empty(hyp.size)
    for s in range(0, hyp.size, 100):
        h = hyp[s:s + 100]
        e2 = transfer_errors(votes.alpha_i[h], votes.alpha_j[h], votes.Z, votes.xi, votes.xj,
                             H0, v_i, l_i, v_j, l_j)
        med[s:s + 100] = np.median(e2, axis=1)
    b = int(hyp[np.argmin(med)])
    mbest = float(med.min())
    sigma = 1.4826 * (1.0 + 5.0 / max(n - 2, 1)) * np.sqrt(mbest)
    e2 = transfer_errors(votes.alpha_i[b], votes.alpha_j[b], votes.Z, votes.xi, votes.xj,
                         H0, v_i, l_i, v_j, l_j)[0]
    inl = e2 < (2.5 * sigma) ** 2
    return AlphaEstimate(float(votes.alpha_i[b]), float(votes.alpha_j[b]), float(np.sqrt(mbest)),
                         float(sigma), inl, n)


def refine_alphas(pairs: list, v_i, l_i, alpha_i: float, alpha_j: dict) -> tuple[float, dict, float]:
    """Least-squares refinement of the LMedS models, jointly over the neighbours.

    Parameters
    ----------
    pairs : list of (j, Votes, inliers (N,) bool, H0, v_j, l_j)
    v_i, l_i : (3,) arrays
        Reference vanishing point and line.
    alpha_i : float
        Initial reference alpha (e.g. the median of the pairs' LMedS choices).
    alpha_j : dict of str -> float
        Initial neighbour alphas.

    Returns
    -------
    alpha_i : float
    alpha_j : dict of str -> float
    rms_px : float
        RMS of the symmetric transfer residuals (per direction) on the inliers.
    """
    ids = [p[0] for p in pairs]
    x0 = np.log(np.array([alpha_i] + [alpha_j[j] for j in ids]))

    def fun(x):
        out = []
        for k, (_j, vt, inl, H0, vj, lj) in enumerate(pairs):
            df, db = transfer_errors(np.exp(x[0]), np.exp(x[k + 1]), vt.Z[inl], vt.xi[inl], vt.xj[inl],
                                     H0, v_i, l_i, vj, lj, split=True)
            out.append(df.ravel())
            out.append(db.ravel())
        return np.concatenate(out)

    sol = least_squares(fun, x0, loss="soft_l1", f_scale=1.0, method="trf")
    a = np.exp(sol.x)
    r = fun(sol.x)
    rms = float(np.sqrt(np.mean(r ** 2)) * np.sqrt(2))
    return float(a[0]), {j: float(a[k + 1]) for k, j in enumerate(ids)}, rms
