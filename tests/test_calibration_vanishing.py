"""Step 5: vertical vanishing point and ground vanishing line (crowdheads.calibration.vanishing)."""

import cv2
import numpy as np
import pytest

from crowdheads import camera as cm
from crowdheads.calibration.synthetic import synthetic_rig, synthetic_segments
from crowdheads.calibration.vanishing import (detect_segments, manual_vanishing, segment_residuals,
                                              static_background, vanishing_geometry)
from crowdheads.errors import UserError


def _angle(a, b):
    return np.degrees(np.arccos(np.clip(abs(a @ b) / np.linalg.norm(a) / np.linalg.norm(b), -1, 1)))


def _line_angle(l1, l2):
    d = abs(np.degrees(np.arctan2(l1[1], l1[0]) - np.arctan2(l2[1], l2[0]))) % 180
    return min(d, 180 - d)


@pytest.fixture(scope="module")
def rig():
    return synthetic_rig()


class TestSegmentResiduals:
    def test_hand_computed(self):
        # vertical segment x = 10 from y = 0 to 20; vanishing point at infinity along y -> 0
        seg = np.array([[10.0, 0.0, 10.0, 20.0]])
        r = segment_residuals(seg, np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]))
        assert r[0, 0] == pytest.approx(0.0)
        assert r[0, 1] == pytest.approx(10.0)          # horizontal VP: end point 10 px off


class TestVanishingGeometry:
    @pytest.mark.parametrize("cid", ["left", "center", "right"])
    def test_synthetic_segments_with_clutter(self, rig, cid):
        cams, _ = rig
        cam = cams[cid]
        segs = synthetic_segments(cam, n_per_direction=40, noise_px=0.3, n_outliers=60, seed=1)
        g = vanishing_geometry(segs, cam.K)
        v_t, l_t = cm.vertical_vanishing_point(cam), cm.vanishing_line(cam)
        assert _angle(g.up, cam.R[:, 2]) < 0.2            # vertical direction error, degrees
        assert g.up @ cam.R[:, 2] > 0                     # the sign of up
        assert v_t @ g.v > 0.99999                        # same unit vector, same sign
        assert _line_angle(g.l, l_t) < 0.2
        assert l_t @ g.l > 0.9999                         # sign: positive on the ground
        assert g.n_segments[0] >= 30
        assert np.all(g.residual_px[np.isfinite(g.residual_px)] < 1.0)

    def test_too_few_segments_raises_with_hint(self, rig):
        cams, _ = rig
        with pytest.raises(UserError, match="vertical_vp"):
            vanishing_geometry(np.zeros((2, 4)), cams["center"].K, camera="center")

    def test_no_vertical_structure_raises(self, rig):
        cams, _ = rig
        rng = np.random.default_rng(0)
        c = rng.uniform([0, 0], [959, 539], (40, 2))
        a = rng.uniform(-0.3, 0.3, 40)                       # nearly horizontal clutter only
        segs = np.column_stack([c - 20 * np.column_stack([np.cos(a), np.sin(a)]),
                                c + 20 * np.column_stack([np.cos(a), np.sin(a)])])
        with pytest.raises(UserError, match="vanishing point"):
            vanishing_geometry(segs, cams["center"].K, min_vertical=30, camera="center")


class TestManualVanishing:
    def test_matches_camera_conventions(self, rig):
        cams, _ = rig
        cam = cams["left"]
        v_t, l_t = cm.vertical_vanishing_point(cam), cm.vanishing_line(cam)
        p = v_t[:2] / v_t[2]
        g = manual_vanishing(cam.K, vertical_vp=p)                      # l derived from K
        np.testing.assert_allclose(g.v, v_t, atol=1e-9)
        np.testing.assert_allclose(g.l, l_t, atol=1e-9)
        g2 = manual_vanishing(cam.K, horizon=-3.0 * l_t)                # v derived, sign fixed
        np.testing.assert_allclose(g2.v, v_t, atol=1e-9)
        np.testing.assert_allclose(g2.l, l_t, atol=1e-9)
        g3 = manual_vanishing(cam.K, vertical_vp=-2 * v_t, horizon=l_t)
        np.testing.assert_allclose(g3.v, v_t, atol=1e-9)
        assert g3.source == "manual"
        # the homology built from them is the camera's
        a = cm.homology_alpha(cam, g.v, g.l)
        X = np.array([[1.0, 4.0, 0.0]])
        top = cm.apply_homography(cm.homology(g.v, g.l, a, 1.7), cam.project(X))
        np.testing.assert_allclose(top, cam.project(X + [0, 0, 1.7]), atol=1e-6)


class TestImages:
    def test_static_background_removes_a_moving_blob(self):
        frames = []
        for k in range(5):
            im = np.full((40, 60), 100, np.uint8)
            im[10:20, 5 + 10 * k: 12 + 10 * k] = 250
            frames.append(im)
        bg = static_background(frames)
        assert np.all(bg == 100)

    def test_detect_segments_on_drawn_lines(self):
        img = np.full((200, 300), 60, np.uint8)
        cv2.rectangle(img, (50, 40), (250, 160), 200, -1)
        segs = detect_segments(img, min_length=50)
        assert len(segs) >= 4
        L = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1])
        assert np.all(L >= 50)
        vert = segs[np.abs(segs[:, 2] - segs[:, 0]) < 2]
        assert np.any(np.abs(vert[:, 0] - 49.5) < 1.5) and np.any(np.abs(vert[:, 0] - 250.5) < 1.5)


class TestFuseVertical:
    def test_fused_frame_is_common_and_accurate(self, rig):
        from crowdheads.calibration.vanishing import from_up, fuse_vertical

        cams, ref = rig
        views, single = [], {}
        for k, c in enumerate(["center", "left", "right"]):
            cam = cams[c]
            segs = synthetic_segments(cam, n_per_direction=30, noise_px=0.4, n_outliers=60, seed=10 + k)
            single[c] = vanishing_geometry(segs, cam.K)
            Rc = cam.R @ cams[ref].R.T                        # reference frame -> camera c
            views.append((segs, cam.K, Rc))
        D, info = fuse_vertical(views, single[ref].directions)
        assert D.shape == (3, 3) and np.allclose(D @ D.T, np.eye(3), atol=1e-9)
        up_ref_true = cams[ref].R @ np.array([0.0, 0.0, 1.0])
        err = _angle(D[0], up_ref_true)
        assert err < 0.1
        assert D[0] @ up_ref_true > 0
        assert err <= max(_angle(single[c].up, cams[c].R[:, 2]) for c in single) + 1e-9
        assert all(info["views"][k]["n_segments"][0] >= 20 for k in range(3))
        sd = np.degrees(np.sqrt(np.trace(info["up_cov"]) / 2))       # predicted error, degrees
        assert 0.001 < sd < 0.2
        g = from_up(cams["left"].K, views[1][2] @ D[0])
        np.testing.assert_allclose(g.v, cm.vertical_vanishing_point(cams["left"]), atol=1e-3)
        assert g.l @ cm.vanishing_line(cams["left"]) > 0.9999
