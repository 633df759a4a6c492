"""The world frame of an inferred rig: z up, ground z = 0, metres.

The bundle adjustment works in the reference camera's frame (reference centre at the
origin).  The world frame is fixed by this rule:

* ``z`` axis: the reference camera's up direction ``K_i^-1 v_i`` (normalised), so that the
  rig's ``v`` of the reference is exactly ``K R e_z``;
* ground ``z = 0``: the reference camera's height ``H`` above the ground is the median of
  ``-up . P`` over the 3D ground points ``P`` (the ground clusters of all pairs);
* origin: the ground point vertically below the reference camera centre (so the reference
  centre is at ``(0, 0, H)``);
* ``x`` axis: the reference camera's x axis (image rows' direction) projected on the ground
  plane and normalised; ``y = z x x``.

Examples
--------
>>> import numpy as np
>>> P = np.array([[0.0, 5.0, 10.0], [1.0, 5.0, 12.0], [-1.0, 5.0, 9.0]])   # ground 5 m below
>>> w = world_frame(np.array([0.0, -1.0, 0.0]), P)
>>> round(w.camera_height, 6)
5.0
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import camera as cm
from ..errors import UserError

__all__ = ["WorldFrame", "world_frame", "world_cameras", "plane_fit", "ground_normal"]


@dataclass(frozen=True, eq=False)
class WorldFrame:
    """``X_ref = M^T X_world + origin``.

    Attributes
    ----------
    M : (3, 3) array
        Rows: world x, y, z axes in the reference camera frame.
    origin : (3,) array
        World origin in the reference camera frame, metres.
    camera_height : float
        Height of the reference camera above the ground, metres.
    ground_normal_angle_deg : float
        Angle between ``up`` and the normal of a least-squares plane through the ground points
        (a check of the vanishing point against the reconstruction).
    """

    M: np.ndarray
    origin: np.ndarray
    camera_height: float
    ground_normal_angle_deg: float

    def to_world(self, X_ref: np.ndarray) -> np.ndarray:
        """Reference-frame points (N, 3) -> world points (N, 3)."""
        return (np.atleast_2d(X_ref) - self.origin) @ self.M.T


def plane_fit(P: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares plane ``n . X = d`` through points (N, 3): ``(n (3,) unit, d)``."""
    c = P.mean(axis=0)
    _, _, Vt = np.linalg.svd(P - c)
    n = Vt[2]
    return n, float(n @ c)


def ground_normal(P: np.ndarray, up: np.ndarray, rounds: int = 3) -> tuple[np.ndarray, np.ndarray, float]:
    """Robust plane through 3D ground points (N, 3): normal (3,) (sign of ``up``), its covariance.

    Least-squares plane, re-fitted on the points within 3 robust sigmas of it.  The
    covariance of the normal is ``s^2 / N`` times the inverse spread of the points along the
    two in-plane axes (``s`` the robust residual spread, metres).

    Returns
    -------
    n : (3,) array
    cov : (3, 3) array
    sigma : float
        Robust spread of the points about the plane, metres.
    """
    P = np.atleast_2d(np.asarray(P, float))
    P = P[np.all(np.isfinite(P), axis=1)]
    up = np.asarray(up, float)
    keep = np.ones(len(P), bool)
    n, d, s = up / np.linalg.norm(up), 0.0, np.inf
    for _ in range(rounds):
        if keep.sum() < 3:
            break
        n, d = plane_fit(P[keep])
        if n @ up < 0:
            n, d = -n, -d
        r = P @ n - d
        s = max(1.4826 * float(np.median(np.abs(r[keep]))), 1e-9)
        keep = np.abs(r) < 3.0 * s
    Q = P[keep] - P[keep].mean(axis=0)
    w, V = np.linalg.eigh(Q.T @ Q / max(len(Q), 1))
    cov = np.zeros((3, 3))
    for k in (1, 2):                       # the two in-plane axes (largest spreads)
        cov += np.outer(V[:, k], V[:, k]) * s ** 2 / (max(len(Q), 1) * max(w[k], 1e-12))
    return n, cov, float(s)


def world_frame(up: np.ndarray, ground_points: np.ndarray) -> WorldFrame:
    """World frame from the up direction (3,) and 3D ground points (N, 3), reference frame."""
    up = np.asarray(up, float)
    up = up / np.linalg.norm(up)
    P = np.atleast_2d(np.asarray(ground_points, float))
    P = P[np.all(np.isfinite(P), axis=1)]
    if len(P) < 3:
        raise UserError("calibration: fewer than 3 ground points to place the ground plane")
    hs = -(P @ up)
    H = float(np.median(hs))
    if not H > 0:
        raise UserError(f"calibration: the ground points are not below the reference camera "
                        f"(height {H:.3g} m); check the vanishing point of the reference camera")
    n, _, _ = ground_normal(P, up)     # a check of the vertical against the reconstruction
    ang = float(np.degrees(np.arccos(min(1.0, abs(n @ up)))))
    ex = np.array([1.0, 0.0, 0.0])
    x = ex - (ex @ up) * up
    if np.linalg.norm(x) < 1e-6:  # camera x axis vertical: use its y axis
        ey = np.array([0.0, 1.0, 0.0])
        x = ey - (ey @ up) * up
    x /= np.linalg.norm(x)
    y = np.cross(up, x)
    M = np.vstack([x, y, up])
    return WorldFrame(M, -H * up, H, ang)


def world_cameras(frame: WorldFrame, K: dict, poses: dict, reference: str, sizes: dict) -> dict:
    """World cameras ``{id: Camera}`` from reference-frame poses ``X_c = R X_ref + t``.

    ``R_w = R M^T``, ``t_w = R origin + t`` (the reference has ``R = I, t = 0``).
    """
    out = {}
    for cid in [reference] + [c for c in poses if c != reference]:
        R, t = (np.eye(3), np.zeros(3)) if cid == reference else poses[cid]
        Rw = R @ frame.M.T
        tw = R @ frame.origin + t
        U, _, Vt = np.linalg.svd(Rw)   # re-orthonormalise (numerical)
        Rw = U @ Vt
        w, h = sizes.get(cid, (0, 0))
        out[cid] = cm.Camera(K[cid], Rw, tw, int(w), int(h), cid)
    return out
