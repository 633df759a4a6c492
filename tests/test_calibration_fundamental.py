"""Step 2: F by MAGSAC++ and its inliers (crowdheads.calibration.fundamental)."""

import numpy as np
import pytest

from crowdheads import camera as cm
from crowdheads.calibration.fundamental import (estimate_fundamental, sampson_distance,
                                                symmetric_epipolar_distance)
from crowdheads.calibration.synthetic import synthetic_points, synthetic_rig
from crowdheads.errors import UserError


@pytest.fixture(scope="module")
def data():
    cams, ref = synthetic_rig()
    return cams, ref, synthetic_points(cams, noise_px=0.3, n_outliers=150, seed=2)


class TestSampsonDistance:
    def test_hand_computed(self):
        # F of a pure x translation with identity intrinsics: epipolar lines are rows
        F = np.array([[0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
        d = sampson_distance(F, np.array([[3.0, 4.0]]), np.array([[9.0, 6.0]]))
        # x_j^T F x_i = -6 + 4 = -2; gradient norm^2 = 1 + 1 -> |e| / sqrt(2)
        assert d[0] == pytest.approx(2.0 / np.sqrt(2.0))
        s = symmetric_epipolar_distance(F, np.array([[3.0, 4.0]]), np.array([[9.0, 6.0]]))
        assert s[0] == pytest.approx(2.0)


class TestEstimateFundamental:
    def test_recovers_epipolar_geometry_and_rejects_outliers(self, data):
        cams, ref, sp = data
        est = estimate_fundamental(sp.x[ref], sp.x["left"], threshold=1.0)
        Ft = cm.fundamental_matrix(cams[ref], cams["left"])
        good = sp.kind != "outlier"
        # exact projections lie on the estimated epipolar lines
        xi = cams[ref].project(sp.X[good])
        xj = cams["left"].project(sp.X[good])
        assert np.median(symmetric_epipolar_distance(est.F, xi, xj)) < 0.3
        assert np.linalg.norm(est.F) == pytest.approx(1.0)
        assert min(np.linalg.norm(est.F - Ft), np.linalg.norm(est.F + Ft)) < 0.05
        assert est.inliers[good].mean() > 0.95
        assert est.inliers[~good].mean() < 0.1
        assert est.sampson_rms < 0.6
        assert 0.0 < est.homography_fraction < 0.9

    def test_too_few_matches(self):
        with pytest.raises(UserError, match="only 10 matches.*more frames"):
            estimate_fundamental(np.zeros((10, 2)), np.zeros((10, 2)), pair="center-left")

    def test_pure_rotation_is_degenerate(self, data):
        cams, ref, sp = data
        c = cams[ref]
        Rz = cm.look_at(c.K, eye=c.center, target=c.center + np.array([3.0, 20.0, -6.0])).R
        rot = cm.Camera(c.K, Rz, -Rz @ c.center, c.width, c.height)        # same centre
        good = sp.kind != "outlier"
        xi = c.project(sp.X[good]) + np.random.default_rng(0).normal(0, 0.2, (good.sum(), 2))
        xj = rot.project(sp.X[good]) + np.random.default_rng(1).normal(0, 0.2, (good.sum(), 2))
        with pytest.raises(UserError, match="degenerate"):
            estimate_fundamental(xi, xj, pair="center-rot")
