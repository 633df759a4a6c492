"""Min-sum loopy belief propagation for Eq. (2) on the 4-connected pixel grid (numba).

Energy (Eq. 2)::

    E(l) = sum_p D_p(l_p) + lam sum_{(p,q)} V_pq(l_p, l_q)

with labels ``0 .. L-1`` (heights ``h_floor + k dh``, body band included) and ``L`` = unknown.
For an edge ``p -> q`` (``q`` the right or lower neighbour of ``p``) the pairwise term of
Eqs. (5)-(7) is, in label units (see :mod:`.pairwise`),

    V(a, b) = min(|a - b - m_pq| + g_pq, K_pq)     a, b known
    V(a, u) = V(u, b) = K_vu,   V(u, u) = 0

where ``m_pq`` (real, not an integer) and ``g_pq >= 0`` come from the two shifted distances
``D_pq`` and ``D_qp``: ``max(|d - u|, |d + w|) = |d - (u - w)/2| + |u + w|/2``.  The
truncation ``K_pq`` is the paper's ``K`` on every edge, or one per edge (the
contrast-sensitive truncation of :mod:`.contrast`: cheaper jumps across colour edges); the
kernels always read it per edge (a constant array for the paper's term).

O(L) message update
    A message ``p -> q`` is ``M(b) = min_a h(a) + lam V(a, b)`` with ``h`` the belief of
    ``p`` minus the message it received from ``q``.  For known ``a, b`` the untruncated part
    is the lower envelope of cones of slope ``lam`` centred on the integers ``a``, read at
    the real point ``t = b + m``::

        G(t) = min_a h(a) + lam |a - t|
             = min(F[i] + lam phi, B[i + 1] + lam (1 - phi)),  i = floor(t), phi = t - i

    where ``F[i] = min_{a <= i} h(a) + lam (i - a)`` and ``B[i] = min_{a >= i} h(a) + lam (a - i)``
    are the forward-only and backward-only passes of the L1 distance transform (every
    ``a <= i`` is left of ``t`` and every ``a >= i + 1`` right of it, so each side is exactly
    a one-sided transform plus the fractional distance); for ``t < 0`` it is
    ``B[0] + lam (0 - t)``, for ``t > L - 1`` ``F[L-1] + lam (t - L + 1)``.  Then

        M(b) = min(G(b + m) + lam g, min_a h(a) + lam K, h(u) + lam K_vu)   (b known)
        M(u) = min(min_a h(a) + lam K_vu, h(u))

    -- three passes over the labels instead of L^2 pairs.  :func:`message_reference` is
    the O(L^2) brute force; the tests check equality on random inputs.

    The grid kernel (:func:`_half_step`) uses the same envelope in the equivalent form
    ``G(t) = min(P[i] + lam t, S[i + 1] - lam t)`` with the prefix minimum
    ``P[i] = min_{a <= i} (h(a) - lam a)`` and the suffix minimum
    ``S[i] = min_{a >= i} (h(a) + lam a)``: the sequential part is then a chain of ``min``
    only, and the four messages of a pixel run their eight chains in one loop.  It is
    checked against a numpy implementation built on :func:`message_reference`.

Schedule
    Checkerboard ("red-black", Felzenszwalb & Huttenlocher 2006): one iteration updates the
    messages sent by all pixels with ``(x + y)`` even, from the current messages, then those
    sent by the odd pixels (which already see the new even messages).  Updates are in place
    (a half-step only reads messages sent by the other colour), parallel over rows.
    No damping.

Normalisation
    A min-sum message is defined up to an additive constant.  :func:`message` returns it
    with minimum 0; the grid kernel stores it minus its *unknown* entry, ``M(u) = 0``.
    ``M(u) = min(min_a h(a) + lam K_vu, h(u))`` is known before the pass over the labels,
    so computing, normalising, storing and comparing with the old message (active set) are
    one loop instead of three (the minimum needs a pass of its own).  The stored values stay
    bounded: with ``n = min_a h(a)`` over the known labels, ``min(n, h(u)) <= M(b) <=
    min(n + lam K, h(u) + lam K_vu)`` and ``M(u) = min(n + lam K_vu, h(u))``, so
    ``-lam K_vu <= M(b) - M(u) <= lam max(K, K_vu)``: no drift over the iterations.

Active set
    A pixel whose four incoming messages are bit for bit those of its last update would send
    the same messages again, so it is skipped: every message store compares the new message
    with the one it replaces and flags the receiver when they differ (:func:`_half_step`).
    With ``active_tol = 0`` this is exact (the tests compare messages and labels with
    ``active_set=False``); on the dense scene at 960x540 with the default parameters about
    16 % of the pixels are still updated after 20 iterations (ground far from people stops
    changing first).  Many of those only move in the last bits of a float, so by default a
    message counts as changed when the sum of its absolute differences exceeds
    ``active_tol = 1e-3`` (data-cost units; ``lam K`` is 3).  The float32 round-off of a
    normalised message summed over its labels is of the order of 1e-5 - 1e-4 (it grows with
    the number of labels), so a tolerance of 1e-4 still follows that jitter on large label
    sets: measured on the dense scene, 30 iterations, stopping rule off, labels compared with every
    pixel updated (ms per megapixel x label x iteration, tolerance 1e-4 / 3e-4 / 1e-3 / 3e-3):
    960x540 and 26 labels 2.78 / 2.24 / 2.19 / 2.14 (99.93 % of the labels the same for all
    four, energies equal to 0.2 in 356325); 960x540 and the default 62 labels 3.68 / 2.78 /
    2.76 / 2.76 (labels and energy identical); 1920x1080 and 26 labels 4.34 / 3.54 / 3.51 /
    3.54 (99.999 %); every pixel: 5.9-7.0.  (Measured with messages of minimum 0; storing
    them minus their unknown entry, as now, moves the L1 change of a message that shifts as
    a whole, but on a 270x480, 26-label test the fraction of pixels still updated after 30
    iterations is the same to 4 decimals either way, 9.11 %.)

Stopping rule and output
    After every iteration the MAP labelling ``argmin_l (D_p(l) + sum incoming)`` and its true
    energy ``E(l)`` (Eq. 2, float64) are computed; the label of a pixel is taken when its
    colour is updated (its belief then holds every message the other colour has sent; this
    saves a pass over the messages).  The energy of the first iteration is summed over the
    whole grid; later ones add the change of the terms of the pixels whose label changed
    and of their edges (:func:`_energy_delta_kernel`: one pass over the labels, the costs
    read only where a label changed; a full sum took 17-20 ms of a 1920x1080 iteration
    of ~160 ms).  BP stops after ``iterations`` iterations,
    or earlier (``converged``) when at most ``change_tol`` (fraction, default 0.5 %) of the
    pixels changed label in the last iteration and the energy changed by at most
    ``energy_tol`` (relative, default 2.5e-4).  On the synthetic dense scene at 960x540 this
    stops after 17-20 iterations; the energy then still drops by < 0.1 % in 10 more
    iterations and the head / ground scores move by < 1 point.
    The labelling returned is the one of lowest energy seen (loopy BP is not monotone).

Kernels shared with :mod:`.icm` and :mod:`.trws`
    :func:`message_kernel`, :func:`v_pq`, :func:`energy_kernel` and :func:`grid_inputs` are
    public so that the other solvers of Eq. (2) compute the same message, pairwise cost and
    energy.  Numba compiles them into the callers' kernels and caches those per source file:
    an edit here does not invalidate the cached ICM and TRW-S kernels, so clear the numba
    cache (``NUMBA_CACHE_DIR``) after one.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ._jit import compile_vectorized, run_vectorized

__all__ = ["message", "message_reference", "pairwise_matrix", "bp_solve", "energy", "beliefs",
           "map_labels", "FROM_LEFT", "FROM_RIGHT", "FROM_UP", "FROM_DOWN",
           "message_kernel", "v_pq", "energy_kernel", "grid_inputs"]

#: message array index: message received by pixel (y, x) from its left / right / upper / lower neighbour
FROM_LEFT, FROM_RIGHT, FROM_UP, FROM_DOWN = 0, 1, 2, 3


# ----------------------------------------------------------------------------- the message

@njit(cache=True, inline="always")
def _floor(m):
    """``floor(m)`` as int64 without a libm call (truncation, then one step down if negative)."""
    i = np.int64(m)
    return i - 1 if np.float32(i) > m else i


@njit(cache=True, inline="always", fastmath=True)
def message_kernel(h, L, m, g, lam, K, Kvu, F, B, out):
    """O(L) min-sum message (see module docstring); ``h`` (L+1,), writes ``out`` (L+1,) normalised.

    Numba kernel (float32 arguments, ``F, B`` (L,) scratch), inlined by BP and TRW-S.
    """
    F[0] = h[0]
    minh = h[0]
    for i in range(1, L):
        v = F[i - 1] + lam
        hi = h[i]
        F[i] = hi if hi < v else v
        if hi < minh:
            minh = hi
    B[L - 1] = h[L - 1]
    for i in range(L - 2, -1, -1):
        v = B[i + 1] + lam
        hi = h[i]
        B[i] = hi if hi < v else v
    hu = h[L]
    trunc = minh + lam * K
    tu = hu + lam * Kvu
    if tu < trunc:
        trunc = tu
    fmi = _floor(m)
    phi = m - np.float32(fmi)
    lg = lam * g
    a1 = lam * phi + lg
    a2 = lam * (1 - phi) + lg
    # b ranges: i = b + fmi < 0  |  0 <= i <= L-2  |  i >= L-1
    b_lo = min(max(-fmi, 0), L)
    b_hi = min(max(L - 1 - fmi, b_lo), L)
    mn = np.float32(np.inf)
    for b in range(0, b_lo):
        v = B[0] + lam * (-(b + m)) + lg
        v = v if v < trunc else trunc
        out[b] = v
        mn = v if v < mn else mn
    for b in range(b_lo, b_hi):
        v1 = F[b + fmi] + a1
        v2 = B[b + fmi + 1] + a2
        v = v1 if v1 < v2 else v2
        v = v if v < trunc else trunc
        out[b] = v
        mn = v if v < mn else mn
    for b in range(b_hi, L):
        v = F[L - 1] + lam * (b + m - (L - 1)) + lg
        v = v if v < trunc else trunc
        out[b] = v
        mn = v if v < mn else mn
    vu = minh + lam * Kvu
    vu = vu if vu < hu else hu
    out[L] = vu
    mn = vu if vu < mn else mn
    for b in range(L + 1):
        out[b] -= mn


@njit(cache=True, nogil=True)
def _message_py(h, m, g, lam, K, Kvu):
    L = h.shape[0] - 1
    F = np.empty(L, np.float32)
    B = np.empty(L, np.float32)
    out = np.empty(L + 1, np.float32)
    message_kernel(h, L, np.float32(m), np.float32(g), np.float32(lam), np.float32(K), np.float32(Kvu),
             F, B, out)
    return out


def message(h: np.ndarray, m: float, g: float, lam: float, K: float, K_vu: float) -> np.ndarray:
    """O(L) min-sum message ``M(b) = min_a h(a) + lam V(a, b)``, normalised to minimum 0.

    Parameters
    ----------
    h : (L + 1,) array
        Sender's belief minus the receiver's message (last entry: unknown label).
    m, g : float
        Edge offset and half-gap of ``V(a, b) = min(|a - b - m| + g, K)`` (labels).
    lam, K, K_vu : float
        Weight, truncation (labels) and unknown-vs-known cost of Eqs. (2), (6), (7).

    Returns
    -------
    (L + 1,) float32
    """
    return run_vectorized(_message_py, np.ascontiguousarray(h, dtype=np.float32), m, g, lam, K, K_vu)


def pairwise_matrix(L: int, m: float, g: float, K: float, K_vu: float) -> np.ndarray:
    """``V(a, b)`` of Eq. (7) in label units as an (L + 1, L + 1) float64 matrix (tests)."""
    a = np.arange(L)[:, None].astype(np.float64)
    b = np.arange(L)[None, :].astype(np.float64)
    V = np.empty((L + 1, L + 1))
    V[:L, :L] = np.minimum(np.abs(a - b - m) + g, K)
    V[L, :L] = K_vu
    V[:L, L] = K_vu
    V[L, L] = 0.0
    return V


def message_reference(h: np.ndarray, m: float, g: float, lam: float, K: float,
                      K_vu: float) -> np.ndarray:
    """Brute-force O(L^2) message, same contract as :func:`message` (float64)."""
    h = np.asarray(h, dtype=np.float64)
    L = h.shape[0] - 1
    V = pairwise_matrix(L, m, g, K, K_vu)
    out = (h[:, None] + lam * V).min(axis=0)
    return out - out.min()


# ----------------------------------------------------------------------------- the grid

#: guard cells on each side of the pass buffers: the fast combine covers |m| < PAD - 1
PAD = 4


@njit(cache=True, inline="always", fastmath=True)
def _combine_store(P, S, d, L, lamk, hu, minh, m, g, lam, K, Kvu, msg, dirn, y, x, dirty, tol):
    """Last pass of the O(L) message for direction ``d``, into ``msg[dirn, y, x]``.

    With ``P[i] = min_{a <= i} (h(a) - lam a)`` and ``S[i] = min_{a >= i} (h(a) + lam a)``
    (stored at ``PAD + i``), the cone envelope at ``t = b + m`` is
    ``min(P[floor t] + lam t, S[floor t + 1] - lam t)``.  The guard cells hold ``P = inf``
    left of 0 and ``P[L-1]`` right of ``L - 1``, ``S = S[0]`` left of 0 and ``inf`` right
    of ``L - 1``, so for ``|m| < PAD - 1`` the pass is one branch-free vector loop; larger
    offsets clamp ``floor t`` into the guard band, which gives the same values.

    The message is normalised by its *unknown* entry (``M(u) = 0``; module docstring,
    "Normalisation"), which is known before the pass, so computing, normalising, storing
    and flagging a change are one loop over the labels.
    """
    trunc = minh + lam * K
    tu = hu + lam * Kvu
    if tu < trunc:
        trunc = tu
    vu = minh + lam * Kvu
    vu = vu if vu < hu else hu
    trunc -= vu
    fmi = _floor(m)
    lm = lam * m
    lg = lam * g - vu
    ch = np.float32(0.0)
    if fmi >= 1 - PAD and fmi <= PAD - 2:
        o = np.uint64(PAD + fmi)   # >= 1: unsigned indices, no wrap-around checks
        for b in range(L):
            ub = np.uint64(b)
            t = lamk[b] + lm
            v1 = P[d, o + ub] + t
            v2 = S[d, o + ub + np.uint64(1)] - t
            v = (v1 if v1 < v2 else v2) + lg
            v = v if v < trunc else trunc
            ch += abs(v - msg[dirn, y, x, b])
            msg[dirn, y, x, b] = v
    else:
        for b in range(L):
            i = min(max(b + fmi, -1), L)
            t = lamk[b] + lm
            v1 = P[d, PAD + i] + t
            v2 = S[d, PAD + i + 1] - t
            v = (v1 if v1 < v2 else v2) + lg
            v = v if v < trunc else trunc
            ch += abs(v - msg[dirn, y, x, b])
            msg[dirn, y, x, b] = v
    # flag the receiver when the message changed by more than tol (L1, active set)
    ch += abs(msg[dirn, y, x, L])
    msg[dirn, y, x, L] = 0.0
    if ch > tol:
        dirty[y, x] = 1


@njit(cache=True, parallel=True, fastmath=True, nogil=True)
def _half_step(D, msg, mr, gr, md, gd, kr, kd, colour, lam, Kvu, Kdu, labels, dirty, skip, tol):
    """Update the messages sent by the pixels of one colour (``(x + y) % 2 == colour``).

    With ``skip``, a pixel whose ``dirty`` flag is 0 (none of its incoming messages changed
    by more than ``tol`` since it was last updated) is left as it is; with ``tol = 0`` its
    outgoing messages and label would come out bit for bit the same.  Every message written
    that differs from the one it replaces by more than ``tol`` (sum of absolute differences)
    sets the receiver's flag (several threads may write the same 1: benign).

    ``labels[y, x]`` of these pixels receives the argmin of their belief (computed here
    anyway), i.e. the MAP label given every message the other colour has sent so far.

    Per pixel the four outgoing messages are computed together: the one-sided passes are
    written as a prefix minimum of ``h(a) - lam a`` and a suffix minimum of ``h(a) + lam a``
    (a chain of ``min`` only), and the eight chains run in one loop so that the CPU
    overlaps them; every other pass is a contiguous vector loop over the labels.  The four
    "belief minus message" vectors are stored label-major, ``hh[k, direction]``, so that a step
    of the four prefix (or suffix) chains reads four adjacent floats (the same labels and
    energies as direction-major storage; ``benchmarks/bench_heightmap.py`` at 960x540, 26
    labels, 2.04-2.08 -> 1.79-1.83 ms per Mpx x label x iteration with the active set,
    4.96-5.14 -> 4.50-4.55 full).
    Direction order: 0 to the right, 1 to the left, 2 down, 3 up.
    """
    H, W, L1 = D.shape
    L = L1 - 1
    inf = np.float32(np.inf)
    for y in prange(H):
        bel = np.empty(L1, np.float32)
        hh = np.empty((L, 4), np.float32)
        P = np.full((4, L + 2 * PAD), inf, np.float32)
        S = np.full((4, L + 2 * PAD), inf, np.float32)
        lamk = np.empty(L, np.float32)
        for k in range(L):
            lamk[k] = lam * np.float32(k)
        x0 = (colour + y) & 1
        for x in range(x0, W, 2):
            if skip:
                if dirty[y, x] == 0:
                    continue
                dirty[y, x] = 0
            # one pass: the belief, its minimum over the heights, and the four "belief minus
            # the receiver's message" vectors with their minima
            bv = inf
            n0 = inf
            n1 = inf
            n2 = inf
            n3 = inf
            for k in range(L):
                m0 = msg[0, y, x, k]
                m1 = msg[1, y, x, k]
                m2 = msg[2, y, x, k]
                m3 = msg[3, y, x, k]
                b = D[y, x, k] + ((m0 + m1) + (m2 + m3))
                bel[k] = b
                bv = b if b < bv else bv
                h0 = b - m1     # to the right: minus the message from the right (FROM_RIGHT)
                h1 = b - m0     # to the left: FROM_LEFT
                h2 = b - m3     # down: FROM_DOWN
                h3 = b - m2     # up: FROM_UP
                n0 = h0 if h0 < n0 else n0
                n1 = h1 if h1 < n1 else n1
                n2 = h2 if h2 < n2 else n2
                n3 = h3 if h3 < n3 else n3
                hh[k, 0] = h0
                hh[k, 1] = h1
                hh[k, 2] = h2
                hh[k, 3] = h3
            bel[L] = Kdu + ((msg[0, y, x, L] + msg[1, y, x, L]) + (msg[2, y, x, L] + msg[3, y, x, L]))
            # argmin, unknown on ties, lowest label among equal heights: the minimum above,
            # then a search for its first position (no data-dependent branch per label)
            bk = L
            if bv < bel[L]:
                bk = 0
                while bel[bk] != bv:
                    bk += 1
            labels[y, x] = bk
            hu0 = bel[L] - msg[FROM_RIGHT, y, x, L]
            hu1 = bel[L] - msg[FROM_LEFT, y, x, L]
            hu2 = bel[L] - msg[FROM_DOWN, y, x, L]
            hu3 = bel[L] - msg[FROM_UP, y, x, L]
            lL = lamk[L - 1]
            p0 = hh[0, 0]
            p1 = hh[0, 1]
            p2 = hh[0, 2]
            p3 = hh[0, 3]
            s0 = hh[L - 1, 0] + lL
            s1 = hh[L - 1, 1] + lL
            s2 = hh[L - 1, 2] + lL
            s3 = hh[L - 1, 3] + lL
            P[0, PAD] = p0
            P[1, PAD] = p1
            P[2, PAD] = p2
            P[3, PAD] = p3
            S[0, PAD + L - 1] = s0
            S[1, PAD + L - 1] = s1
            S[2, PAD + L - 1] = s2
            S[3, PAD + L - 1] = s3
            for i in range(1, L):
                j = L - 1 - i
                li = lamk[i]
                lj = lamk[j]
                p0 = min(p0, hh[i, 0] - li)
                p1 = min(p1, hh[i, 1] - li)
                p2 = min(p2, hh[i, 2] - li)
                p3 = min(p3, hh[i, 3] - li)
                s0 = min(s0, hh[j, 0] + lj)
                s1 = min(s1, hh[j, 1] + lj)
                s2 = min(s2, hh[j, 2] + lj)
                s3 = min(s3, hh[j, 3] + lj)
                P[0, PAD + i] = p0
                P[1, PAD + i] = p1
                P[2, PAD + i] = p2
                P[3, PAD + i] = p3
                S[0, PAD + j] = s0
                S[1, PAD + j] = s1
                S[2, PAD + j] = s2
                S[3, PAD + j] = s3
            for j in range(PAD):
                P[0, PAD + L + j] = p0
                P[1, PAD + L + j] = p1
                P[2, PAD + L + j] = p2
                P[3, PAD + L + j] = p3
                S[0, j] = s0
                S[1, j] = s1
                S[2, j] = s2
                S[3, j] = s3
            if x + 1 < W:   # to the right neighbour: V(a_p, a_q) with m = mr[y, x]
                _combine_store(P, S, 0, L, lamk, hu0, n0, mr[y, x], gr[y, x], lam, kr[y, x], Kvu,
                               msg, FROM_LEFT, y, x + 1, dirty, tol)
            if x > 0:       # to the left neighbour q: edge (q, p) has V(a_q, a_p), offset -m
                _combine_store(P, S, 1, L, lamk, hu1, n1, -mr[y, x - 1], gr[y, x - 1], lam, kr[y, x - 1], Kvu,
                               msg, FROM_RIGHT, y, x - 1, dirty, tol)
            if y + 1 < H:   # down
                _combine_store(P, S, 2, L, lamk, hu2, n2, md[y, x], gd[y, x], lam, kd[y, x], Kvu,
                               msg, FROM_UP, y + 1, x, dirty, tol)
            if y > 0:       # up
                _combine_store(P, S, 3, L, lamk, hu3, n3, -md[y - 1, x], gd[y - 1, x], lam, kd[y - 1, x], Kvu,
                               msg, FROM_DOWN, y - 1, x, dirty, tol)


@njit(cache=True, inline="always")
def v_pq(a, b, L, m, g, K, Kvu):
    """Pairwise cost ``V(a, b)`` of Eqs. (5)-(7) of one edge, labels (``L`` = unknown; numba)."""
    if a == L:
        return 0.0 if b == L else Kvu
    if b == L:
        return Kvu
    v = abs(a - b - m) + g
    return v if v < K else K


@njit(cache=True, parallel=True, nogil=True)
def energy_kernel(D, labels, mr, gr, md, gd, kr, kd, lam, Kvu, Kdu):
    """Energy of Eq. (2) of ``labels`` in float64 (numba; arguments from :func:`grid_inputs`)."""
    H, W, L1 = D.shape
    L = L1 - 1
    rows = np.zeros(H, np.float64)
    for y in prange(H):
        e = 0.0
        for x in range(W):
            a = labels[y, x]
            e += Kdu if a == L else D[y, x, a]
            if x + 1 < W:
                e += lam * v_pq(a, labels[y, x + 1], L, mr[y, x], gr[y, x], kr[y, x], Kvu)
            if y + 1 < H:
                e += lam * v_pq(a, labels[y + 1, x], L, md[y, x], gd[y, x], kd[y, x], Kvu)
        rows[y] = e
    return rows.sum()


@njit(cache=True, parallel=True, nogil=True)
def _energy_delta_kernel(D, labels, prev, mr, gr, md, gd, kr, kd, lam, Kvu, Kdu):
    """``(E(labels) - E(prev), number of pixels whose label differs)`` (Eq. 2).

    Only the pixels that changed and their four edges are visited: an edge is counted by
    its changed endpoint, by the upper / left one when both changed.  Every term is added
    (or subtracted) in float64 exactly as :func:`energy_kernel` adds it, so a running sum
    of these differences follows the full energy to float64 round-off.
    """
    H, W, L1 = D.shape
    L = L1 - 1
    rows = np.zeros(H, np.float64)
    counts = np.zeros(H, np.int64)
    for y in prange(H):
        e = 0.0
        c = 0
        for x in range(W):
            a = labels[y, x]
            b = prev[y, x]
            if a == b:
                continue
            c += 1
            e += Kdu if a == L else D[y, x, a]
            e -= Kdu if b == L else D[y, x, b]
            if x + 1 < W:
                e += lam * v_pq(a, labels[y, x + 1], L, mr[y, x], gr[y, x], kr[y, x], Kvu)
                e -= lam * v_pq(b, prev[y, x + 1], L, mr[y, x], gr[y, x], kr[y, x], Kvu)
            if y + 1 < H:
                e += lam * v_pq(a, labels[y + 1, x], L, md[y, x], gd[y, x], kd[y, x], Kvu)
                e -= lam * v_pq(b, prev[y + 1, x], L, md[y, x], gd[y, x], kd[y, x], Kvu)
            if x > 0 and labels[y, x - 1] == prev[y, x - 1]:
                q = labels[y, x - 1]
                e += lam * v_pq(q, a, L, mr[y, x - 1], gr[y, x - 1], kr[y, x - 1], Kvu)
                e -= lam * v_pq(q, b, L, mr[y, x - 1], gr[y, x - 1], kr[y, x - 1], Kvu)
            if y > 0 and labels[y - 1, x] == prev[y - 1, x]:
                q = labels[y - 1, x]
                e += lam * v_pq(q, a, L, md[y - 1, x], gd[y - 1, x], kd[y - 1, x], Kvu)
                e -= lam * v_pq(q, b, L, md[y - 1, x], gd[y - 1, x], kd[y - 1, x], Kvu)
        rows[y] = e
        counts[y] = c
    return rows.sum(), counts.sum()


def _f32(a):
    return np.ascontiguousarray(a, dtype=np.float32)


def grid_inputs(D, edges, K):
    """``(D, (m_right, g_right, m_down, g_down, K_right, K_down))`` as contiguous float32.

    ``edges`` has 4 arrays (the truncation is the scalar ``K`` on every edge) or 6, the
    last two the per-edge truncations (labels, :mod:`.contrast`); ``K`` is then unused.
    """
    D = _f32(D)
    H, W = D.shape[:2]
    if len(edges) not in (4, 6):
        raise ValueError(f"edges must be (m_right, g_right, m_down, g_down[, K_right, K_down]), "
                         f"got {len(edges)} arrays")
    e = [_f32(a) for a in edges]
    if len(e) == 4:
        k = np.full((H, W), np.float32(K), np.float32)
        e += [k, k]
    for a in e:
        if a.shape != (H, W):
            raise ValueError(f"edge arrays must have shape {(H, W)}, got {a.shape}")
    return D, tuple(e)


def energy(D, labels, edges, lam, K, K_vu, K_du) -> float:
    """True energy of Eq. (2) of a labelling.

    Parameters
    ----------
    D : (H, W, L + 1) float32
        Data costs (column ``L`` is ignored: the unknown label costs ``K_du``).
    labels : (H, W) int
    edges : tuple of 4 or 6 (H, W) float32 arrays, label units
        ``(m_right, g_right, m_down, g_down[, K_right, K_down])`` (:func:`bp_solve`).
    lam, K, K_vu, K_du : float
        ``K`` is the truncation of every edge when ``edges`` has no per-edge one.
    """
    D, g = grid_inputs(D, edges, K)
    return float(run_vectorized(energy_kernel, D, np.ascontiguousarray(labels, dtype=np.int32),
                                *g, np.float32(lam), np.float32(K_vu), np.float32(K_du)))


def beliefs(D, msg, K_du) -> np.ndarray:
    """``D_p(l) + sum of incoming messages`` (H, W, L + 1) (unknown data cost ``K_du``)."""
    b = D.astype(np.float32, copy=True)
    b[..., -1] = K_du
    return b + msg.sum(axis=0)


def map_labels(D, msg, K_du) -> np.ndarray:
    """``argmin`` of the beliefs, (H, W) int32 (ties go to the lowest label)."""
    return beliefs(D, msg, K_du).argmin(axis=2).astype(np.int32)


def bp_solve(D, edges, lam, K, K_vu, K_du, iterations=30, change_tol=5e-3, energy_tol=2.5e-4,
             messages=None, callback=None, active_set=True, active_tol=1e-3):
    """Loopy min-sum BP for Eq. (2) (checkerboard schedule, O(L) messages).

    Parameters
    ----------
    D : (H, W, L + 1) float32
        Data costs; the unknown column is replaced by ``K_du``.
    edges : tuple ``(m_right, g_right, m_down, g_down[, K_right, K_down])`` of (H, W) float32
        Pairwise offsets and half-gaps in label units (:func:`.pairwise.edge_terms`);
        ``m_right[y, x]`` belongs to the edge ``(y, x) - (y, x + 1)``, ``m_down[y, x]`` to
        ``(y, x) - (y + 1, x)``.  The optional last two are per-edge truncations ``K_pq``
        (labels; the contrast-sensitive truncation of :mod:`.contrast`), in place of ``K``.
    lam, K, K_vu, K_du : float
        Eq. (2) weight, truncation (labels; every edge, unless ``edges`` has its own),
        unknown pairwise cost, unknown data cost.
    iterations : int
        Maximum number of iterations (each: both colours once).
    change_tol, energy_tol : float
        Stopping rule (module docstring).
    messages : (4, H, W, L + 1) float32, optional
        Initial messages (warm start); updated in place.  Zeros by default.
    callback : callable(iteration, labels, energy), optional
    active_set : bool
        Skip the pixels none of whose incoming messages changed since their last update
        (module docstring, "Active set").
    active_tol : float
        A message "changed" when the sum of its absolute differences exceeds this (data-cost
        units).  0: exact, the same messages and labels as ``active_set=False``; the default
        1e-3 also skips round-off jitter (module docstring).

    Returns
    -------
    labels : (H, W) int32
        Lowest-energy labelling seen.
    energies : (n,) float64
        Energy of the MAP labelling after each iteration.
    converged : bool
    messages : (4, H, W, L + 1) float32
    """
    D, g = grid_inputs(D, edges, K)
    H, W, L1 = D.shape
    if messages is None:
        msg = np.zeros((4, H, W, L1), np.float32)
    else:
        msg = messages
        if msg.shape != (4, H, W, L1) or msg.dtype != np.float32 or not msg.flags.c_contiguous:
            raise ValueError(f"messages must be C-contiguous float32 {(4, H, W, L1)}")
    lam32, Kvu32, Kdu32 = (np.float32(v) for v in (lam, K_vu, K_du))
    labels = np.full((H, W), L1 - 1, np.int32)
    prev = np.full((H, W), -1, np.int32)
    dirty = np.ones((H, W), np.uint8)
    skip = bool(active_set)
    tol32 = np.float32(max(float(active_tol), 0.0))
    best = None
    best_e = np.inf
    energies = []
    converged = False
    n = H * W
    # compiled (or loaded) once with SLP vectorisation; the loop runs without the global flags
    compile_vectorized(_half_step, D, msg, *g, 0, lam32, Kvu32, Kdu32, labels, dirty, skip, tol32)
    compile_vectorized(energy_kernel, D, labels, *g, lam32, Kvu32, Kdu32)
    compile_vectorized(_energy_delta_kernel, D, labels, prev, *g, lam32, Kvu32, Kdu32)
    for it in range(int(iterations)):
        _half_step(D, msg, *g, 0, lam32, Kvu32, Kdu32, labels, dirty, skip, tol32)
        _half_step(D, msg, *g, 1, lam32, Kvu32, Kdu32, labels, dirty, skip, tol32)
        if it == 0:
            e = float(energy_kernel(D, labels, *g, lam32, Kvu32, Kdu32))
            changed = n
        else:   # only the pixels that changed label (few after the first iterations)
            de, changed = _energy_delta_kernel(D, labels, prev, *g, lam32, Kvu32, Kdu32)
            e = energies[-1] + float(de)
        energies.append(e)
        if callback is not None:
            callback(it, labels, e)
        if e < best_e:
            best_e = e
            best = labels.copy()
        if it > 0 and changed <= change_tol * n and \
                abs(energies[-2] - e) <= energy_tol * max(abs(e), 1.0):
            converged = True
            break
        prev[...] = labels    # skipped pixels keep their label in ``labels``
    if best is None:  # iterations == 0
        best = map_labels(D, msg, K_du)
    return best, np.array(energies, dtype=np.float64), converged, msg
