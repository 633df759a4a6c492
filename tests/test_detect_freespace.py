"""Free-space check of multi-reference detections (crowdheads.detect.freespace, fuse_references)."""

import dataclasses

import numpy as np
import pandas as pd
import pytest

from crowdheads.camera import intrinsics, look_at
from crowdheads.detect import DetectParams, fuse_detections, fuse_references
from crowdheads.detect.freespace import (CONFIRMED, CONTRADICTED, NOT_SEEN, OCCLUDED, free_space_filter,
                                         free_space_keep, view_status)

W, H = 320, 240


def _cam(eye, target=(0.0, 0.0, 1.7), cid=""):
    c = look_at(intrinsics(300, 300, (W - 1) / 2, (H - 1) / 2), eye=eye, target=target, width=W, height=H)
    return c.with_id(cid) if cid else c


def _det(points):
    p = np.asarray(points, np.float64).reshape(-1, 3)
    return pd.DataFrame({"frame": 0, "x": p[:, 0], "y": p[:, 1], "height": p[:, 2], "support": 20,
                         "score": 0.5, "u": 0.0, "v": 0.0})


def _paint(cam, points_values, base=np.nan, r=0):
    """A height map of ``cam``: ``base`` everywhere, ``value`` in a (2r+1)^2 patch at the
    projection of each 3D point."""
    m = np.full((H, W), base, np.float32)
    for X, val in points_values:
        u, v = np.rint(cam.project(np.asarray(X, float))[0]).astype(int)
        m[max(0, v - r):v + r + 1, max(0, u - r):u + r + 1] = val
    return m


class TestViewStatus:
    cam = _cam((0.0, -10.0, 6.0))

    @pytest.mark.parametrize("value, status", [(1.70, CONFIRMED), (1.75, CONFIRMED), (1.65, CONFIRMED), (1.58, CONTRADICTED),
                                               (1.00, CONTRADICTED), (np.nan, CONTRADICTED),
                                               (1.85, OCCLUDED), (2.10, OCCLUDED)])
    def test_one_value_in_the_window(self, value, status):
        # tol 0.1: 1.75 and 1.65 confirm 1.70; 1.58 is lower (the ray goes on to something behind)
        det = _det([(0.0, 0.0, 1.70)])
        hm = np.full((H, W), value, np.float32)
        assert view_status(det, hm, self.cam, window=2, tol=0.1).tolist() == [status]

    def test_window_size(self):
        X = (0.0, 0.0, 1.70)
        u, v = np.rint(self.cam.project(np.array(X))[0]).astype(int)
        hm = np.full((H, W), np.nan, np.float32)
        hm[v, u + 3] = 1.70   # a confirming pixel 3 px to the right
        det = _det([X])
        assert view_status(det, hm, self.cam, window=3).tolist() == [CONFIRMED]
        assert view_status(det, hm, self.cam, window=2).tolist() == [CONTRADICTED]
        # a confirmation wins over an occluder in the same window
        hm[v, u - 1] = 2.0
        assert view_status(det, hm, self.cam, window=3).tolist() == [CONFIRMED]
        assert view_status(det, hm, self.cam, window=2).tolist() == [OCCLUDED]

    def test_not_seen(self):
        # behind the camera, and outside the image (far to the side)
        det = _det([(0.0, -20.0, 1.7), (40.0, 0.0, 1.7)])
        hm = np.full((H, W), 1.7, np.float32)
        assert view_status(det, hm, self.cam).tolist() == [NOT_SEEN, NOT_SEEN]

    def test_empty(self):
        assert view_status(_det([]), np.zeros((H, W), np.float32), self.cam).shape == (0,)


class TestFreeSpaceKeep:
    def test_rules(self):
        C, O, X, N = CONFIRMED, OCCLUDED, CONTRADICTED, NOT_SEEN
        s = np.array([[X, X], [X, C], [X, O], [X, N], [O, O], [N, N], [C, C]])
        assert free_space_keep(s, "any").tolist() == [False, True, False, False, True, True, True]
        assert free_space_keep(s, "all").tolist() == [False, True, True, True, True, True, True]
        assert free_space_keep(s, "off").all()
        assert free_space_keep(np.zeros((3, 0), int), "any").all()

    def test_bad_input(self):
        with pytest.raises(ValueError, match="rule"):
            free_space_keep(np.zeros((1, 2), int), "most")
        with pytest.raises(ValueError, match=r"\(N, J\)"):
            free_space_keep(np.zeros(3, int), "any")


class TestFreeSpaceFilter:
    """Three cameras around a head (all see it), a phantom of camera 0 (the others see the
    ground through it) and a head that camera 0 alone sees (the others see an occluder in
    front of it)."""

    cams = [_cam((0.0, -10.0, 6.0), cid="a"), _cam((-9.0, 5.0, 6.0), cid="b"), _cam((9.0, 5.0, 6.0), cid="c")]
    head, phantom, hidden = (0.0, 0.0, 1.75), (1.5, 1.0, 1.60), (-1.0, -1.0, 1.70)

    def _maps(self):
        maps = []
        for k, cam in enumerate(self.cams):
            pv = [(self.head, 1.75)]
            if k > 0:
                pv.append((self.hidden, 1.95))      # the occluder in front of the hidden head
            else:
                pv.append((self.hidden, 1.70))
            maps.append(_paint(cam, pv, r=2))       # NaN elsewhere: ground / unknown
        return maps

    def test_drops_the_phantom_keeps_seen_and_occluded_heads(self):
        tables = [_det([self.head, self.phantom, self.hidden]), _det([self.head]), _det([self.head])]
        out = free_space_filter(tables, self._maps(), self.cams, "any", window=3, tol=0.1)
        kept = out[0][["x", "y"]].to_numpy()
        assert np.allclose(kept, [self.head[:2], self.hidden[:2]])
        assert len(out[1]) == len(out[2]) == 1 and list(out[0].index) == [0, 1]
        # 'off' keeps everything; 'all' also drops the phantom (both others see through it)
        assert [len(t) for t in free_space_filter(tables, self._maps(), self.cams, "off")] == [3, 1, 1]
        assert len(free_space_filter(tables, self._maps(), self.cams, "all")[0]) == 2

    def test_one_view_that_missed_the_head_does_not_drop_it(self):
        maps = self._maps()
        maps[2][:] = np.nan          # camera c's height map lost the head: contradiction ...
        tables = [_det([self.head]), _det([]), _det([])]
        out = free_space_filter(tables, maps, self.cams, "any")
        assert len(out[0]) == 1      # ... but camera b confirms it
        maps[1][:] = np.nan
        assert len(free_space_filter(tables, maps, self.cams, "any")[0]) == 0

    def test_lengths_must_agree(self):
        with pytest.raises(ValueError, match="one table, height map and camera"):
            free_space_filter([_det([])], self._maps(), self.cams)


class TestFuseReferences:
    cams = TestFreeSpaceFilter.cams

    def test_off_is_the_plain_fusion_and_any_drops_the_phantom(self):
        from crowdheads.rig import rig_from_cameras

        rig = rig_from_cameras({c.id: c for c in self.cams}, "a")
        f = TestFreeSpaceFilter()
        tables = [_det([f.head, f.phantom]), _det([f.head]), _det([f.head])]
        maps = f._maps()
        off = fuse_references(tables, maps, self.cams, rig.ref, DetectParams(references="all", free_space="off"))
        assert off.equals(fuse_detections(tables, rig.ref, 0.3))
        assert sorted(off["n_refs"]) == [1, 3]
        on = fuse_references(tables, maps, self.cams, rig.ref, DetectParams(references="all"))
        assert on["n_refs"].tolist() == [3] and np.allclose(on[["x", "y"]].to_numpy(), [f.head[:2]])

    def test_window_scales_with_the_image_width(self):
        from crowdheads.rig import rig_from_cameras

        rig = rig_from_cameras({c.id: c for c in self.cams}, "a")
        X = TestFreeSpaceFilter.head
        maps = []
        for cam in self.cams:       # a confirming pixel 2 px right of the projection, nothing else
            m = np.full((H, W), np.nan, np.float32)
            u, v = np.rint(cam.project(np.array(X))[0]).astype(int)
            m[v, u + 2] = X[2]
            maps.append(m)
        tables = [_det([X]), _det([]), _det([])]
        # window 3 px at 960 wide -> 1 px at 320: the confirmation 2 px away is outside it
        p = DetectParams(references="all", free_space_window=3.0)
        assert len(fuse_references(tables, maps, self.cams, rig.ref, p)) == 0
        p = dataclasses.replace(p, free_space_window=6.0)   # -> 2 px
        assert len(fuse_references(tables, maps, self.cams, rig.ref, p)) == 1


class TestDetectParams:
    def test_validation(self):
        with pytest.raises(ValueError, match="free_space must be"):
            DetectParams(free_space="some")
        with pytest.raises(ValueError, match="free_space_tol"):
            DetectParams(free_space_tol=0.0)
        with pytest.raises(ValueError, match="free_space_window"):
            DetectParams(free_space_window=-1.0)
