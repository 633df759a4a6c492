"""Calibration from video, end to end (crowdheads.calibration.calibrate_from_video).

Accuracy of issue 3 on rendered scenes: the sparse and the dense presets at 960x540.  To keep
the suite fast the scenes have N_FRAMES = 8 frames (the issue's 60-frame numbers are printed
by ``benchmarks/bench_calibration.py``), rendered once per module.  The ground truth folder
is moved away before calibrating, so the calibration provably reads only what a user has.
"""

import shutil

import numpy as np
import pytest

from crowdheads import camera as cm
from crowdheads.calibration import CalibrationOptions, calibrate_from_images, calibrate_from_video, select_frames
from crowdheads.calibration.accuracy import HEIGHTS, rig_errors
from crowdheads.config import load_scene
from crowdheads.errors import UserError
from crowdheads.rig import load_cameras_json, load_rig, save_rig

N_FRAMES = 8
SIZE = (960, 540)
PRESETS = ["sparse", "dense"]
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module", params=PRESETS)
def calibrated(request, tmp_path_factory):
    from crowdheads.synth import render_scene

    base = tmp_path_factory.mktemp(f"calib-{request.param}")
    d = base / "scene"
    render_scene(request.param, N_FRAMES, seed=0, size=SIZE, out=d, progress=False)
    gt = base / "gt-hidden"
    shutil.move(str(d / "gt"), str(gt))             # the calibration must not need it
    scene = load_scene(d / "scene.toml")
    steps = []
    rig = calibrate_from_video(scene, progress=lambda step, frac: steps.append(step))
    cams, _ = load_cameras_json(gt / "cameras.json")
    return {"preset": request.param, "dir": d, "scene": scene, "rig": rig, "cams": cams,
            "err": rig_errors(rig, cams), "steps": steps}


class TestAccuracy:
    """Thresholds of issue 3 (not to be loosened)."""

    def test_relative_rotation(self, calibrated):
        for j, e in calibrated["err"]["pairs"].items():
            assert e["rotation_deg"] <= 0.3, (calibrated["preset"], j, e)

    def test_translation_direction(self, calibrated):
        for j, e in calibrated["err"]["pairs"].items():
            assert e["translation_dir_deg"] <= 1.0, (calibrated["preset"], j, e)

    def test_metric_baseline(self, calibrated):
        for j, e in calibrated["err"]["pairs"].items():
            assert e["baseline_err_pct"] <= 1.0, (calibrated["preset"], j, e)

    def test_vertical_vanishing_point(self, calibrated):
        for c, e in calibrated["err"]["cameras"].items():
            assert e["vertical_deg"] <= 0.3 and e["v_sign_ok"], (calibrated["preset"], c, e)

    def test_horizon(self, calibrated):
        for c, e in calibrated["err"]["cameras"].items():
            assert e["horizon_deg"] <= 0.3 and e["l_sign_ok"], (calibrated["preset"], c, e)

    def test_alpha(self, calibrated):
        for c, e in calibrated["err"]["cameras"].items():
            assert e["alpha"] > 0
            assert e["alpha_err_pct"] <= 3.0, (calibrated["preset"], c, e)

    @pytest.mark.parametrize("h", HEIGHTS)
    def test_transfer_error(self, calibrated, h):
        for j, d in calibrated["err"]["transfer"].items():
            assert d[h]["n_pixels"] > 500
            assert d[h]["median_px"] <= 1.5, (calibrated["preset"], j, h, d[h])

    def test_world_frame(self, calibrated):
        rig, cams = calibrated["rig"], calibrated["cams"]
        ref = rig.reference
        c = rig.cameras[ref].camera.center
        assert abs(c[0]) < 1e-9 and abs(c[1]) < 1e-9           # origin below the reference
        for cid, g in rig.cameras.items():                      # heights are metric and z is up
            assert g.camera.center[2] == pytest.approx(cams[cid].center[2], abs=0.05)


class TestRigAndDiagnostics:
    def test_conventions_and_file(self, calibrated, tmp_path):
        rig = calibrated["rig"]
        assert rig.source == "video" and rig.reference == "center"
        assert list(rig.cameras) == list(calibrated["scene"].camera_ids)
        for j in rig.neighbours:
            g_i, g_j = rig.ref, rig.cameras[j]
            # F from the reference: x_j^T F x_i = 0 for a point seen by both
            X = np.array([[0.5, 2.0, 1.2]])
            xi = cm.to_homogeneous(g_i.camera.project(X))[0]
            xj = cm.to_homogeneous(g_j.camera.project(X))[0]
            assert abs(xj @ rig.F[j] @ xi) / np.linalg.norm(rig.F[j] @ xi) < 1e-6
            # H^h points lie near the epipolar line of the reference pixel
            p = np.array([[480.0, 400.0]])
            q = cm.apply_homography(rig.H(j, 1.7), p)
            line = rig.F[j] @ np.array([480.0, 400.0, 1.0])
            assert abs(line @ np.append(q[0], 1.0)) / np.hypot(*line[:2]) < 1.0
        out = save_rig(rig, tmp_path / "calibration.json")
        back = load_rig(out)
        assert back.source == "video"
        np.testing.assert_allclose(back.H("left", 1.7), rig.H("left", 1.7))
        assert back.diagnostics["triple_matches"] == rig.diagnostics["triple_matches"]

    def test_diagnostics_block(self, calibrated):
        d = calibrated["rig"].diagnostics
        for j in calibrated["rig"].neighbours:
            assert d["matches"][j] > d["inliers"][j] > 200
            assert d["ground"][j]["cluster_size"] > 100
            assert np.isfinite(d["alpha"][j]["lmeds_residual_px"]) and d["alpha"][j]["votes"] > 30
            assert d["baselines"][j]["laser_m"] > 0
        assert d["triple_matches"] > 50
        assert d["bundle"]["rms_after_px"] < d["bundle"]["rms_before_px"]
        for c in calibrated["rig"].cameras:
            assert "residual_px" in d["vanishing"][c]
        for step in ("matches", "vanishing", "ground_views", "fundamental", "pose", "bundle", "ground",
                     "alpha", "world", "total"):
            assert d["time_s"][step] >= 0
        assert len(d["frames_used"]) == N_FRAMES
        assert {"matches", "bundle", "alpha"} <= set(calibrated["steps"])


class TestCli:
    def test_calibrate_without_known_calls_the_video_path(self, calibrated, tmp_path, monkeypatch):
        import crowdheads.calibration as calib
        from crowdheads import cli

        seen = {}

        def fake(scene, **kw):
            seen["scene"] = scene.path
            return calibrated["rig"]

        monkeypatch.setattr(calib, "calibrate_from_video", fake)
        out = tmp_path / "c.json"
        assert cli.main(["calibrate", str(calibrated["dir"] / "scene.toml"), "-o", str(out)]) == 0
        assert seen["scene"] == calibrated["scene"].path
        assert load_rig(out).source == "video"


def _blank_frames(n, size=(320, 180)):
    for i in range(n):
        img = np.full((size[1], size[0], 3), 90, np.uint8)
        yield i, {"center": img, "left": img.copy(), "right": img.copy()}


class TestErrors:
    K = {c: cm.intrinsics(300, 300, 159.5, 89.5) for c in ("center", "left", "right")}
    B = {"left": 9.4, "right": 9.7}

    def test_missing_baseline(self):
        with pytest.raises(UserError, match="right.*baseline"):
            calibrate_from_images(_blank_frames(2), "center", self.K, {"left": 9.4})

    def test_blank_frames_have_no_matches(self):
        # no line is needed any more (the ground plane gives the vertical): a scene without
        # texture fails on its matches
        with pytest.raises(UserError, match=r"only \d+ matches between cameras"):
            calibrate_from_images(_blank_frames(2), "center", self.K, self.B)

    def test_too_few_matches(self):
        manual = {c: {"vertical_vp": [159.5, 3000.0]} for c in self.K}
        with pytest.raises(UserError, match=r"only \d+ matches.*more frames"):
            calibrate_from_images(_blank_frames(2), "center", self.K, self.B, manual=manual,
                                  options=CalibrationOptions(ground_view_features=500))


def test_select_frames():
    assert select_frames(range(10), 20) == list(range(10))
    s = select_frames(range(60), 30)
    assert len(s) == 30 and s[0] == 0 and s[-1] == 59 and s == sorted(set(s))
