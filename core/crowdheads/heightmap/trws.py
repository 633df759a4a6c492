"""Sequential tree-reweighted message passing (TRW-S, Kolmogorov 2006) for Eq. (2).

A second solver beside loopy BP (:mod:`.bp`), for the same energy, labels and pairwise
term (``V(a, b) = min(|a - b - m_pq| + g_pq, K)``, ``K_vu`` against the unknown label, 0
between two unknowns).  Nodes are visited in raster order, then in reverse, and each node
weighs its belief by ``gamma_p = 1 / max(#forward edges, #backward edges)`` (Kolmogorov's
choice for a given order: the number of monotonic chains through the node that the order
needs; 1/2 inside the grid):

* forward pass, node ``p``: ``theta_hat = D_p + sum of the four incoming messages``; the
  messages to the right and lower neighbours are ``M(b) = min_a gamma_p theta_hat(a) -
  M_{q->p}(a) + lam V(a, b)`` (the O(L) lower envelope of :func:`.bp.message`), with
  ``gamma_p`` as above (1 for the two corners that have one edge each way);
* backward pass: the same towards the left and upper neighbours.

Labels are chosen during the forward pass, from the labels already chosen:
``l_p = argmin_a D_p(a) + lam V(l_left, a) + lam V(l_up, a) + M_{right->p}(a) +
M_{down->p}(a)`` (Kolmogorov 2006, section 3.4), and the energy of Eq. (2) of that labelling
is reported per iteration (one iteration = a backward pass, then a forward pass, so that the
labels of the first iteration already see messages from both sides); the lowest-energy
labelling is returned.  On a chain (a 1 x N or N x 1 grid) ``gamma = 1`` and one iteration is
exact dynamic programming (tested against brute force).

TRW-S is sequential (one core): on the dense synthetic frame at 960x540 with the default
62 labels it takes about 6 times the time of BP's parallel kernel (23 s against 4 s,
``benchmarks/bench_solvers.py``); it is there to check BP's optimisation (compare energies:
``crowdheads heightmap --solver trws``), not for production.  The lower bound of TRW-S is not
computed, and its energies are not monotone: on strongly frustrated random grids it can end
above BP.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ._jit import compile_vectorized
from .bp import FROM_DOWN, FROM_LEFT, FROM_RIGHT, FROM_UP, energy_kernel, grid_inputs, message_kernel, v_pq

__all__ = ["trws_solve"]


@njit(cache=True, inline="always")
def _send(theta, gamma, incoming, L, m, g, lam, K, Kvu, h, F, B, out, dst):
    """``dst = min_a gamma theta(a) - incoming(a) + lam V(a, .)`` (normalised to minimum 0)."""
    for k in range(L + 1):
        h[k] = gamma * theta[k] - incoming[k]
    message_kernel(h, L, m, g, lam, K, Kvu, F, B, out)
    for k in range(L + 1):
        dst[k] = out[k]


@njit(cache=True, nogil=True, fastmath=True)
def _sweep(D, msg, mr, gr, md, gd, kr, kd, lam, Kvu, Kdu, labels, forward):
    """One TRW-S pass over the grid (raster order if ``forward``, else reversed); the
    forward pass also writes ``labels`` (module docstring)."""
    H, W, L1 = D.shape
    L = L1 - 1
    theta = np.empty(L1, np.float32)
    h = np.empty(L1, np.float32)
    F = np.empty(L, np.float32)
    B = np.empty(L, np.float32)
    out = np.empty(L1, np.float32)
    n = H * W
    for t in range(n):
        idx = t if forward else n - 1 - t
        y = idx // W
        x = idx - y * W
        for k in range(L):
            theta[k] = D[y, x, k] + ((msg[0, y, x, k] + msg[1, y, x, k])
                                     + (msg[2, y, x, k] + msg[3, y, x, k]))
        theta[L] = Kdu + ((msg[0, y, x, L] + msg[1, y, x, L]) + (msg[2, y, x, L] + msg[3, y, x, L]))
        n_fwd = (1 if x + 1 < W else 0) + (1 if y + 1 < H else 0)
        n_bwd = (1 if x > 0 else 0) + (1 if y > 0 else 0)
        nmax = max(n_fwd, n_bwd)
        gamma = np.float32(1.0 / nmax) if nmax > 0 else np.float32(1.0)
        if forward:
            # label from the labels already chosen (left, up) and the messages of the rest
            best = np.float32(np.inf)
            bk = L
            for a in range(L1):
                v = (D[y, x, a] if a < L else Kdu) + msg[FROM_RIGHT, y, x, a] + msg[FROM_DOWN, y, x, a]
                if x > 0:
                    v += lam * v_pq(labels[y, x - 1], a, L, mr[y, x - 1], gr[y, x - 1], kr[y, x - 1], Kvu)
                if y > 0:
                    v += lam * v_pq(labels[y - 1, x], a, L, md[y - 1, x], gd[y - 1, x], kd[y - 1, x], Kvu)
                if v < best or (v == best and a == L):
                    best = v
                    bk = a
            labels[y, x] = bk
            if x + 1 < W:
                _send(theta, gamma, msg[FROM_RIGHT, y, x], L, mr[y, x], gr[y, x], lam, kr[y, x], Kvu,
                      h, F, B, out, msg[FROM_LEFT, y, x + 1])
            if y + 1 < H:
                _send(theta, gamma, msg[FROM_DOWN, y, x], L, md[y, x], gd[y, x], lam, kd[y, x], Kvu,
                      h, F, B, out, msg[FROM_UP, y + 1, x])
        else:
            if x > 0:
                _send(theta, gamma, msg[FROM_LEFT, y, x], L, -mr[y, x - 1], gr[y, x - 1], lam,
                      kr[y, x - 1], Kvu, h, F, B, out, msg[FROM_RIGHT, y, x - 1])
            if y > 0:
                _send(theta, gamma, msg[FROM_UP, y, x], L, -md[y - 1, x], gd[y - 1, x], lam,
                      kd[y - 1, x], Kvu, h, F, B, out, msg[FROM_DOWN, y - 1, x])


def trws_solve(D, edges, lam, K, K_vu, K_du, iterations=30, change_tol=5e-3, energy_tol=2.5e-4,
               callback=None):
    """TRW-S for Eq. (2); same arguments and stopping rule as :func:`.bp.bp_solve`.

    Parameters
    ----------
    D : (H, W, L + 1) float32
        Data costs; the unknown column is replaced by ``K_du``.
    edges : tuple ``(m_right, g_right, m_down, g_down[, K_right, K_down])`` of (H, W) float32
    lam, K, K_vu, K_du : float
    iterations : int
        Maximum number of iterations (each: a backward and a forward pass).
    change_tol, energy_tol : float
        Stop when at most ``change_tol`` of the pixels changed label and the energy changed
        by at most ``energy_tol`` (relative) in the last iteration.
    callback : callable(iteration, labels, energy), optional

    Returns
    -------
    labels : (H, W) int32
        Lowest-energy labelling seen.
    energies : (n,) float64
        Energy of the forward-pass labelling of each iteration.
    converged : bool

    Examples
    --------
    A chain of three pixels, two labels + unknown: one iteration is exact.

    >>> D = np.array([[[0.0, 1.0, 0.9], [1.0, 0.0, 0.9], [0.0, 1.0, 0.9]]], np.float32)
    >>> z = np.zeros((1, 3), np.float32)
    >>> lab, E, _ = trws_solve(D, (z, z, z, z), lam=0.3, K=2.0, K_vu=1.0, K_du=0.9, iterations=1)
    >>> lab.tolist(), round(float(E[0]), 3)
    ([[0, 1, 0]], 0.6)
    """
    D, ge = grid_inputs(D, edges, K)
    H, W, L1 = D.shape
    msg = np.zeros((4, H, W, L1), np.float32)
    a = tuple(np.float32(v) for v in (lam, K_vu, K_du))
    labels = np.full((H, W), L1 - 1, np.int32)
    prev = labels.copy()
    compile_vectorized(energy_kernel, D, labels, *ge, *a)
    best, best_e = labels.copy(), np.inf
    energies = []
    converged = False
    for it in range(int(iterations)):
        _sweep(D, msg, *ge, *a, labels, False)   # backward: messages to the left / up
        _sweep(D, msg, *ge, *a, labels, True)    # forward: labels, messages right / down
        e = float(energy_kernel(D, labels, *ge, *a))
        energies.append(e)
        if callback is not None:
            callback(it, labels, e)
        if e < best_e:
            best, best_e = labels.copy(), e
        changed = int((labels != prev).sum())
        if it > 0 and changed <= change_tol * H * W and \
                abs(energies[-2] - e) <= energy_tol * max(abs(e), 1.0):
            converged = True
            break
        prev[...] = labels
    return best, np.array(energies, dtype=np.float64), converged
