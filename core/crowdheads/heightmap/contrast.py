"""Contrast-sensitive truncation of the height-gradient term (an extension of Eq. 6).

The paper truncates the height-gradient cost of every edge at the same ``K`` (Eq. 6).
With ``K`` at or above ``2 K_vu`` a jump between two labelled surfaces costs more than two
edges to the unknown label, so BP puts a one-pixel "moat" of unknown pixels between a head
and any other surface it touches (a person behind, a shoulder), and a jump that the data
term puts one pixel off the true boundary costs the whole ``lam K``.
Depth boundaries between people are mostly colour edges (hair against a coat behind), so,
as in contrast-sensitive stereo MRFs (Boykov, Veksler and Zabih 2001), a jump across a
colour edge is made cheaper::

    K_pq = min(K, max(K_min, K exp(-||c_p - c_q|| / sigma)))

with ``c`` the CIE Lab colour of the reference image (L in [0, 100], not smoothed: the edges
of a head 8 px wide are one or two pixels wide).  Only the truncation changes: the linear part
``|a - b - m_pq| + g_pq`` of Eqs. (5)-(6), which keeps a surface's slope, and ``K_vu`` between a
known and an unknown label are the paper's.  ``sigma = None`` (or ``<= 0``) gives the paper's
``K`` on every edge.

Off by default (``HeightmapParams.contrast_sigma = None``).  Measured (dense
scenes seeds 0 / 1 / 2 at 960x540, true cameras, head-top pixels within 5 cm, unknown counted
as wrong, at the visible ground unknown): the paper's truncation with ``K_vu = 0.5``
74.3 / 72.5 / 73.4 % at 96.5 / 96.0 / 96.6 %; ``sigma = 6``, ``K_min = 0.5``, ``K_vu = 0.8``
(chosen on seed 0) 81.3 / 80.7 / 78.1 % at 95.9 / 95.8 / 96.2 %.  The detector, though, loses
precision (dense seed 3, frames 0-19, every reference: 0.925 / 0.861 -> 0.821 / 0.898
precision / recall): where a colour edge makes the jump cheap, body pixels next to a head take
its height and project to the ground as extra heads (``docs/method.md``).
"""

from __future__ import annotations

import numpy as np

from .support import reference_colour

__all__ = ["colour_differences", "edge_truncation"]


def colour_differences(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lab colour distance across every 4-neighbour edge of the reference image.

    Parameters
    ----------
    image : (H, W, 3) uint8 RGB, or (H, W) grey (uint8, or float in [0, 1])
        Grey images use ``100 * grey`` as the colour (the L of Lab).

    Returns
    -------
    d_right, d_down : (H, W) float32
        ``||c(y, x + 1) - c(y, x)||`` and ``||c(y + 1, x) - c(y, x)||``, Lab units; 0 in the
        last column / row (no edge there).

    Examples
    --------
    >>> img = np.zeros((2, 3), np.float32); img[:, 2] = 0.5
    >>> d_right, d_down = colour_differences(img)
    >>> d_right.tolist(), float(d_down.max())
    ([[0.0, 50.0, 0.0], [0.0, 50.0, 0.0]], 0.0)
    """
    c = reference_colour(image, sigma=0.0)
    H, W = c.shape[:2]
    d_right = np.zeros((H, W), np.float32)
    d_down = np.zeros((H, W), np.float32)
    d_right[:, :-1] = np.sqrt(np.square(c[:, 1:] - c[:, :-1]).sum(axis=2))
    d_down[:-1] = np.sqrt(np.square(c[1:] - c[:-1]).sum(axis=2))
    return d_right, d_down


def edge_truncation(d_right: np.ndarray, d_down: np.ndarray, K: float, K_min: float,
                    sigma: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Per-edge truncation ``K_pq`` of the height-gradient term (module docstring).

    Parameters
    ----------
    d_right, d_down : (H, W) float32
        Colour distances across the edges (:func:`colour_differences`), Lab units.
    K : float
        The paper's truncation (labels), Eq. (6): the value of an edge of no contrast.
    K_min : float
        Floor of ``K_pq`` (labels); ``K_pq`` never exceeds ``K``.
    sigma : float or None
        Contrast scale, Lab units; None or ``<= 0``: ``K`` on every edge (the paper's).

    Returns
    -------
    K_right, K_down : (H, W) float32
        ``K_pq`` of the edges ``(y, x) - (y, x + 1)`` and ``(y, x) - (y + 1, x)``.

    Examples
    --------
    ``K = 5``, ``K_min = 0.5``, ``sigma = 6``: no contrast keeps 5; a difference of
    ``6 ln 2`` halves it; a strong edge stops at the floor.

    >>> d = np.array([[0.0, 6 * np.log(2.0), 40.0]], np.float32)
    >>> kr, kd = edge_truncation(d, d, 5.0, 0.5, 6.0)
    >>> np.round(kr, 4).tolist()
    [[5.0, 2.5, 0.5]]
    """
    K = np.float32(K)
    if sigma is None or sigma <= 0:
        return (np.full(d_right.shape, K, np.float32), np.full(d_down.shape, K, np.float32))
    lo = np.float32(min(float(K_min), float(K)))
    s = np.float32(-1.0 / float(sigma))
    out = []
    for d in (d_right, d_down):
        k = np.exp(np.asarray(d, np.float32) * s, dtype=np.float32)
        k *= K
        np.maximum(k, lo, out=k)
        out.append(k)
    return out[0], out[1]
