"""Data cost volume of Eq. (3): DAISY dissimilarity along the epipolar segments.

For a reference pixel ``p`` and a height label ``k`` (height ``h_k = h_floor + k dh``, with
``h_floor = h_min - h_body``, see :class:`crowdheads.config.HeightmapParams`)

    D_p^{i,j}(k) = 1/S sum_s || D_i^[s](p) - D_j^[s](H_ij^{h_k} p) ||           (Eq. 3)

with ``H_ij^h`` the variable-height homography of the rig (``rig.H(j, h)``, i.e. the
paper's ``B_j^h H_ij^0 (B_i^h)^-1`` from ``v, l, alpha, H0`` only), and the total cost
``D_p(k)`` is the mean of ``D_p^{i,j}(k)`` over the neighbours ``j`` that *see* the point.

Sampling between pixels
    ``H_ij^h p`` is not a pixel centre.  ``sampling="nearest"`` (the default) reads the
    neighbour descriptor at the nearest pixel; ``"bilinear"`` evaluates Eq. (3) at the four
    surrounding pixels and interpolates these costs bilinearly (the corners shared by
    consecutive labels are computed once).  On the synthetic scenes at 960x540 consecutive
    labels are 1.6-3.5 px apart along the epipolar segment, and bilinear sampling changed
    neither the winner-take-all accuracy nor the costs at the true heights (measured:
    69.7 % / 0.328 both ways, DAISY radius 6) while costing about 2.4x the time; at lower
    resolutions (labels < 1 px apart) it removes the staircase of equal costs.

Which neighbours see the point (documented rule)
    A neighbour ``j`` contributes to label ``k`` only if

    * the 3D point of ``p`` at height ``h_k`` is in front of the reference camera:
      ``(l_i . p) (1 + alpha_i h_k (l_i . v_i)) > 0`` (for a camera higher than ``h_k``
      this is "``p`` below the horizon line");
    * it is in front of camera ``j``: the same test with ``l_j, v_j, alpha_j`` at
      ``q = H_ij^{h_k} p`` (Euclidean, third coordinate 1);
    * ``q`` lies inside image ``j``: ``0 <= x_q <= W_j - 1`` and ``0 <= y_q <= H_j - 1``
      (the descriptors there are complete thanks to the padding of :mod:`.daisy`).

    (Derivation: the image of the plane point ``(X, Y, h)`` is
    ``x = p1 X + p2 Y + p4 + h p3`` and ``l . x = (l . p4)(1 + alpha h (l . v))`` with
    ``l . p4 > 0`` by the sign convention of :mod:`crowdheads.camera`; dividing ``x`` by
    the depth gives the Euclidean point, so the sign of ``l . x~`` times that factor is the
    sign of the depth.)  If no neighbour sees the point, the label costs
    :data:`INVALID_COST` (far above any DAISY distance, which is at most ``sqrt 2``), so such
    labels are never chosen and a pixel with no valid label (above the horizon, or whose
    segments leave both neighbour images) ends up *unknown*.

The unknown label ``L`` costs ``K_du`` (last column of the volume).

Adaptive support weights (an extension of the paper, ``support``)
    The mean ``1/S sum_s`` of Eq. (3) becomes ``sum_s w_s(p)`` with weights from the colour of
    the reference image around ``p`` (:mod:`.support`), computed once per reference pixel in
    the kernel.
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import njit, prange
from numba.core import cgutils, types
from numba.extending import intrinsic

from ._jit import STRICT_FASTMATH, run_vectorized
from .daisy import DaisyMaps
from .support import pixel_weights

__all__ = ["INVALID_COST", "label_heights", "label_homographies", "visibility_factors",
           "cost_volume", "cost_volume_reference"]

#: data cost of a height label that no neighbour can see (never chosen by BP)
INVALID_COST = 100.0


def label_heights(h_min: float, h_max: float, dh: float) -> np.ndarray:
    """Heights of the labels ``0 .. L-1``: ``h_min + k dh`` up to ``h_max`` inclusive, (L,) float64.

    Examples
    --------
    >>> label_heights(1.40, 2.00, 0.025).shape
    (25,)
    """
    if not dh > 0 or not h_max >= h_min:
        raise ValueError(f"need dh > 0 and h_max >= h_min (got h_min={h_min}, h_max={h_max}, dh={dh})")
    n = int(math.floor((h_max - h_min) / dh + 1e-6)) + 1
    return h_min + dh * np.arange(n, dtype=np.float64)


def label_homographies(rig, neighbours, heights) -> np.ndarray:
    """``H_ij^{h_k}`` for every neighbour and label, (J, L, 3, 3) float64 (``x_j ~ H x_i``)."""
    return np.array([[rig.H(j, float(h)) for h in heights] for j in neighbours], dtype=np.float64)


def visibility_factors(geometry, heights) -> tuple[np.ndarray, np.ndarray]:
    """``(l, f)``: the vanishing line (3,) and ``f_k = 1 + alpha h_k (l . v)`` (L,) of a camera.

    A pixel ``x`` (Euclidean, third coordinate 1) sees the plane ``z = h_k`` in front of
    the camera iff ``(l . x) f_k > 0``.
    """
    l = np.asarray(geometry.l, dtype=np.float64)
    v = np.asarray(geometry.v, dtype=np.float64)
    f = 1.0 + float(geometry.alpha) * np.asarray(heights, np.float64) * float(l @ v)
    return l, f


@njit(cache=True, inline="always", fastmath=STRICT_FASTMATH)
def hist_sq(a, b):
    """``||a - b||^2`` of two 8-bin histograms (1-D views), summed in a fixed tree (no
    reassociation is allowed, :data:`._jit.STRICT_FASTMATH`): SLP vectorises it as written.
    Shared with the ground evidence kernel (:mod:`.ground`)."""
    d0 = a[0] - b[0]
    d1 = a[1] - b[1]
    d2 = a[2] - b[2]
    d3 = a[3] - b[3]
    d4 = a[4] - b[4]
    d5 = a[5] - b[5]
    d6 = a[6] - b[6]
    d7 = a[7] - b[7]
    return ((d0 * d0 + d4 * d4) + (d2 * d2 + d6 * d6)) + ((d1 * d1 + d5 * d5) + (d3 * d3 + d7 * d7))


@intrinsic
def _dist8(typingctx, rbuf, nb, base, row_off, s0, sq):
    """``sq[s0 + i] = ||rbuf[s0 + i] - nb[base + row_off[s0 + i]]||`` for ``i = 0 .. 7``: eight
    8-bin histogram distances in 8-lane vector code (LLVM IR, any target: one 256-bit register
    with AVX, two 128-bit halves with SSE2 or NEON).

    The squared distance of each histogram is summed in the tree of :func:`hist_sq`,
    ``((q0 + q4) + (q2 + q6)) + ((q1 + q5) + (q3 + q7))``, but for eight histograms at once:
    the first level as ``fmuladd(d_i, d_i, d_{i+4}^2)`` (fused on targets with FMA, the
    contraction the kernels' ``contract`` flag allows in :func:`hist_sq`), then two levels of
    vector shuffles and adds, one vector square root and one vector store.  A histogram summed
    alone needs a horizontal reduction of its own (three shuffles and three adds for one
    number); here 7 shuffle-add steps give all eight (no ``reassoc``: the order is fixed, so
    the result is the same compiled fresh or loaded from numba's cache).  On the dense scene
    at 960x540 the cost volume equals the one of the scalar tree bit for bit and takes
    0.69 s instead of 0.89 s on a 2-core machine (``benchmarks/bench_cost_kernel.py``, best
    of the repeats, SLP on; 0.78 s instead of 1.03-1.15 s in ``benchmarks/bench_heightmap.py``).
    It lives in this module on purpose: numba's cache of a kernel is invalidated by edits
    to the kernel's own source file only.

    ``rbuf`` (S, >= 8) and ``nb`` (rows, >= 8) C-contiguous float32 (the first 8 columns are
    the bins), ``row_off`` (S,) contiguous, any integer dtype, ``sq`` (>= s0 + 8,) contiguous
    float32; no bounds checks (other layouts or dtypes do not type: use :func:`hist_sq`).
    """
    for a, nd in ((rbuf, 2), (nb, 2), (sq, 1)):
        if not (isinstance(a, types.Array) and a.dtype == types.float32 and a.ndim == nd
                and a.layout == "C"):
            return None
    if not (isinstance(row_off, types.Array) and row_off.ndim == 1 and row_off.layout == "C"
            and isinstance(row_off.dtype, types.Integer)):
        return None
    if not (isinstance(base, types.Integer) and isinstance(s0, types.Integer)):
        return None
    sig = types.void(rbuf, nb, base, row_off, s0, sq)

    def codegen(context, builder, signature, args):
        rbuf_v, nb_v, base_v, off_v, s0_v, sq_v = args
        rt, nt, bt, ot, st, qt = signature.args
        ra = context.make_array(rt)(context, builder, rbuf_v)
        na = context.make_array(nt)(context, builder, nb_v)
        oa = context.make_array(ot)(context, builder, off_v)
        qa = context.make_array(qt)(context, builder, sq_v)
        i64 = ir.IntType(64)
        v8 = ir.VectorType(ir.FloatType(), 8)
        base_i = context.cast(builder, base_v, bt, types.int64)
        s0_i = context.cast(builder, s0_v, st, types.int64)
        four = ir.Constant(i64, 4)
        # row strides in elements (8 for the layers, but any row length >= 8 reads its first 8)
        r_row = builder.sdiv(cgutils.unpack_tuple(builder, ra.strides, 2)[0], four)
        n_row = builder.sdiv(cgutils.unpack_tuple(builder, na.strides, 2)[0], four)
        d = []
        for i in range(8):
            s = builder.add(s0_i, ir.Constant(i64, i))
            rp = builder.gep(ra.data, [builder.mul(s, r_row)])
            off = context.cast(builder, builder.load(builder.gep(oa.data, [s])), ot.dtype, types.int64)
            npt = builder.gep(na.data, [builder.mul(builder.add(base_i, off), n_row)])
            d.append(builder.fsub(builder.load(builder.bitcast(rp, v8.as_pointer()), align=4),
                                  builder.load(builder.bitcast(npt, v8.as_pointer()), align=4)))

        def shuffle(a, b, idx):
            return builder.shuffle_vector(a, b, ir.Constant(ir.VectorType(ir.IntType(32), 8), idx))

        fmuladd = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(v8, [v8, v8, v8]), "llvm.fmuladd.v8f32")
        vsqrt = cgutils.get_or_insert_function(builder.module, ir.FunctionType(v8, [v8]),
                                               "llvm.sqrt.v8f32")
        # level 1, histograms (2i, 2i + 1): [q0 + q4, q1 + q5, q2 + q6, q3 + q7] of each
        a = []
        for i in range(4):
            lo = shuffle(d[2 * i], d[2 * i + 1], [0, 1, 2, 3, 8, 9, 10, 11])
            hi = shuffle(d[2 * i], d[2 * i + 1], [4, 5, 6, 7, 12, 13, 14, 15])
            a.append(builder.call(fmuladd, [lo, lo, builder.fmul(hi, hi)]))
        # level 2, four histograms: [(q0 + q4) + (q2 + q6), (q1 + q5) + (q3 + q7)] of each
        c = [builder.fadd(shuffle(a[2 * i], a[2 * i + 1], [0, 1, 4, 5, 8, 9, 12, 13]),
                          shuffle(a[2 * i], a[2 * i + 1], [2, 3, 6, 7, 10, 11, 14, 15]))
             for i in range(2)]
        # level 3: the eight sums, in histogram order
        r = builder.fadd(shuffle(c[0], c[1], [0, 2, 4, 6, 8, 10, 12, 14]),
                         shuffle(c[0], c[1], [1, 3, 5, 7, 9, 11, 13, 15]))
        qp = builder.gep(qa.data, [s0_i])
        builder.store(builder.call(vsqrt, [r]), builder.bitcast(qp, v8.as_pointer()), align=4)
        return context.get_dummy_value()

    return sig, codegen


@njit(cache=True, inline="always", fastmath=STRICT_FASTMATH)
def _hist_dists(rbuf, nb, base, row_off, sq):
    """``sq[s] = ||ref_s - nb_s||`` for the ``S`` histograms: eight at a time in vector code
    (:func:`_dist8`), the last ``S mod 8`` one by one (:func:`hist_sq`, the same tree)."""
    S = row_off.shape[0]
    s = 0
    while s + 8 <= S:
        _dist8(rbuf, nb, base, row_off, s, sq)
        s += 8
    while s < S:
        sq[s] = math.sqrt(hist_sq(rbuf[s], nb[np.uint64(base + row_off[s])]))
        s += 1


@njit(cache=True, inline="always", fastmath=STRICT_FASTMATH)
def _pixel_cost(rbuf, nb, base, row_off, sq):
    """Eq. (3) for one pair: mean over histograms of ``||ref_s - nb_s||`` (8 bins each).

    ``rbuf`` (S, 8) reference histograms; ``nb`` (rows, 8) neighbour layers flattened to
    rows ``(level, y, x)``; ``base`` the row of the neighbour pixel at level 0; ``sq`` (S,)
    scratch.
    """
    S = row_off.shape[0]
    _hist_dists(rbuf, nb, base, row_off, sq)
    tot = np.float32(0.0)
    for s in range(S):
        tot += sq[s]
    return tot / S


@njit(cache=True, inline="always", fastmath=STRICT_FASTMATH)
def _pixel_cost_prefix(rbuf, nb, base, row_off, n_pre, sq):
    """:func:`_pixel_cost` over all ``S`` histograms and over the first ``n_pre`` of them, in
    one pass: ``(mean over S, mean over n_pre)``.  The sums are the same sequential sums as
    two calls would make, so both values are bit-identical to them."""
    S = row_off.shape[0]
    _hist_dists(rbuf, nb, base, row_off, sq)
    tot = np.float32(0.0)
    pre = np.float32(0.0)
    for s in range(S):
        tot += sq[s]
        if s == n_pre - 1:
            pre = tot
    return tot / S, pre / n_pre


@njit(cache=True, inline="always", fastmath=STRICT_FASTMATH)
def _pixel_cost_weighted(rbuf, nb, base, row_off, sq, wb):
    """Eq. (3) with per-histogram weights (adaptive support, :mod:`.support`):
    ``sum_s wb[s] ||ref_s - nb_s||``, the products eight at a time summed in a fixed tree (a
    sequential chain of 17 fused multiply-adds is latency-bound)."""
    S = row_off.shape[0]
    _hist_dists(rbuf, nb, base, row_off, sq)
    tot = np.float32(0.0)
    s = 0
    while s + 8 <= S:
        p0 = sq[s] * wb[s]
        p1 = sq[s + 1] * wb[s + 1]
        p2 = sq[s + 2] * wb[s + 2]
        p3 = sq[s + 3] * wb[s + 3]
        p4 = sq[s + 4] * wb[s + 4]
        p5 = sq[s + 5] * wb[s + 5]
        p6 = sq[s + 6] * wb[s + 6]
        p7 = sq[s + 7] * wb[s + 7]
        tot += ((p0 + p4) + (p2 + p6)) + ((p1 + p5) + (p3 + p7))
        s += 8
    while s < S:
        tot += sq[s] * wb[s]
        s += 1
    return tot


@njit(cache=True, inline="always", fastmath=STRICT_FASTMATH)
def _neighbour_cost(rbuf, fbuf, nb, fnb, xx, yy, pad, wp, fpad, fwp, row_off, frow_off,
                    w_fine, fine, n_pre, sq, wb, weighted):
    """The data cost of the reference pixel (``rbuf``, ``fbuf``) against neighbour pixel
    ``(xx, yy)``: Eq. (3), mixed ``(1 - w) c + w c_fine`` with the fine term read from the
    separate set (``fine``) or from the first ``n_pre`` histograms (``n_pre > 0``); with
    ``weighted``, the weighted sum over the histograms with the pixel's weights ``wb``, into
    which :func:`.support.pixel_weights` has already mixed a prefix fine term."""
    base = (yy + pad) * wp + xx + pad
    if weighted:
        c = _pixel_cost_weighted(rbuf, nb, base, row_off, sq, wb)
        if fine:
            c = (np.float32(1.0) - w_fine) * c + w_fine * _pixel_cost(
                fbuf, fnb, (yy + fpad) * fwp + xx + fpad, frow_off, sq)
        return c
    if w_fine > 0 and n_pre > 0:
        ca, cp = _pixel_cost_prefix(rbuf, nb, base, row_off, n_pre, sq)
        return (np.float32(1.0) - w_fine) * ca + w_fine * cp
    c = _pixel_cost(rbuf, nb, base, row_off, sq)
    if fine:
        c = (np.float32(1.0) - w_fine) * c + w_fine * _pixel_cost(
            fbuf, fnb, (yy + fpad) * fwp + xx + fpad, frow_off, sq)
    return c


@njit(cache=True, parallel=True, fastmath=STRICT_FASTMATH, nogil=True)
def _cost_kernel(ref, ref_hw, ref_pad, row_off_ref, neigh, neigh_pad, neigh_hw, neigh_wp,
                 row_off_nb, Hs, l_ref, f_ref, l_nb, f_nb, k_du, bilinear, invalid,
                 w_fine, fref, fref_pad, frow_off_ref, fneigh, fneigh_pad, fneigh_wp, frow_off_nb,
                 occ, n_pre, colour, cpad, offsets, inv_gamma, weighted):
    """(H, W, L + 1) cost volume; see :func:`cost_volume` (parallel over rows).

    With ``w_fine > 0`` every pixel cost is ``(1 - w) c + w c_fine``, ``c_fine`` Eq. (3) on the
    second (fine) descriptor set ``f*`` read at the same neighbour pixel (two-scale data term),
    or, with ``n_pre > 0``, on the first ``n_pre`` histograms of the main set (``f*`` unused).
    With ``weighted``, each pixel's histograms are weighted by the adaptive support weights of
    :func:`.support.pixel_weights` (``colour`` padded by ``cpad``, the histogram ``offsets``
    (S, 3), ``inv_gamma``), the prefix fine term mixed in, so one weighted sum is the cost.
    With ``occ >= 0`` a label costs ``min(mean, min + occ)`` over the neighbours that see it
    (occlusion margin); ``occ < 0``: the mean.
    """
    Hh = ref_hw[0]
    Ww = ref_hw[1]
    Wpr = Ww + 2 * ref_pad
    J = Hs.shape[0]
    L = Hs.shape[1]
    S = row_off_ref.shape[0]
    Sf = frow_off_ref.shape[0]
    fine = w_fine > 0 and n_pre <= 0
    mix = w_fine > 0 and n_pre > 0
    Wpf = Ww + 2 * fref_pad
    D = np.empty((Hh, Ww, L + 1), dtype=np.float32)
    for y in prange(Hh):
        rbuf = np.empty((S, 8), dtype=np.float32)
        fbuf = np.empty((Sf, 8), dtype=np.float32)
        sq = np.empty(max(S, Sf), dtype=np.float32)
        wb = np.empty(S, dtype=np.float32)
        acc = np.empty(L, dtype=np.float32)
        cnt = np.empty(L, dtype=np.int32)
        mn = np.empty(L, dtype=np.float32)
        mx = np.empty(4, dtype=np.int64)   # memo of the previous label's 4 corners
        my = np.empty(4, dtype=np.int64)
        mc = np.empty(4, dtype=np.float32)
        cx = np.empty(4, dtype=np.int64)
        cy = np.empty(4, dtype=np.int64)
        cc = np.empty(4, dtype=np.float32)
        for x in range(Ww):
            b0 = (y + ref_pad) * Wpr + x + ref_pad
            for s in range(S):
                r = np.uint64(b0 + row_off_ref[s])
                for o in range(8):
                    rbuf[s, o] = ref[r, o]
            if fine:
                bf = (y + fref_pad) * Wpf + x + fref_pad
                for s in range(Sf):
                    r = np.uint64(bf + frow_off_ref[s])
                    for o in range(8):
                        fbuf[s, o] = fref[r, o]
            if weighted:
                # (1 - w) sum_s a_s d_s + w sum_{s < n} b_s d_s = sum_s c_s d_s: one weighted sum
                pixel_weights(colour, cpad, y, x, offsets, inv_gamma, n_pre if mix else 0, w_fine, wb)
            lp = l_ref[0] * x + l_ref[1] * y + l_ref[2]
            for k in range(L):
                acc[k] = 0.0
                cnt[k] = 0
                mn[k] = invalid
            for j in range(J):
                nb = neigh[j]
                fnb = fneigh[j]
                hj = neigh_hw[j, 0]
                wj = neigh_hw[j, 1]
                pad = neigh_pad[j]
                wp = neigh_wp[j]
                fpad = fneigh_pad[j]
                fwp = fneigh_wp[j]
                for i in range(4):
                    mx[i] = -1 << 40
                    my[i] = -1 << 40
                for k in range(L):
                    if lp * f_ref[k] <= 0.0:
                        continue
                    h = Hs[j, k]
                    qz = h[2, 0] * x + h[2, 1] * y + h[2, 2]
                    if abs(qz) < 1e-12:
                        continue
                    qx = (h[0, 0] * x + h[0, 1] * y + h[0, 2]) / qz
                    qy = (h[1, 0] * x + h[1, 1] * y + h[1, 2]) / qz
                    if not (qx >= 0.0 and qx <= wj - 1 and qy >= 0.0 and qy <= hj - 1):
                        continue
                    if (l_nb[j, 0] * qx + l_nb[j, 1] * qy + l_nb[j, 2]) * f_nb[j, k] <= 0.0:
                        continue
                    if bilinear:
                        x0 = min(int(math.floor(qx)), wj - 2)
                        y0 = min(int(math.floor(qy)), hj - 2)
                        fx = np.float32(qx - x0)
                        fy = np.float32(qy - y0)
                        c = np.float32(0.0)
                        for i in range(4):
                            xx = x0 + (i & 1)
                            yy = y0 + (i >> 1)
                            cx[i] = xx
                            cy[i] = yy
                            v = np.float32(-1.0)
                            for m in range(4):
                                if mx[m] == xx and my[m] == yy:
                                    v = mc[m]
                            if v < 0.0:
                                v = _neighbour_cost(rbuf, fbuf, nb, fnb, xx, yy, pad, wp, fpad, fwp,
                                                    row_off_nb[j], frow_off_nb[j], w_fine, fine, n_pre, sq,
                                                    wb, weighted)
                            cc[i] = v
                        for i in range(4):
                            mx[i] = cx[i]
                            my[i] = cy[i]
                            mc[i] = cc[i]
                        c = ((1 - fx) * (1 - fy) * cc[0] + fx * (1 - fy) * cc[1]
                             + (1 - fx) * fy * cc[2] + fx * fy * cc[3])
                    else:
                        xi = int(qx + 0.5)
                        yi = int(qy + 0.5)
                        if mx[0] == xi and my[0] == yi:
                            c = mc[0]
                        else:
                            c = _neighbour_cost(rbuf, fbuf, nb, fnb, xi, yi, pad, wp, fpad, fwp,
                                                row_off_nb[j], frow_off_nb[j], w_fine, fine, n_pre, sq,
                                                wb, weighted)
                            mx[0] = xi
                            my[0] = yi
                            mc[0] = c
                    acc[k] += c
                    cnt[k] += 1
                    if c < mn[k]:
                        mn[k] = c
            for k in range(L):
                if cnt[k] > 0:
                    v = acc[k] / cnt[k]
                    if occ >= 0.0 and mn[k] + occ < v:
                        v = mn[k] + occ
                    D[y, x, k] = v
                else:
                    D[y, x, k] = invalid
            D[y, x, L] = k_du
    return D


def _descriptor_set(ref: DaisyMaps, neighbours: list) -> tuple:
    """One descriptor set as the cost kernel reads it: ``(ref rows, ref row offsets, neighbour
    rows (tuple), neighbour row offsets (J, S), padded widths (J,), pads (J,))``; the
    neighbours must use the reference's DAISY layout."""
    for nb in neighbours:
        if nb.layers.shape[0] != ref.layers.shape[0] or nb.layers.shape[3] != ref.layers.shape[3] \
                or not np.array_equal(nb.offsets, ref.offsets):
            raise ValueError("neighbour descriptors must use the reference's DAISY layout")
    ref_rows, ref_off, _ = _rows(ref)
    nb_rows = [_rows(nb) for nb in neighbours]
    return (ref_rows, ref_off, tuple(r for r, _, _ in nb_rows),
            np.array([o for _, o, _ in nb_rows], dtype=np.int64).reshape(len(neighbours), -1),
            np.array([wp for _, _, wp in nb_rows], dtype=np.int64),
            np.array([nb.pad for nb in neighbours], dtype=np.int64))


def _rows(maps: DaisyMaps) -> tuple[np.ndarray, np.ndarray, int]:
    """Layers as (rows, 8) and the row offset of each histogram, plus the padded width."""
    n_lev, hp, wp, O = maps.layers.shape
    if O != 8:
        raise ValueError(f"the cost kernel is specialised for 8 orientations, got {O}")
    off = np.array([(lv * hp + dy) * wp + dx for lv, dy, dx in maps.offsets], dtype=np.int64)
    return np.ascontiguousarray(maps.layers, dtype=np.float32).reshape(-1, 8), off, wp


def cost_volume(ref: DaisyMaps, neighbours: list, homographies: np.ndarray, ref_geometry,
                neighbour_geometries: list, heights: np.ndarray, K_du: float,
                sampling: str = "nearest", fine: tuple | None = None,
                fine_weight: float = 0.0, occlusion_margin: float | None = None,
                fine_prefix: int = 0, support=None) -> np.ndarray:
    """Data cost ``D_p(l)`` of Eq. (3) for every reference pixel and label, plus the unknown.

    Parameters
    ----------
    ref : DaisyMaps
        Descriptors of the reference image (H, W).
    neighbours : list of DaisyMaps
        Descriptors of each neighbour image (same DAISY layout as ``ref``).
    homographies : (J, L, 3, 3) array
        ``H_ij^{h_k}`` (:func:`label_homographies`).
    ref_geometry, neighbour_geometries : objects with ``v, l, alpha``
        :class:`crowdheads.rig.CameraGeometry` of the reference and of each neighbour.
    heights : (L,) array
        Label heights, metres.
    K_du : float
        Data cost of the unknown label.
    sampling : {"nearest", "bilinear"}
        How Eq. (3) is read at the non-integer point ``H p`` (module docstring).
    fine : (DaisyMaps, list of DaisyMaps), optional
        A second, finer descriptor set of the reference and the neighbours (same images):
        with ``fine_weight = w > 0`` each pixel cost is ``(1 - w) c + w c_fine``, both read at
        the same neighbour pixel in one pass (the two-scale data term,
        :class:`crowdheads.config.HeightmapParams` ``fine_weight``).
    fine_weight : float
        ``w`` in ``[0, 1]``; 0 ignores ``fine``, ``> 0`` needs it (or ``fine_prefix``).
    fine_prefix : int
        ``n > 0``: the fine descriptor is the first ``n`` histograms of ``ref`` / ``neighbours``
        (``fine`` is then not needed and ignored).  This is the case of the default layouts:
        the fine layout (half the radius, one ring) of a 2-ring layout with an even radius has
        the centre and first ring of the main one, same positions and smoothing
        (:func:`crowdheads.heightmap.daisy.prefix_histograms`), so its distances are computed
        once (the same sums in the same order: the costs equal those of a separate fine set
        except within a few pixels of the image borders, where the two paddings differ).
    occlusion_margin : float or None
        ``tau >= 0``: a label costs ``min(mean_j D^j, min_j D^j + tau)`` over the neighbours
        ``j`` that see the point (an extension of the paper: a head hidden in one neighbour
        costs at most ``tau`` more than in the other; :class:`crowdheads.config.HeightmapParams`
        ``occlusion_margin``); None: the mean of Eq. (3) (the paper).
    support : crowdheads.heightmap.support.SupportColour, optional
        Adaptive support weights of the reference histograms (:mod:`.support`): Eq. (3)'s
        mean over the histograms becomes the weighted sum with the weights of
        :func:`crowdheads.heightmap.support.support_weights` (the prefix fine term weighted
        the same way over its histograms; a separate fine set stays unweighted).  None: the
        plain mean (the paper).

    Returns
    -------
    D : (H, W, L + 1) float32
        Mean DAISY dissimilarity over the neighbours that see the point (or the occlusion
        margin's ``min(mean, min + tau)``; :data:`INVALID_COST` if none); column ``L`` is
        ``K_du``.

    Examples
    --------
    The rule of ``occlusion_margin`` on the costs of two neighbours, 0.30 (it sees the head)
    and 0.90 (the head is hidden behind another one): the mean is 0.60; with ``tau = 0.1``,
    ``min(0.60, 0.30 + 0.10) = 0.40``; a pixel both neighbours match equally keeps its mean.

    >>> c = np.array([[0.30, 0.90], [0.50, 0.52]])
    >>> np.minimum(c.mean(axis=1), c.min(axis=1) + 0.1).round(2).tolist()
    [0.4, 0.51]
    """
    if sampling not in ("bilinear", "nearest"):
        raise ValueError(f"sampling must be 'bilinear' or 'nearest', got {sampling!r}")
    J = len(neighbours)
    Hs = np.ascontiguousarray(homographies, dtype=np.float64)
    if Hs.shape[:2] != (J, len(heights)):
        raise ValueError(f"homographies have shape {Hs.shape}, expected ({J}, {len(heights)}, 3, 3)")
    ref_rows, ref_off, neigh, row_off_nb, neigh_wp, neigh_pad = _descriptor_set(ref, neighbours)
    neigh_hw = np.array([nb.shape for nb in neighbours], dtype=np.int64)
    l_ref, f_ref = visibility_factors(ref_geometry, heights)
    lf = [visibility_factors(g, heights) for g in neighbour_geometries]
    l_nb = np.array([a for a, _ in lf], dtype=np.float64).reshape(J, 3)
    f_nb = np.array([b for _, b in lf], dtype=np.float64).reshape(J, len(heights))
    w = float(fine_weight)
    if not 0.0 <= w <= 1.0:
        raise ValueError(f"fine_weight must be in [0, 1], got {fine_weight}")
    occ = -1.0 if occlusion_margin is None else float(occlusion_margin)
    if occlusion_margin is not None and not occ >= 0.0:
        raise ValueError(f"occlusion_margin must be >= 0 or None, got {occlusion_margin}")
    n_pre = int(fine_prefix)
    if n_pre < 0 or n_pre > len(ref.offsets):
        raise ValueError(f"fine_prefix must be in [0, {len(ref.offsets)}], got {fine_prefix}")
    if support is not None:
        colour, cpad, inv_g = support.colour, int(support.pad), np.float32(1.0 / support.gamma)
        H, W = ref.shape
        if colour.shape[:2] != (H + 2 * cpad, W + 2 * cpad) or cpad < np.abs(ref.offsets[:, 1:]).max():
            raise ValueError(f"support colour is {colour.shape[:2]} padded by {cpad}, expected the "
                             f"reference image {(H, W)} padded by the descriptor radius "
                             "(crowdheads.heightmap.support.support_colour)")
    else:   # typed placeholder (never read)
        colour, cpad, inv_g = np.zeros((1, 1, 1), np.float32), 0, np.float32(1.0)
    if w > 0 and n_pre == 0:
        if fine is None:
            raise ValueError("fine_weight > 0 needs the fine descriptors (fine=(ref, [neighbours]))")
        fref, fnbs = fine
        if (len(fnbs) != J or fref.shape != ref.shape
                or any(a.shape != b.shape for a, b in zip(fnbs, neighbours))):
            raise ValueError("fine descriptors must cover the reference and every neighbour, "
                             "same image sizes")
        f_rows, f_off, fneigh, frow_off_nb, fneigh_wp, fneigh_pad = _descriptor_set(fref, fnbs)
        fpad = int(fref.pad)
    else:   # typed placeholders (never read)
        f_rows, f_off, fpad = ref_rows[:1], ref_off[:1], 0
        fneigh, frow_off_nb = tuple(r[:1] for r in neigh), row_off_nb[:, :1].copy()
        fneigh_wp, fneigh_pad = neigh_wp, neigh_pad
    return run_vectorized(_cost_kernel, ref_rows, np.array(ref.shape, dtype=np.int64), int(ref.pad),
                          ref_off, neigh, neigh_pad, neigh_hw, neigh_wp, row_off_nb, Hs, l_ref, f_ref,
                          l_nb, f_nb, np.float32(K_du), sampling == "bilinear",
                          np.float32(INVALID_COST), np.float32(w), f_rows, fpad, f_off, fneigh,
                          fneigh_pad, fneigh_wp, frow_off_nb, np.float32(occ), n_pre,
                          np.ascontiguousarray(colour, np.float32), cpad,
                          np.ascontiguousarray(ref.offsets, np.int64), inv_g, support is not None,
                          loop=False)


def cost_volume_reference(ref_desc: np.ndarray, neigh_descs: list, homographies: np.ndarray,
                          visible: np.ndarray, K_du: float,
                          occlusion_margin: float | None = None,
                          support: np.ndarray | None = None) -> np.ndarray:
    """Slow pure-numpy Eq. (3) with nearest sampling on full descriptors, for tests.

    Parameters
    ----------
    ref_desc : (H, W, S * O) array
    neigh_descs : list of (H_j, W_j, S * O) arrays
    homographies : (J, L, 3, 3)
    visible : (J, L, H, W) bool
        Whether neighbour ``j`` sees pixel ``p`` at label ``k`` (besides the image bounds).
    K_du : float
    occlusion_margin : float or None
        As in :func:`cost_volume`.
    support : (H, W, S) array, optional
        Weights of the histograms (the weighted sum instead of the mean).

    Returns
    -------
    (H, W, L + 1) float64
    """
    H, W, DS = ref_desc.shape
    O = 8
    S = DS // O
    J, L = homographies.shape[:2]
    ys, xs = np.mgrid[0:H, 0:W]
    pts = np.stack([xs.ravel(), ys.ravel(), np.ones(H * W)], 1).astype(np.float64)
    acc = np.zeros((H * W, L))
    cnt = np.zeros((H * W, L))
    mn = np.full((H * W, L), np.inf)
    for j in range(J):
        hj, wj = neigh_descs[j].shape[:2]
        for k in range(L):
            q = pts @ homographies[j, k].T
            qx, qy = q[:, 0] / q[:, 2], q[:, 1] / q[:, 2]
            ok = (qx >= 0) & (qx <= wj - 1) & (qy >= 0) & (qy <= hj - 1) & visible[j, k].ravel()
            xi = np.floor(qx[ok] + 0.5).astype(int)
            yi = np.floor(qy[ok] + 0.5).astype(int)
            a = ref_desc.reshape(-1, S, O)[ok]
            b = neigh_descs[j][yi, xi].reshape(-1, S, O)
            d = np.linalg.norm(a - b, axis=2)
            c = d.mean(axis=1) if support is None else (d * support.reshape(-1, S)[ok]).sum(axis=1)
            acc[ok, k] += c
            cnt[ok, k] += 1
            mn[ok, k] = np.minimum(mn[ok, k], c)
    D = np.full((H * W, L + 1), INVALID_COST)
    m = cnt > 0
    v = acc[m] / cnt[m]
    if occlusion_margin is not None:
        v = np.minimum(v, mn[m] + occlusion_margin)
    D[:, :L][m] = v
    D[:, L] = K_du
    return D.reshape(H, W, L + 1)
