"""Dense DAISY descriptors (Tola et al. 2010), the matching feature of Eq. (3).

The descriptor follows ``skimage.feature.daisy`` exactly (same gradients, orientation
weighting, Gaussian smoothing, ring layout and per-histogram normalisation
``normalization='daisy'``), but it is stored in a compact, exact form instead of the
``(H, W, S * O)`` array:

* ``layers`` ``(n_levels, H + 2 r, W + 2 r, O)`` float32: for each distinct smoothing
  sigma (skimage smooths the centre histogram with the first ring's sigma, so the default
  layout has ``n_levels = R`` levels for ``R`` rings: level 0 the centre and ring 1, level
  ``i`` ring ``i + 1``) and each pixel of the image padded by the radius ``r``, the
  orientation histogram smoothed at that sigma, *normalised to unit L2 norm*;
* ``offsets`` ``(S, 3)`` int32: for each of the ``S = R * Hn + 1`` histograms of a
  descriptor, its level and its integer offset ``(dy, dx)`` from the descriptor centre
  (skimage rounds the ring positions to whole pixels, so a histogram of the descriptor at
  pixel ``p`` *is* ``layers[level, p + offset]``).

Storing the centre and the first ring in one level (they have the same smoothing) saves a
third of the memory and of the cache footprint of the cost kernel, which reads the same
numbers from one place.

Hence the ``k``-th histogram of the descriptor at ``(y, x)`` is
``layers[offsets[k, 0], y + r + offsets[k, 1], x + r + offsets[k, 2]]``; :func:`expand`
assembles the full ``(H, W, S * O)`` array, which equals
``skimage.feature.daisy(np.pad(grey, r, mode="symmetric"), step=1, normalization="daisy")``
(tested).  The compact form is 8.5x smaller than the full one for the default 17 histograms
(16 instead of 136 floats per pixel), which is what keeps 1920x1080 under 3 GB.

Borders: the grey image is padded by ``r`` pixels with half-sample symmetric reflection
(``np.pad(mode="symmetric")``), so every pixel of the image has a descriptor.

Default layout: ``radius=4, rings=2, histograms=8, orientations=8`` at 960x540 (S = 17
histograms of 8 bins, ring radii 2 and 4 px, smoothing sigmas 1, 1, 2 px); at other sizes
:func:`default_radius` scales the radius with the image width (8 px at 1920).  Measured on
the synthetic dense scene at 960x540 (true cameras, winner-take-all over the 25 heights,
head-top pixels within 5 cm): radius 15 / 3 rings (the skimage and Tola et al. default)
53 %, radius 10 / 2 rings 54 %, 8 / 2: 62 %, 6 / 2: 70 %, 5 / 2: 73 %, 4 / 2: 75 %,
4 / 1: 64 %, 3 / 1: 71 %.  Heads are ~10 px wide there and a large window is dominated by
the background, which differs between wide-baseline views.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit, prange

__all__ = ["DaisyParams", "DaisyMaps", "daisy_maps", "expand", "histogram_offsets", "to_grey",
           "default_radius", "prefix_histograms"]


@dataclass(frozen=True)
class DaisyParams:
    """Layout of the DAISY descriptor (pixels).

    Parameters
    ----------
    radius : int
        Radius of the outermost ring, pixels.
    rings : int
        Number of rings ``R``.
    histograms : int
        Histograms per ring ``Hn``.
    orientations : int
        Orientation bins ``O`` per histogram.
    """

    radius: int = 4
    rings: int = 2
    histograms: int = 8
    orientations: int = 8

    @property
    def n_histograms(self) -> int:
        """``S = rings * histograms + 1``."""
        return self.rings * self.histograms + 1

    @property
    def sigmas(self) -> list[float]:
        """Smoothing sigma of each level (centre first), pixels, as in skimage."""
        s = [self.radius * (i + 1) / float(2 * self.rings) for i in range(self.rings)]
        return [s[0]] + s

    @property
    def ring_radii(self) -> list[float]:
        return [self.radius * (i + 1) / float(self.rings) for i in range(self.rings)]


def default_radius(width: int) -> int:
    """DAISY radius for an image ``width`` pixels wide: 4 px at 960, scaled linearly (>= 2)."""
    return max(2, int(round(4 * width / 960.0)))


@dataclass(frozen=True, eq=False)
class DaisyMaps:
    """Dense DAISY descriptors of one image in compact form (see the module docstring).

    Attributes
    ----------
    layers : (n_levels, H + 2 pad, W + 2 pad, O) float32
        Unit-norm smoothed orientation histograms per distinct smoothing sigma and padded
        pixel.
    offsets : (S, 3) int32
        ``(level, dy, dx)`` of each histogram.
    pad : int
        Padding (= radius), pixels.
    shape : (int, int)
        ``(H, W)`` of the image.
    params : DaisyParams
    """

    layers: np.ndarray
    offsets: np.ndarray
    pad: int
    shape: tuple
    params: DaisyParams

    @property
    def nbytes(self) -> int:
        return int(self.layers.nbytes)


def histogram_offsets(params: DaisyParams) -> np.ndarray:
    """``(S, 3)`` int32 ``(ring, dy, dx)`` of the histograms, in skimage's descriptor order
    (ring 0 the centre); :func:`daisy_maps` replaces the ring by the level that holds it."""
    out = [(0, 0, 0)]
    theta = [2 * math.pi * j / params.histograms for j in range(params.histograms)]
    for i, rr in enumerate(params.ring_radii):
        for t in theta:
            out.append((i + 1, int(round(rr * math.sin(t))), int(round(rr * math.cos(t)))))
    return np.array(out, dtype=np.int32)


def prefix_histograms(main: DaisyParams, fine: DaisyParams) -> int:
    """``n`` if the histograms of ``fine`` are the first ``n`` of ``main`` (same levels, same
    positions, same smoothing, same bins), else 0.

    The two-scale data term's fine layout (half the radius, one ring) of the default layout
    (radius 4, 2 rings) is its centre and inner ring, so the cost kernel reads it from the main
    descriptors (:func:`crowdheads.heightmap.cost.cost_volume` ``fine_prefix``).

    Examples
    --------
    >>> prefix_histograms(DaisyParams(radius=4, rings=2), DaisyParams(radius=2, rings=1))
    9
    >>> prefix_histograms(DaisyParams(radius=5, rings=2), DaisyParams(radius=2, rings=1))
    0
    """
    if fine.orientations != main.orientations or fine.histograms != main.histograms \
            or fine.rings > main.rings:
        return 0
    n = fine.n_histograms
    if fine.sigmas != main.sigmas[:fine.rings + 1]:
        return 0
    if not np.array_equal(histogram_offsets(fine), histogram_offsets(main)[:n]):
        return 0
    return n


def to_grey(image: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB or (H, W) -> (H, W) float32 grey in [0, 1] (ITU-R 601 weights)."""
    a = np.asarray(image)
    if a.ndim == 3:
        a = cv2.cvtColor(np.ascontiguousarray(a[..., :3]), cv2.COLOR_RGB2GRAY) if a.dtype == np.uint8 \
            else (a[..., 0] * 0.299 + a[..., 1] * 0.587 + a[..., 2] * 0.114)
    if a.dtype == np.uint8:
        return a.astype(np.float32) * np.float32(1.0 / 255.0)
    return a.astype(np.float32, copy=False)


@njit(cache=True, parallel=True, fastmath=True)
def _orientation_maps(img, n_ori):
    """Gradient magnitude times the von Mises weight of each orientation bin (skimage DAISY).

    ``img`` (H, W) float32 -> (H, W, O) float32; forward differences, zero on the last
    column / row, bin ``o`` centred at ``2 pi o / O - pi``, concentration ``O / pi``.
    """
    H, W = img.shape
    out = np.empty((H, W, n_ori), dtype=np.float32)
    kappa = n_ori / math.pi
    co = np.empty(n_ori, dtype=np.float32)
    so = np.empty(n_ori, dtype=np.float32)
    for o in range(n_ori):
        a = 2.0 * math.pi * o / n_ori - math.pi
        co[o] = math.cos(a)
        so[o] = math.sin(a)
    for y in prange(H):
        for x in range(W):
            dx = img[y, x + 1] - img[y, x] if x + 1 < W else np.float32(0.0)
            dy = img[y + 1, x] - img[y, x] if y + 1 < H else np.float32(0.0)
            mag = math.sqrt(dx * dx + dy * dy)
            if mag > 0.0:
                cx = dx / mag
                cy = dy / mag
                for o in range(n_ori):
                    out[y, x, o] = mag * math.exp(kappa * (cx * co[o] + cy * so[o]))
            else:
                for o in range(n_ori):
                    out[y, x, o] = 0.0
    return out


@njit(cache=True, parallel=True, fastmath=True)
def _normalize_into(src, dst):
    """``dst[y, x] = (src[y, x] + 1e-10) / ||src[y, x] + 1e-10||`` over the last axis."""
    H, W, O = src.shape
    for y in prange(H):
        for x in range(W):
            s = 0.0
            for o in range(O):
                v = src[y, x, o] + 1e-10
                s += v * v
            inv = 1.0 / math.sqrt(s)
            for o in range(O):
                dst[y, x, o] = (src[y, x, o] + 1e-10) * inv


def _gauss_ksize(sigma: float) -> int:
    # scipy.ndimage.gaussian_filter's default truncate=4.0 (what skimage uses)
    return 2 * int(4.0 * sigma + 0.5) + 1


def daisy_maps(image: np.ndarray, params: DaisyParams | None = None) -> DaisyMaps:
    """Dense DAISY descriptors of an image, every pixel (step 1), in compact form.

    Parameters
    ----------
    image : (H, W, 3) uint8 RGB or (H, W) float grey in [0, 1]
    params : DaisyParams, optional

    Returns
    -------
    DaisyMaps
        ``layers`` (R + 1, H + 2 r, W + 2 r, O) float32 and ``offsets`` (S, 3).
    """
    p = params or DaisyParams()
    grey = to_grey(image)
    H, W = grey.shape
    r = int(p.radius)
    padded = np.ascontiguousarray(np.pad(grey, r, mode="symmetric"))
    hist = _orientation_maps(padded, int(p.orientations))
    sig, level = _levels(p)
    layers = np.empty((len(sig),) + hist.shape, dtype=np.float32)
    for i, s in enumerate(sig):
        k = _gauss_ksize(s)
        sm = cv2.GaussianBlur(hist, (k, k), s, sigmaY=s, borderType=cv2.BORDER_REFLECT)
        _normalize_into(sm.reshape(hist.shape), layers[i])
    off = histogram_offsets(p)
    off[:, 0] = level[off[:, 0]]
    return DaisyMaps(layers, off, r, (H, W), p)


def _levels(p: DaisyParams) -> tuple[list, np.ndarray]:
    """The distinct smoothing sigmas of a layout (in order of first use) and, for each ring
    index of :func:`histogram_offsets` (0 the centre), the level that holds it."""
    sig: list = []
    level = []
    for s in p.sigmas:
        if s not in sig:
            sig.append(s)
        level.append(sig.index(s))
    return sig, np.array(level, dtype=np.int32)


def expand(maps: DaisyMaps) -> np.ndarray:
    """Full descriptors ``(H, W, S * O)`` float32 from the compact form (skimage's layout)."""
    H, W = maps.shape
    r = maps.pad
    parts = [maps.layers[lv, r + dy:r + dy + H, r + dx:r + dx + W] for lv, dy, dx in maps.offsets]
    return np.concatenate(parts, axis=2)
