"""`crowdheads validate` and `crowdheads calibrate --known` through crowdheads.cli.main."""

import json

import cv2
import numpy as np
import pytest

import crowdheads.cli as cli
from crowdheads import camera as cm
from crowdheads.rig import load_rig, save_cameras_json, save_rig

W, H, N = 64, 48, 3
IDS = ("left", "center", "right")
K = cm.intrinsics(60.0, 60.0, 31.5, 23.5)
EYES = {"left": (-9.0, -10.0, 6.0), "center": (0.0, -12.0, 6.5), "right": (9.5, -10.0, 5.5)}


@pytest.fixture(autouse=True)
def only_these_commands(monkeypatch):
    """Build the parser with the two commands under test only, so that these tests do not
    depend on the import health of the other subcommands (tests/test_cli.py checks those)."""
    monkeypatch.setattr(cli, "COMMANDS", ["validate", "calibrate"])


def true_cameras():
    return {cid: cm.look_at(K, eye=EYES[cid], target=(0.0, 0.0, 0.0), width=W, height=H, id=cid)
            for cid in IDS}


def make_scene(folder, baselines=None, extra_scene="", body_edit=None):
    """Three cameras x N frames of WxH in folder/<id>/, and folder/scene.toml."""
    cams = true_cameras()
    if baselines is None:
        baselines = {c: float(np.linalg.norm(cams[c].center - cams["center"].center))
                     for c in ("left", "right")}
    rng = np.random.default_rng(1)
    for cid in IDS:
        (folder / cid).mkdir(parents=True, exist_ok=True)
        for i in range(N):
            cv2.imwrite(str(folder / cid / f"{i:03d}.png"), rng.integers(0, 255, (H, W, 3), np.uint8))
    text = f'[scene]\nversion = 1\nname = "cli-test"\nreference = "center"\n{extra_scene}\n'
    for cid in IDS:
        text += (f'[[camera]]\nid = "{cid}"\nframes = "{cid}"\nfx = 60.0\nfy = 60.0\n'
                 f'cx = 31.5\ncy = 23.5\n')
        if cid in baselines:
            text += f"baseline = {baselines[cid]!r}\n"
    if body_edit:
        text = body_edit(text)
    p = folder / "scene.toml"
    p.write_text(text)
    return p


def run_cli(argv, capsys):
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return code, out, err


def up_to_scale(A, B):
    A = np.asarray(A) / np.linalg.norm(A)
    B = np.asarray(B) / np.linalg.norm(B)
    return min(np.abs(A - B).max(), np.abs(A + B).max())


class TestValidate:
    def test_ok_summary(self, tmp_path, capsys):
        p = make_scene(tmp_path)
        code, out, err = run_cli(["validate", p], capsys)
        assert code == 0, err
        assert "cli-test" in out and "reference camera: center" in out
        for cid in IDS:
            assert cid in out
        assert f"{W}x{H}" in out and "3 of 3 frames used" in out
        assert "h_min=1.4" in out and "25 height labels" in out and "theta_l=1" in out
        assert "max_gap=3 (a kept tracklet has more than 3 detections)" in out
        assert "calibration: none named" in out and "annotations: none" in out
        assert err == ""

    def test_error_exit_2_names_file_and_field(self, tmp_path, capsys):
        p = make_scene(tmp_path, body_edit=lambda t: t.replace("fx = 60.0", 'fx = "abc"', 1))
        code, out, err = run_cli(["validate", p], capsys)
        assert code == 2 and out == ""
        assert err.startswith("crowdheads validate: error: ")
        assert str(p) in err and "camera 'left'.fx" in err and "expected a number" in err

    def test_frame_problems_exit_2(self, tmp_path, capsys):
        p = make_scene(tmp_path)
        (tmp_path / "right" / "001.png").unlink()
        code, _, err = run_cli(["validate", p], capsys)
        assert code == 2 and "camera 'right'.frames" in err and "has 2 frames" in err
        code, out, _ = run_cli(["validate", p, "--no-frames"], capsys)
        assert code == 0 and "frames not checked" in out

    def test_missing_scene_file(self, tmp_path, capsys):
        code, _, err = run_cli(["validate", tmp_path / "nope.toml"], capsys)
        assert code == 2 and "nope.toml" in err and "does not exist" in err

    def test_reports_calibration_and_annotations(self, tmp_path, capsys):
        p = make_scene(tmp_path, extra_scene='calibration = "calib.json"\nannotations = "a.csv"')
        code, out, _ = run_cli(["validate", p], capsys)
        assert code == 0 and "calib.json (not there yet" in out and "a.csv (WARNING" in out
        from crowdheads.rig import rig_from_cameras

        save_rig(rig_from_cameras(true_cameras(), "center"), tmp_path / "calib.json")
        (tmp_path / "a.csv").write_text("frame,x,y\n")
        code, out, _ = run_cli(["validate", p], capsys)
        assert code == 0 and "matches the scene" in out and "a.csv (present)" in out

    def test_calibration_of_another_rig_exit_2(self, tmp_path, capsys):
        from crowdheads.rig import rig_from_cameras

        p = make_scene(tmp_path, extra_scene='calibration = "calib.json"')
        save_rig(rig_from_cameras(true_cameras(), "left"), tmp_path / "calib.json")
        code, _, err = run_cli(["validate", p], capsys)
        assert code == 2 and "calib.json" in err and "reference" in err
        (tmp_path / "calib.json").write_text("{not json")
        code, _, err = run_cli(["validate", p], capsys)
        assert code == 2 and "not valid JSON" in err


class TestCalibrateKnown:
    def test_round_trip(self, tmp_path, capsys):
        p = make_scene(tmp_path)
        cams = true_cameras()
        save_cameras_json(cams, tmp_path / "cameras.json", reference="center")
        out = tmp_path / "out" / "calibration.json"
        code, stdout, err = run_cli(["calibrate", p, "--known", tmp_path / "cameras.json", "-o", out],
                                    capsys)
        assert code == 0, err
        assert err == ""  # no warnings: K and sizes agree
        assert "center -> left" in stdout and "center -> right" in stdout and "+0.00%" in stdout
        rig = load_rig(out)
        assert rig.reference == "center" and rig.source == "known"
        assert list(rig.cameras) == list(IDS) and rig.neighbours == ["left", "right"]
        for cid in IDS:
            c = rig.cameras[cid].camera
            np.testing.assert_allclose(c.K, cams[cid].K, atol=1e-12)
            np.testing.assert_allclose(c.R, cams[cid].R, atol=1e-12)
            np.testing.assert_allclose(c.t, cams[cid].t, atol=1e-12)
            assert (c.width, c.height) == (W, H)
        for j in ("left", "right"):
            for h in (0.0, 1.4, 2.0):
                assert up_to_scale(rig.H(j, h), cm.plane_homography(cams["center"], cams[j], h)) < 1e-9
        diag = rig.diagnostics
        assert diag["method"] == "known" and diag["cameras_file"].endswith("cameras.json")
        d_left = np.linalg.norm(cams["left"].center - cams["center"].center)
        assert diag["baselines"]["left"]["cameras_m"] == pytest.approx(d_left)
        # save_rig / load_rig preserve everything
        save_rig(rig, tmp_path / "again.json")
        rig2 = load_rig(tmp_path / "again.json")
        for j in rig.neighbours:
            np.testing.assert_array_equal(rig2.F[j], rig.F[j])
            np.testing.assert_array_equal(rig2.H0[j], rig.H0[j])

    def test_default_output_is_scene_calibration_field(self, tmp_path, capsys):
        p = make_scene(tmp_path, extra_scene='calibration = "geom/rig.json"')
        save_cameras_json(true_cameras(), tmp_path / "cameras.json")
        code, stdout, _ = run_cli(["calibrate", p, "--known", tmp_path / "cameras.json"], capsys)
        assert code == 0 and (tmp_path / "geom" / "rig.json").is_file()
        assert "rig.json" in stdout
        code, out, _ = run_cli(["validate", p], capsys)  # and validate accepts it
        assert code == 0 and "matches the scene" in out

    def test_laser_baseline_difference_is_reported(self, tmp_path, capsys):
        p = make_scene(tmp_path, baselines={"left": 10.0, "right": 9.0})
        save_cameras_json(true_cameras(), tmp_path / "cameras.json")
        code, stdout, _ = run_cli(["calibrate", p, "--known", tmp_path / "cameras.json",
                                   "-o", tmp_path / "c.json"], capsys)
        d_left = np.linalg.norm(np.array(EYES["left"]) - EYES["center"])
        assert code == 0 and f"{d_left:.4f} m" in stdout
        assert f"{100 * (d_left - 10.0) / 10.0:+.2f}%" in stdout

    def test_missing_camera_exit_2(self, tmp_path, capsys):
        p = make_scene(tmp_path)
        cams = true_cameras()
        del cams["right"]
        save_cameras_json(cams, tmp_path / "cameras.json")
        code, _, err = run_cli(["calibrate", p, "--known", tmp_path / "cameras.json",
                                "-o", tmp_path / "c.json"], capsys)
        assert code == 2 and "cameras.json" in err and "no camera 'right'" in err
        assert not (tmp_path / "c.json").exists()

    def test_size_mismatch_exit_2(self, tmp_path, capsys):
        p = make_scene(tmp_path)
        cams = true_cameras()
        cams["left"] = cm.Camera(K, cams["left"].R, cams["left"].t, 128, 96, "left")
        save_cameras_json(cams, tmp_path / "cameras.json")
        code, _, err = run_cli(["calibrate", p, "--known", tmp_path / "cameras.json",
                                "-o", tmp_path / "c.json"], capsys)
        assert code == 2 and "cameras.left is 128x96" in err and "64x48" in err

    def test_K_mismatch_warns_and_uses_cameras_json(self, tmp_path, capsys):
        p = make_scene(tmp_path)
        cams = true_cameras()
        K2 = cm.intrinsics(63.0, 63.0, 31.5, 23.5)  # 5 % longer focal length
        cams["right"] = cm.Camera(K2, cams["right"].R, cams["right"].t, W, H, "right")
        save_cameras_json(cams, tmp_path / "cameras.json")
        code, _, err = run_cli(["calibrate", p, "--known", tmp_path / "cameras.json",
                                "-o", tmp_path / "c.json"], capsys)
        assert code == 0
        assert "warning: camera 'right'" in err and "5.0%" in err
        assert "left" not in err  # only the camera that differs
        np.testing.assert_allclose(load_rig(tmp_path / "c.json").cameras["right"].camera.K, K2)

    def test_malformed_cameras_json_exit_2(self, tmp_path, capsys):
        p = make_scene(tmp_path)
        d = {"format": "crowdheads-cameras", "version": 1,
             "cameras": {c: {"K": K.tolist(), "R": [[1, 0], [0, 1]], "t": [0, 0, 1]} for c in IDS}}
        (tmp_path / "cameras.json").write_text(json.dumps(d))
        code, _, err = run_cli(["calibrate", p, "--known", tmp_path / "cameras.json",
                                "-o", tmp_path / "c.json"], capsys)
        assert code == 2 and "cameras.json" in err and "R has shape" in err

    def test_camera_below_ground_exit_2(self, tmp_path, capsys):
        p = make_scene(tmp_path)
        cams = true_cameras()
        cams["left"] = cm.look_at(K, eye=(-9.0, -10.0, -1.0), target=(0, 0, -3.0), id="left")
        save_cameras_json(cams, tmp_path / "cameras.json")
        code, _, err = run_cli(["calibrate", p, "--known", tmp_path / "cameras.json",
                                "-o", tmp_path / "c.json"], capsys)
        assert code == 2 and "camera 'left' is not above the ground" in err


class TestCalibrateFromVideo:
    def test_frames_without_lines_exit_2_and_say_what_to_try(self, tmp_path, capsys):
        """Random-noise frames have no line segments: a clear error pointing at vertical_vp."""
        p = make_scene(tmp_path)
        code, _, err = run_cli(["calibrate", p, "-o", tmp_path / "c.json"], capsys)
        assert code == 2 and "vertical_vp" in err and "Traceback" not in err
        assert not (tmp_path / "c.json").exists()
