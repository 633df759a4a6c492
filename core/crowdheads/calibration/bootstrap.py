"""First relative poses of every pair, robust to a scene dominated by the ground plane.

On wide baselines most correct matches are on the static ground (pavement, grass, shadows)
and few on the people: a fundamental matrix is then nearly degenerate (every ``F = [e]_x H``
of the ground homography ``H`` explains the ground matches, whatever the epipole ``e``), and
the pose decomposed from the one MAGSAC++ picks can be off by many degrees.  With known
intrinsics the ground homography itself gives the pose: ``K_j^-1 H K_i = R + (t / d) m^T``
(Faugeras & Lustman; ``cv2.decomposeHomographyMat``), with ``m`` the plane's normal and ``d``
its distance, at most two solutions with the plane in front of the cameras.

Candidates per pair (:func:`pair_candidates`):

* ``"homography"``: the decompositions of the dominant-plane homography (PROSAC + MAGSAC++
  on the matches ordered by Lowe's ratio), kept when the plane can be the ground
  (:func:`crowdheads.calibration.plane.plausible`: both cameras above it, looking down on
  it); the laser distance gives the metric ``t`` and the reference camera's height
  ``h = D d / |t|``;
* ``"fundamental"``: the pose of ``F`` (:mod:`.fundamental`, :mod:`.pose`) and the ground
  plane of that pair alone (:func:`crowdheads.calibration.plane.ground_plane`).

:func:`select_candidates` keeps one candidate per pair: the combination whose ground planes
agree best over the pairs (same normal within ``max_angle_deg`` and same reference camera
height within ``max_height_ratio``, in the reference frame: all pairs see the same ground),
then the most inliers.  The chosen poses are only a start: the bundle adjustment refines
them on every match.

Examples
--------
>>> import numpy as np
>>> a = Candidate("homography", np.eye(3), np.array([1.0, 0, 0]), np.array([0, -0.8, -0.6]), 5.0, 100)
>>> b = Candidate("homography", np.eye(3), np.array([1.0, 0, 0]), np.array([0, -0.8, -0.61]), 5.1, 80)
>>> agree(a, b)
True
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import product

import cv2
import numpy as np

from ..errors import UserError
from .fundamental import estimate_fundamental, sampson_distance
from .plane import ground_plane, plausible
from .pose import _skew, relative_pose

__all__ = ["Candidate", "homography_candidates", "pair_candidates", "agree", "select_candidates"]


@dataclass(frozen=True, eq=False)
class Candidate:
    """A relative pose reference -> neighbour with the ground plane it implies.

    Attributes
    ----------
    source : str
        ``"homography"`` or ``"fundamental"``.
    R : (3, 3) array
    t : (3,) array
        Metric translation (laser distance), ``X_j = R X_i + t``.
    up : (3,) array or None
        Ground normal (up), reference frame.
    height : float
        Reference camera height above that ground, metres (NaN if unknown).
    support : int
        Matches explained (homography inliers, or ``F`` inliers).
    """

    source: str
    R: np.ndarray
    t: np.ndarray
    up: np.ndarray | None
    height: float
    support: int

    def F(self, K_i: np.ndarray, K_j: np.ndarray) -> np.ndarray:
        """``F = K_j^-T [t]_x R K_i^-1`` (unit Frobenius norm)."""
        F = np.linalg.inv(K_j).T @ _skew(self.t) @ self.R @ np.linalg.inv(K_i)
        return F / np.linalg.norm(F)


def _usac(threshold: float, iters: int = 20000):
    p = cv2.UsacParams()
    p.confidence, p.maxIterations, p.threshold = 0.99999, iters, threshold
    p.sampler, p.score = cv2.SAMPLING_PROSAC, cv2.SCORE_METHOD_MAGSAC
    p.loMethod, p.loIterations, p.loSampleSize = cv2.LOCAL_OPTIM_SIGMA, 10, 50
    p.isParallel = False
    return p


def homography_candidates(xi: np.ndarray, xj: np.ndarray, quality: np.ndarray, K_i: np.ndarray,
                          K_j: np.ndarray, D: float, threshold_px: float = 2.0, min_inliers: int = 15,
                          max_tilt_deg: float = 85.0) -> tuple[list, np.ndarray]:
    """Poses of the dominant-plane homography of matches (N, 2) that can be the ground.

    Parameters
    ----------
    quality : (N,) array
        Lower is better (Lowe's ratio): PROSAC order.
    D : float
        Laser distance between the cameras, metres.

    Returns
    -------
    candidates : list of Candidate
    inliers : (N,) bool
        Inliers of the homography.
    """
    n = len(xi)
    if n < max(min_inliers, 8):
        return [], np.zeros(n, bool)
    order = np.argsort(np.asarray(quality, float), kind="stable")
    H, m = cv2.findHomography(np.ascontiguousarray(xi[order]), np.ascontiguousarray(xj[order]),
                              _usac(threshold_px))
    if H is None or m is None:
        return [], np.zeros(n, bool)
    inl = np.zeros(n, bool)
    inl[order] = m.ravel().astype(bool)
    if inl.sum() < min_inliers:
        return [], inl
    Hn = np.linalg.inv(K_j) @ H @ K_i
    _, Rs, ts, ns = cv2.decomposeHomographyMat(Hn, np.eye(3))
    rays = np.column_stack([xi[inl], np.ones(int(inl.sum()))]) @ np.linalg.inv(K_i).T
    out = []
    for R, t, nrm in zip(Rs, ts, ns):
        R, t, nrm = np.asarray(R, float), np.asarray(t, float).ravel(), np.asarray(nrm, float).ravel()
        if np.mean(rays @ nrm > 0) < 0.9 or np.linalg.norm(t) < 1e-9:
            continue                                   # plane behind the reference camera
        # K_j^-1 H K_i = R + t m^T / d (H normalised to unit d by OpenCV): the plane m . X = d,
        # seen from the reference camera; up = -m, height d = D / |t|
        up = -nrm / np.linalg.norm(nrm)
        h = D / np.linalg.norm(t)
        tm = D * t / np.linalg.norm(t)
        Cj = -R.T @ tm
        if not plausible(up, h, [np.eye(3), R], [np.zeros(3), Cj], max_tilt_deg=max_tilt_deg):
            continue
        out.append(Candidate("homography", R, tm, up, float(h), int(inl.sum())))
    return out, inl


def pair_candidates(xi: np.ndarray, xj: np.ndarray, quality: np.ndarray, K_i: np.ndarray, K_j: np.ndarray,
                    D: float, f_threshold: float = 1.0, h_threshold: float = 2.0,
                    min_inliers: int = 25, plane_threshold_px: float = 1.5, pair: str = "",
                    seed: int = 0) -> tuple[list, dict]:
    """Candidates of one pair (module doc) and a report ``{"fundamental": ..., "homography": ...}``.

    Raises nothing: a route that fails is reported with its message.
    """
    cands, rep = [], {}
    try:
        est = estimate_fundamental(xi, xj, f_threshold, pair=pair, min_inliers=min_inliers, quality=quality)
        r = np.flatnonzero(est.inliers)
        pose = relative_pose(est.F, K_i, K_j, xi[r], xj[r], pair=pair)
        t = D * pose.t / np.linalg.norm(pose.t)
        gp = ground_plane({"j": xi[r]}, {"j": xj[r]}, {"i": K_i, "j": K_j}, {"j": (pose.R, t)}, "i",
                          threshold_px=plane_threshold_px, min_inliers=10, seed=seed)
        cands.append(Candidate("fundamental", pose.R, t, None if gp is None else gp.normal,
                               float("nan") if gp is None else gp.height, est.n_inliers))
        rep["fundamental"] = {"inliers": est.n_inliers, "ground_plane": gp is not None}
    except UserError as e:
        rep["fundamental"] = {"error": str(e).replace("calibration: ", "")}
    hc, hin = homography_candidates(xi, xj, quality, K_i, K_j, D, h_threshold)
    cands += hc
    rep["homography"] = {"inliers": int(hin.sum()), "plausible_solutions": len(hc)}
    return cands, rep


def agree(a: Candidate, b: Candidate, max_angle_deg: float = 3.0, max_height_ratio: float = 0.1) -> bool:
    """Whether two pairs' candidates imply the same ground (normal and reference height)."""
    if a.up is None or b.up is None or not (np.isfinite(a.height) and np.isfinite(b.height)):
        return False
    ang = np.degrees(np.arccos(np.clip(a.up @ b.up, -1.0, 1.0)))
    return bool(ang <= max_angle_deg and abs(a.height - b.height) <= max_height_ratio * max(a.height, b.height))


def select_candidates(cands: dict, max_angle_deg: float = 3.0, max_height_ratio: float = 0.1) -> tuple[dict, dict]:
    """One candidate per pair: the combination with the most agreeing pairs, then the most support.

    Parameters
    ----------
    cands : dict of str -> list of Candidate
        Per neighbour (every list non-empty).

    Returns
    -------
    chosen : dict of str -> Candidate
    report : dict
        ``{"agreeing_pairs": int, "pairs": int}``.
    """
    ids = list(cands)
    best, best_key = None, None
    for combo in product(*[range(len(cands[j])) for j in ids]):
        c = [cands[j][k] for j, k in zip(ids, combo)]
        n_agree = sum(agree(c[a], c[b], max_angle_deg, max_height_ratio)
                      for a in range(len(c)) for b in range(a + 1, len(c)))
        plaus = sum(x.up is not None for x in c)
        key = (n_agree, plaus, sum(x.support for x in c))
        if best_key is None or key > best_key:
            best, best_key = c, key
    chosen = dict(zip(ids, best))
    return chosen, {"agreeing_pairs": int(best_key[0]), "pairs": len(ids) * (len(ids) - 1) // 2}


def support_mask(c: Candidate, K_i, K_j, xi: np.ndarray, xj: np.ndarray, threshold_px: float) -> np.ndarray:
    """(N,) bool: matches within ``threshold_px`` (Sampson) of the candidate's epipolar geometry."""
    return sampson_distance(c.F(K_i, K_j), xi, xj) < threshold_px
