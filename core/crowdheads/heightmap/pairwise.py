"""Height-gradient pairwise term of the MRF, Eqs. (4)-(7) of the paper.

Per reference pixel ``p`` (computed once per rig, from the reference ``v, l, alpha`` only):

* ``|grad_p| = L / d(p, p^L)`` (Eq. 4), ``p^L = B^{hbar - L} (B^{hbar})^{-1} p``, with
  ``hbar = (h_min + h_max) / 2`` and ``L`` the head length: metres of height per pixel
  along the vertical through ``p``;
* ``r_p``, the line through ``p`` and the vertical vanishing point ``v``, as a unit
  direction ``u_p`` (:func:`vertical_directions`).

Per 4-neighbour pair ``(p, q)``:

* ``q_perp = p + ((q - p) . u_p) u_p``, the orthogonal projection of ``q`` on ``r_p``, and
  ``d(p, q_perp) = |(q - p) . u_p|``;
* ``s_p = +1`` if ``y_p < y_qperp`` else ``-1`` (``y_qperp - y_p = ((q - p) . u_p) u_py``);
* ``c_pq = s_p |grad_p| d(p, q_perp)`` (metres), so that Eq. (5) reads
  ``D_pq(l_p, l_q) = |l_p - l_q - c_pq|``, and likewise ``D_qp(l_q, l_p) = |l_q - l_p - c_qp|``.

Eq. (6) takes ``min(max(D_pq, D_qp) / dh, K)``.  With ``d = (l_p - l_q) / dh`` (labels),
``U = c_pq / dh`` and ``Wq = c_qp / dh``, ``max(|d - U|, |d + Wq|) = |d - m| + g`` with

    m = (U - Wq) / 2,    g = |U + Wq| / 2

(the larger of two distances to the points ``U`` and ``-Wq`` is the distance to their
midpoint plus half their gap), so each edge is described by two numbers ``(m, g)`` in label
units, computed once per rig: ``V(a, b) = min(|a - b - m| + g, K)`` for known labels
``a`` (at ``p``) and ``b`` (at ``q``), ``K_vu`` against the unknown label, 0 between two
unknowns (Eq. 7).  Since ``c_qp ~ -c_pq``, ``m ~ c_pq / dh`` and ``g ~ 0``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import camera as cm

__all__ = ["gradient_magnitude", "vertical_directions", "edge_offset", "pairwise_cost",
           "edge_terms", "PairwiseTerm", "pairwise_term", "EDGE_CLIP"]

#: |m| and g are clipped to this many labels (pixels on the horizon have |grad_p| -> inf;
#: beyond ~L + K labels the truncated term is constant anyway)
EDGE_CLIP = 1000.0


def _pixels(shape):
    H, W = shape
    ys, xs = np.mgrid[0:H, 0:W].astype(np.float64)
    return xs, ys


def gradient_magnitude(v, l, alpha, shape, h_bar: float, head_length: float) -> np.ndarray:
    """``|grad_p|`` of Eq. (4) for every pixel, (H, W) float32, metres per pixel.

    Parameters
    ----------
    v, l : (3,) arrays
        Vertical vanishing point and ground vanishing line of the reference camera.
    alpha : float
        Homology coefficient (``B^h = I + alpha h v l^T``).
    shape : (H, W)
    h_bar : float
        Central height ``(h_min + h_max) / 2``, metres.
    head_length : float
        ``L``, metres.

    Notes
    -----
    Pixels on the horizon line are fixed points of every homology (``d = 0``); their
    gradient is reported as ``inf``.
    """
    M = cm.homology(v, l, alpha, h_bar - head_length) @ np.linalg.inv(cm.homology(v, l, alpha, h_bar))
    xs, ys = _pixels(shape)
    X = M[0, 0] * xs + M[0, 1] * ys + M[0, 2]
    Y = M[1, 0] * xs + M[1, 1] * ys + M[1, 2]
    Z = M[2, 0] * xs + M[2, 1] * ys + M[2, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.hypot(X / Z - xs, Y / Z - ys)
        g = head_length / d
    g[~np.isfinite(g)] = np.inf
    return g.astype(np.float32)


def vertical_directions(v, shape) -> np.ndarray:
    """Unit direction ``u_p`` of the line ``r_p`` from each pixel to ``v``, (H, W, 2) float32.

    ``u_p ~ sign(v_3) (v_12 - v_3 p)`` points from ``p`` to the vanishing point when it is
    finite, and along ``(v_1, v_2)`` when it is at infinity.  Only the line matters for
    Eqs. (5)-(7); the sign ``s_p`` is taken from image rows.
    """
    v = np.asarray(v, dtype=np.float64).reshape(3)
    xs, ys = _pixels(shape)
    sg = 1.0 if v[2] >= 0 else -1.0
    dx = sg * (v[0] - v[2] * xs)
    dy = sg * (v[1] - v[2] * ys)
    n = np.hypot(dx, dy)
    n[n == 0] = 1.0
    return np.stack([dx / n, dy / n], axis=-1).astype(np.float32)


def edge_offset(p, q, grad_p: float, u_p) -> float:
    """``c_pq = s_p |grad_p| d(p, q_perp)`` (metres), the height drop expected from ``p`` to ``q``.

    Parameters
    ----------
    p, q : (2,) pixel coordinates ``(x, y)``
    grad_p : float
        ``|grad_p|``, metres per pixel.
    u_p : (2,) unit direction of ``r_p``.
    """
    p = np.asarray(p, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    u = np.asarray(u_p, dtype=np.float64)
    t = float((q - p) @ u)
    q_perp = p + t * u
    s = 1.0 if p[1] < q_perp[1] else -1.0
    return s * float(grad_p) * abs(t)


def pairwise_cost(l_p, l_q, c_pq: float, c_qp: float, dh: float, K: float, K_vu: float) -> float:
    """``V_pq(l_p, l_q)`` of Eqs. (5)-(7) written literally (heights in metres, ``None`` = unknown)."""
    if l_p is None and l_q is None:
        return 0.0
    if l_p is None or l_q is None:
        return float(K_vu)
    d_pq = abs(l_p - l_q - c_pq)             # Eq. (5)
    d_qp = abs(l_q - l_p - c_qp)             # Eq. (5) from q
    return min(max(d_pq, d_qp) / dh, K)      # Eq. (6)


def edge_terms(grad: np.ndarray, u: np.ndarray, dh: float) -> tuple:
    """Per-edge ``(m, g)`` in label units for the right and the down edges.

    Parameters
    ----------
    grad : (H, W) array
        ``|grad_p|`` (:func:`gradient_magnitude`).
    u : (H, W, 2) array
        ``u_p`` (:func:`vertical_directions`).
    dh : float
        Label step, metres.

    Returns
    -------
    m_right, g_right, m_down, g_down : (H, W) float32
        ``m_right[y, x], g_right[y, x]`` for the edge ``p = (y, x) - q = (y, x + 1)``
        (last column 0), ``m_down, g_down`` for ``(y, x) - (y + 1, x)`` (last row 0).
    """
    grad = np.asarray(grad, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    H, W = grad.shape
    out = []
    for dy, dx in ((0, 1), (1, 0)):
        gp = grad[: H - dy, : W - dx]
        gq = grad[dy:, dx:]
        up = u[: H - dy, : W - dx]
        uq = u[dy:, dx:]
        # from p to q = p + (dx, dy):  t = (q - p) . u_p ;  y_qperp - y_p = t u_py
        tp = dx * up[..., 0] + dy * up[..., 1]
        sp = np.where(tp * up[..., 1] > 0, 1.0, -1.0)
        # from q to p: t = (p - q) . u_q
        tq = -(dx * uq[..., 0] + dy * uq[..., 1])
        sq = np.where(tq * uq[..., 1] > 0, 1.0, -1.0)
        with np.errstate(invalid="ignore"):
            c_pq = sp * gp * np.abs(tp) / dh
            c_qp = sq * gq * np.abs(tq) / dh
            m = 0.5 * (c_pq - c_qp)
            g = 0.5 * np.abs(c_pq + c_qp)
        m = np.nan_to_num(m, nan=0.0, posinf=EDGE_CLIP, neginf=-EDGE_CLIP)
        g = np.nan_to_num(g, nan=0.0, posinf=EDGE_CLIP, neginf=EDGE_CLIP)
        M = np.zeros((H, W), np.float32)
        G = np.zeros((H, W), np.float32)
        M[: H - dy, : W - dx] = np.clip(m, -EDGE_CLIP, EDGE_CLIP)
        G[: H - dy, : W - dx] = np.clip(g, 0.0, EDGE_CLIP)
        out += [M, G]
    return tuple(out)


@dataclass(frozen=True, eq=False)
class PairwiseTerm:
    """Everything of Eqs. (4)-(7) that depends only on the rig (computed once).

    Attributes
    ----------
    grad : (H, W) float32
        ``|grad_p|``, metres per pixel (Eq. 4).
    u : (H, W, 2) float32
        Unit direction of ``r_p``.
    m_right, g_right, m_down, g_down : (H, W) float32
        Edge offsets and half-gaps, labels (:func:`edge_terms`).
    dh : float
    """

    grad: np.ndarray
    u: np.ndarray
    m_right: np.ndarray
    g_right: np.ndarray
    m_down: np.ndarray
    g_down: np.ndarray
    dh: float

    @property
    def edges(self) -> tuple:
        return (self.m_right, self.g_right, self.m_down, self.g_down)


def pairwise_term(geometry, shape, h_min: float, h_max: float, dh: float,
                  head_length: float) -> PairwiseTerm:
    """:class:`PairwiseTerm` of the reference camera (``geometry`` has ``v, l, alpha``)."""
    h_bar = 0.5 * (h_min + h_max)
    grad = gradient_magnitude(geometry.v, geometry.l, geometry.alpha, shape, h_bar, head_length)
    u = vertical_directions(geometry.v, shape)
    g = np.where(np.isfinite(grad), grad, EDGE_CLIP * dh)
    return PairwiseTerm(grad, u, *edge_terms(g, u, dh), dh=float(dh))
