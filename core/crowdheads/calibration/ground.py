"""Step 6 of paper section 2: ground identification and the ground homography ``H_ij^0``.

Camera-height label (Fig. 2(a), :func:`camera_height_labels`): for a match ``(p_i, p_j)``
below both vanishing lines, ``r_i = p_i x v_i`` is the image of the vertical line through
the 3D point; ``p~_i = r_i x l_i`` is the image of the point of that vertical at the height
of camera ``i``; in view ``j`` it is ``p~_j = (F_ij p~_i) x r_j``.  Triangulating
``(p_i, p_j) -> P`` and ``(p~_i, p~_j) -> P~`` with the metric poses gives
``h~ = |P - P~|``, the height of camera ``i`` above the point.  Every ground point (feet,
shadows, pavement) therefore gets the same label, the camera height; points on bodies get
less, facade points anything.  Here ``h~`` carries the sign of ``(P~ - P) . up`` (negative
for points above the camera), a small refinement of the paper's norm that keeps points
above the camera away from the ground cluster.

Clustering (:func:`robust_em`): a 1-D Gaussian mixture plus a uniform outlier component over
the data range, fitted by EM (in the spirit of Gebru et al. 2016, robust EM with an outlier
class), numpy only.  The ground cluster is the Gaussian component of highest peak density
``pi_k / sigma_k``: all ground points share one label, bodies and facades spread theirs;
components centred on it (heavy tails of the same cluster) are merged with it.

``H_ij^0`` (:func:`fit_ground_homography`) is fitted on the ground cluster with
``cv2.findHomography`` (RANSAC, then least squares on its inliers).

Examples
--------
>>> import numpy as np
>>> rng = np.random.default_rng(0)
>>> y = np.concatenate([rng.normal(7.0, 0.02, 300), rng.uniform(-3, 8, 300)])
>>> em = robust_em(y, n_components=3)
>>> bool(abs(em.means[em.ground] - 7.0) < 0.02)
True
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .. import camera as cm
from ..errors import UserError
from .pose import triangulate_pair

__all__ = ["camera_height_labels", "below_horizon", "EMResult", "robust_em", "GroundCluster",
           "identify_ground", "fit_ground_homography"]


def below_horizon(x: np.ndarray, l: np.ndarray, margin_px: float = 0.0) -> np.ndarray:
    """(N,) bool: pixels (N, 2) on the ground side of the vanishing line ``l`` (by ``margin_px``)."""
    l = np.asarray(l, float)
    return (cm.to_homogeneous(x) @ l) / np.hypot(l[0], l[1]) > margin_px


def camera_height_labels(xi: np.ndarray, xj: np.ndarray, F: np.ndarray, v_i, l_i, v_j,
                         K_i: np.ndarray, K_j: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Camera-height label ``h~`` (N,) in metres of each match (paper Fig. 2(a)).

    Parameters
    ----------
    xi, xj : (N, 2) arrays
        Matched pixels (reference i, neighbour j).
    F : (3, 3) array
        ``F_ij`` (``x_j^T F x_i = 0``).
    v_i, l_i, v_j : (3,) arrays
        Vertical vanishing points and the reference's vanishing line.
    K_i, K_j, R, t : arrays
        Intrinsics and the metric relative pose ``X_j = R X_i + t``.

    Returns
    -------
    h : (N,) array
        ``|P - P~|`` signed by ``(P~ - P) . up`` (``up = K_i^-1 v_i`` normalised); NaN where the
        construction is degenerate.
    """
    a, b = cm.to_homogeneous(xi), cm.to_homogeneous(xj)
    v_i, l_i, v_j = (np.asarray(q, float) for q in (v_i, l_i, v_j))
    r_i = np.cross(a, v_i)
    r_j = np.cross(b, v_j)
    pt_i = np.cross(r_i, l_i)
    pt_j = np.cross(pt_i @ F.T, r_j)
    with np.errstate(divide="ignore", invalid="ignore"):
        pi2 = pt_i[:, :2] / pt_i[:, 2:3]
        pj2 = pt_j[:, :2] / pt_j[:, 2:3]
    P = triangulate_pair(K_i, K_j, R, t, xi, xj)
    ok = np.all(np.isfinite(pi2), axis=1) & np.all(np.isfinite(pj2), axis=1)
    Pt = np.full_like(P, np.nan)
    if ok.any():
        Pt[ok] = triangulate_pair(K_i, K_j, R, t, pi2[ok], pj2[ok])
    up = np.linalg.solve(K_i, v_i)
    up /= np.linalg.norm(up)
    d = Pt - P
    return np.linalg.norm(d, axis=1) * np.sign(d @ up)


@dataclass(frozen=True, eq=False)
class EMResult:
    """Robust 1-D mixture: Gaussians ``(means, sigmas, weights[:-1])`` + uniform outliers.

    Attributes
    ----------
    means, sigmas : (K,) arrays
    weights : (K + 1,) array
        Mixing weights, the last one the outlier class.
    resp : (N, K + 1) array
        Posterior of each class per sample.
    ground : int
        Index of the component of highest peak density ``weights / sigmas``.
    loglik : float
    n_iter : int
    """

    means: np.ndarray
    sigmas: np.ndarray
    weights: np.ndarray
    resp: np.ndarray
    ground: int
    loglik: float
    n_iter: int


def robust_em(y: np.ndarray, n_components: int = 3, max_iter: int = 300, tol: float = 1e-8,
              min_sigma: float = 1e-3) -> EMResult:
    """EM for a 1-D Gaussian mixture with a uniform outlier class (robust clustering).

    Initialisation: one component at the densest histogram bin (bin width from the robust
    spread of the data), the others at evenly spaced quantiles.

    Parameters
    ----------
    y : (N,) array
        Samples (NaN ignored by the caller).
    n_components : int
        Number of Gaussian components ``K``.
    min_sigma : float
        Lower bound of the standard deviations (avoids collapse on repeated samples).
    """
    y = np.asarray(y, np.float64).ravel()
    n = y.size
    K = int(n_components)
    if n < K + 2:
        raise ValueError("too few samples for the mixture")
    lo, hi = float(y.min()), float(y.max())
    span = max(hi - lo, 1e-9)
    u = 1.0 / span
    mad = 1.4826 * np.median(np.abs(y - np.median(y)))
    bw = max(mad, 1e-3) / 10.0
    nb = int(np.clip(np.ceil(span / bw), 10, 4000))
    hist, edges = np.histogram(y, bins=nb)
    k0 = int(np.argmax(hist))
    mu = np.empty(K)
    mu[0] = 0.5 * (edges[k0] + edges[k0 + 1])
    if K > 1:
        mu[1:] = np.quantile(y, np.linspace(0.1, 0.9, K - 1))
    sig = np.full(K, max(np.std(y) / K, min_sigma))
    sig[0] = max(edges[1] - edges[0], min_sigma)
    w = np.full(K + 1, 1.0 / (K + 1))
    ll_old = -np.inf
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007  (the count is reported after the loop)
        g = np.exp(-0.5 * ((y[:, None] - mu) / sig) ** 2) / (np.sqrt(2 * np.pi) * sig)
        lik = np.hstack([g * w[:K], np.full((n, 1), u * w[K])])
        tot = lik.sum(axis=1, keepdims=True)
        tot = np.maximum(tot, 1e-300)
        resp = lik / tot
        ll = float(np.sum(np.log(tot)))
        nk = resp.sum(axis=0)
        w = nk / n
        nkg = np.maximum(nk[:K], 1e-12)
        mu = (resp[:, :K] * y[:, None]).sum(axis=0) / nkg
        sig = np.sqrt((resp[:, :K] * (y[:, None] - mu) ** 2).sum(axis=0) / nkg)
        sig = np.maximum(sig, min_sigma)
        if abs(ll - ll_old) < tol * max(1.0, abs(ll)):
            break
        ll_old = ll
    g = np.exp(-0.5 * ((y[:, None] - mu) / sig) ** 2) / (np.sqrt(2 * np.pi) * sig)
    lik = np.hstack([g * w[:K], np.full((n, 1), u * w[K])])
    resp = lik / np.maximum(lik.sum(axis=1, keepdims=True), 1e-300)
    ground = int(np.argmax(w[:K] / sig))
    return EMResult(mu, sig, w, resp, ground, float(ll), it)


@dataclass(frozen=True, eq=False)
class GroundCluster:
    """Ground matches of one pair.

    Attributes
    ----------
    mask : (N,) bool
        Matches of the ground cluster: posterior of the ground component (merged with the
        components centred on it) above 0.5, and within 5 robust sigmas of its median.
    labels : (N,) float
        ``h~`` of each match (NaN above a horizon).
    camera_height : float
        Median label of the cluster: the reference camera's height, metres.
    sigma : float
        Its robust standard deviation (1.4826 MAD), metres.
    em : EMResult or None
    """

    mask: np.ndarray
    labels: np.ndarray
    camera_height: float
    sigma: float
    em: EMResult | None

    @property
    def size(self) -> int:
        return int(self.mask.sum())


def identify_ground(labels: np.ndarray, n_components: int = 3, min_points: int = 12,
                    pair: str = "") -> GroundCluster:
    """Ground cluster of the camera-height labels ``h~`` (N,) (NaN ignored).

    Raises
    ------
    UserError
        Fewer than ``min_points`` labelled matches or ground matches.
    """
    labels = np.asarray(labels, float)
    ok = np.isfinite(labels)
    tip = ("more frames, or frames where the ground (pavement, feet, shadows) is visible and "
           "textured, give more ground matches")
    if ok.sum() < max(min_points, n_components + 2):
        raise UserError(f"calibration: cameras {pair}: only {int(ok.sum())} matches below the horizon "
                        f"to identify the ground plane; {tip}")
    em = robust_em(labels[ok], n_components)
    k = em.ground
    # the ground labels are heavy-tailed: other components centred on the ground's (within
    # two of their own sigmas) model the same cluster and are merged with it
    merged = [j for j in range(len(em.means)) if j == k or abs(em.means[j] - em.means[k]) <= 2 * em.sigmas[j]]
    r = em.resp[:, merged].sum(axis=1)
    y = labels[ok]
    sel = r > 0.5
    if sel.sum() >= 3:
        mu = float(np.median(y[sel]))
        sg = float(max(1.4826 * np.median(np.abs(y[sel] - mu)), 1e-4))
        sel &= np.abs(y - mu) < 5.0 * sg
    else:
        mu, sg = float(em.means[k]), float(em.sigmas[k])
    m = np.zeros(labels.size, bool)
    m[np.flatnonzero(ok)] = sel
    if m.sum() < min_points:
        raise UserError(f"calibration: cameras {pair}: only {int(m.sum())} matches on the ground "
                        f"plane (need {min_points}); {tip}")
    return GroundCluster(m, labels, mu, sg, em)


def fit_ground_homography(xi: np.ndarray, xj: np.ndarray, threshold: float = 1.0,
                          pair: str = "") -> tuple[np.ndarray, np.ndarray]:
    """``H_ij^0`` (3, 3), ``H[2, 2] = 1``, from ground matches (N, 2); returns ``(H0, inliers)``."""
    xi = np.ascontiguousarray(xi, np.float64)
    xj = np.ascontiguousarray(xj, np.float64)
    if len(xi) < 8:
        raise UserError(f"calibration: cameras {pair}: only {len(xi)} ground matches, at least 8 are "
                        f"needed for the ground homography; more frames with a visible, textured "
                        f"ground help")
    H, mask = cv2.findHomography(xi, xj, cv2.RANSAC, threshold, maxIters=5000, confidence=0.9999)
    if H is None:
        raise UserError(f"calibration: cameras {pair}: no ground homography fits the {len(xi)} "
                        f"ground matches")
    inl = mask.ravel().astype(bool)
    if inl.sum() >= 8:
        H2, _ = cv2.findHomography(xi[inl], xj[inl], 0)
        if H2 is not None:
            H = H2
    e = np.linalg.norm(cm.apply_homography(H, xi) - xj, axis=1)
    inl = e < threshold
    return H / H[2, 2], inl
