"""Ground projection of labelled height-map pixels (paper section 3, temporal filtering step 1).

A reference pixel ``p`` labelled with height ``h`` is the image of a 3D point ``h`` metres
above the ground.  The image of the ground point below it is ``g = (B^h)^-1 p`` with the
homology ``B^h = I + alpha h v l^T`` of the reference camera, and its world coordinates on
the ground are ``G0^-1 g`` with ``G0`` the ground-plane-to-image homography of the reference
camera (:func:`crowdheads.camera.plane_to_image` at ``h = 0``).  Only ``v``, ``l``, ``alpha``
and the ground homography are used, so a rig inferred from video behaves like a known one.

By Sherman-Morrison, ``(B^h)^-1 = I - alpha h v l^T / (1 + alpha h l.v)``, so the projection
is closed-form and vectorised over pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import camera as cm

__all__ = ["GroundPoints", "ground_points", "project_heightmap", "head_pixels", "ground_to_world",
           "world_to_ground_image"]


def _geometry(geom):
    """``(v, l, alpha, G0)`` of a :class:`crowdheads.rig.CameraGeometry`."""
    return (np.asarray(geom.v, dtype=np.float64), np.asarray(geom.l, dtype=np.float64),
            float(geom.alpha), cm.plane_to_image(geom.camera, 0.0))


def ground_to_world(geom, g: np.ndarray) -> np.ndarray:
    """World ground coordinates (N, 2) m of ground image points ``g`` (N, 3) homogeneous."""
    G0 = cm.plane_to_image(geom.camera, 0.0)
    w = np.linalg.solve(G0, np.atleast_2d(g).T).T
    return w[:, :2] / w[:, 2:3]


def world_to_ground_image(geom, xy: np.ndarray) -> np.ndarray:
    """Homogeneous images (N, 3) of ground points ``xy`` (N, 2) m in the reference view."""
    G0 = cm.plane_to_image(geom.camera, 0.0)
    return cm.to_homogeneous(xy) @ G0.T


def ground_points(geom, pixels: np.ndarray, h: np.ndarray) -> np.ndarray:
    """World ground point below each pixel seen at height ``h``.

    ``XY ~ G0^-1 (B^h)^-1 p`` (homology of paper section 2, inverted in closed form).

    Parameters
    ----------
    geom : crowdheads.rig.CameraGeometry
        The reference camera (``v``, ``l``, ``alpha`` and its ground homography).
    pixels : (N, 2) array
        Image points ``(x, y)`` = (column, row), pixels.
    h : (N,) array or float
        Height of the observed point above the ground, metres.

    Returns
    -------
    xy : (N, 2) float64 array
        Ground coordinates, metres.

    Examples
    --------
    >>> from crowdheads.camera import look_at, intrinsics
    >>> from crowdheads.rig import rig_from_cameras
    >>> cam = look_at(intrinsics(800, 800, 480, 270), eye=(0, -10, 6), target=(0, 5, 0), id="c")
    >>> rig = rig_from_cameras({"c": cam}, "c")
    >>> p = cam.project(np.array([[1.0, 2.0, 1.7]]))
    >>> np.round(ground_points(rig.ref, p, 1.7), 6)
    array([[1., 2.]])
    """
    v, l, alpha, G0 = _geometry(geom)
    pixels = np.atleast_2d(np.asarray(pixels, dtype=np.float64))
    x, y = pixels[:, 0], pixels[:, 1]
    h = np.asarray(h, dtype=np.float64)
    # g = (B^h)^-1 p = p - c (l . p) v, then w = G0^-1 g (element-wise: no BLAS call per frame)
    s = (alpha * h / (1.0 + alpha * h * float(l @ v))) * (l[0] * x + l[1] * y + l[2])
    g0, g1, g2 = x - s * v[0], y - s * v[1], 1.0 - s * v[2]
    M = np.linalg.inv(G0)
    w2 = M[2, 0] * g0 + M[2, 1] * g1 + M[2, 2] * g2
    return np.column_stack([(M[0, 0] * g0 + M[0, 1] * g1 + M[0, 2] * g2) / w2,
                            (M[1, 0] * g0 + M[1, 1] * g1 + M[1, 2] * g2) / w2])


def head_pixels(geom, xy: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Reference-image position (N, 2) of the point ``h`` m above ground point ``xy`` (N, 2).

    ``p ~ B^h G0 (x, y, 1)^T``, the inverse of :func:`ground_points`.
    """
    v, l, alpha, G0 = _geometry(geom)
    g = cm.to_homogeneous(xy) @ G0.T
    h = np.broadcast_to(np.asarray(h, dtype=np.float64), (g.shape[0],))
    p = g + (alpha * h * (g @ l))[:, None] * v[None, :]
    return p[:, :2] / p[:, 2:3]


@dataclass(frozen=True)
class GroundPoints:
    """Labelled height-map pixels projected to the ground.

    Attributes
    ----------
    xy : (N, 2) float64
        Ground point below each pixel, metres.
    h : (N,) float64
        Height of each pixel, metres.
    pixels : (N, 2) int64
        ``(x, y)`` = (column, row) of each pixel in the reference image.
    """

    xy: np.ndarray
    h: np.ndarray
    pixels: np.ndarray

    def __len__(self) -> int:
        return int(self.h.shape[0])


def project_heightmap(heights: np.ndarray, geom, mask: np.ndarray | None = None) -> GroundPoints:
    """Project every labelled pixel of a height map to the ground (temporal filtering step 1).

    Parameters
    ----------
    heights : (H, W) float array
        Height map of the reference view, metres, NaN = unknown.
    geom : crowdheads.rig.CameraGeometry
        The reference camera.
    mask : (H, W) bool array, optional
        Only pixels where ``mask`` is true are projected.

    Returns
    -------
    GroundPoints
        Pixels in row-major order.  Pixels whose ground point is not finite (at or above
        the horizon) are dropped.
    """
    heights = np.asarray(heights)
    if heights.ndim != 2:
        raise ValueError(f"height map must be 2-D (H, W), got shape {heights.shape}")
    ok = np.isfinite(heights)
    if mask is not None:
        ok &= np.asarray(mask, dtype=bool)
    rows, cols = np.nonzero(ok)
    pix = np.column_stack([cols, rows]).astype(np.int64)
    h = heights[rows, cols].astype(np.float64)
    if len(h) == 0:
        return GroundPoints(np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2), np.int64))
    with np.errstate(divide="ignore", invalid="ignore"):
        xy = ground_points(geom, pix.astype(np.float64), h)
        # keep points in front of the camera: (l . p)(1 + alpha h (l . v)) > 0 (for a camera
        # higher than h: p below the horizon)
        v, l, alpha, _ = _geometry(geom)
        front = (cm.to_homogeneous(pix) @ l) * (1.0 + alpha * h * float(l @ v)) > 0
    good = np.all(np.isfinite(xy), axis=1) & front
    return GroundPoints(xy[good], h[good], pix[good])
