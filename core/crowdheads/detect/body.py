"""Body check: a head stands on a body that hides the ground (an extension of the paper).

A height-map cluster is a pedestrian only if something stands below it.  Below a true head
at ground point ``(x, y)`` the reference view sees the person's body (or another person in
front of it) all the way down to the feet; below a phantom -- a facade pixel or a ground
pixel given a head height, projected to a ground point where nobody stands -- it sees the
ground itself.  The ground evidence of :mod:`crowdheads.heightmap.ground` (Eq. 3 at ``h = 0``
read at the same pixel after warping a neighbour onto the reference by the ground
homography) is small exactly where the reference view and that neighbour see the ground, so:

    f = fraction of the samples ``z_k`` (0.05, 0.15, ..., < body_top m) of the vertical
        segment above ``(x, y)`` whose reference pixel ``B^{z_k} G0 (x, y, 1)`` has
        ``G_p^min < ground_G``

and a detection with ``f > max_ground_seen`` is dropped.  Which neighbours must see the ground
(``DetectParams.body_evidence``):

* above ``legs_top`` (0.4 m) *one* is enough: ``G_p^min``, the best neighbour's distance.
  The mean over the neighbours (the unknown label's ``G_p``) calls a ground pixel hidden as
  soon as one neighbour sees a person there instead, and in a crowd one side camera or the
  other nearly always does: the phantoms in front of a dense crowd (crowd bodies given a head
  height, projected to the free ground before it) would keep their ground "hidden" and
  their detections;
* below ``legs_top`` *both* must (the mean): between the legs of a lone walker one side camera
  may see the ground behind the person.

Samples outside the image, or where no neighbour sees the ground (``inf``), are not counted; a
detection with no usable sample is kept.  Only the images and the calibration are used.

Measured on the tuning scenes (seeds 0 and 1 dense, seed 3 sparse, frames 0-19, 960x540,
calibration from the videos, default height map, ``theta_l = 1``; precision / recall):

==========================================  ===============  ===============  ===============
rule                                        dense seed 0     dense seed 1     sparse seed 3
==========================================  ===============  ===============  ===============
mean, ``max_ground_seen`` 0.3                0.770 / 0.841    0.827 / 0.739    0.905 / 0.983
min everywhere, 0.3                         0.819 / 0.836    0.867 / 0.734
min everywhere, 0.1                         0.852 / 0.825    0.899 / 0.719    0.953 / 0.880
split at 0.4 m, 0.1 (the default)           0.830 / 0.834    0.881 / 0.731    0.956 / 0.933
==========================================  ===============  ===============  ===============

(held-out numbers in ``docs/method.md``).
"""

from __future__ import annotations

import numpy as np

from .ground import head_pixels

__all__ = ["body_samples", "ground_seen_fraction", "body_evidence"]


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
                         ground_G: float = 0.25, step: float = 0.10,
                         low_evidence: np.ndarray | None = None, legs_top: float = 0.0) -> np.ndarray:
    """Fraction of the body segment above each ground point where the ground is seen.

    Parameters
    ----------
    geom : crowdheads.rig.CameraGeometry
        Reference camera of the rig (``rig.ref``).
    xy : (N, 2) array
        Ground points of the detections, metres.
    ground_evidence : (H, W) float array
        :func:`crowdheads.heightmap.ground_cost` with ``reduce = "min"`` or ``"mean"``, read
        at the samples from ``legs_top`` up (all of them when ``low_evidence`` is None);
        ``inf`` where no neighbour sees the ground.  :func:`body_evidence` picks it from the
        ``(mean, min)`` pair.
    body_top : float
        Top of the segment, metres above the ground.
    ground_G : float
        ``G_p`` below this means "the ground is seen at p" (DAISY distance units).
    step : float
        Sampling step along the segment, metres.
    low_evidence : (H, W) float array, optional
        Read instead of ``ground_evidence`` for the samples below ``legs_top`` (the mean
        over the neighbours there, module docstring).
    legs_top : float
        Height below which ``low_evidence`` is read, metres (0: nowhere).

    Returns
    -------
    (N,) float64
        In [0, 1]; NaN where no sample is usable.
    """
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    G = np.asarray(ground_evidence)
    if G.ndim != 2:
        raise ValueError(f"ground_evidence must be an (H, W) array, got shape {G.shape}")
    G_low = G if low_evidence is None else np.asarray(low_evidence)
    if G_low.shape != G.shape:
        raise ValueError(f"low_evidence has shape {G_low.shape}, ground_evidence {G.shape}")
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
        g[ok] = (G_low if z < legs_top else G)[vi[ok].astype(np.int64), ui[ok].astype(np.int64)]
        ok &= np.isfinite(g)
        used += ok
        seen += ok & (g < ground_G)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(used > 0, seen / np.maximum(used, 1), np.nan)


def body_evidence(ground_evidence, mode: str = "split", legs_top: float = 0.4) -> tuple:
    """``(evidence, low_evidence, legs_top)`` for :func:`ground_seen_fraction`.

    Parameters
    ----------
    ground_evidence : (H, W) array or pair of them
        One map (used for every sample, whatever ``mode``), or ``(G_mean, G_min)`` as
        :func:`crowdheads.heightmap.ground_cost` with ``reduce = "both"`` gives them.
    mode : {"split", "min", "mean"}
        For a pair: ``G_min`` above ``legs_top`` and ``G_mean`` below it (``"split"``), or
        one of the two everywhere.
    legs_top : float
        Metres (``"split"`` only).

    Examples
    --------
    >>> a, b = np.zeros((2, 2)), np.ones((2, 2))
    >>> e, low, top = body_evidence((a, b), "split", 0.4)
    >>> float(e[0, 0]), float(low[0, 0]), top
    (1.0, 0.0, 0.4)
    >>> body_evidence((a, b), "mean")[0] is a, body_evidence(a, "min")[0] is a
    (True, True)
    """
    if mode not in ("split", "min", "mean"):
        raise ValueError(f"mode must be 'split', 'min' or 'mean', got {mode!r}")
    if isinstance(ground_evidence, (tuple, list)):
        if len(ground_evidence) != 2:
            raise ValueError("ground_evidence must be one (H, W) map or a (mean, min) pair")
        G_mean, G_min = ground_evidence
        if mode == "mean":
            return G_mean, None, 0.0
        if mode == "min":
            return G_min, None, 0.0
        return G_min, G_mean, float(legs_top)
    return ground_evidence, None, 0.0
