"""Matching and scores, evaluation region (crowdheads.evaluate)."""

import numpy as np
import pandas as pd
import pytest

from crowdheads.camera import intrinsics, look_at
from crowdheads.errors import UserError
from crowdheads.evaluate import (camera_footprint, clip_polygon, evaluate, format_report,
                                 load_evaluation_settings, match_points, points_in_polygon,
                                 polygon_area, scores, visible_region)
from crowdheads.rig import rig_from_cameras


def pts(rows):
    return pd.DataFrame(rows, columns=["frame", "x", "y"])


class TestMatchPoints:
    def test_one_to_one_maximises_matches(self):
        # greedy nearest-first would match det 0 to gt 0 (0.1) and leave det 1 unmatched
        det = np.array([[0.0, 0.0], [0.45, 0.0]])
        gt = np.array([[0.1, 0.0], [-0.4, 0.0]])
        di, gi, d = match_points(det, gt, 0.5)
        assert sorted(zip(di.tolist(), gi.tolist())) == [(0, 1), (1, 0)]
        np.testing.assert_allclose(sorted(d), [0.35, 0.4])

    def test_radius_inclusive_and_exclusive(self):
        di, _, _ = match_points(np.array([[0.5, 0.0]]), np.array([[0.0, 0.0]]), 0.5)
        assert len(di) == 1
        di, _, _ = match_points(np.array([[0.5001, 0.0]]), np.array([[0.0, 0.0]]), 0.5)
        assert len(di) == 0

    def test_empty(self):
        assert len(match_points(np.zeros((0, 2)), np.ones((3, 2)), 0.5)[0]) == 0


class TestScores:
    def test_hand_computed(self):
        s = scores(tp=3, fp=1, fn=2, sum_overlap=1.5)
        assert s["precision"] == pytest.approx(0.75)
        assert s["recall"] == pytest.approx(0.6)
        assert s["f1"] == pytest.approx(2 * 0.75 * 0.6 / 1.35)
        assert s["moda"] == pytest.approx(1 - 3 / 5)
        assert s["modp"] == pytest.approx(0.5)

    def test_undefined_are_nan(self):
        s = scores(0, 0, 0, 0.0)
        assert all(np.isnan(v) for v in s.values())


class TestEvaluate:
    def test_counts_per_frame_and_overall(self):
        gt = pts([(0, 0, 0), (0, 2, 0), (0, 4, 0), (1, 0, 0)])
        det = pts([(0, 0.1, 0), (0, 2.3, 0), (0, 9, 9), (1, 0, 0.2), (1, 5, 5), (2, 1, 1)])
        ev = evaluate(det, gt, radius=0.5)
        pf = ev.per_frame.set_index("frame")
        # frame 2 has no annotations: not evaluated by default
        assert pf.index.tolist() == [0, 1]
        assert pf.loc[0, ["tp", "fp", "fn"]].tolist() == [2, 1, 1]
        assert pf.loc[1, ["tp", "fp", "fn"]].tolist() == [1, 1, 0]
        o = ev.overall
        assert (o["tp"], o["fp"], o["fn"], o["n_gt"], o["n_det"]) == (3, 2, 1, 4, 5)
        assert o["precision"] == pytest.approx(3 / 5)
        assert o["recall"] == pytest.approx(3 / 4)
        assert o["moda"] == pytest.approx(1 - 3 / 4)
        assert o["modp"] == pytest.approx(np.mean([1 - 0.1 / 0.5, 1 - 0.3 / 0.5, 1 - 0.2 / 0.5]))
        assert pf.loc[0, "moda"] == pytest.approx(1 - 2 / 3)
        st = ev.matches
        assert (st[(st.kind == "det")].status.value_counts().to_dict() == {"TP": 3, "FP": 2})

    def test_explicit_frames(self):
        gt = pts([(0, 0, 0)])
        det = pts([(0, 0, 0), (5, 1, 1)])
        ev = evaluate(det, gt, frames=[0, 5, 6])
        assert ev.per_frame["frame"].tolist() == [0, 5, 6]
        assert ev.overall["fp"] == 1 and ev.overall["tp"] == 1

    def test_region_ignores_outside_annotations_and_detections(self):
        region = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float)
        gt = pts([(0, 1, 1), (0, 5, 5), (0, 12, 5), (0, 9.9, 3)])
        # det matched to the outside gt at 12,5 -> ignored; unmatched outside det -> ignored;
        # det at 10.2, 3 is outside but matches the inside gt 9.9, 3 -> TP
        det = pts([(0, 1, 1.2), (0, 12.2, 5), (0, -3, -3), (0, 10.2, 3), (0, 3, 3)])
        ev = evaluate(det, gt, region=region)
        o = ev.overall
        assert (o["tp"], o["fp"], o["fn"]) == (2, 1, 1)
        assert o["ignored_gt"] == 1 and o["ignored_det"] == 2
        assert o["n_gt"] == 3

    def test_image_space(self):
        gt = pd.DataFrame({"frame": [0, 0], "u": [100.0, 200.0], "v": [50.0, 50.0]})
        det = pd.DataFrame({"frame": [0, 0], "u": [103.0, 260.0], "v": [50.0, 50.0],
                            "x": [0.0, 0.0], "y": [0.0, 0.0]})
        ev = evaluate(det, gt, radius=5.0, space="image")
        assert (ev.overall["tp"], ev.overall["fp"], ev.overall["fn"]) == (1, 1, 1)
        with pytest.raises(UserError, match="u, v|x, y"):
            evaluate(det, pts([(0, 1, 1)]), space="image")

    def test_report_table(self):
        ev = evaluate(pts([(0, 0, 0)]), pts([(0, 0, 0), (0, 3, 3)]))
        txt = format_report(ev, per_frame=True)
        assert "precision" in txt and "all" in txt and "0.5000" in txt
        t = ev.table()
        assert t["frame"].tolist() == [0, "all"]


class TestPolygons:
    def test_area_clip_and_inside(self):
        sq = np.array([[0, 0], [2, 0], [2, 2], [0, 2]], float)
        assert polygon_area(sq) == pytest.approx(4.0)
        assert polygon_area(sq[::-1]) == pytest.approx(-4.0)
        diamond = np.array([[1, -0.5], [2.5, 1], [1, 2.5], [-0.5, 1]], float)
        inter = clip_polygon(sq, diamond)
        assert polygon_area(inter) == pytest.approx(4.0 - 4 * 0.125)  # four corners cut off
        assert len(inter) == 8
        assert len(clip_polygon(sq, sq + 5)) == 0
        # concave L shape
        L = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], float)
        assert points_in_polygon(np.array([[0.5, 1.5], [1.5, 1.5], [1.5, 0.5]]), L).tolist() == \
            [True, False, True]


class TestVisibleRegion:
    @pytest.fixture(scope="class")
    def rig(self):
        K = intrinsics(400, 400, 239.5, 134.5)
        cams = {"left": look_at(K, (-8, -12, 6), (0, 4, 0), width=480, height=270),
                "center": look_at(K, (0, -14, 7), (0, 4, 0), width=480, height=270),
                "right": look_at(K, (8, -12, 6), (0, 4, 0), width=480, height=270)}
        return rig_from_cameras(cams, "center")

    def test_footprint_corners_project_to_the_image_corners(self, rig):
        g = rig.ref
        fp = camera_footprint(g, 0.0)
        uv = g.camera.project(np.column_stack([fp, np.zeros(len(fp))]))
        W, H = g.camera.width, g.camera.height
        on_edge = (np.isclose(uv[:, 0], -0.5) | np.isclose(uv[:, 0], W - 0.5) |
                   np.isclose(uv[:, 1], -0.5) | np.isclose(uv[:, 1], H - 0.5))
        assert on_edge.all()

    def test_points_inside_are_seen_by_all_cameras(self, rig):
        region = visible_region(rig, heights=(0.0, 2.0))
        assert polygon_area(region) > 10
        rng = np.random.default_rng(0)
        P = np.column_stack([rng.uniform(-30, 30, 4000), rng.uniform(-20, 60, 4000)])
        inside = points_in_polygon(P, region)
        assert 50 < inside.sum() < len(P)

        def seen(X):
            ok = np.ones(len(X), bool)
            for g in rig.cameras.values():
                c = g.camera
                uv = c.project(X)
                ok &= (c.depth(X) > 0) & (uv[:, 0] >= -0.5) & (uv[:, 0] <= c.width - 0.5) & \
                      (uv[:, 1] >= -0.5) & (uv[:, 1] <= c.height - 0.5)
            return ok

        both = seen(np.column_stack([P, np.zeros(len(P))])) & seen(np.column_stack([P, np.full(len(P), 2.0)]))
        # the region is exactly the set of ground points whose feet and 2 m point are seen
        # (up to the 1 px horizon margin)
        assert (inside == both).mean() > 0.998
        assert inside[both].mean() > 0.99 and both[inside].all()

    def test_no_image_size(self, rig):
        cam = look_at(intrinsics(400, 400, 240, 135), (0, -14, 7), (0, 4, 0), id="c")
        r = rig_from_cameras({"c": cam}, "c")
        with pytest.raises(UserError, match="image size"):
            visible_region(r)


class TestEvaluationSettings:
    def test_read_and_validate(self, tmp_path):
        p = tmp_path / "scene.toml"
        p.write_text('[scene]\nversion = 1\n[evaluation]\nregion = [[0, 0], [4, 0], [4, 3]]\nradius = 0.3\n')
        s = load_evaluation_settings(p)
        assert s.radius == 0.3 and s.region.shape == (3, 2)
        p.write_text('[scene]\nversion = 1\n')
        s = load_evaluation_settings(p)
        assert s.region is None and s.radius is None
        p.write_text('[evaluation]\nregion = [[0, 0], [4, 0]]\n')
        with pytest.raises(UserError, match=r"scene.toml: \[evaluation\] region"):
            load_evaluation_settings(p)
        p.write_text('[evaluation]\nradius = -1\n')
        with pytest.raises(UserError, match="radius"):
            load_evaluation_settings(p)
        p.write_text('[evaluation]\nradious = 1\n')
        with pytest.raises(UserError, match="unknown"):
            load_evaluation_settings(p)

    def test_region_and_radius_used_by_evaluate(self, tmp_path):
        p = tmp_path / "scene.toml"
        p.write_text("[evaluation]\nregion = [[-10, -10], [10, -10], [10, 10], [-10, 10]]\nradius = 0.3\n")
        s = load_evaluation_settings(p)
        gt = pts([(0, 0, 0), (0, 2, 0), (0, 40, 0)])
        det = pts([(0, 0.1, 0), (0, 2.4, 0), (0, 40, 0)])
        ev = evaluate(det, gt, radius=s.radius, region=s.region)
        # 2.4 is 0.4 m away: beyond the file's radius 0.3 (it would match at 0.5)
        assert (ev.overall["tp"], ev.overall["fp"], ev.overall["fn"]) == (1, 1, 1)
        assert ev.overall["ignored_gt"] == 1 and ev.overall["ignored_det"] == 1
