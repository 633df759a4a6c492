"""Tests of crowdheads.heightmap.trws (TRW-S, a third solver for Eq. 2)."""

import itertools

import numpy as np
import pytest

from crowdheads.heightmap.bp import bp_solve, energy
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

    def test_optimal_on_small_loopy_grids(self):
        """3 x 3 grids (with loops), 2 heights + unknown: the brute-force minimum."""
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
        assert E.min() <= Eb.min() * 1.01       # about as good as BP (usually lower)

    def test_stops_and_rejects_bad_edges(self):
        rng = np.random.default_rng(4)
        D = rng.random((6, 7, 5)).astype(np.float32)
        _, E, conv = trws_solve(D, _random_edges(rng, 6, 7), 0.3, 3.0, 1.0, 0.6, iterations=50)
        assert conv and len(E) < 50
        with pytest.raises(ValueError, match="edge arrays"):
            trws_solve(D, (np.zeros((2, 2)),) * 4, 0.3, 3.0, 1.0, 0.6)
