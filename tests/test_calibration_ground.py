"""Step 6: camera-height labels, robust EM, ground homography (crowdheads.calibration.ground)."""

import numpy as np
import pytest

from crowdheads import camera as cm
from crowdheads.calibration.ground import (below_horizon, camera_height_labels,
                                           fit_ground_homography, identify_ground, robust_em)
from crowdheads.calibration.synthetic import synthetic_points, synthetic_rig
from crowdheads.errors import UserError


@pytest.fixture(scope="module")
def scene():
    cams, ref = synthetic_rig()
    sp = synthetic_points(cams, n_ground=300, n_person=300, n_facade=150, n_outliers=0,
                          noise_px=0.0, seed=5)
    return cams, ref, sp


def _rel(ci, cj):
    R = cj.R @ ci.R.T
    return R, cj.t - R @ ci.t


class TestBelowHorizon:
    def test_sign(self, scene):
        cams, ref, sp = scene
        c = cams[ref]
        l = cm.vanishing_line(c)
        assert below_horizon(c.project(np.array([[0.0, 5.0, 0.0]])), l)[0]
        far_up = c.project(np.array([[0.0, 200.0, 30.0]]))        # above the camera height
        assert not below_horizon(far_up, l)[0]


class TestCameraHeightLabels:
    def test_exact_geometry(self, scene):
        cams, ref, sp = scene
        ci, cj = cams[ref], cams["left"]
        R, t = _rel(ci, cj)
        keep = below_horizon(sp.x[ref], cm.vanishing_line(ci))
        h = camera_height_labels(sp.x[ref][keep], sp.x["left"][keep], cm.fundamental_matrix(ci, cj),
                                 cm.vertical_vanishing_point(ci), cm.vanishing_line(ci),
                                 cm.vertical_vanishing_point(cj), ci.K, cj.K, R, t)
        H = ci.center[2]
        # the label is the camera height above the point: H on the ground, H - z elsewhere
        np.testing.assert_allclose(h, H - sp.X[keep, 2], atol=1e-5)


class TestRobustEM:
    def test_finds_tight_cluster_among_outliers(self):
        rng = np.random.default_rng(0)
        y = np.concatenate([rng.normal(6.5, 0.03, 200), rng.normal(5.5, 0.5, 300),
                            rng.uniform(-5, 8, 200)])
        em = robust_em(y, 3)
        g = em.ground
        assert em.means[g] == pytest.approx(6.5, abs=0.01)
        assert em.sigmas[g] == pytest.approx(0.03, rel=0.25)
        assert em.weights.sum() == pytest.approx(1.0)
        assert em.resp.shape == (700, 4)
        np.testing.assert_allclose(em.resp.sum(axis=1), 1.0)
        assert em.resp[:200, g].mean() > 0.8 and em.resp[500:, g].mean() < 0.1

    def test_identify_ground_and_errors(self):
        rng = np.random.default_rng(1)
        lab = np.concatenate([rng.normal(7.0, 0.02, 100), rng.uniform(4, 7, 150), [np.nan] * 20])
        gc = identify_ground(lab)
        assert gc.camera_height == pytest.approx(7.0, abs=0.01)
        assert 90 <= gc.size <= 125
        assert not gc.mask[-20:].any()
        with pytest.raises(UserError, match="below the horizon"):
            identify_ground(np.full(30, np.nan), pair="center-left")


class TestFitGroundHomography:
    def test_equals_plane_homography(self, scene):
        cams, ref, sp = scene
        g = sp.kind == "ground"
        rng = np.random.default_rng(2)
        xi = sp.x[ref][g] + rng.normal(0, 0.3, (g.sum(), 2))
        xj = sp.x["right"][g] + rng.normal(0, 0.3, (g.sum(), 2))
        xj[:20] += 30.0                                              # outliers
        H, inl = fit_ground_homography(xi, xj, 1.0)
        Ht = cm.plane_homography(cams[ref], cams["right"], 0.0)
        e = np.linalg.norm(cm.apply_homography(H, sp.x[ref][g]) - cm.apply_homography(Ht, sp.x[ref][g]), axis=1)
        assert np.median(e) < 0.15 and e.max() < 1.0
        assert H[2, 2] == pytest.approx(1.0)
        assert not inl[:20].any() and inl[20:].mean() > 0.75     # one-sided transfer, noise in both views
        with pytest.raises(UserError, match="ground matches"):
            fit_ground_homography(xi[:5], xj[:5])
