"""Ground evidence for the unknown label (an extension of the paper, off by default).

Across the wide baselines of a surveillance rig, DAISY at a wrong height can match a ground
pixel about as well as the true head, so the constant unknown cost ``K_du`` of the paper
leaves many visible ground pixels with a head height.  The ground plane ``h = 0`` has its
own homography ``H_ij^0``: warping neighbour ``j`` into the reference view with it removes
every perspective difference *on the ground*, so comparing descriptors at the same pixel

    G_p = mean_j 1/S sum_s || D_i^[s](p) - D_{j->i}^[s](p) ||        (Eq. 3 at h = 0, same pixel)

is close to 0 on the ground and large on people (``D_{j->i}`` the DAISY of the warped
neighbour, same parameters as the reference).  The mean is over the neighbours that see the
ground point: the warped pixel inside image ``j`` and the point in front of both cameras
(``l . x > 0`` on the reference and on ``H_ij^0 p``, the ``h = 0`` case of the rule in
:mod:`.cost`); where none does, ``G_p = inf`` (no ground evidence).

The unknown label then costs less where the ground explains the pixel:

    D_p(u) = min(K_du, G_p + ground_margin)

The minimum over the neighbours, ``G_p^min`` (``reduce = "min"``), is small where the
reference and *at least one* neighbour see the ground: the evidence of the detector's body
check (:mod:`crowdheads.detect.body`), computed in the same pass.

Only images and calibration are used.  BP keeps a scalar ``K_du``: lowering ``D_p(u)`` by
``delta_p = max(0, K_du - G_p - margin)`` is the same labelling problem as adding
``delta_p`` to every height label of ``p`` (:func:`unknown_shift`), which is how
:class:`.solve.HeightMapper` applies it (the energies it reports are those of ``D_p(u)``).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numba import njit, prange

from ._jit import STRICT_FASTMATH, run_vectorized
from .cost import hist_sq
from .daisy import DaisyMaps, DaisyParams, daisy_maps

__all__ = ["descriptor_distance", "warp_to_reference", "ground_cost", "unknown_shift"]


@njit(cache=True, parallel=True, fastmath=STRICT_FASTMATH, nogil=True)
def _distance_kernel(A, B, offsets, pad, M, l_ref, l_nb, wj, hj, check, acc, cnt, low):
    """Add Eq. (3) at the same pixel into ``acc`` (and 1 into ``cnt``) where the ground is seen,
    and keep the smallest such distance in ``low``.

    ``A``, ``B`` (R + 1, H + 2 pad, W + 2 pad, 8) layers; with ``check``, a pixel counts only
    if ``l_ref . p > 0``, ``q = M p`` lies inside the ``wj x hj`` neighbour image and
    ``l_nb . q > 0`` (the rule of :func:`ground_cost`); without, every pixel counts.
    """
    H, W = acc.shape
    S = offsets.shape[0]
    for y in prange(H):
        for x in range(W):
            if check:
                if l_ref[0] * x + l_ref[1] * y + l_ref[2] <= 0.0:
                    continue
                qz = M[2, 0] * x + M[2, 1] * y + M[2, 2]
                if qz == 0.0:
                    continue
                qx = (M[0, 0] * x + M[0, 1] * y + M[0, 2]) / qz
                qy = (M[1, 0] * x + M[1, 1] * y + M[1, 2]) / qz
                if not (qx >= -0.5 and qx < wj - 0.5 and qy >= -0.5 and qy < hj - 0.5):
                    continue
                if l_nb[0] * qx + l_nb[1] * qy + l_nb[2] <= 0.0:
                    continue
            tot = np.float32(0.0)
            for s in range(S):
                lv = offsets[s, 0]
                yy = pad + y + offsets[s, 1]
                xx = pad + x + offsets[s, 2]
                ss = hist_sq(A[lv, yy, xx], B[lv, yy, xx])
                tot += math.sqrt(ss)
            c = tot / S
            acc[y, x] += c
            cnt[y, x] += 1
            if c < low[y, x]:
                low[y, x] = c


def _check_layouts(a: DaisyMaps, b: DaisyMaps) -> None:
    if a.layers.shape != b.layers.shape or not np.array_equal(a.offsets, b.offsets):
        raise ValueError("descriptor maps must have the same shape and DAISY layout")
    if a.layers.shape[3] != 8:
        raise ValueError(f"the distance kernel is specialised for 8 orientations, got {a.layers.shape[3]}")


def descriptor_distance(a: DaisyMaps, b: DaisyMaps) -> np.ndarray:
    """Eq. (3) between two descriptor maps at the same pixel, (H, W) float32.

    ``1/S sum_s ||a_s(p) - b_s(p)||`` (L2 over the orientations of each histogram).
    """
    _check_layouts(a, b)
    H, W = a.shape
    acc = np.zeros((H, W), np.float32)
    cnt = np.zeros((H, W), np.float32)
    z3 = np.zeros(3, np.float64)
    run_vectorized(_distance_kernel, np.ascontiguousarray(a.layers, np.float32),
                   np.ascontiguousarray(b.layers, np.float32), np.ascontiguousarray(a.offsets, np.int64),
                   int(a.pad), np.eye(3), z3, z3, 0, 0, False, acc, cnt,
                   np.full((H, W), np.inf, np.float32), loop=False)
    return acc


def warp_to_reference(image: np.ndarray, H0: np.ndarray, shape) -> tuple[np.ndarray, np.ndarray]:
    """Neighbour image resampled on the reference grid through the ground homography.

    Parameters
    ----------
    image : (H_j, W_j[, 3]) array
        Neighbour image.
    H0 : (3, 3) array
        ``H_ij^0``: reference pixel -> neighbour pixel on the ground (``rig.H(j, 0.0)``).
    shape : (H, W)
        Reference image size.

    Returns
    -------
    warped : (H, W[, 3]) array, same dtype as ``image`` (bilinear; 0 outside)
    inside : (H, W) bool
        ``H0 p`` falls inside the neighbour image.
    """
    H, W = int(shape[0]), int(shape[1])
    M = np.asarray(H0, np.float64)
    ones = np.ones(image.shape[:2], np.uint8)
    inside = cv2.warpPerspective(ones, M, (W, H), flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP) > 0
    return _warp(image, M, (H, W)), inside


def _warp(image: np.ndarray, M: np.ndarray, shape) -> np.ndarray:
    """``image`` resampled bilinearly on the ``shape`` = (H, W) reference grid, ``x_j ~ M x_i``."""
    return cv2.warpPerspective(image, M, (int(shape[1]), int(shape[0])),
                               flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)


def check_reduce(reduce: str) -> None:
    """Raise a ValueError unless ``reduce`` is ``"mean"``, ``"min"`` or ``"both"``."""
    if reduce not in ("mean", "min", "both"):
        raise ValueError(f"reduce must be 'mean', 'min' or 'both', got {reduce!r}")


def reduced(pair: tuple, reduce: str):
    """The map of the ``(mean, min)`` ``pair`` that ``reduce`` names, or the pair (``"both"``).

    Examples
    --------
    >>> reduced(("G", "low"), "min"), reduced(("G", "low"), "both")
    ('low', ('G', 'low'))
    """
    check_reduce(reduce)
    return pair[0] if reduce == "mean" else pair[1] if reduce == "min" else pair


def ground_cost(ref_image: np.ndarray, neighbour_images: list, ground_homographies: list,
                ref_geometry, neighbour_geometries: list, daisy: DaisyParams,
                ref_maps: DaisyMaps | None = None, reduce: str = "mean"):
    """Ground evidence ``G_p``: Eq. (3) at ``h = 0`` read at the same pixel, (H, W) float32.

    Parameters
    ----------
    ref_image : (H, W, 3) uint8 RGB or (H, W) float grey
    neighbour_images : list of images
    ground_homographies : list of (3, 3) arrays
        ``H_ij^0`` of each neighbour (reference pixel -> neighbour pixel).
    ref_geometry, neighbour_geometries : objects with ``l`` (the vanishing line, (3,))
    daisy : DaisyParams
        The descriptor layout of the cost volume.
    ref_maps : DaisyMaps, optional
        Descriptors of the reference image if already computed.
    reduce : {"mean", "min", "both"}
        Over the neighbours that see the ground point: the mean (``G_p``, the unknown cost's
        evidence), the minimum (``G_p^min``: small where the reference and *at least one*
        neighbour see the ground, the body check's evidence, :mod:`crowdheads.detect.body`),
        or both as ``(mean, min)``.

    Returns
    -------
    G : (H, W) float32, or a pair of them for ``reduce = "both"``
        ``inf`` where no neighbour sees the ground point.
    """
    check_reduce(reduce)
    H, W = ref_image.shape[:2]
    a = ref_maps if ref_maps is not None else daisy_maps(ref_image, daisy)
    l = np.asarray(ref_geometry.l, np.float64)
    acc = np.zeros((H, W), np.float32)
    cnt = np.zeros((H, W), np.float32)
    low = np.full((H, W), np.inf, np.float32)
    A = np.ascontiguousarray(a.layers, np.float32)
    off = np.ascontiguousarray(a.offsets, np.int64)
    for img, H0, g in zip(neighbour_images, ground_homographies, neighbour_geometries):
        M = np.asarray(H0, np.float64)
        b = daisy_maps(_warp(img, M, (H, W)), daisy)
        _check_layouts(a, b)
        run_vectorized(_distance_kernel, A, np.ascontiguousarray(b.layers, np.float32), off,
                       int(a.pad), M, l, np.asarray(g.l, np.float64), int(img.shape[1]),
                       int(img.shape[0]), True, acc, cnt, low, loop=False)
    G = np.full((H, W), np.inf, np.float32)
    m = cnt > 0
    G[m] = acc[m] / cnt[m]
    return reduced((G, low), reduce)


def unknown_shift(G: np.ndarray, K_du: float, ground_margin: float) -> np.ndarray:
    """``delta_p = K_du - D_p(u) = max(0, K_du - G_p - ground_margin)``, (H, W) float32.

    0 where ``G_p`` is ``inf`` (no neighbour sees the ground there).

    Examples
    --------
    >>> d = unknown_shift(np.array([0.1, 0.5, np.inf], np.float32), 0.7, 0.3)
    >>> d.dtype, [round(float(x), 3) for x in d]
    (dtype('float32'), [0.3, 0.0, 0.0])
    """
    d = np.float32(K_du) - np.asarray(G, np.float32) - np.float32(ground_margin)
    return np.where(np.isfinite(d), np.maximum(d, np.float32(0)), np.float32(0)).astype(np.float32)
