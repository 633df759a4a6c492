"""Step 4: scale propagation and bundle adjustment (crowdheads.calibration.bundle)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from crowdheads.calibration.bundle import (_mixed_loss, bundle_adjust, propagate_scale,
                                           triangulate_tracks)
from crowdheads.calibration.matches import Tracks
from crowdheads.calibration.pose import RelativePose
from crowdheads.calibration.synthetic import synthetic_points, synthetic_rig
from crowdheads.errors import UserError

NB = ("left", "right")


def _rel(ci, cj):
    R = cj.R @ ci.R.T
    return R, cj.t - R @ ci.t


def _rot_err(A, B):
    return np.degrees(np.arccos(np.clip((np.trace(A @ B.T) - 1) / 2, -1, 1)))


def _tdir_err(a, b):
    return np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1)))


@pytest.fixture(scope="module")
def scene():
    cams, ref = synthetic_rig()
    sp = synthetic_points(cams, n_ground=250, n_person=300, n_facade=150, n_outliers=0,
                          noise_px=0.3, seed=4)
    ids = (ref,) + NB
    T = len(sp.kind)
    x = {c: sp.x[c].copy() for c in ids}
    rng = np.random.default_rng(1)
    x["left"][rng.random(T) < 0.3] = np.nan
    x["right"][rng.random(T) < 0.3] = np.nan
    tr = Tracks(ref, ids, x, np.zeros(T, int), np.ones(T, int), 1)
    inl = {j: tr.has(j) for j in NB}
    K = {c: cams[c].K for c in ids}
    D = {j: float(np.linalg.norm(cams[j].center - cams[ref].center)) for j in NB}
    # perturbed unit-baseline poses (as if from F): 0.3 deg rotation, 2 deg direction errors
    poses = {}
    for k, j in enumerate(NB):
        R, t = _rel(cams[ref], cams[j])
        dR = Rotation.from_rotvec(np.radians(0.3) * np.array([1.0, -0.5, 0.2]) / 1.14).as_matrix()
        tn = t / np.linalg.norm(t) + np.radians(2.0) * np.array([0.0, 0.7, 0.7]) * (1 if k else -1)
        poses[j] = RelativePose(dR @ R, tn / np.linalg.norm(tn))
    return cams, ref, tr, inl, K, D, poses


class TestMixedLoss:
    def test_values_and_derivatives(self):
        z = np.array([0.0, 3.0, 8.0, 4.0])
        rho = _mixed_loss(1, 1.0, "soft_l1")(z)
        np.testing.assert_allclose(rho[0], [0.0, 2.0, 4.0, 4.0])        # 2 (sqrt(1+z) - 1); prior z
        np.testing.assert_allclose(rho[1], [1.0, 0.5, 1 / 3, 1.0])
        h = _mixed_loss(0, 2.0, "huber")(np.array([1.0, 16.0]))
        np.testing.assert_allclose(h[0], [1.0, 4.0 * (2.0 * 2.0 - 1.0)])  # quadratic, then linear


class TestTriangulateTracks:
    def test_missing_views_are_ignored(self, scene):
        cams, ref, tr, *_ = scene
        P = [cams[c].P for c in tr.ids]
        xs = [np.array([cams[c].project(np.array([[1.0, 5.0, 1.5]]))[0], [np.nan, np.nan]])
              for c in tr.ids]
        xs[0][1] = cams[ref].project(np.array([[2.0, 3.0, 0.0]]))[0]
        xs[1][1] = cams["left"].project(np.array([[2.0, 3.0, 0.0]]))[0]
        X = triangulate_tracks(P, xs)
        np.testing.assert_allclose(X, [[1.0, 5.0, 1.5], [2.0, 3.0, 0.0]], atol=1e-8)


class TestPropagateScale:
    def test_second_neighbour_scale_from_triples(self, scene):
        cams, ref, tr, inl, K, D, _ = scene
        exact = {j: RelativePose(*_rel(cams[ref], cams[j])) for j in NB}
        unit = {j: RelativePose(p.R, p.t / np.linalg.norm(p.t)) for j, p in exact.items()}
        out, rep = propagate_scale(tr, inl, K, unit, D)
        assert rep.source["left"] == "laser" and rep.source["right"] == "triple:left"
        assert rep.n_triples["right"] > 100
        assert rep.laser_ratio["right"] == pytest.approx(1.0, abs=0.01)
        assert np.linalg.norm(out["right"].t) == pytest.approx(D["right"], rel=0.01)

    def test_no_baseline(self, scene):
        cams, ref, tr, inl, K, D, poses = scene
        with pytest.raises(UserError, match="baseline"):
            propagate_scale(tr, inl, K, poses, {})


class TestBundleAdjust:
    def test_recovers_poses(self, scene):
        cams, ref, tr, inl, K, D, poses = scene
        metric, _ = propagate_scale(tr, inl, K, poses, D)
        ba = bundle_adjust(tr, inl, K, metric, D, max_points=600)
        assert ba.rms_after < 0.5 < ba.rms_before
        for j in NB:
            R, t = ba.poses[j]
            Rt, tt = _rel(cams[ref], cams[j])
            assert _rot_err(R, Rt) < 0.03
            assert _tdir_err(t, tt) < 0.2
            assert np.linalg.norm(t) == pytest.approx(D[j], rel=0.002)
            assert _rot_err(metric[j].R, Rt) > 0.2          # the BA did the work
        assert ba.n_points <= 600 and ba.n_triples > 100

    def test_huber_loss_also_works(self, scene):
        cams, ref, tr, inl, K, D, poses = scene
        metric, _ = propagate_scale(tr, inl, K, poses, D)
        ba = bundle_adjust(tr, inl, K, metric, D, loss="huber", max_points=300)
        R, t = ba.poses["left"]
        assert _rot_err(R, _rel(cams[ref], cams["left"])[0]) < 0.05
