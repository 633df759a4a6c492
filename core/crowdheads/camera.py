"""Pinhole cameras and the plane geometry of the paper (section 2).

Conventions (``docs/development.md``):

* world frame in metres, z up, ground plane ``z = 0``;
* a camera maps a world point ``X`` to ``x ~ K (R X + t)`` (``R, t`` world to camera);
* image points are ``(x, y)`` = (column, row), pixel centres at integers;
  arrays of points are ``(N, 2)`` (Euclidean) or ``(N, 3)`` (homogeneous rows).

Homogeneous normalisation of the two quantities the paper builds on:

* the vertical vanishing point ``v`` is the unit 3-vector ``v ~ K R e_z`` with the sign of
  ``K R e_z`` (the image of the *upward* direction);
* the vanishing line of the ground ``l`` is the unit 3-vector ``l ~ p1 x p2`` (``p_k`` the
  columns of ``P = K [R | t]``) with the sign that makes ``l . x > 0`` for the image ``x``
  (third coordinate > 0) of a ground point in front of the camera.

With these, the homology of the paper, ``B^h = I + alpha h v l^T``, maps the image of a
ground point to the image of the point ``h`` metres above it, and ``alpha > 0``.

Examples
--------
>>> import numpy as np
>>> cam = look_at(K=intrinsics(800, 800, 479.5, 269.5), eye=(0, -10, 5), target=(0, 0, 0))
>>> x = cam.project(np.array([[0.0, 0.0, 0.0]]))
>>> np.allclose(x, [[479.5, 269.5]])
True
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "Camera",
    "intrinsics",
    "look_at",
    "to_homogeneous",
    "from_homogeneous",
    "apply_homography",
    "triangulate",
    "skew_matrix",
    "fundamental_matrix",
    "vertical_vanishing_point",
    "vanishing_line",
    "homology_alpha",
    "homology",
    "plane_to_image",
    "plane_homography",
    "plane_homography_from_homologies",
    "epipolar_segment",
    "ground_point_below",
    "ground_point_below_image",
]


def intrinsics(fx: float, fy: float, cx: float, cy: float, skew: float = 0.0) -> np.ndarray:
    """Intrinsic matrix ``K`` (3, 3), pixels."""
    return np.array([[fx, skew, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]], dtype=np.float64)


def _as3(a) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    return a.reshape(3)


@dataclass(frozen=True, eq=False)
class Camera:
    """A pinhole camera ``x ~ K (R X + t)``.

    Parameters
    ----------
    K : (3, 3) array
        Intrinsic matrix, pixels.
    R : (3, 3) array
        Rotation world to camera.
    t : (3,) array
        Translation world to camera, metres (the camera centre is ``-R^T t``).
    width, height : int
        Image size in pixels (0 if unknown).
    id : str
        Camera identifier.
    """

    K: np.ndarray
    R: np.ndarray
    t: np.ndarray
    width: int = 0
    height: int = 0
    id: str = ""
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "K", np.asarray(self.K, dtype=np.float64).reshape(3, 3))
        object.__setattr__(self, "R", np.asarray(self.R, dtype=np.float64).reshape(3, 3))
        object.__setattr__(self, "t", _as3(self.t))
        for name in ("K", "R", "t"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise ValueError(f"camera {self.id!r}: {name} has non-finite entries")
        if abs(np.linalg.det(self.R) - 1.0) > 1e-6:
            raise ValueError(f"camera {self.id!r}: R is not a rotation (det = {np.linalg.det(self.R):.6g})")
        dev = np.abs(self.R @ self.R.T - np.eye(3)).max()
        if dev > 1e-6:
            raise ValueError(f"camera {self.id!r}: R is not a rotation (|R R^T - I| = {dev:.3g})")

    @property
    def P(self) -> np.ndarray:
        """Projection matrix ``K [R | t]``, shape (3, 4)."""
        return self.K @ np.hstack([self.R, self.t[:, None]])

    @property
    def center(self) -> np.ndarray:
        """Camera centre in world coordinates, (3,) metres."""
        return -self.R.T @ self.t

    def project(self, X: np.ndarray) -> np.ndarray:
        """Project world points (N, 3) to pixels (N, 2)."""
        X = np.atleast_2d(np.asarray(X, dtype=np.float64))
        xc = X @ self.R.T + self.t
        xh = xc @ self.K.T
        return xh[:, :2] / xh[:, 2:3]

    def depth(self, X: np.ndarray) -> np.ndarray:
        """Depth (camera z, metres) of world points (N, 3); negative behind the camera."""
        X = np.atleast_2d(np.asarray(X, dtype=np.float64))
        return X @ self.R[2] + self.t[2]

    def rays(self, x: np.ndarray) -> np.ndarray:
        """Unit viewing directions in world coordinates (N, 3) of pixels (N, 2)."""
        xh = to_homogeneous(np.atleast_2d(x))
        d = np.linalg.solve(self.K, xh.T).T @ self.R
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def with_id(self, id: str) -> Camera:
        return Camera(self.K, self.R, self.t, self.width, self.height, id)

    def to_dict(self) -> dict:
        """Plain JSON-ready dict (K, R, t, width, height)."""
        return {
            "K": self.K.tolist(),
            "R": self.R.tolist(),
            "t": self.t.tolist(),
            "width": int(self.width),
            "height": int(self.height),
        }

    @classmethod
    def from_dict(cls, d: dict, id: str = "") -> Camera:
        return cls(
            K=np.array(d["K"], dtype=np.float64),
            R=np.array(d["R"], dtype=np.float64),
            t=np.array(d["t"], dtype=np.float64),
            width=int(d.get("width", 0)),
            height=int(d.get("height", 0)),
            id=id,
        )


def look_at(K: np.ndarray, eye, target, up=(0.0, 0.0, 1.0), width: int = 0, height: int = 0,
            id: str = "") -> Camera:
    """Camera at ``eye`` (3,) looking at ``target`` (3,), image y pointing down along ``-up``.

    Examples
    --------
    >>> cam = look_at(intrinsics(500, 500, 320, 240), eye=(0, 0, 10), target=(0, 10, 0))
    >>> bool(np.allclose(cam.center, [0, 0, 10]))
    True
    """
    eye = _as3(eye)
    zc = _as3(target) - eye
    zc /= np.linalg.norm(zc)
    xc = np.cross(zc, _as3(up))
    if np.linalg.norm(xc) < 1e-9:
        raise ValueError("look_at: viewing direction is parallel to 'up'")
    xc /= np.linalg.norm(xc)
    yc = np.cross(zc, xc)
    R = np.vstack([xc, yc, zc])
    return Camera(K=K, R=R, t=-R @ eye, width=width, height=height, id=id)


def to_homogeneous(x: np.ndarray) -> np.ndarray:
    """(N, 2) -> (N, 3) with a trailing 1."""
    x = np.atleast_2d(np.asarray(x, dtype=np.float64))
    return np.hstack([x, np.ones((x.shape[0], 1))])


def from_homogeneous(xh: np.ndarray) -> np.ndarray:
    """(N, 3) -> (N, 2) by dividing by the last coordinate."""
    xh = np.atleast_2d(np.asarray(xh, dtype=np.float64))
    return xh[:, :2] / xh[:, 2:3]


def apply_homography(H: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Map points (N, 2) through a homography (3, 3); returns (N, 2).

    Examples
    --------
    >>> apply_homography(np.diag([2.0, 2.0, 1.0]), np.array([[1.0, 3.0]]))
    array([[2., 6.]])
    """
    return from_homogeneous(to_homogeneous(x) @ np.asarray(H, dtype=np.float64).T)


def triangulate(P1: np.ndarray, P2: np.ndarray, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Linear (DLT) triangulation of matched pixels.

    Parameters
    ----------
    P1, P2 : (3, 4) arrays
        Projection matrices.
    x1, x2 : (N, 2) arrays
        Matched pixels in the two views.

    Returns
    -------
    X : (N, 3) array
        World points, metres.
    """
    x1 = np.atleast_2d(np.asarray(x1, dtype=np.float64))
    x2 = np.atleast_2d(np.asarray(x2, dtype=np.float64))
    n = x1.shape[0]
    A = np.empty((n, 4, 4))
    A[:, 0] = x1[:, 0:1] * P1[2] - P1[0]
    A[:, 1] = x1[:, 1:2] * P1[2] - P1[1]
    A[:, 2] = x2[:, 0:1] * P2[2] - P2[0]
    A[:, 3] = x2[:, 1:2] * P2[2] - P2[1]
    # row-normalise for conditioning
    A /= np.linalg.norm(A, axis=2, keepdims=True)
    _, _, Vt = np.linalg.svd(A)
    Xh = Vt[:, -1, :]
    return Xh[:, :3] / Xh[:, 3:4]


def skew_matrix(t: np.ndarray) -> np.ndarray:
    """Cross-product matrix ``[t]_x`` (3, 3) of a 3-vector: ``skew_matrix(t) @ x == cross(t, x)``.

    Examples
    --------
    >>> skew_matrix(np.array([1.0, 2.0, 3.0])) @ np.array([4.0, 5.0, 6.0])
    array([-3.,  6., -3.])
    """
    return np.array([[0.0, -t[2], t[1]], [t[2], 0.0, -t[0]], [-t[1], t[0], 0.0]], dtype=np.float64)


def fundamental_matrix(cam_i: Camera, cam_j: Camera) -> np.ndarray:
    """Fundamental matrix ``F_ij`` (3, 3) with ``x_j^T F_ij x_i = 0``, normalised to unit norm."""
    R = cam_j.R @ cam_i.R.T
    t = cam_j.t - R @ cam_i.t
    F = np.linalg.inv(cam_j.K).T @ skew_matrix(t) @ R @ np.linalg.inv(cam_i.K)
    return F / np.linalg.norm(F)


def vertical_vanishing_point(cam: Camera) -> np.ndarray:
    """Vertical vanishing point ``v ~ K R e_z``, unit 3-vector (image of 'up')."""
    v = cam.K @ cam.R[:, 2]
    return v / np.linalg.norm(v)


def vanishing_line(cam: Camera) -> np.ndarray:
    """Vanishing line of the ground ``l ~ p1 x p2``, unit 3-vector, ``l . x > 0`` on visible ground."""
    P = cam.P
    l = np.cross(P[:, 0], P[:, 1])
    # sign: positive on the image of a ground point in front of the camera.  P[:, 3] is
    # the image of the world origin scaled by its depth; l . (a p1 + b p2 + p4) = l . p4 for
    # every ground point, so the sign of l . p4 times the sign of that point's depth decides.
    s = l @ P[:, 3]
    if s < 0:
        l = -l
    return l / np.linalg.norm(l)


def homology_alpha(cam: Camera, v: np.ndarray | None = None, l: np.ndarray | None = None) -> float:
    """Metric coefficient ``alpha`` of the homology ``B^h = I + alpha h v l^T``.

    With ``P = K [R | t] = [p1 p2 p3 p4]``, the image of ``(X, Y, h)`` is
    ``p1 X + p2 Y + p4 + h p3``, and ``p3 = sigma v``; ``l . (p1 X + p2 Y + p4) = l . p4``
    on the whole ground, hence ``alpha = sigma / (l . p4)`` (Criminisi et al. 1999).
    """
    v = vertical_vanishing_point(cam) if v is None else _as3(v)
    l = vanishing_line(cam) if l is None else _as3(l)
    P = cam.P
    sigma = P[:, 2] @ v / (v @ v)
    return float(sigma / (l @ P[:, 3]))


def homology(v: np.ndarray, l: np.ndarray, alpha: float, h: float) -> np.ndarray:
    """Homology ``B^h = I + alpha h v l^T`` (3, 3): ground image point -> image point ``h`` m above.

    Examples
    --------
    >>> B = homology(np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0]), 0.5, 2.0)
    >>> B @ np.array([3.0, 4.0, 1.0])
    array([3., 5., 1.])
    """
    return np.eye(3) + float(alpha) * float(h) * np.outer(_as3(v), _as3(l))


def plane_to_image(cam: Camera, h: float) -> np.ndarray:
    """Homography (3, 3) from world plane coordinates ``(X, Y, 1)`` on ``z = h`` to pixels."""
    P = cam.P
    return np.column_stack([P[:, 0], P[:, 1], P[:, 3] + h * P[:, 2]])


def plane_homography(cam_i: Camera, cam_j: Camera, h: float) -> np.ndarray:
    """``H_ij^h`` (3, 3) for the plane ``z = h``, directly from the cameras (``x_j ~ H x_i``)."""
    H = plane_to_image(cam_j, h) @ np.linalg.inv(plane_to_image(cam_i, h))
    return H / H[2, 2] if abs(H[2, 2]) > 1e-12 else H / np.linalg.norm(H)


def plane_homography_from_homologies(H0: np.ndarray, v_i, l_i, alpha_i, v_j, l_j, alpha_j,
                                     h: float) -> np.ndarray:
    """``H_ij^h = B_j^h H_ij^0 (B_i^h)^-1`` (paper section 2, variable-height homography)."""
    B_i = homology(v_i, l_i, alpha_i, h)
    B_j = homology(v_j, l_j, alpha_j, h)
    H = B_j @ np.asarray(H0, dtype=np.float64) @ np.linalg.inv(B_i)
    return H / H[2, 2] if abs(H[2, 2]) > 1e-12 else H / np.linalg.norm(H)


def epipolar_segment(H_min: np.ndarray, H_max: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Epipolar segment ``[H^{h_min} x, H^{h_max} x]`` of reference pixels.

    Parameters
    ----------
    H_min, H_max : (3, 3) arrays
        ``H_ij^{h_min}`` and ``H_ij^{h_max}``.
    x : (N, 2) array
        Reference pixels.

    Returns
    -------
    p_min, p_max : (N, 2) arrays
        Segment end points in the neighbour image (both on the epipolar line ``F_ij x``).
    """
    return apply_homography(H_min, x), apply_homography(H_max, x)


def ground_point_below(cam: Camera, x: np.ndarray, h: float | np.ndarray) -> np.ndarray:
    """World ground point ``(X, Y)`` below the point seen at pixel ``x`` at height ``h``.

    Parameters
    ----------
    cam : Camera
    x : (N, 2) array
        Pixels.
    h : float or (N,) array
        Height of the observed point above the ground, metres.

    Returns
    -------
    XY : (N, 2) array, metres.
    """
    x = np.atleast_2d(np.asarray(x, dtype=np.float64))
    h = np.broadcast_to(np.asarray(h, dtype=np.float64), (x.shape[0],))
    C = cam.center
    d = cam.rays(x)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (h - C[2]) / d[:, 2]
    return C[:2] + s[:, None] * d[:, :2]


def ground_point_below_image(v: np.ndarray, l: np.ndarray, alpha: float, x: np.ndarray,
                             h: float) -> np.ndarray:
    """Image of the ground point below pixel ``x`` seen at height ``h``: ``(B^h)^-1 x``, (N, 2)."""
    return apply_homography(np.linalg.inv(homology(v, l, alpha, h)), x)
