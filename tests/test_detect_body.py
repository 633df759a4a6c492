"""Body check: the ground must be hidden below a head (crowdheads.detect.body)."""

import numpy as np
import pytest

from crowdheads.detect.body import body_evidence, body_samples, ground_seen_fraction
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
        with pytest.raises(ValueError, match="body_evidence"):
            DetectParams(body_evidence="max")


class TestFrameProcessorEvidence:
    """The pipeline hands the detector the ``(mean, min)`` pair from the mapper's cache."""

    def test_pair(self, monkeypatch):
        import dataclasses

        from crowdheads.pipeline import FrameProcessor, FrameSpec

        calls = []

        class Est:
            def ground_evidence(self, key, images=None, reduce="mean"):
                calls.append(reduce)
                return (np.full((2, 2), 0.3, np.float32), np.full((2, 2), 0.1, np.float32))

        spec = FrameSpec("scene.toml", "calibration.json", None)
        proc = FrameProcessor(spec, scene=object(), rig=type("R", (), {"reference": "c"})())
        monkeypatch.setattr(proc, "_estimator", lambda ref: Est())
        G = proc.ground_evidence(0)
        assert calls == ["both"] and float(G[1][0, 0]) == pytest.approx(0.1)
        proc.spec = dataclasses.replace(spec, detect=DetectParams(max_ground_seen=1.0))
        assert proc.ground_evidence(0) is None


class TestBodyEvidence:
    """``body_evidence``: the min above ``legs_top``, the mean below it (split), or one of them."""

    rig = make_rig()

    def test_split_reads_the_mean_below_legs_top(self):
        geom = self.rig.ref
        H, W = geom.camera.height, geom.camera.width
        xy = np.array([[0.0, 4.0]])
        zs = body_samples(1.2)
        G_min = np.ones((H, W), np.float32)
        G_mean = np.ones((H, W), np.float32)
        px = [np.floor(head_pixels(geom, xy, np.array([z])) + 0.5).astype(int)[0] for z in zs]
        low = [p for p, z in zip(px, zs) if z < 0.4]
        for p in low:                    # the ground seen by one neighbour between the legs
            G_min[p[1], p[0]] = 0.1
        f_min = ground_seen_fraction(geom, xy, G_min)[0]
        assert f_min == pytest.approx(len({tuple(p) for p in low} & {tuple(q) for q in px}) /
                                      len(zs), abs=1 / len(zs))
        assert f_min > 0.1
        # split: below 0.4 m both neighbours must see it (the mean, still 1 here): nothing seen
        G, G_low, legs = body_evidence((G_mean, G_min), "split", 0.4)
        assert G is G_min and G_low is G_mean and legs == 0.4
        assert ground_seen_fraction(geom, xy, G, low_evidence=G_low, legs_top=legs)[0] == 0.0
        # the same ground seen higher up (the torso of a phantom) counts with split
        G_min2 = np.ones((H, W), np.float32)
        for p, z in zip(px, zs):
            if 0.6 < z < 1.0:
                G_min2[p[1], p[0]] = 0.1
        f = ground_seen_fraction(geom, xy, G_min2, low_evidence=G_mean, legs_top=0.4)[0]
        assert f == pytest.approx(ground_seen_fraction(geom, xy, G_min2)[0]) and f > 0.1

    def test_detector_chooses_from_the_pair(self):
        people = [(-1.5, 3.0, 1.75), (1.5, 5.0, 1.65)]
        hm = render_heads(self.rig.ref.camera, people)
        H, W = hm.shape
        seen, hidden = np.zeros((H, W), np.float32), np.ones((H, W), np.float32)
        p = DetectParams(min_head_px=0.0)
        # the min says ground everywhere, the mean says hidden: min drops both, mean keeps both
        assert len(detect_heads(hm, self.rig.ref, p, ground_evidence=(hidden, seen))) == 0
        pm = DetectParams(min_head_px=0.0, body_evidence="mean")
        assert len(detect_heads(hm, self.rig.ref, pm, ground_evidence=(hidden, seen))) == 2
        # a single map is used for every sample whatever the mode
        assert len(detect_heads(hm, self.rig.ref, pm, ground_evidence=seen)) == 0

    def test_bad(self):
        with pytest.raises(ValueError, match="mode"):
            body_evidence(np.zeros((2, 2)), "max")
        with pytest.raises(ValueError, match="pair"):
            body_evidence((np.zeros((2, 2)),) * 3)
        with pytest.raises(ValueError, match="legs_top"):
            DetectParams(legs_top=-1.0)
        with pytest.raises(ValueError, match="low_evidence"):
            ground_seen_fraction(self.rig.ref, np.zeros((1, 2)), np.zeros((4, 4)),
                                 low_evidence=np.zeros((3, 3)))
