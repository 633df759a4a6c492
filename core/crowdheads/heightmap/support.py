"""Adaptive support weights of the DAISY histograms (an extension of the paper).

A reference descriptor near the outline of a head has some of its histograms on the head and
some on what lies behind it, and the neighbours see a different background there (the
baselines are wide), so at the head's true height Eq. (3) still pays for the background
histograms and a neighbouring surface wins: the height map "fattens" the nearer surface over
the outline.  Following the adaptive support weights of stereo matching (Yoon & Kweon 2006),
each histogram ``s`` of the reference descriptor at ``p`` gets a weight from the colour
difference between its centre ``p + o_s`` and ``p`` in the *reference* image only:

    w_s(p) = exp(-||c(p + o_s) - c(p)|| / gamma) / sum_t exp(-||c(p + o_t) - c(p)|| / gamma)

with ``c`` the CIE Lab colour (L in [0, 100]) of the reference image smoothed with a Gaussian
of ``sigma = 1`` px, ``o_s`` the histogram offsets of :mod:`.daisy` (the centre histogram has
weight ``exp(0)``), and Eq. (3) becomes the weighted sum ``sum_s w_s(p) ||D_i^[s](p) -
D_j^[s](H p)||`` (:func:`crowdheads.heightmap.cost.cost_volume` ``support``).  The weights
depend on the reference pixel only; the cost kernel computes them once per pixel from the
padded colour image (:class:`SupportColour`, :func:`pixel_weights`) rather than reading an
(H, W, S) array (computing and writing that array took 0.05-0.11 s per 960x540 frame), and
:func:`support_weights` returns them as an array (the same function, for tests and for
inspection).  The two-scale data term's fine part (the first ``n_pre`` histograms) gets the
same weights normalised over those histograms.  ``gamma -> inf`` gives the paper's uniform
mean.  The ground evidence (:mod:`.ground`) keeps the plain mean.

On the dense synthetic frames (seed 1 and seed 0, frame 0, true cameras) ``gamma = 3`` raised
the share of labelled head-top pixels within 5 cm from 83.1 / 83.4 % to 85.9 / 87.0 %
(``docs/method.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit, prange

from ._jit import STRICT_FASTMATH
from .daisy import DaisyMaps, to_grey

__all__ = ["SupportColour", "reference_colour", "support_colour", "pixel_weights", "support_weights"]


def reference_colour(image: np.ndarray, sigma: float = 1.0) -> np.ndarray:
    """CIE Lab colour of an image smoothed with a Gaussian of ``sigma`` px, (H, W, C) float32.

    Parameters
    ----------
    image : (H, W, 3) uint8 RGB, or (H, W) grey (uint8, or float in [0, 1])
    sigma : float
        Smoothing, pixels (1 for the support weights); 0: none.

    Returns
    -------
    (H, W, 3) float32 Lab (L in [0, 100]) for RGB input; (H, W, 1) ``100 * grey`` for grey.
    """
    a = np.asarray(image)
    if a.ndim == 3 and a.shape[2] == 3:
        f = a.astype(np.float32) * np.float32(1.0 / 255.0) if a.dtype == np.uint8 else a.astype(np.float32)
        c = cv2.cvtColor(np.ascontiguousarray(f), cv2.COLOR_RGB2LAB)
    elif a.ndim == 2:
        c = (np.float32(100.0) * to_grey(a))[..., None]
    else:
        raise ValueError(f"expected an (H, W, 3) RGB or (H, W) grey image, got shape {a.shape}")
    if sigma > 0:
        c = cv2.GaussianBlur(c, (0, 0), float(sigma), borderType=cv2.BORDER_REFLECT)
    return np.ascontiguousarray(c.reshape(a.shape[0], a.shape[1], -1), dtype=np.float32)


@dataclass(frozen=True, eq=False)
class SupportColour:
    """The reference colour the cost kernel weighs the histograms with.

    Attributes
    ----------
    colour : (H + 2 pad, W + 2 pad, C) float32
        :func:`reference_colour`, padded by ``pad`` pixels (half-sample symmetric).
    pad : int
        At least the largest histogram offset of the descriptor layout, pixels.
    gamma : float
        Colour scale, Lab units.
    """

    colour: np.ndarray
    pad: int
    gamma: float


def support_colour(image: np.ndarray, maps: DaisyMaps, gamma: float) -> SupportColour:
    """:class:`SupportColour` of a reference image for the descriptor layout of ``maps``."""
    if not gamma > 0:
        raise ValueError(f"gamma must be > 0, got {gamma}")
    H, W = maps.shape
    if tuple(np.asarray(image).shape[:2]) != (H, W):
        raise ValueError(f"image is {np.asarray(image).shape[:2]}, descriptors are {(H, W)}")
    r = int(np.abs(maps.offsets[:, 1:]).max())
    c = reference_colour(image)
    cp = np.ascontiguousarray(np.pad(c, ((r, r), (r, r), (0, 0)), mode="symmetric"))
    return SupportColour(cp, r, float(gamma))


@njit(cache=True, inline="always", fastmath=STRICT_FASTMATH)
def pixel_weights(colour, pad, y, x, offsets, inv_gamma, n_pre, w_fine, out):
    """The weights of pixel ``(y, x)``'s histograms into ``out`` (S,): normalised over the S
    histograms, or with ``n_pre > 0`` the two-scale mix ``(1 - w_fine) a_s + w_fine b_s``
    (``b`` normalised over the first ``n_pre``; 0 beyond), so that one weighted sum is the
    whole data term."""
    S = offsets.shape[0]
    C = colour.shape[2]
    tot = np.float32(0.0)
    pre = np.float32(0.0)
    for s in range(S):
        yy = pad + y + offsets[s, 1]
        xx = pad + x + offsets[s, 2]
        d2 = np.float32(0.0)
        for c in range(C):
            d = colour[yy, xx, c] - colour[pad + y, pad + x, c]
            d2 += d * d
        e = np.float32(math.exp(-math.sqrt(d2) * inv_gamma))
        out[s] = e
        tot += e
        if s == n_pre - 1:
            pre = tot
    a = np.float32(1.0) / tot
    if n_pre > 0:
        b = w_fine / pre
        a = a * (np.float32(1.0) - w_fine)
        for s in range(n_pre):
            out[s] = out[s] * (a + b)
        for s in range(n_pre, S):
            out[s] = out[s] * a
    else:
        for s in range(S):
            out[s] = out[s] * a


@njit(cache=True, parallel=True, fastmath=STRICT_FASTMATH, nogil=True)
def _weights_kernel(colour, pad, offsets, inv_gamma, n_pre, w_fine, out):
    """``out[y, x] = pixel_weights(y, x)`` for every pixel."""
    H, W, S = out.shape
    for y in prange(H):
        for x in range(W):
            pixel_weights(colour, pad, y, x, offsets, inv_gamma, n_pre, w_fine, out[y, x])


def support_weights(image: np.ndarray, maps: DaisyMaps, gamma: float, n_pre: int = 0,
                    fine_weight: float = 0.0) -> np.ndarray:
    """Adaptive support weights of every reference descriptor's histograms.

    Parameters
    ----------
    image : (H, W, 3) uint8 RGB or (H, W) grey
        The reference image the descriptors ``maps`` were computed from.
    maps : DaisyMaps
        Its descriptors (only the layout is used: offsets and size).
    gamma : float
        Colour scale of the weights (> 0), Lab units.
    n_pre, fine_weight : int, float
        With ``n_pre > 0`` and ``fine_weight = w > 0``, the weights of the two-scale data
        term: ``(1 - w) a_s + w b_s``, ``b`` normalised over the first ``n_pre`` histograms
        (:func:`crowdheads.heightmap.cost.cost_volume` ``fine_prefix``).

    Returns
    -------
    (H, W, S) float32
        They sum to 1 at each pixel.

    Examples
    --------
    A black | white edge (L 0 | 100) between columns 14 and 15: 10 px left of it every
    histogram of the (radius 4) descriptor lies on black and weighs ``1 / 17``; 2 px left of
    it, the 6 histograms centred on or next to the white side weigh almost nothing.

    >>> from crowdheads.heightmap.daisy import DaisyParams, daisy_maps
    >>> img = np.zeros((20, 30), np.float32); img[:, 15:] = 1.0
    >>> m = daisy_maps(img, DaisyParams(radius=4, rings=2))
    >>> w = support_weights(img, m, gamma=3.0)
    >>> w.shape, round(float(w[10, 5].min()), 6), round(float(w[10, 5].max()), 6)
    ((20, 30, 17), 0.058824, 0.058824)
    >>> round(float(w[10, 13].sum()), 6), int((w[10, 13] < 0.001).sum())
    (1.0, 6)
    """
    S = len(maps.offsets)
    if not 0 <= n_pre <= S:
        raise ValueError(f"n_pre must be in [0, {S}], got {n_pre}")
    if not 0.0 <= fine_weight <= 1.0:
        raise ValueError(f"fine_weight must be in [0, 1], got {fine_weight}")
    sc = support_colour(image, maps, gamma)
    H, W = maps.shape
    out = np.empty((H, W, S), np.float32)
    n = int(n_pre) if fine_weight > 0 else 0
    _weights_kernel(sc.colour, sc.pad, np.ascontiguousarray(maps.offsets, np.int64),
                    np.float32(1.0 / sc.gamma), n, np.float32(fine_weight), out)
    return out
