"""Body check: the ground must be hidden below a head (crowdheads.detect.body)."""

import numpy as np
import pytest

from crowdheads.detect.body import body_samples, ground_seen_fraction
from crowdheads.detect.ground import head_pixels
from crowdheads.detect.maxima import DetectParams, detect_heads


def _load_helpers():
    """``make_rig`` and ``render_heads`` of test_detect_maxima (tests are not a package)."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("_maxima_helpers",
                                                  Path(__file__).with_name("test_detect_maxima.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.make_rig, mod.render_heads


make_rig, render_heads = _load_helpers()


class TestBodySamples:
    def test_midpoints_below_the_top(self):
        np.testing.assert_allclose(body_samples(1.2), np.arange(12) * 0.1 + 0.05)
        assert body_samples(0.1, 0.1).tolist() == [0.05]

    def test_bad(self):
        with pytest.raises(ValueError):
            body_samples(0.0)


class TestGroundSeenFraction:
    rig = make_rig()

    def _pixels(self, xy, zs):
        return [np.floor(head_pixels(self.rig.ref, xy, np.full(len(xy), z)) + 0.5).astype(int) for z in zs]

    def test_hand_made_evidence(self):
        """Mark exactly the pixels of the first k samples of one segment as ground: f = k / Z."""
        geom = self.rig.ref
        H, W = geom.camera.height, geom.camera.width
        xy = np.array([[0.0, 4.0], [2.0, 6.0]])
        zs = body_samples(1.2)
        G = np.ones((H, W), np.float32)
        px = self._pixels(xy[:1], zs)
        for p in px[:3]:
            G[p[0, 1], p[0, 0]] = 0.1
        # the segments are a few pixels apart: the second one may share no marked pixel
        f = ground_seen_fraction(geom, xy, G, body_top=1.2, ground_G=0.25)
        assert f.shape == (2,)
        distinct = len({(int(p[0, 0]), int(p[0, 1])) for p in px[:3]})
        n_hit = sum(1 for p in px if (int(p[0, 0]), int(p[0, 1])) in
                    {(int(q[0, 0]), int(q[0, 1])) for q in px[:3]})
        assert distinct >= 1
        assert f[0] == pytest.approx(n_hit / len(zs))
        assert f[1] == 0.0

    def test_all_ground_none_ground_and_unusable(self):
        geom = self.rig.ref
        H, W = geom.camera.height, geom.camera.width
        xy = np.array([[0.0, 4.0]])
        assert ground_seen_fraction(geom, xy, np.zeros((H, W))) == pytest.approx(1.0)
        assert ground_seen_fraction(geom, xy, np.ones((H, W))) == pytest.approx(0.0)
        assert np.isnan(ground_seen_fraction(geom, xy, np.full((H, W), np.inf)))[0]
        far = np.array([[0.0, 500.0], [300.0, 4.0]])   # behind the horizon / outside the image
        assert np.all(np.isnan(ground_seen_fraction(geom, far, np.zeros((H, W)))))
        assert ground_seen_fraction(geom, np.zeros((0, 2)), np.zeros((H, W))).shape == (0,)
        with pytest.raises(ValueError, match="ground_evidence"):
            ground_seen_fraction(geom, xy, np.zeros(5))


class TestDetectHeadsBodyCheck:
    rig = make_rig()

    def test_drops_a_head_floating_over_visible_ground(self):
        people = [(-1.5, 3.0, 1.75), (1.5, 5.0, 1.65)]
        cam = self.rig.ref.camera
        hm = render_heads(cam, people)
        H, W = hm.shape
        p = DetectParams(min_head_px=0.0)
        kept_all = detect_heads(hm, self.rig.ref, p)
        assert len(kept_all) == 2
        # ground seen everywhere except below the first person: only that one stands on something
        G = np.zeros((H, W), np.float32)
        zs = body_samples(p.body_top)
        for z in zs:
            q = np.floor(head_pixels(self.rig.ref, np.array(people[0][:2])[None], np.array([z])) + 0.5)
            u, v = int(q[0, 0]), int(q[0, 1])
            G[max(v - 3, 0):v + 4, max(u - 6, 0):u + 7] = 0.6
        det = detect_heads(hm, self.rig.ref, p, ground_evidence=G)
        assert len(det) == 1
        assert np.hypot(det.x[0] - people[0][0], det.y[0] - people[0][1]) < 0.2
        # no evidence, or the check off: both kept
        assert len(detect_heads(hm, self.rig.ref, p, ground_evidence=None)) == 2
        off = DetectParams(min_head_px=0.0, max_ground_seen=1.0)
        assert len(detect_heads(hm, self.rig.ref, off, ground_evidence=G)) == 2

    def test_bad_params(self):
        with pytest.raises(ValueError, match="max_ground_seen"):
            DetectParams(max_ground_seen=-0.1)
        with pytest.raises(ValueError, match="body_top"):
            DetectParams(body_top=0.0)


class TestTallClusters:
    """Clusters made of guard-band points (above h_max) are dropped (max_tall_fraction)."""

    rig = make_rig()

    def test_drops_a_cluster_above_h_max(self):
        people = [(-1.5, 3.0, 1.75), (1.5, 5.0, 1.65)]
        hm = render_heads(self.rig.ref.camera, people)
        p = DetectParams(min_head_px=0.0)
        assert len(detect_heads(hm, self.rig.ref, p, h_max=2.0)) == 2
        # lift the second person into the guard band (2.0 .. 2.2 m): a "facade"
        lifted = render_heads(self.rig.ref.camera, [people[0], (1.5, 5.0, 2.15)])
        det = detect_heads(lifted, self.rig.ref, p, h_max=2.0)
        assert len(det) == 1 and abs(det.x[0] - people[0][0]) < 0.2
        # without h_max, or with the check off, it stays
        assert len(detect_heads(lifted, self.rig.ref, p)) == 2
        off = DetectParams(min_head_px=0.0, max_tall_fraction=1.0)
        assert len(detect_heads(lifted, self.rig.ref, off, h_max=2.0)) == 2

    def test_a_few_points_above_are_tolerated(self):
        hm = render_heads(self.rig.ref.camera, [(0.0, 4.0, 1.95)], shoulders=True)
        p = DetectParams(min_head_px=0.0)
        # 2 % of the pixels of the head nudged above h_max = 1.95 (a ramp overshoot)
        lab = np.argwhere(np.isfinite(hm))
        k = max(1, len(lab) // 50)
        bumped = hm.copy()
        bumped[lab[:k, 0], lab[:k, 1]] = 1.975
        assert len(detect_heads(bumped, self.rig.ref, p, h_max=1.95)) == 1

    def test_bad_fraction(self):
        with pytest.raises(ValueError, match="max_tall_fraction"):
            DetectParams(max_tall_fraction=-1)


class TestBodyBand:
    """Pixels labelled in the body band (below h_min) are bodies: never projected as heads."""

    rig = make_rig()

    def test_body_band_pixels_are_ignored(self):
        people = [(-1.5, 3.0, 1.75), (1.5, 5.0, 1.65)]
        p = DetectParams(min_head_px=0.0)
        hm = render_heads(self.rig.ref.camera, people)
        # a "body" at 1.1 m where nobody's head is: without h_min it is a third head
        body = render_heads(self.rig.ref.camera, [(0.0, 8.0, 1.10)])
        both = np.where(np.isfinite(hm), hm, body)
        assert len(detect_heads(both, self.rig.ref, p)) == 3
        det = detect_heads(both, self.rig.ref, p, h_min=1.4)
        assert len(det) == 2
        assert sorted(np.round(det.x, 1).tolist()) == [-1.5, 1.5]
        # the same with already projected points
        from crowdheads.detect.ground import project_heightmap
        pts = project_heightmap(both, self.rig.ref)
        assert len(detect_heads(both, self.rig.ref, p, points=pts, h_min=1.4)) == 2
        # a short person's head (top 1.55 m, the lower part of the sphere below h_min) is kept
        low = render_heads(self.rig.ref.camera, [(0.0, 8.0, 1.55)])
        assert len(detect_heads(np.where(np.isfinite(hm), hm, low), self.rig.ref, p, h_min=1.4)) == 3
