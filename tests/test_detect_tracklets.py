"""Tracklets, the paper's temporal filtering steps 4-5 and theta_l (crowdheads.detect.tracklets)."""

import numpy as np
import pandas as pd
import pytest

from crowdheads.detect.tracklets import (filter_tracklets, length_threshold, link_tracklets, track,
                                         tracklets_table)


def table(rows):
    return pd.DataFrame(rows, columns=["frame", "x", "y", "height"])


class TestLinkTracklets:
    def test_steady_walker_is_one_tracklet_and_a_jump_breaks_it(self):
        rows = [(0, 0.0, 0.0, 1.7), (1, 0.15, 0.0, 1.7), (2, 0.30, 0.0, 1.7), (3, 0.45, 0.0, 1.7)]
        ids = link_tracklets(table(rows), theta_d=0.2, theta_h=0.15)
        assert len(set(ids)) == 1 and ids[0] == 1
        # 0.1 then 0.3 per frame: the prediction 0.2 is 0.2 away (not closer than theta_d)
        rows = [(0, 0.0, 0.0, 1.7), (1, 0.1, 0.0, 1.7), (2, 0.4, 0.0, 1.7)]
        ids = link_tracklets(table(rows), theta_d=0.2, theta_h=0.15)
        assert ids[2] != ids[1] and ids[0] == ids[1]

    def test_linear_prediction_links_a_step_longer_than_theta_d(self):
        # 0.19 then 0.24 m: 0.24 from the last position (> theta_d) but 0.05 from the linear
        # prediction 0.38
        rows = [(0, 0.0, 0.0, 1.7), (1, 0.19, 0.0, 1.7), (2, 0.43, 0.0, 1.7)]
        ids = link_tracklets(table(rows), theta_d=0.2)
        assert ids[2] == ids[1] == ids[0]
        # a point 0.06 from the last position but 0.25 behind the prediction is not linked
        rows = [(0, 0.0, 0.0, 1.7), (1, 0.19, 0.0, 1.7), (2, 0.13, 0.0, 1.7)]
        ids = link_tracklets(table(rows), theta_d=0.2)
        assert ids[2] != ids[1]

    def test_theta_d_is_exclusive(self):
        rows = [(0, 0.0, 0.0, 1.7), (1, 0.25, 0.0, 1.7)]
        assert len(set(link_tracklets(table(rows), theta_d=0.25))) == 2
        assert len(set(link_tracklets(table(rows), theta_d=0.2501))) == 1

    def test_height_against_the_tracklet_mean(self):
        # heights 1.60, 1.70 -> mean 1.65; 1.79 is 0.14 from the mean (< 0.15) but 0.09 from
        # the last; 1.81 is 0.16 from the mean -> new tracklet
        base = [(0, 0.0, 0.0, 1.60), (1, 0.0, 0.0, 1.70)]
        ids = link_tracklets(table(base + [(2, 0.0, 0.0, 1.79)]), theta_h=0.15)
        assert len(set(ids)) == 1
        ids = link_tracklets(table(base + [(2, 0.0, 0.0, 1.81)]), theta_h=0.15)
        assert ids[2] != ids[1]

    def test_a_gap_terminates(self):
        rows = [(0, 0.0, 0.0, 1.7), (1, 0.0, 0.0, 1.7), (3, 0.0, 0.0, 1.7)]
        # frame 2 processed, nothing detected there -> the tracklet ended
        ids = link_tracklets(table(rows), frames=[0, 1, 2, 3])
        assert ids[2] != ids[1]
        # without frame 2 in the processed frames, 1 -> 3 are consecutive
        ids = link_tracklets(table(rows))
        assert ids[2] == ids[1]

    def test_one_to_one_and_closest(self):
        # two tracklets and two centroids both admissible for both: the assignment minimising
        # the summed distance wins; a third centroid starts a new tracklet
        rows = [(0, 0.0, 0.0, 1.7), (0, 0.3, 0.0, 1.7),
                (1, 0.05, 0.0, 1.7), (1, 0.2, 0.0, 1.7), (1, 0.1, 0.05, 1.7)]
        ids = link_tracklets(table(rows), theta_d=0.2)
        assert ids[2] == ids[0] and ids[3] == ids[1]
        assert ids[4] not in (ids[0], ids[1])
        assert len(set(ids[2:])) == 3

    def test_ids_start_at_one_in_creation_order_and_rows_any_order(self):
        rows = [(1, 5.0, 5.0, 1.7), (0, 0.0, 0.0, 1.7), (0, 5.0, 5.0, 1.7), (1, 0.0, 0.0, 1.7)]
        ids = link_tracklets(table(rows))
        assert ids.tolist() == [2, 1, 2, 1]

    def test_empty(self):
        assert link_tracklets(table([])).shape == (0,)


class TestFilterTracklets:
    @pytest.mark.parametrize("theta_l, kept", [(0, 6), (1, 5), (2, 3), (3, 0)])
    def test_length_at_most_theta_l_is_dropped(self, theta_l, kept):
        ids = np.array([1, 2, 2, 3, 3, 3])  # lengths 1, 2, 3
        assert int(filter_tracklets(ids, theta_l).sum()) == kept


class TestLengthThreshold:
    """The length rule with gap bridging: more than ``theta_l + max_gap - 1`` detections."""

    @pytest.mark.parametrize("theta_l, max_gap, n", [(1, 0, 1), (1, 1, 1), (1, 2, 2), (1, 3, 3),
                                                      (2, 3, 4), (3, 5, 7), (0, 0, 0), (0, 4, 0)])
    def test_hand_computed(self, theta_l, max_gap, n):
        assert length_threshold(theta_l, max_gap) == n

    def test_rejects_negative(self):
        with pytest.raises(ValueError, match="theta_l and max_gap"):
            length_threshold(-1, 1)
        with pytest.raises(ValueError, match="theta_l and max_gap"):
            length_threshold(1, -2)

    def test_filter_uses_it(self):
        ids = np.array([1, 2, 2, 3, 3, 3, 4, 4, 4, 4])  # lengths 1, 2, 3, 4
        assert filter_tracklets(ids, 1, max_gap=0).sum() == 9
        assert filter_tracklets(ids, 1, max_gap=2).sum() == 7       # > 2: lengths 3 and 4
        assert filter_tracklets(ids, 1, max_gap=3).sum() == 4       # > 3: length 4 only
        assert filter_tracklets(ids, 0, max_gap=3).all()            # theta_l = 0 keeps all

    def test_intermittent_head_kept_scattered_pairs_dropped(self):
        # a walker detected every other frame (gaps of 1-2 frames) and, in the same frames,
        # phantoms that come in pairs of nearby frames at random places
        rng = np.random.default_rng(3)
        rows = [(f, 0.05 * f, 0.0, 1.55) for f in (0, 2, 3, 6, 8, 9, 11)]
        for f in range(0, 12, 3):
            x, y = rng.uniform(3, 20, 2)
            rows += [(f, x, y, 1.7), (f + 2, x, y, 1.7)]
        det = table(rows)
        frames = range(12)
        # the paper (no bridging): the walker falls apart into short pieces, the phantoms die
        kept0, _ = track(det, frames=frames, theta_l=1, max_gap=0, fill=False)
        assert set(kept0["x"].round(2)) <= {0.1, 0.15, 0.4, 0.45}
        # bridging 2 frames with the paper's length rule: the walker and every phantom pair
        ids = link_tracklets(det, frames=frames, max_gap=2, predict_window=5)
        assert filter_tracklets(ids, 1, max_gap=0).sum() == len(det)
        # the length rule with gaps: the walker (7 detections > 2), no phantom pair
        kept, _ = track(det, frames=frames, theta_l=1, max_gap=2, fill=False)
        assert kept["track_id"].nunique() == 1 and len(kept) == 7 and kept["x"].max() < 0.6


class TestTrack:
    def test_filters_and_tabulates(self):
        rng = np.random.default_rng(0)
        rows = []
        for f in range(5):  # a walker along x and a static person, plus one-frame noise
            rows.append((f, 0.1 * f, 0.0, 1.75 + 0.01 * rng.standard_normal()))
            rows.append((f, 3.0, 3.0, 1.60))
        rows.append((2, 8.0, 8.0, 1.5))
        det = table(rows)
        det["score"] = 1.0
        kept, tr = track(det, theta_l=1)
        assert len(kept) == 10 and "score" in kept.columns
        assert kept["track_id"].nunique() == 2
        assert list(tr.columns) == ["track_id", "frame", "x", "y", "height"]
        assert tr.groupby("track_id").size().tolist() == [5, 5]
        kept0, tr0 = track(det, theta_l=0)
        assert len(kept0) == 11
        # ids of the kept tracklets do not depend on theta_l
        assert set(kept["track_id"]) <= set(kept0["track_id"])

    def test_params_object(self):
        from types import SimpleNamespace

        det = table([(0, 0.0, 0.0, 1.7), (1, 0.1, 0.0, 1.7)])
        kept, _ = track(det, SimpleNamespace(theta_d=0.05, theta_h=0.15, theta_l=0))
        assert kept["track_id"].nunique() == 2
        kept, _ = track(det, {"theta_d": 0.2, "theta_h": 0.15, "theta_l": 1, "max_gap": 1})
        assert kept["track_id"].nunique() == 1
        # without max_gap the default (3) applies: a 2-detection tracklet is then too short
        assert len(track(det, {"theta_d": 0.2, "theta_h": 0.15, "theta_l": 1})[0]) == 0

    def test_tracklets_table_sorted(self):
        det = table([(1, 0.0, 0.0, 1.7), (0, 0.0, 0.0, 1.7)])
        det["track_id"] = [1, 1]
        assert tracklets_table(det)["frame"].tolist() == [0, 1]


class TestMaxGap:
    """Gap bridging (``max_gap``, an extension of the paper's step 5)."""

    # a walker at 0.15 m per frame along x, missed in frame 2 (processed, nothing there)
    WALK = [(0, 0.0, 0.0, 1.7), (1, 0.15, 0.0, 1.7), (3, 0.45, 0.0, 1.7), (4, 0.60, 0.0, 1.7)]

    def test_zero_is_the_paper(self):
        ids = link_tracklets(table(self.WALK), frames=range(5), max_gap=0)
        assert ids.tolist() == [1, 1, 2, 2]

    def test_one_missed_frame_is_bridged_with_the_velocity(self):
        ids = link_tracklets(table(self.WALK), frames=range(5), max_gap=1)
        assert ids.tolist() == [1, 1, 1, 1]
        # across the gap the prediction is 0.15 + 2 * 0.15 = 0.45: a point at 0.50 is 0.05
        # from it (linked) but 0.20 from the one-frame prediction 0.30 and 0.35 from the last
        # position, so neither of those would link it
        rows = [(0, 0.0, 0.0, 1.7), (1, 0.15, 0.0, 1.7), (3, 0.50, 0.0, 1.7)]
        assert link_tracklets(table(rows), frames=range(4), max_gap=1).tolist() == [1, 1, 1]
        # a point near the last position is 0.33 behind the prediction: a new tracklet
        rows = [(0, 0.0, 0.0, 1.7), (1, 0.15, 0.0, 1.7), (3, 0.12, 0.0, 1.7)]
        assert link_tracklets(table(rows), frames=range(4), max_gap=1).tolist() == [1, 1, 2]

    def test_longer_gaps_need_a_larger_max_gap(self):
        rows = [(0, 0.0, 0.0, 1.7), (1, 0.0, 0.0, 1.7), (4, 0.0, 0.0, 1.7)]  # 2 and 3 missed
        assert link_tracklets(table(rows), frames=range(5), max_gap=1).tolist() == [1, 1, 2]
        assert link_tracklets(table(rows), frames=range(5), max_gap=2).tolist() == [1, 1, 1]

    def test_an_active_tracklet_comes_before_an_open_one(self):
        # tracklet A (x = 0) missed frame 2; tracklet B (0.3 -> 0.2) was extended there; the
        # frame-3 centroid at x = 0.03 is admissible for both, nearer to A's prediction (0.0)
        # than to B's (0.2 + (0.2 - 0.3) = 0.1): B, active, still takes it (step 4 first)
        rows = [(0, 0.0, 0.0, 1.7), (1, 0.0, 0.0, 1.7),
                (1, 0.3, 0.0, 1.7), (2, 0.2, 0.0, 1.7),
                (3, 0.03, 0.0, 1.7)]
        ids = link_tracklets(table(rows), frames=range(4), max_gap=1)
        assert ids[4] == ids[3] != ids[0]
        # without B, A takes it across the gap
        ids = link_tracklets(table(rows[:2] + rows[4:]), frames=range(4), max_gap=1)
        assert ids.tolist() == [1, 1, 1]

    def test_height_gate_still_applies(self):
        rows = [(0, 0.0, 0.0, 1.7), (1, 0.0, 0.0, 1.7), (3, 0.0, 0.0, 1.9)]
        assert link_tracklets(table(rows), frames=range(4), max_gap=1).tolist() == [1, 1, 2]

    def test_negative_is_refused(self):
        with pytest.raises(ValueError, match="max_gap"):
            link_tracklets(table(self.WALK), max_gap=-1)


class TestPredictWindow:
    """The linear prediction fitted to the last ``predict_window`` detections."""

    def test_fitted_prediction_by_hand(self):
        from crowdheads.detect.tracklets import _fitted_prediction

        # x = 0, 0.1, 0.3 at t = 0, 1, 2: t_mean 1, x_mean 0.1333, slope (-1 * -0.1333 + 0 +
        # 1 * 0.1667) / 2 = 0.15, at t = 3: 0.1333 + 0.15 * 2 = 0.4333; y is constant 1
        hp = np.array([[[0.0, 1.0], [0.1, 1.0], [0.3, 1.0]]])
        ht = np.array([[0.0, 1.0, 2.0]])
        p = _fitted_prediction(hp, ht, np.array([3]), 3.0)
        assert p[0] == pytest.approx([0.4333333, 1.0])
        # only the last two of the three count: the line through (1, 0.1), (2, 0.3) -> 0.5
        assert _fitted_prediction(hp, ht, np.array([2]), 3.0)[0] == pytest.approx([0.5, 1.0])
        # one detection: its position; over a gap the line is evaluated further on
        assert _fitted_prediction(hp, ht, np.array([1]), 7.0)[0] == pytest.approx([0.3, 1.0])
        assert _fitted_prediction(hp, ht, np.array([3]), 4.0)[0] == pytest.approx([0.5833333, 1.0])

    def test_windows_agree_on_exact_straight_walks(self):
        rows = [(f, 0.12 * f, 2.0 - 0.05 * f, 1.7) for f in range(8)]
        rows += [(f, 3.0, 0.11 * f, 1.8) for f in range(8)]
        ids = [link_tracklets(table(rows), predict_window=n).tolist() for n in (1, 2, 3, 5, 8)]
        assert all(i == ids[1] for i in ids[1:]) and len(set(ids[1])) == 2
        # n = 1 predicts the last position: a 0.12 m step is still closer than theta_d
        assert len(set(ids[0])) == 2

    def test_window_two_is_the_line_through_the_last_two(self):
        # 0.1 m per frame, then the detection of frame 4 is 0.12 m too far: the line through
        # the last two predicts 0.74 in frame 5 (0.24 from 0.50), the fit of five 0.596
        rows = [(f, x, 0.0, 1.7) for f, x in enumerate([0.0, 0.1, 0.2, 0.3, 0.52, 0.5])]
        assert link_tracklets(table(rows), predict_window=2).tolist() == [1, 1, 1, 1, 1, 2]
        assert link_tracklets(table(rows), predict_window=5).tolist() == [1] * 6
        # the fit of three (0.2, 0.3, 0.52 at frames 2-4: mean 0.34 at frame 3, slope 0.16)
        # predicts 0.66 in frame 5, 0.16 from 0.5: linked
        assert link_tracklets(table(rows), predict_window=3).tolist() == [1] * 6

    def test_noisy_walkers_break_less_with_a_longer_window(self):
        rng = np.random.default_rng(0)
        rows = []
        for k in range(40):                       # 40 walkers, 1 m/s at 10 frames/s, 5 cm noise
            d = rng.normal(size=2)
            d = 0.1 * d / np.linalg.norm(d)
            start = np.array([3.0 * (k % 8), 3.0 * (k // 8)])
            for f in range(30):
                p = start + f * d + rng.normal(scale=0.05, size=2)
                rows.append((f, p[0], p[1], 1.7))
        counts = {n: len(set(link_tracklets(table(rows), predict_window=n))) for n in (2, 5)}
        assert counts[5] < 0.6 * counts[2]       # measured: 260 tracklets with 2, 101 with 5
        assert counts[5] >= 40

    def test_track_default_and_refusal(self):
        from crowdheads.config import ParameterError, TrackingParams

        rows = [(f, x, 0.0, 1.7) for f, x in enumerate([0.0, 0.1, 0.2, 0.3, 0.52, 0.5])]
        assert TrackingParams().predict_window == 5
        kept, _ = track(table(rows), frames=range(6))
        assert kept["track_id"].nunique() == 1
        kept, _ = track(table(rows), frames=range(6), predict_window=2)
        assert sorted(kept["track_id"].unique()) == [1]            # the second one (1 long) dropped
        assert len(kept) == 5
        with pytest.raises(ValueError, match="predict_window"):
            link_tracklets(table(rows), predict_window=0)
        with pytest.raises(ParameterError, match="tracking.predict_window"):
            TrackingParams(predict_window=0)
        with pytest.raises(ParameterError, match="tracking.predict_window: expected an integer"):
            TrackingParams(predict_window=2.5)


class TestFillGaps:
    def test_interpolates_position_height_and_marks_support_zero(self):
        from crowdheads.detect.tracklets import fill_gaps

        det = pd.DataFrame({"frame": [0, 3, 0], "x": [0.0, 0.6, 5.0], "y": [1.0, 1.3, 5.0],
                            "height": [1.60, 1.75, 1.8], "support": [40, 10, 7],
                            "score": [0.9, 0.6, 0.5], "u": [10.0, 16.0, 50.0], "v": [20.0, 23.0, 50.0],
                            "n_refs": [3, 1, 2], "track_id": [1, 1, 2]})
        f = fill_gaps(det, frames=[0, 1, 2, 3])
        assert len(f) == 5 and f["frame"].tolist() == [0, 0, 1, 2, 3]
        g = f[f["support"] == 0]
        assert g["frame"].tolist() == [1, 2] and (g["track_id"] == 1).all()
        assert np.allclose(g["x"], [0.2, 0.4]) and np.allclose(g["y"], [1.1, 1.2])
        assert np.allclose(g["height"], [1.65, 1.70]) and np.allclose(g["score"], [0.8, 0.7])
        assert np.allclose(g["u"], [12, 14]) and np.allclose(g["v"], [21, 22])
        assert (g["n_refs"] == 0).all()
        assert f.dtypes.to_dict() == det.dtypes.to_dict()

    def test_only_processed_frames_are_filled(self):
        from crowdheads.detect.tracklets import fill_gaps

        det = pd.DataFrame({"frame": [0, 6], "x": [0.0, 0.6], "y": 0.0, "height": 1.7,
                            "support": 5, "track_id": 1})
        f = fill_gaps(det, frames=[0, 2, 4, 6])  # a run with step 2
        assert f["frame"].tolist() == [0, 2, 4, 6] and np.allclose(f["x"], [0, 0.2, 0.4, 0.6])
        assert len(fill_gaps(det, frames=[0, 6])) == 2

    def test_track_fills_only_kept_tracklets_and_theta_l_counts_detections(self):
        rows = [(0, 0.0, 0.0, 1.7), (2, 0.0, 0.0, 1.7),            # 2 detections, 1 gap
                (0, 5.0, 5.0, 1.7), (1, 5.0, 5.0, 1.7), (3, 5.0, 5.0, 1.7)]  # 3 detections
        det = table(rows)
        det["support"] = 9
        kept, tr = track(det, frames=range(4), theta_l=2, max_gap=1)
        assert kept["track_id"].nunique() == 1 and len(kept) == 4
        assert kept.loc[kept["support"] == 0, "frame"].tolist() == [2]
        assert len(tr) == 4
        kept, _ = track(det, frames=range(4), theta_l=2, max_gap=1, fill=False)
        assert len(kept) == 3
        # max_gap 0: nothing to fill, the paper's result
        kept, _ = track(det, frames=range(4), theta_l=1, max_gap=0)
        assert (kept["support"] > 0).all() and kept["track_id"].nunique() == 1
