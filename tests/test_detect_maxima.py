"""Local maxima on the ground, clusters and detections (crowdheads.detect.maxima)."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from crowdheads.camera import intrinsics, look_at
from crowdheads.detect.maxima import (DetectParams, cluster_points, detect_heads, local_maxima,
                                      rasterize_max)
from crowdheads.rig import rig_from_cameras

# the clustering itself, without the head-size filters (min_score, min_head_px)
NOFILTER = DetectParams(min_score=0.0, min_head_px=0.0)


def make_rig(w=480, h=270, f=400.0):
    K = intrinsics(f, f, (w - 1) / 2, (h - 1) / 2)
    cams = {"left": look_at(K, (-8, -12, 6), (0, 4, 0), width=w, height=h),
            "center": look_at(K, (0, -14, 7), (0, 4, 0), width=w, height=h),
            "right": look_at(K, (8, -12, 6), (0, 4, 0), width=w, height=h)}
    return rig_from_cameras(cams, "center")


def render_heads(cam, people, r=0.11, shoulders=True):
    """True height map of the reference view: each person a head sphere (radius r, top at
    the person's height) and, optionally, a shoulder disc 0.25 m below the top (radius 0.22 m).
    """
    H, W = cam.height, cam.width
    yy, xx = np.mgrid[0:H, 0:W]
    pix = np.column_stack([xx.ravel(), yy.ravel()]).astype(float)
    d = cam.rays(pix)
    C = cam.center
    best = np.full(len(pix), np.inf)
    hz = np.full(len(pix), np.nan)
    for X, Y, Hh in people:
        c = np.array([X, Y, Hh - r])
        oc = C - c
        b = d @ oc
        disc = b * b - (oc @ oc - r * r)
        t = -b - np.sqrt(np.where(disc > 0, disc, 0))
        hit = (disc > 0) & (t > 0) & (t < best)
        best[hit], hz[hit] = t[hit], (C[2] + t * d[:, 2])[hit]
        if shoulders:  # horizontal disc
            zs = Hh - 0.25
            t = (zs - C[2]) / d[:, 2]
            P = C + t[:, None] * d
            hit = (t > 0) & (t < best) & (np.hypot(P[:, 0] - X, P[:, 1] - Y) < 0.22)
            best[hit], hz[hit] = t[hit], zs
    return hz.reshape(H, W).astype(np.float32)


class TestRasterizeMax:
    def test_keeps_the_highest_point_per_cell(self):
        xy = np.array([[0.01, 0.01], [0.02, 0.03], [0.12, 0.01]])
        grid, origin, ij = rasterize_max(xy, np.array([1.5, 1.7, 1.6]), 0.05, pad=0)
        assert grid.shape == (1, 3)
        np.testing.assert_allclose(grid[0], [1.7, -np.inf, 1.6])
        np.testing.assert_array_equal(ij, [[0, 0], [0, 0], [2, 0]])
        np.testing.assert_allclose(origin, [0.0, 0.0])


class TestLocalMaxima:
    def test_two_peaks_farther_than_the_radius(self):
        # two cones 0.40 m apart: two maxima at their tips
        g = np.mgrid[-0.5:0.9:0.01, -0.5:0.5:0.01].reshape(2, -1).T
        h = np.maximum(1.8 - np.hypot(*(g - [0, 0]).T), 1.75 - np.hypot(*(g - [0.4, 0]).T))
        peaks, ph = local_maxima(g, h, cell=0.05, radius=0.25)
        order = np.argsort(peaks[:, 0])
        np.testing.assert_allclose(peaks[order], [[0.0, 0.0], [0.4, 0.0]], atol=0.05)
        np.testing.assert_allclose(ph[order], [1.8, 1.75], atol=0.02)

    def test_peaks_closer_than_the_radius_merge(self):
        g = np.mgrid[-0.5:0.7:0.01, -0.5:0.5:0.01].reshape(2, -1).T
        h = np.maximum(1.8 - np.hypot(*(g - [0, 0]).T), 1.79 - np.hypot(*(g - [0.20, 0]).T))
        peaks, _ = local_maxima(g, h, cell=0.05, radius=0.25)
        assert len(peaks) == 1
        peaks, _ = local_maxima(g, h, cell=0.05, radius=0.10)  # a smaller one separates them
        assert len(peaks) == 2

    def test_a_plateau_is_one_maximum_at_its_centre(self):
        g = np.mgrid[0:1:0.01, 0:1:0.01].reshape(2, -1).T
        r = np.hypot(*(g - 0.5).T)
        h = np.where(r < 0.2, 1.70, 1.70 - (r - 0.2))  # a flat disc (quantised heights), sloping out
        peaks, ph = local_maxima(g, h, cell=0.05, radius=0.25)
        assert len(peaks) == 1
        np.testing.assert_allclose(peaks[0], [0.5, 0.5], atol=0.03)
        assert ph[0] == pytest.approx(1.70)

    def test_a_ring_plateau_gives_a_maximum_on_the_ring(self):
        g = np.mgrid[0:1:0.01, 0:1:0.01].reshape(2, -1).T
        r = np.hypot(*(g - 0.5).T)
        h = np.where(np.abs(r - 0.3) < 0.03, 1.70, 1.40)
        peaks, _ = local_maxima(g, h, cell=0.05, radius=0.25)
        ring = [abs(np.hypot(*(p - 0.5)) - 0.3) < 0.06 for p in peaks]
        assert any(ring)

    def test_empty(self):
        p, h = local_maxima(np.zeros((0, 2)), np.zeros(0))
        assert p.shape == (0, 2) and h.shape == (0,)


class TestClusterPoints:
    def test_nearest_peak(self):
        peaks = np.array([[0.0, 0.0], [1.0, 0.0]])
        lab = cluster_points(np.array([[0.1, 0.0], [0.6, 0.0], [0.4, 0.2], [5, 5]]), peaks)
        np.testing.assert_array_equal(lab, [0, 1, 0, 1])


class TestDetectHeads:
    @pytest.fixture(scope="class")
    def scene(self):
        rig = make_rig()
        rng = np.random.default_rng(3)
        # people on a jittered grid, at least 0.6 m apart
        gx, gy = np.meshgrid(np.arange(-3.5, 3.6, 1.0), np.arange(-1.0, 7.1, 1.0))
        xy = np.column_stack([gx.ravel(), gy.ravel()]) + rng.uniform(-0.2, 0.2, (gx.size, 2))
        people = np.column_stack([xy, rng.uniform(1.55, 1.95, len(xy))])
        return rig, people, render_heads(rig.ref.camera, people)

    def test_finds_every_head_near_its_position(self, scene):
        rig, people, hm = scene
        det = detect_heads(hm, rig.ref, NOFILTER, frame=7)
        assert list(det.columns) == ["frame", "x", "y", "height", "support", "score", "u", "v"]
        assert (det["frame"] == 7).all()
        d, idx = cKDTree(people[:, :2]).query(det[["x", "y"]].to_numpy())
        # one detection per person (heads are the only maxima), within 0.15 m of the head
        assert len(det) == len(people)
        assert len(np.unique(idx)) == len(people)
        assert np.percentile(d, 95) < 0.15
        # height is the head top within 3 cm (0.95 quantile of the head and shoulder pixels)
        assert np.median(np.abs(det["height"].to_numpy() - people[idx, 2])) < 0.03
        # u, v is the image of the head top
        uv = rig.ref.camera.project(np.column_stack([det[["x", "y", "height"]].to_numpy()]))
        np.testing.assert_allclose(det[["u", "v"]].to_numpy(), uv, atol=1e-6)

    def test_support_and_score(self, scene):
        rig, _, hm = scene
        det = detect_heads(hm, rig.ref, NOFILTER)
        assert det["support"].sum() == np.isfinite(hm).sum()
        assert ((det["score"] > 0) & (det["score"] < 1)).all()
        # the score is about metric area, so it does not depend on distance: far heads have
        # fewer pixels but similar scores
        far = det["y"] > 5
        near = det["y"] < 1
        assert det.loc[far, "support"].mean() < 0.7 * det.loc[near, "support"].mean()
        assert det.loc[far, "score"].mean() == pytest.approx(det.loc[near, "score"].mean(), rel=0.35)

    def test_min_support_and_min_score_filter(self, scene):
        rig, _, hm = scene
        det = detect_heads(hm, rig.ref, NOFILTER)
        k = int(det["support"].median())
        assert (detect_heads(hm, rig.ref, DetectParams(min_support=k, min_score=0.0))["support"] >= k).all()
        s = float(det["score"].median())
        assert len(detect_heads(hm, rig.ref, DetectParams(min_score=s))) < len(det)

    def test_resolution_independent(self, scene):
        _, people, _ = scene
        rig2 = make_rig(640, 360, 400.0 * 640 / 480)
        hm2 = render_heads(rig2.ref.camera, people)
        det = detect_heads(hm2, rig2.ref, NOFILTER)
        d, idx = cKDTree(people[:, :2]).query(det[["x", "y"]].to_numpy())
        assert len(det) == len(people) and len(np.unique(idx)) == len(people)
        assert np.percentile(d, 95) < 0.15

    def test_head_size_filters(self, scene):
        rig, people, hm = scene
        all_ = detect_heads(hm, rig.ref, NOFILTER)
        # min_score: a cluster with the frontal area of a 0.2 m head disc scores 0.386
        a = np.pi * 0.1 ** 2
        s = a / (a + DetectParams().score_area)
        det = detect_heads(hm, rig.ref, DetectParams(min_head_px=0.0, min_score=s))
        assert len(det) == (all_["score"] >= s).sum() < len(all_)
        # min_head_px: head width 0.2 f / depth in pixels, scaled to a 960-px-wide image
        cam = rig.ref.camera
        f = float(np.sqrt(abs(np.linalg.det(cam.K[:2, :2]))))
        px = 0.2 * f / cam.depth(all_[["x", "y", "height"]].to_numpy()) * 960 / hm.shape[1]
        t = float(np.median(px))
        det = detect_heads(hm, rig.ref, DetectParams(min_score=0.0, min_head_px=t))
        assert len(det) == (px >= t).sum() and 0 < len(det) < len(all_)
        with pytest.raises(ValueError):
            DetectParams(min_head_px=-1)
        with pytest.raises(ValueError):
            DetectParams(head_diameter=0)

    def test_empty_map(self, scene):
        rig, _, hm = scene
        det = detect_heads(np.full_like(hm, np.nan), rig.ref)
        assert len(det) == 0 and list(det.columns)[:3] == ["frame", "x", "y"]

    def test_bad_params(self):
        with pytest.raises(ValueError):
            DetectParams(cell=0)
        with pytest.raises(ValueError):
            DetectParams(height_quantile=2)
