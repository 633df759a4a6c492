"""Tests of crowdheads.heightmap.daisy (dense DAISY in compact form)."""

import numpy as np
import pytest
from skimage.feature import daisy as sk_daisy

from crowdheads.heightmap.daisy import (DaisyParams, daisy_maps, default_radius, expand,
                                        histogram_offsets, to_grey)


def _image(h=48, w=64, seed=0):
    rng = np.random.default_rng(seed)
    import cv2
    return cv2.GaussianBlur(rng.random((h, w)).astype(np.float32), (5, 5), 1.0)


class TestDaisyMaps:
    @pytest.mark.parametrize("p", [DaisyParams(), DaisyParams(radius=15, rings=3), DaisyParams(radius=6, rings=2),
                                   DaisyParams(radius=5, rings=1, histograms=4, orientations=8)])
    def test_equals_skimage_on_padded_image(self, p):
        img = _image()
        m = daisy_maps(img, p)
        full = expand(m)
        ref = sk_daisy(np.pad(img, p.radius, mode="symmetric"), step=1, radius=p.radius, rings=p.rings,
                       histograms=p.histograms, orientations=p.orientations, normalization="daisy")
        assert full.shape == ref.shape == (48, 64, p.n_histograms * p.orientations)
        np.testing.assert_allclose(full, ref, atol=2e-5)

    def test_layout_and_unit_histograms(self):
        p = DaisyParams(radius=6, rings=2)
        m = daisy_maps(_image(20, 30), p)
        # sigmas 1.5 (centre), 1.5 (ring 1), 3 (ring 2): two distinct levels
        assert m.layers.shape == (2, 20 + 12, 30 + 12, 8) and m.layers.dtype == np.float32
        assert m.offsets.shape == (17, 3) and m.shape == (20, 30) and m.pad == 6
        np.testing.assert_allclose(np.linalg.norm(m.layers, axis=-1), 1.0, atol=1e-5)
        # ring 1 of radius 3 at angle 0 is 3 px to the right, angle 90 deg 3 px down, both in
        # the centre's level; ring 2 (radius 6) in level 1
        assert tuple(m.offsets[1]) == (0, 0, 3) and tuple(m.offsets[3]) == (0, 3, 0)
        assert tuple(m.offsets[0]) == (0, 0, 0) and tuple(m.offsets[9]) == (1, 0, 6)
        assert (histogram_offsets(p)[:, 0] == [0] + [1] * 8 + [2] * 8).all()

    def test_gain_and_offset_invariance(self):
        img = _image()
        a = expand(daisy_maps(img))
        b = expand(daisy_maps(0.5 * img + 0.2))
        np.testing.assert_allclose(a, b, atol=1e-4)

    def test_rgb_uint8_input(self):
        rgb = (np.random.default_rng(1).random((30, 40, 3)) * 255).astype(np.uint8)
        g = to_grey(rgb)
        assert g.shape == (30, 40) and g.dtype == np.float32 and 0 <= g.min() and g.max() <= 1
        m = daisy_maps(rgb, DaisyParams(radius=4, rings=1))
        assert m.shape == (30, 40)


def test_histogram_offsets_count():
    p = DaisyParams(radius=15, rings=3, histograms=8)
    off = histogram_offsets(p)
    assert off.shape == (25, 3)
    r = np.hypot(off[1:, 1], off[1:, 2])
    np.testing.assert_allclose(r.reshape(3, 8).mean(1), [5, 10, 15], atol=0.5)


def test_default_radius_scales_with_width():
    assert default_radius(480) <= default_radius(960) < default_radius(1920)
