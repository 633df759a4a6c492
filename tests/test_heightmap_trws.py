"""Tests of crowdheads.heightmap.trws (TRW-S, a third solver for Eq. 2)."""

import itertools

import numpy as np
import pytest

from crowdheads.heightmap.bp import bp_solve, energy, pairwise_matrix
from crowdheads.heightmap.icm import icm_solve
from crowdheads.heightmap.trws import trws_solve


def _random_edges(rng, H, W, scale=1.0):
    return tuple(a.astype(np.float32) for a in (rng.normal(0, scale, (H, W)), rng.random((H, W)) * 0.2,
                                                rng.normal(0, scale, (H, W)), rng.random((H, W)) * 0.2))


def _brute_force(D, edges, lam, K, Kvu, Kdu):
    """Minimum of Eq. (2) over every labelling (numpy, vectorised over the labellings)."""
    H, W, L1 = D.shape
    L = L1 - 1
    labs = np.array(list(itertools.product(range(L1), repeat=H * W)), np.int64).reshape(-1, H, W)
    data = np.where(labs == L, Kdu, np.take_along_axis(
        np.broadcast_to(D.astype(np.float64), (len(labs), H, W, L1)), labs[..., None], 3)[..., 0])
    e = data.sum(axis=(1, 2))

    def V(a, b, m, g):
        v = np.minimum(np.abs(a - b - m) + g, K)
        v = np.where((a == L) | (b == L), Kvu, v)
        return np.where((a == L) & (b == L), 0.0, v)

    mr, gr, md, gd = (np.asarray(x, np.float64) for x in edges)
    e = e + lam * V(labs[:, :, :-1], labs[:, :, 1:], mr[:, :-1], gr[:, :-1]).sum(axis=(1, 2))
    e = e + lam * V(labs[:, :-1, :], labs[:, 1:, :], md[:-1, :], gd[:-1, :]).sum(axis=(1, 2))
    return float(e.min())


def test_brute_force_matches_the_energy():
    rng = np.random.default_rng(0)
    D = rng.random((2, 2, 3)).astype(np.float32)
    edges = _random_edges(rng, 2, 2)
    args = (0.5, 3.0, 0.8, 0.6)
    best = min(energy(D, np.array(lab, np.int32).reshape(2, 2), edges, *args)
               for lab in itertools.product(range(3), repeat=4))
    assert _brute_force(D, edges, *args) == pytest.approx(best, rel=1e-6)


def _trws_reference(D, edges, lam, K, Kvu, Kdu, iterations):
    """Dense O(L^2) TRW-S written from Kolmogorov (2006): raster order, gamma_p =
    1 / max(#forward, #backward edges), a backward then a forward pass per iteration, labels
    in the forward pass (ties to the unknown, else the lowest label).  Energies per iteration."""
    H, W, L1 = D.shape
    L = L1 - 1
    th = D.astype(np.float64).copy()
    th[..., L] = Kdu
    mr, gr, md, gd = (np.asarray(e, np.float64) for e in edges)
    # msg[q][p]: message from q to p, keyed by pixel tuples
    msg = {}
    nbrs = {}
    for y in range(H):
        for x in range(W):
            nbrs[(y, x)] = [(y + dy, x + dx) for dy, dx in ((0, -1), (-1, 0), (0, 1), (1, 0))
                            if 0 <= y + dy < H and 0 <= x + dx < W]
            for q in nbrs[(y, x)]:
                msg[(q, (y, x))] = np.zeros(L1)

    def V(p, q):   # lam V(l_p, l_q) as an (L1, L1) matrix, rows = p's label
        (y0, x0), (y1, x1) = p, q
        if (y1, x1) == (y0, x0 + 1):
            return lam * pairwise_matrix(L, mr[y0, x0], gr[y0, x0], K, Kvu)
        if (y1, x1) == (y0 + 1, x0):
            return lam * pairwise_matrix(L, md[y0, x0], gd[y0, x0], K, Kvu)
        return V(q, p).T

    order = [(y, x) for y in range(H) for x in range(W)]
    rank = {p: i for i, p in enumerate(order)}
    energies = []
    for _ in range(iterations):
        for fwd in (False, True):
            lab = {}
            for p in (order if fwd else order[::-1]):
                hat = th[p] + sum(msg[(q, p)] for q in nbrs[p])
                n_f = sum(rank[q] > rank[p] for q in nbrs[p])
                n_b = len(nbrs[p]) - n_f
                gamma = 1.0 / max(n_f, n_b, 1)
                if fwd:
                    c = th[p] + sum(msg[(q, p)] for q in nbrs[p] if rank[q] > rank[p]) \
                        + sum(V(q, p)[lab[q]] for q in nbrs[p] if rank[q] < rank[p])
                    best = c.min()
                    lab[p] = L if c[L] == best else int(np.argmin(c))
                for q in nbrs[p]:
                    if (rank[q] > rank[p]) == fwd:
                        m = (gamma * hat - msg[(q, p)])[:, None] + V(p, q)
                        m = m.min(axis=0)
                        msg[(p, q)] = m - m.min()
        labels = np.array([[lab[(y, x)] for x in range(W)] for y in range(H)], np.int32)
        energies.append(energy(D, labels, edges, lam, K, Kvu, Kdu))
    return labels, np.array(energies)


def test_reference_trws_is_exact_on_a_chain():
    rng = np.random.default_rng(5)
    D = rng.random((1, 4, 4)).astype(np.float32)
    edges = _random_edges(rng, 1, 4)
    args = (0.6, 2.0, 0.7, 0.5)
    _, E = _trws_reference(D, edges, *args, iterations=1)
    assert E[0] == pytest.approx(_brute_force(D, edges, *args), rel=1e-9)


class TestTrwsSolve:
    @pytest.mark.parametrize("transpose", [False, True])
    def test_one_iteration_is_exact_on_a_chain(self, transpose):
        """On a 1 x N (or N x 1) grid gamma = 1: one backward + forward pass is dynamic
        programming, the brute-force minimum of Eq. (2) (unknown label and truncation included)."""
        rng = np.random.default_rng(1)
        args = (0.7, 2.0, 0.5, 0.6)
        for _ in range(8):
            N, L = 5, 3
            D = rng.random((1, N, L + 1)).astype(np.float32)
            edges = (rng.normal(0, 1, (1, N)).astype(np.float32), (rng.random((1, N)) * 0.2).astype(np.float32),
                     np.zeros((1, N), np.float32), np.zeros((1, N), np.float32))
            if transpose:
                D = np.ascontiguousarray(D.transpose(1, 0, 2))
                edges = (edges[2].T.copy(), edges[3].T.copy(), edges[0].T.copy(), edges[1].T.copy())
            lab, E, _ = trws_solve(D, edges, *args, iterations=1)
            assert E[0] == pytest.approx(_brute_force(D, edges, *args), rel=1e-6)
            assert E[0] == pytest.approx(energy(D, lab, edges, *args), rel=1e-6)

    def test_equals_a_dense_reference_implementation(self):
        """Energies and labels of every iteration equal those of :func:`_trws_reference` on
        loopy grids (the reweighting gamma and the tie rule included)."""
        rng = np.random.default_rng(6)
        for H, W, L in ((4, 5, 3), (3, 6, 4), (5, 4, 2)):
            D = rng.random((H, W, L + 1)).astype(np.float32)
            edges = _random_edges(rng, H, W, scale=1.5)
            args = (0.4, 2.5, 0.6, 0.9)       # a mixed labelling, not all unknown
            seen = []
            trws_solve(D, edges, *args, iterations=4, change_tol=-1, energy_tol=-1,
                       callback=lambda it, lab, e: seen.append((lab.copy(), e)))
            lab_ref, E_ref = _trws_reference(D, edges, *args, iterations=4)
            assert len(np.unique(lab_ref)) >= 3
            np.testing.assert_allclose([e for _, e in seen], E_ref, rtol=1e-5)
            np.testing.assert_array_equal(seen[-1][0], lab_ref)

    def test_optimal_on_small_loopy_grids(self):
        """3 x 3 grids (with loops), 2 heights + unknown: the brute-force minimum on these
        instances (TRW-S is not exact on loopy grids in general)."""
        rng = np.random.default_rng(2)
        args = (0.5, 3.0, 0.8, 0.6)
        for _ in range(6):
            D = rng.random((3, 3, 3)).astype(np.float32)
            edges = _random_edges(rng, 3, 3)
            _, E, _ = trws_solve(D, edges, *args, iterations=20)
            assert E.min() == pytest.approx(_brute_force(D, edges, *args), rel=1e-6)

    def test_energies_are_those_of_the_labels_and_beat_icm(self):
        rng = np.random.default_rng(3)
        H, W, L = 14, 16, 7
        D = rng.random((H, W, L + 1)).astype(np.float32)
        edges = _random_edges(rng, H, W)
        args = (0.4, 3.0, 1.0, 0.6)
        seen = []
        lab, E, _ = trws_solve(D, edges, *args, iterations=15,
                               callback=lambda it, l, e: seen.append((l.copy(), e)))
        assert len(seen) == len(E) >= 2
        for l, e in seen:
            assert e == pytest.approx(energy(D, l, edges, *args), rel=1e-9)
        assert energy(D, lab, edges, *args) == pytest.approx(E.min())
        _, Ei, _ = icm_solve(D, edges, *args, iterations=50)
        _, Eb, _, _ = bp_solve(D, edges, *args, iterations=30)
        assert E.min() < Ei[-1]
        assert E.min() <= Eb.min() * 1.01       # within 1 % of BP on this instance

    def test_stops_and_rejects_bad_edges(self):
        rng = np.random.default_rng(4)
        D = rng.random((6, 7, 5)).astype(np.float32)
        _, E, conv = trws_solve(D, _random_edges(rng, 6, 7), 0.3, 3.0, 1.0, 0.6, iterations=50)
        assert conv and len(E) < 50
        with pytest.raises(ValueError, match="edge arrays"):
            trws_solve(D, (np.zeros((2, 2)),) * 4, 0.3, 3.0, 1.0, 0.6)

    def test_ties_go_to_the_unknown_label_as_in_bp(self):
        """A height as cheap as the unknown label loses to it (BP's rule)."""
        D = np.array([[[0.5, 0.8, 9.0], [0.2, 0.5, 9.0]]], np.float32)    # 1 x 2, L = 2
        z = np.zeros((1, 2), np.float32)
        lab, _, _ = trws_solve(D, (z, z, z, z), 0.0, 2.0, 1.0, 0.5, iterations=2)
        lab_bp, _, _, _ = bp_solve(D, (z, z, z, z), 0.0, 2.0, 1.0, 0.5, iterations=2)
        assert lab.tolist() == [[2, 0]] == lab_bp.tolist()
