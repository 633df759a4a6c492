"""Tests of crowdheads.heightmap.icm (ICM baseline solver for Eq. 2)."""

import numpy as np
import pytest

from crowdheads.heightmap.bp import bp_solve, energy
from crowdheads.heightmap.icm import icm_solve, winner_take_all


def _problem(seed, H=8, W=9, L=6):
    rng = np.random.default_rng(seed)
    D = rng.random((H, W, L + 1)).astype(np.float32)
    edges = (rng.normal(0, 1.0, (H, W)).astype(np.float32),
             (rng.random((H, W)) * 0.2).astype(np.float32),
             rng.normal(0.8, 1.0, (H, W)).astype(np.float32),
             (rng.random((H, W)) * 0.2).astype(np.float32))
    return D, edges


class TestWinnerTakeAll:
    def test_hand_made(self):
        D = np.array([[[0.5, 0.2, 9.0], [0.9, 0.8, 9.0]]], np.float32)   # 1 x 2 pixels, L = 2
        np.testing.assert_array_equal(winner_take_all(D, 0.7), [[1, 2]])  # 0.8 >= K_du -> unknown


class TestIcmSolve:
    def test_energy_never_increases_and_is_reported(self):
        for seed in range(5):
            D, edges = _problem(seed)
            lab, E, conv = icm_solve(D, edges, 0.4, 3.0, 1.0, 0.6, iterations=50)
            assert np.all(np.diff(E) <= 1e-9)
            assert E[-1] == pytest.approx(energy(D, lab, edges, 0.4, 3.0, 1.0, 0.6))
            assert E[0] == pytest.approx(energy(D, winner_take_all(D, 0.6), edges, 0.4, 3.0, 1.0, 0.6))
            assert conv

    def test_result_is_a_local_minimum(self):
        """No single-pixel change lowers the energy of the converged labelling (brute force)."""
        D, edges = _problem(7, H=5, W=6, L=4)
        args = (0.5, 2.0, 0.8, 0.55)
        lab, E, conv = icm_solve(D, edges, *args, iterations=100)
        assert conv
        e0 = energy(D, lab, edges, *args)
        for y in range(5):
            for x in range(6):
                for a in range(5):
                    t = lab.copy()
                    t[y, x] = a
                    assert energy(D, t, edges, *args) >= e0 - 1e-6

    def test_bp_is_not_worse_than_icm_on_a_noisy_ramp(self):
        rng = np.random.default_rng(5)
        H, W, L = 30, 20, 12
        truth = (np.arange(H)[:, None] * -0.5 + 11).round().clip(0, L - 1).astype(int) * np.ones((1, W), int)
        D = rng.random((H, W, L + 1)).astype(np.float32) * 0.6
        D[np.arange(H)[:, None], np.arange(W)[None, :], truth] -= 0.3
        D = np.clip(D, 0, None)
        edges = (np.zeros((H, W), np.float32), np.zeros((H, W), np.float32),
                 np.full((H, W), 0.5, np.float32), np.zeros((H, W), np.float32))
        _, Eb, _, _ = bp_solve(D, edges, 0.3, 4.0, 4.0, 0.9, iterations=40)
        lab, Ei, _ = icm_solve(D, edges, 0.3, 4.0, 4.0, 0.9, iterations=40)
        assert Ei[-1] < Ei[0]              # ICM improves on winner-take-all ...
        assert Eb.min() <= Ei[-1] + 1e-6   # ... and BP does at least as well

    def test_init_and_errors(self):
        D, edges = _problem(3)
        start = np.full(D.shape[:2], D.shape[2] - 1, np.int32)      # all unknown
        lab, E, _ = icm_solve(D, edges, 0.4, 3.0, 1.0, 0.6, init=start)
        assert E[0] == pytest.approx(energy(D, start, edges, 0.4, 3.0, 1.0, 0.6))
        assert np.array_equal(start, np.full(D.shape[:2], D.shape[2] - 1))   # not modified
        with pytest.raises(ValueError, match="init"):
            icm_solve(D, edges, 0.4, 3.0, 1.0, 0.6, init=np.zeros((2, 2), np.int32))
        with pytest.raises(ValueError, match="edge arrays"):
            icm_solve(D, (np.zeros((2, 2)),) * 4, 0.4, 3.0, 1.0, 0.6)
