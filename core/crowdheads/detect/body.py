"""Body check: a head stands on a body that hides the ground (an extension of the paper).

A height-map cluster is a pedestrian only if something stands below it.  Below a true head
at ground point ``(x, y)`` the reference view sees the person's body (or another person in
front of it) all the way down to the feet; below a phantom -- a facade pixel or a ground
pixel given a head height, projected to a ground point where nobody stands -- it sees the
ground itself.  The ground evidence ``G_p`` of :mod:`crowdheads.heightmap.ground` (Eq. 3 at
``h = 0`` read at the same pixel after warping each neighbour onto the reference by the
ground homography) is small exactly where the reference view sees the ground, so:

    f = fraction of the samples ``z_k`` (0.05, 0.15, ..., < body_top m) of the vertical
        segment above ``(x, y)`` whose reference pixel ``B^{z_k} G0 (x, y, 1)`` has
        ``G_p < ground_G``

and a detection with ``f > max_ground_seen`` is dropped.  Samples outside the image, or
where no neighbour sees the ground (``G_p = inf``), are not counted; a detection with no
usable sample is kept.  Only the images and the calibration are used.

Measured on held-out rendered scenes (seed 1, 3 frames, 960x540, true cameras, default
height-map parameters; ``ground_G`` 0.25, ``max_ground_seen`` 0.3): it keeps 94 % (sparse)
and 99 % (dense) of the correct detections and removes 58 % / 22 % of the false ones
(see the issue note for the command).
"""

from __future__ import annotations

import numpy as np

from .ground import head_pixels

__all__ = ["body_samples", "ground_seen_fraction"]


def body_samples(body_top: float, step: float = 0.10) -> np.ndarray:
    """Sample heights ``step/2, 3 step/2, ... < body_top`` (m), (Z,) float64.

    Examples
    --------
    >>> body_samples(0.5, 0.1).round(2).tolist()
    [0.05, 0.15, 0.25, 0.35, 0.45]
    """
    if not body_top > 0 or not step > 0:
        raise ValueError(f"need body_top > 0 and step > 0 (got {body_top}, {step})")
    return np.arange(step / 2.0, body_top, step, dtype=np.float64)


def ground_seen_fraction(geom, xy: np.ndarray, ground_evidence: np.ndarray, body_top: float = 1.2,
                         ground_G: float = 0.25, step: float = 0.10) -> np.ndarray:
    """Fraction of the body segment above each ground point where the ground is seen.

    Parameters
    ----------
    geom : crowdheads.rig.CameraGeometry
        Reference camera of the rig (``rig.ref``).
    xy : (N, 2) array
        Ground points of the detections, metres.
    ground_evidence : (H, W) float array
        ``G_p`` of :func:`crowdheads.heightmap.ground_cost` (``inf`` where no neighbour sees
        the ground).
    body_top : float
        Top of the segment, metres above the ground.
    ground_G : float
        ``G_p`` below this means "the ground is seen at p" (DAISY distance units).
    step : float
        Sampling step along the segment, metres.

    Returns
    -------
    (N,) float64
        In [0, 1]; NaN where no sample is usable.
    """
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    G = np.asarray(ground_evidence)
    if G.ndim != 2:
        raise ValueError(f"ground_evidence must be an (H, W) array, got shape {G.shape}")
    n = len(xy)
    if n == 0:
        return np.zeros(0)
    zs = body_samples(body_top, step)
    H, W = G.shape
    seen = np.zeros(n)
    used = np.zeros(n)
    for z in zs:
        p = head_pixels(geom, xy, np.full(n, z))
        with np.errstate(invalid="ignore"):
            ui = np.floor(p[:, 0] + 0.5)
            vi = np.floor(p[:, 1] + 0.5)
            ok = np.isfinite(ui) & np.isfinite(vi) & (ui >= 0) & (ui < W) & (vi >= 0) & (vi < H)
        g = np.full(n, np.inf)
        g[ok] = G[vi[ok].astype(np.int64), ui[ok].astype(np.int64)]
        ok &= np.isfinite(g)
        used += ok
        seen += ok & (g < ground_G)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(used > 0, seen / np.maximum(used, 1), np.nan)
