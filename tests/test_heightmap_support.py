"""Tests of crowdheads.heightmap.support (adaptive support weights of the DAISY histograms)."""

import numpy as np
import pytest

from crowdheads.heightmap.daisy import DaisyParams, daisy_maps
from crowdheads.heightmap.support import reference_colour, support_weights


def _maps(img, radius=4):
    return daisy_maps(img, DaisyParams(radius=radius, rings=2))


class TestSupportWeights:
    def test_flat_image_gives_the_plain_mean(self):
        img = np.full((16, 24, 3), 90, np.uint8)
        w = support_weights(img, _maps(img), 3.0)
        assert w.shape == (16, 24, 17) and w.dtype == np.float32
        np.testing.assert_allclose(w, 1 / 17, rtol=1e-6)
        # the two-scale mix: (1 - 0.5) / 17 + 0.5 / 9 on the first 9, (1 - 0.5) / 17 on the rest
        m = support_weights(img, _maps(img), 3.0, n_pre=9, fine_weight=0.5)
        np.testing.assert_allclose(m[..., :9], 0.5 / 17 + 0.5 / 9, rtol=1e-6)
        np.testing.assert_allclose(m[..., 9:], 0.5 / 17, rtol=1e-6)
        np.testing.assert_allclose(m.sum(-1), 1.0, rtol=1e-6)

    def test_hand_computed_two_colours(self):
        """A left half L = 0 and a right half L = 100 (grey 0 | 1, an edge between columns 19
        and 20): 10 px from it every weight is 1 / 17; 4 px right of it, the histogram of ring 2
        at 180 deg (dx = -4) sits on column 20, whose smoothed L is ~69, and weighs
        exp(-|L(20) - L(24)| / gamma) times the histograms straight above and below the centre
        (dx = 0, on L = 100)."""
        img = np.zeros((20, 40), np.float32)
        img[:, 20:] = 1.0
        m = _maps(img)
        gamma = 20.0
        w = support_weights(img, m, gamma)
        dx = m.offsets[:, 2]
        p = w[10, 30]                                  # far from the edge: uniform
        np.testing.assert_allclose(p, 1 / 17, rtol=1e-5)
        q = w[10, 24]                                  # 4 px right of the edge, reaching 4 px left
        far = dx == -4                                 # column 20: L = 100 * (1 - Phi(-0.5)) ~ 69
        c = reference_colour(img)[10, :, 0]
        expect = np.exp(-abs(c[20] - c[24]) / gamma)
        ratio = q[far] / q[dx == 0].max()
        np.testing.assert_allclose(ratio, expect, rtol=1e-4)
        assert np.isclose(q.sum(), 1.0, atol=1e-6) and q[far].max() < q[dx == 0].min()

    def test_weights_fall_with_colour_difference(self):
        rng = np.random.default_rng(0)
        img = (rng.random((30, 30, 3)) * 255).astype(np.uint8)
        m = _maps(img)
        w = support_weights(img, m, 5.0)
        c = reference_colour(img)
        r = 4
        cp = np.pad(c, ((r, r), (r, r), (0, 0)), mode="symmetric")
        y, x = 15, 15
        d = np.array([np.linalg.norm(cp[r + y + dy, r + x + dx] - cp[r + y, r + x]) for _, dy, dx in m.offsets])
        order = np.argsort(d)
        assert np.all(np.diff(w[y, x][order]) <= 1e-7)
        np.testing.assert_allclose(w[y, x], np.exp(-d / 5.0) / np.exp(-d / 5.0).sum(), rtol=1e-4)

    def test_bad_input(self):
        img = np.zeros((10, 12), np.float32)
        m = _maps(img)
        with pytest.raises(ValueError, match="gamma"):
            support_weights(img, m, 0.0)
        with pytest.raises(ValueError, match="descriptors are"):
            support_weights(np.zeros((10, 13), np.float32), m, 3.0)
        with pytest.raises(ValueError, match="n_pre"):
            support_weights(img, m, 3.0, n_pre=18)
        with pytest.raises(ValueError, match="fine_weight"):
            support_weights(img, m, 3.0, n_pre=9, fine_weight=2.0)
        with pytest.raises(ValueError, match="RGB or"):
            reference_colour(np.zeros((4, 4, 2)))
