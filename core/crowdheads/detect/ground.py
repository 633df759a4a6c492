"""Ground projection of labelled height-map pixels (paper section 3, temporal filtering step 1).

A reference pixel ``p`` labelled with height ``h`` is the image of a 3D point ``h`` metres
above the ground; :func:`project_heightmap` takes every labelled pixel to the ground point
below it.  The image <-> ground geometry (:func:`ground_points`, :func:`head_pixels`,
:func:`ground_to_world`, :func:`world_to_ground_image`) lives in :mod:`crowdheads.groundplane`
and is re-exported here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import camera as cm
from ..groundplane import (ground_geometry, ground_points, ground_to_world, head_pixels,
                           world_to_ground_image)

__all__ = ["GroundPoints", "ground_points", "project_heightmap", "head_pixels", "ground_to_world",
           "world_to_ground_image"]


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
        v, l, alpha, _ = ground_geometry(geom)
        front = (cm.to_homogeneous(pix) @ l) * (1.0 + alpha * h * float(l @ v)) > 0
    good = np.all(np.isfinite(xy), axis=1) & front
    return GroundPoints(xy[good], h[good], pix[good])
