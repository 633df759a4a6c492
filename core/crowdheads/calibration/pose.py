"""Step 3 of paper section 2: relative pose from ``F_ij`` and its metric scale.

The essential matrix is ``E = K_j^T F_ij K_i`` (projected on the essential manifold,
singular values ``(1, 1, 0)``); its SVD ``E = U diag(1, 1, 0) V^T`` gives four candidate
poses ``(U W V^T | U W^T V^T) x (+u3 | -u3)`` (Hartley & Zisserman, Result 9.19), and the
cheirality check (most triangulated inliers in front of both cameras) selects one; it is
then refined on the inliers by minimising their Sampson distances (:func:`refine_pose`).
The pose maps reference-camera coordinates to neighbour coordinates,
``X_j = R_ij X_i + t_ij``; the laser distance fixes its scale,
``t_ij^m = D_ij t_ij / |t_ij|`` (the distance between the camera centres is ``|t_ij|``).

Examples
--------
>>> import numpy as np
>>> E = np.array([[0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])      # t = (1, 0, 0), R = I
>>> sols = decompose_essential(E)
>>> any(np.allclose(R, np.eye(3)) and np.allclose(abs(t), [1, 0, 0]) for R, t in sols)
True
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import camera as cm
from ..errors import UserError

__all__ = ["RelativePose", "essential_from_fundamental", "decompose_essential",
           "triangulate_pair", "relative_pose", "refine_pose", "metric_scale", "parallax_angles"]


@dataclass(frozen=True, eq=False)
class RelativePose:
    """``X_j = R X_i + t``; ``t`` unit length before :func:`metric_scale`, metres after."""

    R: np.ndarray
    t: np.ndarray
    n_front: int = 0
    n_used: int = 0
    parallax_deg: float = float("nan")   # median triangulation angle of the inliers


def essential_from_fundamental(F: np.ndarray, K_i: np.ndarray, K_j: np.ndarray) -> np.ndarray:
    """``E = K_j^T F K_i`` with singular values forced to ``(1, 1, 0)``."""
    E = K_j.T @ F @ K_i
    U, _, Vt = np.linalg.svd(E)
    return U @ np.diag([1.0, 1.0, 0.0]) @ Vt


def decompose_essential(E: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """The four ``(R, t)`` (``|t| = 1``) compatible with ``E`` (SVD decomposition)."""
    U, _, Vt = np.linalg.svd(E)
    if np.linalg.det(U) < 0:
        U = -U
    if np.linalg.det(Vt) < 0:
        Vt = -Vt
    W = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    t = U[:, 2] / np.linalg.norm(U[:, 2])
    out = []
    for R in (U @ W @ Vt, U @ W.T @ Vt):
        for s in (1.0, -1.0):
            out.append((R, s * t))
    return out


def triangulate_pair(K_i, K_j, R, t, xi, xj) -> np.ndarray:
    """Triangulate matches (N, 2) in the reference camera frame (camera i at the origin), (N, 3)."""
    Pi = K_i @ np.hstack([np.eye(3), np.zeros((3, 1))])
    Pj = K_j @ np.hstack([R, np.asarray(t, float).reshape(3, 1)])
    return cm.triangulate(Pi, Pj, xi, xj)


def parallax_angles(X: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Triangulation angle (N,) in degrees at points ``X`` (reference frame) between the two centres."""
    Cj = -R.T @ np.asarray(t, float)
    a = X / np.linalg.norm(X, axis=1, keepdims=True)
    b = X - Cj
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=1), -1.0, 1.0)))


def refine_pose(R: np.ndarray, t: np.ndarray, K_i: np.ndarray, K_j: np.ndarray, xi: np.ndarray,
                xj: np.ndarray, loss: str = "soft_l1", f_scale: float = 1.0,
                max_points: int = 5000, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Refine ``(R, t)`` (``|t| = 1``) by minimising the Sampson distances of the matches (N, 2).

    Five parameters (a rotation increment and two tangent components of the direction), robust
    loss, ``scipy.optimize.least_squares``.  Forcing ``K_j^T F K_i`` onto the essential
    manifold changes the epipolar geometry when ``F`` is dominated by one plane (the ground);
    this step brings the pose back to the matches before the bundle adjustment.
    """
    from scipy.optimize import least_squares
    from scipy.spatial.transform import Rotation

    xi = np.asarray(xi, float)
    xj = np.asarray(xj, float)
    if len(xi) > max_points:
        k = np.random.default_rng(seed).choice(len(xi), max_points, replace=False)
        xi, xj = xi[k], xj[k]
    t0 = np.asarray(t, float) / np.linalg.norm(t)
    a = np.cross(t0, [1.0, 0.0, 0.0] if abs(t0[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(t0, a)
    Kji, Kii = np.linalg.inv(K_j), np.linalg.inv(K_i)
    ones = np.ones((len(xi), 1))
    hi, hj = np.hstack([xi, ones]), np.hstack([xj, ones])

    def unpack(p):
        Rr = Rotation.from_rotvec(p[:3]).as_matrix() @ R
        tt = t0 + p[3] * a + p[4] * b
        return Rr, tt / np.linalg.norm(tt)

    def fun(p):
        Rr, tt = unpack(p)
        F = Kji.T @ cm.skew_matrix(tt) @ Rr @ Kii
        Fx = hi @ F.T
        Ftx = hj @ F
        e = np.sum(hj * Fx, axis=1)
        return e / np.sqrt(Fx[:, 0] ** 2 + Fx[:, 1] ** 2 + Ftx[:, 0] ** 2 + Ftx[:, 1] ** 2)

    sol = least_squares(fun, np.zeros(5), loss=loss, f_scale=f_scale, method="trf", x_scale=1e-3)
    return unpack(sol.x)


def relative_pose(F: np.ndarray, K_i: np.ndarray, K_j: np.ndarray, xi: np.ndarray, xj: np.ndarray,
                  pair: str = "", min_parallax_deg: float = 0.5, refine: bool = True) -> RelativePose:
    """Relative pose ``(R_ij, t_ij)``, ``|t| = 1``, from ``F_ij`` and its inliers (N, 2).

    With ``refine``, the decomposed pose is refined on the matches (:func:`refine_pose`).

    Raises
    ------
    UserError
        If no candidate puts most points in front of both cameras, or the median
        triangulation angle is below ``min_parallax_deg`` (cameras too close, pure rotation).
    """
    E = essential_from_fundamental(F, K_i, K_j)
    best = None
    for R, t in decompose_essential(E):
        X = triangulate_pair(K_i, K_j, R, t, xi, xj)
        zi = X[:, 2]
        zj = X @ R[2] + t[2]
        n = int(np.sum((zi > 0) & (zj > 0)))
        if best is None or n > best[0]:
            best = (n, R, t, X)
    n, R, t, X = best
    if refine and n >= 0.5 * len(xi):
        R, t = refine_pose(R, t, K_i, K_j, xi, xj)
        X = triangulate_pair(K_i, K_j, R, t, xi, xj)
        n = int(np.sum((X[:, 2] > 0) & (X @ R[2] + t[2] > 0)))
    if n < 0.5 * len(xi):
        raise UserError(f"calibration: cameras {pair}: no relative pose puts most of the {len(xi)} matches "
                        f"in front of both cameras (degenerate epipolar geometry); check the intrinsics "
                        f"(fx, fy, cx, cy) of both cameras in the scene file")
    front = (X[:, 2] > 0) & (X @ R[2] + t[2] > 0)
    par = float(np.median(parallax_angles(X[front], R, t)))
    if not par >= min_parallax_deg:
        raise UserError(f"calibration: cameras {pair} see the scene from almost the same place (median "
                        f"triangulation angle {par:.2f} deg): the baseline is too short or the motion is a "
                        f"pure rotation; move the cameras further apart")
    return RelativePose(R, t / np.linalg.norm(t), n, len(xi), par)


def metric_scale(pose: RelativePose, D: float) -> RelativePose:
    """``t^m = D t / |t|`` with ``D`` the laser-measured distance between the centres (metres)."""
    if not (np.isfinite(D) and D > 0):
        raise UserError(f"calibration: baseline {D!r} is not a positive distance in metres")
    t = D * pose.t / np.linalg.norm(pose.t)
    return RelativePose(pose.R, t, pose.n_front, pose.n_used, pose.parallax_deg)
