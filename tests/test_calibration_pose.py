"""Step 3: relative pose from F, cheirality, laser scale (crowdheads.calibration.pose)."""

import numpy as np
import pytest

from crowdheads import camera as cm
from crowdheads.calibration.pose import (decompose_essential, essential_from_fundamental,
                                         metric_scale, parallax_angles, relative_pose,
                                         triangulate_pair)
from crowdheads.calibration.synthetic import synthetic_points, synthetic_rig
from crowdheads.errors import UserError


def _rel(ci, cj):
    R = cj.R @ ci.R.T
    return R, cj.t - R @ ci.t


def _rot_err(A, B):
    return np.degrees(np.arccos(np.clip((np.trace(A @ B.T) - 1) / 2, -1, 1)))


@pytest.fixture(scope="module")
def rig():
    cams, ref = synthetic_rig()
    return cams, ref, synthetic_points(cams, noise_px=0.0, n_outliers=0, seed=3)


class TestDecomposeEssential:
    def test_four_solutions_contain_the_truth(self):
        R = cm.look_at(np.eye(3), eye=(0, 0, 0), target=(0.3, 1.0, -0.2)).R
        t = np.array([0.6, -0.1, 0.2])
        tx = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
        sols = decompose_essential(tx @ R)
        assert len(sols) == 4
        tn = t / np.linalg.norm(t)
        assert any(_rot_err(Rs, R) < 1e-4 and np.allclose(ts, tn) for Rs, ts in sols)
        for Rs, ts in sols:
            assert np.linalg.det(Rs) == pytest.approx(1.0)
            assert np.linalg.norm(ts) == pytest.approx(1.0)

    def test_essential_singular_values(self):
        F = np.random.default_rng(0).normal(size=(3, 3))
        E = essential_from_fundamental(F, np.eye(3), np.eye(3))
        s = np.linalg.svd(E, compute_uv=False)
        np.testing.assert_allclose(s, [1, 1, 0], atol=1e-12)


class TestRelativePose:
    def test_recovers_rotation_and_direction(self, rig):
        cams, ref, sp = rig
        ci, cj = cams[ref], cams["right"]
        F = cm.fundamental_matrix(ci, cj)
        pose = relative_pose(F, ci.K, cj.K, sp.x[ref], sp.x["right"])
        Rt, tt = _rel(ci, cj)
        assert _rot_err(pose.R, Rt) < 1e-4
        np.testing.assert_allclose(pose.t, tt / np.linalg.norm(tt), atol=1e-6)
        assert pose.n_front == len(sp.kind)
        assert 5.0 < pose.parallax_deg < 60.0

    def test_metric_scale_and_triangulation(self, rig):
        cams, ref, sp = rig
        ci, cj = cams[ref], cams["left"]
        pose = relative_pose(cm.fundamental_matrix(ci, cj), ci.K, cj.K, sp.x[ref], sp.x["left"])
        D = float(np.linalg.norm(cj.center - ci.center))
        m = metric_scale(pose, D)
        assert np.linalg.norm(m.t) == pytest.approx(D)
        X = triangulate_pair(ci.K, cj.K, m.R, m.t, sp.x[ref][:20], sp.x["left"][:20])
        Xref = sp.X[:20] @ ci.R.T + ci.t            # truth in the reference camera frame
        np.testing.assert_allclose(X, Xref, atol=1e-6)
        with pytest.raises(UserError, match="positive distance"):
            metric_scale(pose, -1.0)

    def test_parallax_of_hand_case(self):
        # point at (0, 0, 1), second centre at (1, 0, 0): 45 degrees
        a = parallax_angles(np.array([[0.0, 0.0, 1.0]]), np.eye(3), np.array([-1.0, 0.0, 0.0]))
        assert a[0] == pytest.approx(45.0)

    def test_tiny_baseline_is_rejected(self, rig):
        cams, ref, sp = rig
        ci = cams[ref]
        cj = cm.look_at(ci.K, eye=ci.center + [0.01, 0, 0], target=(0.0, 5.0, 0.0), width=ci.width,
                        height=ci.height)
        F = cm.fundamental_matrix(ci, cj)
        with pytest.raises(UserError, match="too short|pure rotation"):
            relative_pose(F, ci.K, cj.K, ci.project(sp.X), cj.project(sp.X), pair="center-x")
