"""The ground plane of the metric reconstruction and the vertical it gives
(crowdheads.calibration.plane), and the first poses from the ground homography
(crowdheads.calibration.bootstrap)."""

import numpy as np
import pytest

from crowdheads import camera as cm
from crowdheads.calibration.bootstrap import (Candidate, agree, homography_candidates, pair_candidates,
                                              select_candidates)
from crowdheads.calibration.plane import ground_plane, plane_homography, plausible, transfer_errors
from crowdheads.calibration.synthetic import synthetic_points, synthetic_rig


def _rel(cams, ref, j):
    R = cams[j].R @ cams[ref].R.T
    return R, cams[j].t - R @ cams[ref].t


def _angle(a, b):
    return float(np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))))


@pytest.fixture(scope="module")
def scene():
    cams, ref = synthetic_rig()
    pts = synthetic_points(cams, n_ground=400, n_person=600, n_facade=300, n_outliers=150, noise_px=0.3)
    return cams, ref, pts


class TestPlausible:
    def test_ground_of_a_pitched_camera(self):
        cams, ref = synthetic_rig()
        up = cams[ref].R[:, 2]                       # world z in the reference camera frame
        h = cams[ref].center[2]
        R = [np.eye(3)] + [_rel(cams, ref, j)[0] for j in cams if j != ref]
        C = [np.zeros(3)] + [cams[ref].R @ (cams[j].center - cams[ref].center) for j in cams if j != ref]
        assert plausible(up, h, R, C)
        assert not plausible(up, -h, R, C)           # camera below the plane
        assert not plausible(-up, h, R, C)           # camera looking at the underside

    def test_a_facade_is_never_a_ground(self):
        cams, ref = synthetic_rig()
        R = [np.eye(3)] + [_rel(cams, ref, j)[0] for j in cams if j != ref]
        C = [np.zeros(3)] + [cams[ref].R @ (cams[j].center - cams[ref].center) for j in cams if j != ref]
        ci = cams[ref]
        # the facade y = 26 (normal towards the cameras: -y world) at distance 26 - C_y
        n_world = np.array([0.0, -1.0, 0.0])
        n = ci.R @ n_world
        d = 26.0 - ci.center[1]
        assert not plausible(n, d, R, C)


class TestTransfer:
    def test_ground_points_transfer_exactly(self, scene):
        cams, ref, pts = scene
        g = pts.kind == "ground"
        up = cams[ref].R[:, 2]
        h = cams[ref].center[2]
        for j in ("left", "right"):
            R, t = _rel(cams, ref, j)
            xi = cams[ref].project(pts.X[g])
            xj = cams[j].project(pts.X[g])
            e = transfer_errors(xi, xj, cams[ref].K, cams[j].K, R, t, up[None], np.array([h]))[:, 0]
            assert np.max(e) < 1e-6
            H = plane_homography(cams[ref].K, cams[j].K, R, t, up, h)
            Ht = cm.plane_homography(cams[ref], cams[j], 0.0)
            np.testing.assert_allclose(H / H[2, 2], Ht / Ht[2, 2], atol=1e-9)


class TestGroundPlane:
    def test_normal_and_height_from_noisy_matches(self, scene):
        cams, ref, pts = scene
        poses = {j: _rel(cams, ref, j) for j in ("left", "right")}
        xr = {j: pts.x[ref] for j in poses}
        xn = {j: pts.x[j] for j in poses}
        gp = ground_plane(xr, xn, {c: cams[c].K for c in cams}, poses, ref, threshold_px=1.5)
        assert gp is not None
        up = cams[ref].R[:, 2]
        assert _angle(gp.normal, up) < 0.15
        assert gp.height == pytest.approx(cams[ref].center[2], rel=0.01)
        ground = pts.kind == "ground"
        for j in poses:                               # the inliers are the ground matches
            assert np.mean(gp.inliers[j][ground]) > 0.9
            assert np.mean(gp.inliers[j][pts.kind == "facade"]) < 0.05
        assert 0 < gp.sigma_deg < 0.2 and gp.spread_m > 2.0

    def test_facades_and_people_only_give_no_ground(self, scene):
        cams, ref, pts = scene
        keep = (pts.kind == "facade")
        poses = {j: _rel(cams, ref, j) for j in ("left", "right")}
        gp = ground_plane({j: pts.x[ref][keep] for j in poses}, {j: pts.x[j][keep] for j in poses},
                          {c: cams[c].K for c in cams}, poses, ref, threshold_px=1.0)
        # the facades are planes, but none can be the ground of these cameras
        assert gp is None or _angle(gp.normal, cams[ref].R[:, 2]) < 5.0


class TestBootstrap:
    def test_homography_gives_the_pose_and_the_ground(self, scene):
        cams, ref, pts = scene
        g = pts.kind == "ground"
        j = "left"
        R, t = _rel(cams, ref, j)
        D = float(np.linalg.norm(cams[j].center - cams[ref].center))
        q = np.random.default_rng(0).uniform(0.3, 0.8, g.sum())
        cands, inl = homography_candidates(pts.x[ref][g], pts.x[j][g], q, cams[ref].K, cams[j].K, D)
        assert inl.mean() > 0.95
        assert len(cands) >= 1
        best = min(cands, key=lambda c: _angle(c.up, cams[ref].R[:, 2]))
        rot = np.degrees(np.arccos(np.clip((np.trace(best.R @ R.T) - 1) / 2, -1, 1)))
        assert rot < 0.5
        assert _angle(best.t, t) < 1.0 and np.linalg.norm(best.t) == pytest.approx(D)
        assert _angle(best.up, cams[ref].R[:, 2]) < 0.5
        assert best.height == pytest.approx(cams[ref].center[2], rel=0.03)

    def test_pair_candidates_include_the_fundamental_route(self, scene):
        cams, ref, pts = scene
        j = "right"
        D = float(np.linalg.norm(cams[j].center - cams[ref].center))
        ok = pts.kind != "outlier"
        cands, rep = pair_candidates(pts.x[ref], pts.x[j], np.full(len(pts.X), 0.5), cams[ref].K, cams[j].K, D)
        assert {c.source for c in cands} >= {"fundamental", "homography"}
        assert rep["fundamental"]["inliers"] > 0.8 * ok.sum()

    def test_selection_keeps_the_agreeing_grounds(self):
        up = np.array([0.0, -0.8, -0.6])
        def unit(v):
            return np.asarray(v, float) / np.linalg.norm(v)

        def good(s):                                  # within 1.2 degrees of each other
            return Candidate("homography", np.eye(3), np.array([1.0, 0, 0]), unit(up + [0.01 * s, 0, 0]), 6.0, 50)

        bad = Candidate("homography", np.eye(3), np.array([1.0, 0, 0]), unit([0.3, -0.7, -0.65]), 9.0, 400)
        chosen, rep = select_candidates({"a": [bad, good(1)], "b": [good(2), bad], "c": [good(0)]})
        assert all(c.height == 6.0 for c in chosen.values())
        assert rep == {"agreeing_pairs": 3, "pairs": 3}
        assert not agree(good(0), bad)
