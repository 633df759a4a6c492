"""The contrast-sensitive truncation K_pq (crowdheads.heightmap.contrast) and its effect on BP."""

import numpy as np
import pytest

from crowdheads.heightmap.bp import bp_solve, energy
from crowdheads.heightmap.contrast import colour_differences, edge_truncation


class TestColourDifferences:
    def test_black_white_is_100_lab_units(self):
        img = np.zeros((3, 4, 3), np.uint8)
        img[:, 2:] = 255
        d_right, d_down = colour_differences(img)
        # L* of black is 0 and of white 100, a* = b* = 0 for both
        np.testing.assert_allclose(d_right[:, 1], 100.0, atol=0.01)
        assert np.all(d_right[:, [0, 2, 3]] == 0)
        assert np.all(d_down == 0)
        assert d_right.dtype == np.float32 and d_right.shape == (3, 4)

    def test_grey_image_uses_100_times_grey(self):
        img = np.zeros((4, 2), np.float32)
        img[2:] = 0.25
        d_right, d_down = colour_differences(img)
        np.testing.assert_allclose(d_down[1], 25.0, rtol=1e-6)
        assert np.all(d_down[[0, 2, 3]] == 0) and np.all(d_right == 0)

    def test_colour_only_edge_is_seen(self):
        """Two colours of nearly equal lightness still differ in a*, b*."""
        img = np.zeros((2, 2, 3), np.uint8)
        img[:, 0] = (200, 40, 40)
        img[:, 1] = (40, 120, 40)
        d_right, _ = colour_differences(img)
        assert d_right[0, 0] > 50


class TestEdgeTruncation:
    def test_hand_computed(self):
        d = np.array([[0.0, 6 * np.log(2.0), 6 * np.log(4.0), 100.0]], np.float32)
        kr, kd = edge_truncation(d, 2 * d, 5.0, 0.5, 6.0)
        np.testing.assert_allclose(kr, [[5.0, 2.5, 1.25, 0.5]], rtol=1e-6)
        np.testing.assert_allclose(kd, [[5.0, 1.25, 0.5, 0.5]], rtol=1e-6)   # exp(-2d/6)
        assert kr.dtype == np.float32

    @pytest.mark.parametrize("sigma", [None, 0.0, -1.0])
    def test_off_is_the_papers_K(self, sigma):
        d = np.full((2, 3), 50.0, np.float32)
        kr, kd = edge_truncation(d, d, 3.0, 0.5, sigma)
        assert np.all(kr == 3.0) and np.all(kd == 3.0)

    def test_floor_never_exceeds_K(self):
        d = np.array([[0.0, 40.0]], np.float32)
        kr, _ = edge_truncation(d, d, 0.4, 0.5, 6.0)
        np.testing.assert_allclose(kr, [[0.4, 0.4]])


def _two_surfaces(colour_edge_at: int, per_edge: bool):
    """A row of 12 pixels: label 1 on the left, label 7 on the right, the data term unsure
    about the two pixels at the boundary; a colour edge between ``colour_edge_at - 1`` and
    ``colour_edge_at``."""
    W, L = 12, 9
    D = np.full((1, W, L + 1), 1.0, np.float32)
    D[0, :6, 1] = 0.1
    D[0, 6:, 7] = 0.1
    D[0, 5:7, :L] = 0.55        # the two boundary pixels: every height alike
    z = np.zeros((1, W), np.float32)
    edges = (z, z, z, z)
    K, K_min, lam, K_vu, K_du = 5.0, 0.5, 0.45, 0.8, 0.7
    if per_edge:
        d = np.zeros((1, W), np.float32)
        d[0, colour_edge_at - 1] = 40.0
        edges = edges + edge_truncation(d, np.zeros_like(d), K, K_min, 6.0)
    lab, E, _, _ = bp_solve(D, edges, lam, K, K_vu, K_du, iterations=30)
    return lab[0], L, energy(D, lab, edges, lam, K, K_vu, K_du)


class TestEffectOnBP:
    def test_papers_truncation_puts_an_unknown_moat_between_surfaces(self):
        lab, L, _ = _two_surfaces(6, per_edge=False)
        assert (lab == L).sum() >= 1          # a jump costs lam K > K_du + 2 lam K_vu - D
        assert lab[0] == 1 and lab[-1] == 7

    @pytest.mark.parametrize("edge", [5, 6, 7])
    def test_contrast_puts_the_jump_on_the_colour_edge(self, edge):
        lab, L, _ = _two_surfaces(edge, per_edge=True)
        assert not np.any(lab == L)           # no moat
        np.testing.assert_array_equal(lab[:edge], 1)
        np.testing.assert_array_equal(lab[edge:], 7)
