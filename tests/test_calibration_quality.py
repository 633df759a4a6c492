"""Quality figures and limits of a calibration from video (crowdheads.calibration.quality), and
``crowdheads calibrate``'s exit 2 / ``--force``."""

import json

import cv2
import numpy as np
import pytest

import crowdheads.cli as cli
from crowdheads import camera as cm
from crowdheads.calibration.quality import LIMITS, CalibrationQualityError, assess, check
from crowdheads.rig import rig_from_cameras


def _diag(**pairs):
    good = {"inliers": 2000, "sampson_rms_px": 0.7, "ground_matches": 900, "ground_fraction": 0.45,
            "scale_vs_laser": 0.003, "n_triples": 400}
    return {"reference": "c", "quality_figures": {
        "pairs": {j: dict(good, **p) for j, p in pairs.items()}, "ground_inliers": 3000,
        "vertical_disagreement_deg": 0.2}}


class TestAssess:
    def test_good_figures_pass(self):
        q = assess(_diag(l={}, r={}))
        assert q["ok"] and q["weakest"] is None and q["limits"] == LIMITS

    @pytest.mark.parametrize("figure,value,needle", [
        ("inliers", 40, "only 40 matches"),
        ("sampson_rms_px", 3.0, "px RMS"),
        ("ground_matches", 4, "only 4 of its 2000 matches"),
        ("scale_vs_laser", 0.3, "baseline +30.0%"),
    ])
    def test_each_limit_names_the_camera(self, figure, value, needle):
        q = assess(_diag(l={}, r={figure: value}))
        assert not q["ok"]
        assert q["weakest"]["figure"] == figure and q["weakest"]["camera"] == "r"
        assert needle in q["weakest"]["message"]
        assert "'r'" in q["weakest"]["message"] or "c-r" in q["weakest"]["message"]

    def test_weakest_is_the_furthest_beyond_its_limit(self):
        q = assess(_diag(l={"inliers": 140}, r={"ground_matches": 2, "ground_fraction": 0.001}))
        assert len(q["failures"]) == 2 and q["weakest"]["camera"] == "r"

    def test_few_triples_do_not_judge_the_scale(self):
        assert assess(_diag(l={"scale_vs_laser": 0.3, "n_triples": 10}))["ok"]

    def test_weak_ground_fails_and_then_the_vertical_disagreement_counts(self):
        d = _diag(l={})
        d["quality_figures"]["ground_inliers"] = 20
        d["quality_figures"]["vertical_disagreement_deg"] = 12.0
        q = assess(d)
        assert {f["figure"] for f in q["failures"]} == {"ground_inliers", "vertical_disagreement_deg"}
        assert "vertical_vp" in q["weakest"]["message"]

    def test_check_raises_one_message(self):
        class R:
            diagnostics = dict(_diag(l={"inliers": 10}), quality=assess(_diag(l={"inliers": 10})))
        with pytest.raises(CalibrationQualityError, match="only 10 matches.*--force"):
            check(R())


W, H = 64, 48
IDS = ("left", "center", "right")
K = cm.intrinsics(60.0, 60.0, 31.5, 23.5)
EYES = {"left": (-9.0, -10.0, 6.0), "center": (0.0, -12.0, 6.5), "right": (9.5, -10.0, 5.5)}


@pytest.fixture()
def tiny_scene(tmp_path):
    cams = {c: cm.look_at(K, eye=EYES[c], target=(0.0, 0.0, 0.0), width=W, height=H, id=c) for c in IDS}
    rng = np.random.default_rng(1)
    text = '[scene]\nversion = 1\nname = "q"\nreference = "center"\n\n'
    for c in IDS:
        (tmp_path / c).mkdir()
        for i in range(2):
            cv2.imwrite(str(tmp_path / c / f"{i:03d}.png"), rng.integers(0, 255, (H, W, 3), np.uint8))
        text += f'[[camera]]\nid = "{c}"\nframes = "{c}"\nfx = 60.0\nfy = 60.0\ncx = 31.5\ncy = 23.5\n'
        if c != "center":
            text += f"baseline = {float(np.linalg.norm(cams[c].center - cams['center'].center))!r}\n"
        text += "\n"
    (tmp_path / "scene.toml").write_text(text)
    return tmp_path, cams


def _fake(cams, ok):
    d = _diag(left={}, right={} if ok else {"ground_matches": 3, "ground_fraction": 0.002})
    d["quality"] = assess(d)
    d["warnings"] = []
    d["baselines"] = {j: {"cameras_m": 9.0, "laser_m": 9.0} for j in ("left", "right")}
    rig = rig_from_cameras(cams, "center", source="video", diagnostics=d)
    return lambda scene, **kw: rig


class TestCli:
    def test_beyond_limits_exits_2_and_writes_nothing(self, tiny_scene, monkeypatch, capsys):
        import crowdheads.calibration as calib

        d, cams = tiny_scene
        monkeypatch.setattr(calib, "calibrate_from_video", _fake(cams, ok=False))
        out = d / "cal.json"
        code = cli.main(["calibrate", str(d / "scene.toml"), "-o", str(out)])
        err = capsys.readouterr().err
        assert code == 2 and not out.exists()
        lines = [s for s in err.splitlines() if "error:" in s]
        assert len(lines) == 1 and "camera 'right'" in lines[0] and "--force" in lines[0]

    def test_force_writes_with_a_warning(self, tiny_scene, monkeypatch, capsys):
        import crowdheads.calibration as calib

        d, cams = tiny_scene
        monkeypatch.setattr(calib, "calibrate_from_video", _fake(cams, ok=False))
        out = d / "cal.json"
        assert cli.main(["calibrate", str(d / "scene.toml"), "-o", str(out), "--force"]) == 0
        assert "written because of --force" in capsys.readouterr().err
        q = json.loads(out.read_text())["diagnostics"]["quality"]
        assert q["ok"] is False and q["weakest"]["camera"] == "right"

    def test_good_quality_is_written(self, tiny_scene, monkeypatch):
        import crowdheads.calibration as calib

        d, cams = tiny_scene
        monkeypatch.setattr(calib, "calibrate_from_video", _fake(cams, ok=True))
        out = d / "cal.json"
        assert cli.main(["calibrate", str(d / "scene.toml"), "-o", str(out)]) == 0 and out.is_file()

