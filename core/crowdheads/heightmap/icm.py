"""Iterated conditional modes (ICM) for Eq. (2): a baseline second solver.

ICM (Besag 1986) replaces each pixel's label by the one minimising Eq. (2) with its four
neighbours' labels fixed:

    l_p <- argmin_a  D_p(a) + lam sum_{q in N(p)} V_pq(a, l_q)

with the same ``D`` and pairwise term (Eqs. 5-7, :mod:`.pairwise`) as loopy BP
(:mod:`.bp`).  Pixels of one colour of the checkerboard do not neighbour each other, so a
half-step updates all of them at once (in parallel) and is an exact block-coordinate
minimisation: the energy never increases.  It stops when no label changes or after
``iterations`` iterations.  ICM only finds a local minimum near its start (winner-take-all
by default): it is here to compare energies and labellings with BP, not to replace it.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ._jit import compile_vectorized
from .bp import energy_kernel, grid_inputs, v_pq

__all__ = ["icm_solve", "winner_take_all"]


@njit(cache=True, parallel=True, nogil=True)
def _icm_half_step(D, labels, mr, gr, md, gd, kr, kd, colour, lam, Kvu, Kdu, changed):
    H, W, L1 = D.shape
    L = L1 - 1
    for y in prange(H):
        c = 0
        for x in range((colour + y) & 1, W, 2):
            cur = labels[y, x]
            best = np.inf
            bk = cur
            for t in range(L1 + 1):     # t = 0: the current label first (ties keep it)
                a = cur if t == 0 else t - 1
                if t > 0 and a == cur:
                    continue
                e = Kdu if a == L else D[y, x, a]
                if x + 1 < W:
                    e += lam * v_pq(a, labels[y, x + 1], L, mr[y, x], gr[y, x], kr[y, x], Kvu)
                if x > 0:
                    e += lam * v_pq(labels[y, x - 1], a, L, mr[y, x - 1], gr[y, x - 1], kr[y, x - 1], Kvu)
                if y + 1 < H:
                    e += lam * v_pq(a, labels[y + 1, x], L, md[y, x], gd[y, x], kd[y, x], Kvu)
                if y > 0:
                    e += lam * v_pq(labels[y - 1, x], a, L, md[y - 1, x], gd[y - 1, x], kd[y - 1, x], Kvu)
                if e < best:
                    best = e
                    bk = a
            if bk != cur:
                labels[y, x] = bk
                c += 1
        changed[y] = c


def winner_take_all(D: np.ndarray, K_du: float) -> np.ndarray:
    """``argmin_l D_p(l)`` with the unknown label costing ``K_du``, (H, W) int32."""
    D = np.asarray(D)
    L = D.shape[2] - 1
    lab = D[..., :L].argmin(axis=2).astype(np.int32)
    best = np.take_along_axis(D[..., :L], lab[..., None].astype(np.int64), axis=2)[..., 0]
    lab[~(best < K_du)] = L
    return lab


def icm_solve(D, edges, lam, K, K_vu, K_du, iterations=30, init=None):
    """ICM on Eq. (2) (checkerboard half-steps), same arguments as :func:`.bp.bp_solve`.

    Parameters
    ----------
    D : (H, W, L + 1) float32
        Data costs (the unknown column is replaced by ``K_du``).
    edges : tuple ``(m_right, g_right, m_down, g_down[, K_right, K_down])`` of (H, W) float32
    lam, K, K_vu, K_du : float
    iterations : int
        Maximum number of iterations (each: both colours once).
    init : (H, W) int array, optional
        Starting labelling; default :func:`winner_take_all`.

    Returns
    -------
    labels : (H, W) int32
    energies : (n + 1,) float64
        Energy of Eq. (2) of the start and after each iteration (non-increasing).
    converged : bool
        No label changed in the last iteration.
    """
    D, g = grid_inputs(D, edges, K)
    H, W, L1 = D.shape
    lab = winner_take_all(D, K_du) if init is None else np.array(init, dtype=np.int32, copy=True)
    if lab.shape != (H, W) or lab.min(initial=0) < 0 or lab.max(initial=0) > L1 - 1:
        raise ValueError(f"init must be an (H, W) = {(H, W)} labelling in 0..{L1 - 1}")
    a = tuple(np.float32(v) for v in (lam, K_vu, K_du))
    compile_vectorized(energy_kernel, D, lab, *g, *a)   # built as bp_solve builds it
    energies = [float(energy_kernel(D, lab, *g, *a))]
    changed = np.zeros(H, np.int64)
    converged = False
    for _ in range(int(iterations)):
        n = 0
        for colour in (0, 1):
            _icm_half_step(D, lab, *g, colour, *a, changed)
            n += int(changed.sum())
        energies.append(float(energy_kernel(D, lab, *g, *a)))
        if n == 0:
            converged = True
            break
    return lab, np.array(energies, dtype=np.float64), converged
