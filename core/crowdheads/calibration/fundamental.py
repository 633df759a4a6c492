"""Step 2 of paper section 2: the fundamental matrix ``F_ij`` and its inlier set ``S_ij``.

``F_ij`` maps a reference pixel ``x_i`` to its epipolar line in the neighbour,
``x_j^T F_ij x_i = 0``.  It is estimated from the accumulated matches with OpenCV's USAC
MAGSAC++ (``cv2.USAC_MAGSAC``); the inliers are the matches within ``threshold`` pixels of
their epipolar lines (symmetric, Sampson-approximated).  When the matches come with a
quality (Lowe's ratio, lower is better), the minimal samples are drawn by PROSAC (Chum &
Matas 2005) from the best matches first, with the same MAGSAC++ score: on wide baselines,
where most matches are wrong but the most distinctive ones mostly right, it finds ``F``
where uniform sampling needs too many iterations.

Examples
--------
>>> import numpy as np
>>> F = np.array([[0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])    # pure x-translation, same K
>>> float(sampson_distance(F, np.array([[3.0, 4.0]]), np.array([[1.0, 4.0]]))[0])
0.0
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..errors import UserError

__all__ = ["FundamentalEstimate", "estimate_fundamental", "sampson_distance",
           "symmetric_epipolar_distance"]


@dataclass(frozen=True, eq=False)
class FundamentalEstimate:
    """``F_ij`` (3, 3) unit Frobenius norm, inlier mask (N,) bool, diagnostics."""

    F: np.ndarray
    inliers: np.ndarray
    n_matches: int
    n_inliers: int
    sampson_rms: float          # px, over the inliers
    homography_fraction: float  # fraction of the inliers a single homography explains


def _h(x):
    x = np.atleast_2d(np.asarray(x, np.float64))
    return np.hstack([x, np.ones((len(x), 1))])


def sampson_distance(F: np.ndarray, xi: np.ndarray, xj: np.ndarray) -> np.ndarray:
    """First-order geometric (Sampson) distance (N,) in pixels of matches (N, 2) to ``F``."""
    a, b = _h(xi), _h(xj)
    Fx = a @ F.T          # epipolar lines in j
    Ftx = b @ F           # epipolar lines in i
    e = np.sum(b * Fx, axis=1)
    d = Fx[:, 0] ** 2 + Fx[:, 1] ** 2 + Ftx[:, 0] ** 2 + Ftx[:, 1] ** 2
    return np.abs(e) / np.sqrt(np.maximum(d, 1e-300))


def symmetric_epipolar_distance(F: np.ndarray, xi: np.ndarray, xj: np.ndarray) -> np.ndarray:
    """Max of the point-to-epipolar-line distances (N,) in both images, pixels."""
    a, b = _h(xi), _h(xj)
    Fx = a @ F.T
    Ftx = b @ F
    e = np.abs(np.sum(b * Fx, axis=1))
    return np.maximum(e / np.hypot(Fx[:, 0], Fx[:, 1]), e / np.hypot(Ftx[:, 0], Ftx[:, 1]))


def estimate_fundamental(xi: np.ndarray, xj: np.ndarray, threshold: float = 1.0,
                         confidence: float = 0.99999, max_iters: int = 20000,
                         min_inliers: int = 50, pair: str = "",
                         quality: np.ndarray | None = None) -> FundamentalEstimate:
    """Robust ``F_ij`` from matches with MAGSAC++ (paper section 2, relative pose estimation).

    Parameters
    ----------
    xi, xj : (N, 2) arrays
        Matched pixels in the reference and the neighbour.
    threshold : float
        Inlier threshold, pixels.
    min_inliers : int
        Fewer inliers raise :class:`UserError`.
    pair : str
        Name of the pair for messages (e.g. ``"center-left"``).
    quality : (N,) array, optional
        Lower is better (e.g. Lowe's ratio): PROSAC sampling in that order.

    Raises
    ------
    UserError
        Too few matches or inliers, or a degenerate configuration (one homography explains
        all inliers: cameras too close together, a pure rotation, or a planar scene).
    """
    xi = np.ascontiguousarray(xi, np.float64).reshape(-1, 2)
    xj = np.ascontiguousarray(xj, np.float64).reshape(-1, 2)
    n = len(xi)
    tip = ("more frames, or frames with more motion of the crowd, give more matches; "
           "check that the cameras overlap and are synchronized")
    if n < max(min_inliers, 15):
        raise UserError(f"calibration: only {n} matches between cameras {pair}; need at least "
                        f"{max(min_inliers, 15)}: {tip}")
    if quality is not None:
        order = np.argsort(np.asarray(quality, float), kind="stable")
        p = cv2.UsacParams()
        p.confidence, p.maxIterations, p.threshold = confidence, max_iters, threshold
        p.sampler, p.score = cv2.SAMPLING_PROSAC, cv2.SCORE_METHOD_MAGSAC
        p.loMethod, p.loIterations, p.loSampleSize = cv2.LOCAL_OPTIM_SIGMA, 10, 50
        p.isParallel = False
        F, m = cv2.findFundamentalMat(xi[order], xj[order], p)
        mask = None
        if m is not None:
            mask = np.zeros(n, np.uint8)
            mask[order] = m.ravel()
    else:
        F, mask = cv2.findFundamentalMat(xi, xj, cv2.USAC_MAGSAC, threshold, confidence, max_iters)
    if F is not None and F.shape[0] > 3:
        F = F[:3]
    if F is None or F.shape != (3, 3):
        raise UserError(f"calibration: no fundamental matrix fits the {n} matches between cameras "
                        f"{pair}: {tip}")
    F = F / np.linalg.norm(F)
    d = sampson_distance(F, xi, xj)
    inl = ((mask.ravel() > 0) if mask is not None else np.ones(n, bool)) & (d < threshold)
    ni = int(inl.sum())
    if ni < min_inliers:
        raise UserError(f"calibration: only {ni} of {n} matches between cameras {pair} agree with one "
                        f"epipolar geometry (need {min_inliers}): {tip}")
    # degeneracy: does one homography explain (nearly) all inliers?
    hf = 0.0
    if ni >= 8:
        H, hm = cv2.findHomography(xi[inl], xj[inl], cv2.RANSAC, threshold, maxIters=2000, confidence=0.999)
        if H is not None:
            hf = float(hm.ravel().astype(bool).mean())
    if hf > 0.985:
        raise UserError(f"calibration: the epipolar geometry between cameras {pair} is degenerate: one "
                        f"homography explains {100 * hf:.1f} % of the {ni} matches (cameras too close "
                        f"together, a pure rotation, or only one plane visible); use cameras further "
                        f"apart, or frames with people walking in the common view")
    rms = float(np.sqrt(np.mean(d[inl] ** 2)))
    return FundamentalEstimate(F, inl, n, ni, rms, hf)
