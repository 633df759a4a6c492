"""The crowd-density switch (``DetectParams.dense_density``): a frame with many detections per
square metre of the evaluation region is detected again with the dense parameters."""

import argparse

import numpy as np
import pandas as pd
import pytest

from crowdheads.detect import DetectParams, crowd_density, density_region, frame_detections
from crowdheads.pipeline import FrameProcessor, FrameSpec, _detect_key


class TestDenseParams:
    def test_dense_takes_the_dense_fields(self):
        p = DetectParams(dense_density=0.1, dense_ground_G=0.4, dense_free_space_window=5.0,
                         ground_G=0.2, free_space_window=2.0, fuse_radius=0.25)
        d = p.dense()
        assert (d.ground_G, d.free_space_window, d.dense_density) == (0.4, 5.0, 0.0)
        assert d.fuse_radius == 0.25 and p.ground_G == 0.2          # the rest kept, p unchanged

    def test_on_by_default(self):
        assert DetectParams().dense_density == 0.1
        assert DetectParams(dense_density=0.0).dense_density == 0.0     # 0: off

    @pytest.mark.parametrize("field, value", [("dense_density", -0.1), ("dense_ground_G", 0.0),
                                              ("dense_free_space_window", -1.0)])
    def test_bad_values_name_the_field(self, field, value):
        with pytest.raises(ValueError, match=field):
            DetectParams(**{field: value})

    def test_key_keeps_earlier_runs(self):
        # a run with the switch off keeps the key it had before the switch existed
        assert not any(k.startswith("dense_") for k in _detect_key(DetectParams(dense_density=0.0)))
        key = _detect_key(DetectParams())
        assert (key["dense_density"], key["dense_ground_G"], key["dense_free_space_window"]) == \
            (0.1, 0.35, 4.0)


SQUARE = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])   # 100 m^2


def _processor(detect: DetectParams, heightmap=None) -> FrameProcessor:
    proc = FrameProcessor(FrameSpec("scene.toml", "calibration.json", heightmap, detect),
                          scene=object(), rig=type("R", (), {"reference": "c"})())
    proc._region = (SQUARE, 100.0)        # the evaluation region: 100 m^2
    return proc


def _detections(n_in: int, n_out: int) -> pd.DataFrame:
    rng = np.random.default_rng(0)
    xy = np.vstack([rng.uniform(0.5, 9.5, (n_in, 2)), rng.uniform(20.0, 30.0, (n_out, 2))])
    return pd.DataFrame({"frame": 0, "x": xy[:, 0], "y": xy[:, 1], "height": 1.7})


class TestCrowdDensity:
    def test_people_per_square_metre_inside_the_region(self):
        assert crowd_density(_detections(10, 4), SQUARE) == pytest.approx(10 / 100.0)
        assert crowd_density(_detections(10, 4), SQUARE, area=50.0) == pytest.approx(10 / 50.0)
        assert crowd_density(_detections(0, 0), SQUARE) == 0.0
        assert crowd_density(_detections(3, 0), SQUARE[:2]) == 0.0      # no area

    def test_processor_counts_in_its_region(self):
        proc = _processor(DetectParams())
        assert proc.crowd_density(_detections(10, 4)) == pytest.approx(10 / 100.0)


class _Geom:
    camera = None


class TestDensitySwitch:
    """:func:`crowdheads.detect.frame_detections` with the per-reference detection replaced
    by one that returns ``n_in`` detections in the 100 m^2 region and records its parameters."""

    def _run(self, monkeypatch, detect, n_in, region=SQUARE):
        import crowdheads.detect.frame as frame

        calls = []

        def fake(points, maps, geoms, params, *args):
            calls.append(params)
            return _detections(n_in, 2)

        monkeypatch.setattr(frame, "_detect", fake)
        monkeypatch.setattr(frame, "project_heightmap", lambda h, g: None)
        frame_detections([np.zeros((2, 2), np.float32)], [_Geom()], detect, region=region)
        return calls

    def test_dense_frame_is_detected_again(self, monkeypatch):
        calls = self._run(monkeypatch, DetectParams(dense_density=0.1), n_in=12)   # 0.12 / m^2
        assert len(calls) == 2
        assert (calls[0].ground_G, calls[1].ground_G) == (0.25, 0.35)
        assert (calls[0].free_space_window, calls[1].free_space_window) == (3.0, 4.0)

    def test_sparse_frame_keeps_the_first_pass(self, monkeypatch):
        calls = self._run(monkeypatch, DetectParams(dense_density=0.1), n_in=8)    # 0.08 / m^2
        assert len(calls) == 1 and calls[0].ground_G == 0.25

    def test_off(self, monkeypatch):
        calls = self._run(monkeypatch, DetectParams(dense_density=0.0), n_in=50)
        assert len(calls) == 1

    def test_no_region_no_switch(self, monkeypatch):
        calls = self._run(monkeypatch, DetectParams(), n_in=50, region=None)
        assert len(calls) == 1

    def test_one_geometry_per_map(self):
        with pytest.raises(ValueError, match="one camera geometry per height map"):
            frame_detections([np.zeros((2, 2), np.float32)] * 2, [_Geom()])


class TestProcessorUsesTheSwitch:
    def test_detect_maps_passes_the_region(self, monkeypatch):
        import crowdheads.pipeline as pipeline

        seen = {}

        def fake(maps, geoms, params, **kw):
            seen.update(kw, params=params)
            return _detections(1, 0)

        hm = type("HM", (), {"h_max": 2.2, "h_min": 1.0})()
        proc = _processor(DetectParams(references="reference"), hm)
        monkeypatch.setattr(proc, "_rig", lambda ref: type("G", (), {"ref": _Geom()})())
        monkeypatch.setattr(pipeline, "frame_detections", fake)
        proc.detect_maps(3, [None], [None])
        assert seen["region"] is SQUARE and seen["region_area"] == 100.0 and seen["frame"] == 3
        assert (seen["h_max"], seen["h_min"]) == (2.2, 1.0) and seen["params"].dense_density == 0.1


class TestCommandLine:
    def test_options(self):
        from crowdheads.cli import build_parser
        from crowdheads.cli.detect import parameters_from_args
        from crowdheads.config import HeightmapParams, TrackingParams
        from crowdheads.errors import UserError

        scene = argparse.Namespace(heightmap=HeightmapParams(), tracking=TrackingParams())
        a = build_parser().parse_args(["detect", "scene.toml", "-o", "out", "--dense-density", "0.1",
                                       "--dense-ground-G", "0.3", "--dense-free-space-window", "5"])
        _, det, _ = parameters_from_args(a, scene)
        assert (det.dense_density, det.dense_ground_G, det.dense_free_space_window) == (0.1, 0.3, 5.0)
        a = build_parser().parse_args(["sweep", "scene.toml", "-o", "out", "--dense-density", "0.2"])
        assert a.dense_density == 0.2
        with pytest.raises(UserError, match="dense_density"):
            parameters_from_args(argparse.Namespace(dense_density=-1.0), scene)


def _rig(targets):
    from crowdheads import camera as cm
    from crowdheads.rig import rig_from_cameras

    K = cm.intrinsics(800, 800, 479.5, 269.5)
    cams = {c: cm.look_at(K, eye=(t[0], t[1] - 8.0, 6.0), target=(t[0], t[1], 0.0), width=960,
                          height=540, id=c) for c, t in zip(("a", "b", "c"), targets)}
    return rig_from_cameras(cams, "a")


class TestDensityRegion:
    def test_shared_ground(self):
        region, area = density_region(None, _rig([(0, 0), (0.5, 0), (-0.5, 0)]), 2.0)
        assert region is not None and region.shape[1] == 2 and area > 1.0

    def test_no_shared_ground_turns_the_switch_off(self, monkeypatch):
        rig = _rig([(0, 0), (200, 0), (-200, 0)])
        assert density_region(None, rig, 2.0) == (None, None)
        hm = type("HM", (), {"h_max": 2.2, "h_min": 1.0})()
        scene = type("S", (), {"path": "scene.toml"})()
        proc = FrameProcessor(FrameSpec("scene.toml", "calibration.json", hm,
                                        DetectParams(references="reference")), scene=scene, rig=rig)
        import crowdheads.pipeline as pipeline

        monkeypatch.setattr(pipeline, "density_region", lambda *a: (None, None))
        seen = {}
        monkeypatch.setattr(pipeline, "frame_detections",
                            lambda maps, geoms, params, **kw: seen.update(kw) or _detections(1, 0))
        with pytest.warns(UserWarning, match=r"scene.toml.*\[evaluation\] region"):
            proc.detect_maps(0, [None], [None])
        assert seen["region"] is None
        assert proc.crowd_density(_detections(5, 0)) == 0.0
