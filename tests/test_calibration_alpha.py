"""Step 7: Eq. (1) ground projections, alpha votes and LMedS (crowdheads.calibration.alpha)."""

import numpy as np
import pytest

from crowdheads import camera as cm
from crowdheads.calibration.alpha import (alpha_from_points, alpha_votes, ground_projection,
                                          lmeds_alpha, refine_alphas, transfer_errors)
from crowdheads.calibration.synthetic import synthetic_points, synthetic_rig
from crowdheads.errors import UserError


def _rel(ci, cj):
    R = cj.R @ ci.R.T
    return R, cj.t - R @ ci.t


@pytest.fixture(scope="module")
def scene():
    cams, ref = synthetic_rig()
    sp = synthetic_points(cams, n_ground=50, n_person=250, n_facade=80, n_outliers=0,
                          noise_px=0.0, seed=6)
    geo = {c: (cm.vertical_vanishing_point(cam), cm.vanishing_line(cam)) for c, cam in cams.items()}
    alpha = {c: cm.homology_alpha(cam) for c, cam in cams.items()}
    return cams, ref, sp, geo, alpha


class TestAlphaFromPoints:
    def test_inverts_the_homology(self, scene):
        cams, ref, sp, geo, alpha = scene
        cam = cams["left"]
        v, l = geo["left"]
        X0 = np.array([[0.0, 3.0, 0.0], [2.0, 8.0, 0.0]])
        Z = np.array([1.7, 0.6])
        a = alpha_from_points(cam.project(X0 + np.column_stack([0 * Z, 0 * Z, Z])), cam.project(X0), Z, v, l)
        np.testing.assert_allclose(a, alpha["left"], rtol=1e-9)


class TestGroundProjection:
    def test_exact_data_gives_the_foot_point(self, scene):
        cams, ref, sp, geo, alpha = scene
        ci, cj = cams[ref], cams["right"]
        p = sp.kind == "person"
        X = sp.X[p][:40]
        H0 = cm.plane_homography(ci, cj, 0.0)
        F = cm.fundamental_matrix(ci, cj)
        xi0, xj0, cost = ground_projection(ci.project(X), cj.project(X), H0, F, geo[ref][0], geo["right"][0])
        G = X * [1, 1, 0]
        np.testing.assert_allclose(xi0, ci.project(G), atol=1e-5)
        np.testing.assert_allclose(xj0, cj.project(G), atol=1e-5)
        assert np.all(cost < 1e-6)

    def test_matches_a_brute_force_search(self, scene):
        # the one-variable problem: minimum over the row y of the Eq. (1) cost, on noisy data
        cams, ref, sp, geo, alpha = scene
        ci, cj = cams[ref], cams["left"]
        X = sp.X[sp.kind == "person"][:3]
        rng = np.random.default_rng(0)
        xi = ci.project(X) + rng.normal(0, 1.0, (3, 2))
        xj = cj.project(X) + rng.normal(0, 1.0, (3, 2))
        H0 = cm.plane_homography(ci, cj, 0.0)
        F = cm.fundamental_matrix(ci, cj)
        vi, vj = geo[ref][0], geo["left"][0]
        xi0, _, _ = ground_projection(xi, xj, H0, F, vi, vj)
        Hinv = np.linalg.inv(H0)
        for k in range(3):
            r_i = np.cross(np.append(xi[k], 1), vi)
            r_j = np.cross(np.append(xj[k], 1), vj)
            ys = np.linspace(xi[k, 1], xi[k, 1] + 400, 40001)
            # the cost at every y of the grid at once (rows are points)
            p = np.column_stack([-(r_i[1] * ys + r_i[2]) / r_i[0], ys, np.ones_like(ys)])
            q = np.cross(p @ F.T, r_j)
            a, b = p @ H0.T, q @ Hinv.T
            cost = (np.sum((a[:, :2] / a[:, 2:] - q[:, :2] / q[:, 2:]) ** 2, axis=1)
                    + np.sum((b[:, :2] / b[:, 2:] - p[:, :2]) ** 2, axis=1))
            y_best = ys[np.argmin(cost)]
            assert xi0[k, 1] == pytest.approx(y_best, abs=0.05)


class TestVotesAndLMedS:
    def test_exact_votes(self, scene):
        cams, ref, sp, geo, alpha = scene
        ci, cj = cams[ref], cams["left"]
        R, t = _rel(ci, cj)
        nong = sp.kind != "ground"
        vt = alpha_votes(sp.x[ref][nong], sp.x["left"][nong], cm.plane_homography(ci, cj, 0.0),
                         cm.fundamental_matrix(ci, cj), *geo[ref], *geo["left"], ci.K, cj.K, R, t)
        assert len(vt) > 0.8 * nong.sum()
        np.testing.assert_allclose(vt.alpha_i, alpha[ref], rtol=1e-5)
        np.testing.assert_allclose(vt.alpha_j, alpha["left"], rtol=1e-5)
        np.testing.assert_allclose(vt.Z, sp.X[nong][vt.rows, 2], atol=1e-5)
        e2 = transfer_errors([alpha[ref]], [alpha["left"]], vt.Z, vt.xi, vt.xj,
                             cm.plane_homography(ci, cj, 0.0), *geo[ref], *geo["left"])
        assert e2.shape == (1, len(vt)) and e2.max() < 1e-6

    def test_lmeds_with_noise_and_outliers(self, scene):
        cams, ref, sp, geo, alpha = scene
        ci, cj = cams[ref], cams["right"]
        R, t = _rel(ci, cj)
        nong = np.flatnonzero(sp.kind != "ground")
        rng = np.random.default_rng(3)
        xi = sp.x[ref][nong] + rng.normal(0, 0.3, (nong.size, 2))
        xj = sp.x["right"][nong] + rng.normal(0, 0.3, (nong.size, 2))
        xj[:60] += rng.normal(0, 8.0, (60, 2))                 # gross errors
        H0 = cm.plane_homography(ci, cj, 0.0)
        vt = alpha_votes(xi, xj, H0, cm.fundamental_matrix(ci, cj), *geo[ref], *geo["right"],
                         ci.K, cj.K, R, t)
        est = lmeds_alpha(vt, H0, *geo[ref], *geo["right"])
        assert est.alpha_i == pytest.approx(alpha[ref], rel=0.02)
        assert est.alpha_j == pytest.approx(alpha["right"], rel=0.02)
        assert est.median_residual_px < 2.0
        a_i, a_j, rms = refine_alphas([("right", vt, est.inliers, H0, *geo["right"])], *geo[ref],
                                      est.alpha_i, {"right": est.alpha_j})
        assert a_i == pytest.approx(alpha[ref], rel=0.01)
        assert a_j["right"] == pytest.approx(alpha["right"], rel=0.01)
        assert rms < 2.0

    def test_too_few_votes(self, scene):
        cams, ref, sp, geo, alpha = scene
        ci, cj = cams[ref], cams["right"]
        R, t = _rel(ci, cj)
        g = np.flatnonzero(sp.kind == "ground")[:10]              # ground matches do not vote
        vt = alpha_votes(sp.x[ref][g], sp.x["right"][g], cm.plane_homography(ci, cj, 0.0),
                         cm.fundamental_matrix(ci, cj), *geo[ref], *geo["right"], ci.K, cj.K, R, t)
        assert len(vt) == 0
        with pytest.raises(UserError, match="vote"):
            lmeds_alpha(vt, np.eye(3), *geo[ref], *geo["right"], pair="center-right")
