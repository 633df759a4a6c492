"""Multi-reference detection: fuse_detections and the min_refs tracklet filter
(``Rig.with_reference`` is tested in test_rig.py)."""

import functools
import importlib.util
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from crowdheads.detect import track as track_
from crowdheads.detect.fuse import FUSED_COLUMNS, fuse_detections
from crowdheads.detect.ground import head_pixels
from crowdheads.detect.tracklets import filter_refs
from crowdheads.rig import rig_from_cameras


def _rig_test_cameras():
    """The three cameras of test_rig.py (tests cannot import each other: --import-mode=importlib)."""
    spec = importlib.util.spec_from_file_location("_rig_helpers", Path(__file__).with_name("test_rig.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.cameras()


def _det(rows):
    return pd.DataFrame(rows, columns=["frame", "x", "y", "height", "support", "score", "u", "v"])


class TestFuseDetections:
    geom = rig_from_cameras(_rig_test_cameras(), "center").ref

    def test_hand_computed_merge(self):
        a = _det([[3, 1.0, 2.0, 1.70, 40, 0.6, 0, 0], [3, -2.0, 0.0, 1.60, 10, 0.3, 0, 0]])
        b = _det([[3, 1.2, 2.0, 1.80, 30, 0.7, 0, 0], [3, 1.05, 2.05, 1.75, 5, 0.1, 0, 0]])
        c = _det([[3, 0.9, 1.9, 1.75, 20, 0.5, 0, 0], [3, 5.0, 5.0, 1.65, 15, 0.4, 0, 0]])
        f = fuse_detections([a, b, c], self.geom, radius=0.3)
        assert list(f.columns) == FUSED_COLUMNS
        # strongest first: a0 (40) takes the nearest of b (b1, 0.07 m) and c0 (0.14 m)
        r = f.iloc[0]
        assert r.n_refs == 3 and r.support == 40 + 5 + 20
        assert r.x == pytest.approx((1.0 + 1.05 + 0.9) / 3) and r.y == pytest.approx((2.0 + 2.05 + 1.9) / 3)
        assert r.height == pytest.approx((1.70 + 1.75 + 1.75) / 3) and r.score == pytest.approx(0.6)
        np.testing.assert_allclose([r.u, r.v], head_pixels(self.geom, np.array([[r.x, r.y]]),
                                                           np.array([r.height]))[0])
        # b0 is left over (b already contributed b1): alone, like c1 and a1
        rest = f.iloc[1:].sort_values("support", ascending=False)
        assert rest.support.tolist() == [30, 15, 10] and rest.n_refs.tolist() == [1, 1, 1]
        assert (f.frame == 3).all() and len(f) == 4

    def test_one_member_per_reference_and_radius(self):
        a = _det([[0, 0.0, 0.0, 1.7, 10, 0.5, 0, 0], [0, 0.1, 0.0, 1.7, 9, 0.5, 0, 0]])
        b = _det([[0, 0.35, 0.0, 1.7, 8, 0.5, 0, 0]])
        f = fuse_detections([a, b], self.geom, radius=0.3)
        # a0 cannot take a1 (same reference) and b0 is 0.35 m away; a1 takes b0 (0.25 m)
        assert len(f) == 2
        alone, pair = f.sort_values("n_refs").itertuples()
        assert (alone.n_refs, alone.x, alone.support) == (1, 0.0, 10)
        assert (pair.n_refs, pair.support) == (2, 17) and pair.x == pytest.approx((0.1 + 0.35) / 2)

    def test_empty_and_errors(self):
        e = fuse_detections([_det([]), _det([])], self.geom)
        assert len(e) == 0 and list(e.columns) == FUSED_COLUMNS
        with pytest.raises(ValueError, match="one frame"):
            fuse_detections([_det([[0, 0, 0, 1.7, 1, 0.5, 0, 0]]), _det([[1, 0, 0, 1.7, 1, 0.5, 0, 0]])],
                            self.geom)
        with pytest.raises(ValueError, match="radius"):
            fuse_detections([_det([])], self.geom, radius=0.0)


class TestMinRefs:
    def test_filter_refs(self):
        d = pd.DataFrame({"n_refs": [1, 3, 1, 1, 2]})
        ids = np.array([7, 7, -1, -1, 4])
        assert filter_refs(d, ids, 2).tolist() == [True, True, False, False, True]
        assert filter_refs(d, ids, 3).tolist() == [True, True, False, False, False]
        assert filter_refs(d, ids, 1).all() and filter_refs(d[[]], ids, 2).all()

    def test_track_drops_tracklets_seen_by_one_reference(self):
        # two walkers over 3 frames; the second is only ever seen by one reference
        rows = []
        for f in range(3):
            rows.append([f, 0.05 * f, 0.0, 1.7, 10, 0.5, 0, 0, 2 if f == 1 else 1])
            rows.append([f, 3.0, 0.05 * f, 1.6, 10, 0.5, 0, 0, 1])
        det = pd.DataFrame(rows, columns=FUSED_COLUMNS)
        track = functools.partial(track_, max_gap=1)  # 3 frames: the paper's length rule
        kept, tr = track(det, theta_l=1)
        assert len(kept) == 3 and np.allclose(kept.y, 0.0)
        kept1, _ = track(det, theta_l=1, min_refs=1)
        assert len(kept1) == 6
        # theta_l = 0 keeps every detection: the min_refs rule is off with the length rule
        assert len(track(det, theta_l=0, min_refs=1)[0]) == 6
        assert len(track(det, theta_l=0)[0]) == 6
        assert len(track(det, theta_l=0, min_refs=3)[0]) == 6
        assert len(track(det, theta_l=1, min_refs=3)[0]) == 0
        # without n_refs (one reference) nothing is dropped by the rule
        kept2, _ = track(det.drop(columns="n_refs"), theta_l=1)
        assert len(kept2) == 6
