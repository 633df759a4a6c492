"""crowdheads.config: the scene file loader, its parameter dataclasses and its error messages."""

import copy
import dataclasses
import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from crowdheads.config import (CameraSpec, FrameRange, HeightmapParams, ParameterError, Scene,
                               SceneError, TrackingParams, load_scene, scene_from_dict)
from crowdheads.errors import UserError

W, H, N = 64, 48, 4
IDS = ("left", "center", "right")


# --------------------------------------------------------------------------- helpers

def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(v)


def dump_toml(d: dict) -> str:
    """Tiny TOML writer for the scene dicts of these tests (tables and arrays of tables)."""
    out = []
    for key, val in d.items():
        if isinstance(val, dict):
            out.append(f"[{key}]")
            out += [f"{k} = {_toml_value(v)}" for k, v in val.items()]
        elif isinstance(val, list) and val and all(isinstance(x, dict) for x in val):
            for t in val:
                out.append(f"[[{key}]]")
                out += [f"{k} = {_toml_value(v)}" for k, v in t.items()]
        else:
            out.insert(0, f"{key} = {_toml_value(val)}")
        out.append("")
    return "\n".join(out)


def write_frames(folder: Path, n=N, w=W, h=H, seed=0):
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    for i in range(n):
        cv2.imwrite(str(folder / f"frame_{i:04d}.png"), rng.integers(0, 255, (h, w, 3), np.uint8))
    return folder


def scene_dict() -> dict:
    """A valid scene (frames in folders 'left', 'center', 'right' next to the scene file)."""
    cams = []
    for cid in IDS:
        c = {"id": cid, "frames": cid, "fx": 60.0, "fy": 61.0, "cx": 31.5, "cy": 23.5}
        if cid != "center":
            c["baseline"] = 9.35 if cid == "left" else 10.1
        cams.append(c)
    return {"scene": {"version": 1, "name": "test-rig", "reference": "center"},
            "frames": {"start": 0, "step": 1},
            "camera": cams,
            "heightmap": {"h_min": 1.4, "h_max": 2.0, "dh": 0.025, "lam": 0.15},
            "tracking": {"theta_d": 0.2, "theta_h": 0.15, "theta_l": 1}}


@pytest.fixture
def rig_dir(tmp_path):
    for k, cid in enumerate(IDS):
        write_frames(tmp_path / cid, seed=k)
    return tmp_path


def write_scene(folder: Path, d: dict, name="scene.toml") -> Path:
    p = folder / name
    p.write_text(dump_toml(d))
    return p


def cam(d, cid):
    return next(c for c in d["camera"] if c["id"] == cid)


def error_of(path, **kw) -> str:
    with pytest.raises(SceneError) as e:
        load_scene(path, **kw)
    assert isinstance(e.value, UserError)
    return str(e.value)


def write_xml(path, K=None, dist=None, nodes=("camera_matrix", "distortion_coefficients")):
    K = np.array([[60.0, 0, 31.5], [0, 61.0, 23.5], [0, 0, 1]]) if K is None else K
    dist = np.zeros((5, 1)) if dist is None else dist
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    if "camera_matrix" in nodes:
        fs.write("camera_matrix", np.asarray(K, float))
    if "distortion_coefficients" in nodes:
        fs.write("distortion_coefficients", np.asarray(dist, float))
    fs.write("image_width", W)
    fs.release()
    return path


# --------------------------------------------------------------------------- good scenes

class TestLoadScene:
    def test_valid_scene_fields(self, rig_dir):
        s = load_scene(write_scene(rig_dir, scene_dict()))
        assert isinstance(s, Scene)
        assert s.name == "test-rig" and s.reference == "center"
        assert s.camera_ids == IDS
        assert s.path == (rig_dir / "scene.toml").resolve()
        left = s.camera("left")
        assert isinstance(left, CameraSpec)
        assert left.frames == (rig_dir / "left").resolve()
        np.testing.assert_array_equal(left.K, [[60, 0, 31.5], [0, 61, 23.5], [0, 0, 1]])
        assert left.K.dtype == np.float64 and not left.K.flags.writeable
        assert left.distortion is None and left.baseline == 9.35
        assert s.camera("right").baseline == 10.1
        assert s.reference_camera.id == "center" and s.reference_camera.baseline is None
        assert [c.id for c in s.neighbours] == ["left", "right"]
        assert all(c.n_frames == N and c.size == (W, H) for c in s.cameras)
        assert s.n_frames == N and s.frame_indices() == range(0, N)

    def test_defaults_when_sections_are_omitted(self, rig_dir):
        d = scene_dict()
        for k in ("frames", "heightmap", "tracking"):
            del d[k]
        del d["scene"]["name"]
        s = load_scene(write_scene(rig_dir, d, "my_rig.toml"))
        assert s.name == "my_rig"
        assert s.frames == FrameRange(0, None, 1)
        assert s.heightmap == HeightmapParams()
        assert (s.heightmap.h_min, s.heightmap.h_max, s.heightmap.dh) == (1.40, 2.00, 0.025)
        assert s.tracking == TrackingParams(0.20, 0.15, 1)
        assert s.calibration is None and s.annotations is None

    def test_paths_relative_to_scene_file_not_cwd(self, rig_dir, tmp_path_factory, monkeypatch):
        d = scene_dict()
        d["scene"]["calibration"] = "out/calibration.json"
        d["scene"]["annotations"] = "ann.csv"
        cam(d, "right")["frames"] = "right/frame_*.png"
        p = write_scene(rig_dir, d)
        monkeypatch.chdir(tmp_path_factory.mktemp("elsewhere"))
        s = load_scene(p)
        assert s.calibration == rig_dir.resolve() / "out" / "calibration.json"
        assert s.annotations == rig_dir.resolve() / "ann.csv"
        right = s.camera("right")
        assert right.is_glob and right.frames == str(rig_dir.resolve() / "right" / "frame_*.png")
        assert right.n_frames == N

    def test_glob_in_folder_with_glob_characters(self, tmp_path):
        folder = tmp_path / "rig[1]"
        for k, cid in enumerate(IDS):
            write_frames(folder / cid, seed=k)
        d = scene_dict()
        cam(d, "left")["frames"] = "left/*.png"
        s = load_scene(write_scene(folder, d))
        assert s.camera("left").n_frames == N and s.camera("center").n_frames == N

    def test_distortion_inline(self, rig_dir):
        d = scene_dict()
        cam(d, "left")["distortion"] = [0.1, -0.02, 0.0, 0.0, 0.001]
        cam(d, "right")["distortion"] = [0.0, 0.0, 0.0, 0.0, 0.0]
        s = load_scene(write_scene(rig_dir, d))
        np.testing.assert_array_equal(s.camera("left").distortion, [0.1, -0.02, 0, 0, 0.001])
        assert s.camera("right").distortion is None  # all zeros = pinhole

    def test_parameters_are_read(self, rig_dir):
        d = scene_dict()
        d["heightmap"].update(h_min=1.5, h_max=1.9, dh=0.05, lam=0.07, K=4, K_du=0.3, K_vu=2.5,
                              head_length=0.2, bp_iterations=10)
        d["tracking"].update(theta_d=0.3, theta_h=0.1, theta_l=3)
        d["frames"] = {"start": 1, "stop": 4, "step": 2}
        s = load_scene(write_scene(rig_dir, d))
        hm = s.heightmap
        assert (hm.h_min, hm.h_max, hm.dh, hm.lam, hm.K, hm.K_vu) == (1.5, 1.9, 0.05, 0.07, 4.0, 2.5)
        assert isinstance(hm.K, float) and hm.K_vu_effective == 2.5 and hm.n_labels == 9
        assert s.tracking == TrackingParams(0.3, 0.1, 3)
        assert s.frame_indices() == range(1, 4, 2)

    def test_check_frames_false_does_not_open_frames(self, tmp_path):
        s = load_scene(write_scene(tmp_path, scene_dict()), check_frames=False)  # no folders
        assert s.camera("left").n_frames is None and s.n_frames is None

    def test_template_parses(self):
        tpl = Path(__file__).resolve().parents[1] / "sample_configs" / "real_rig_template.toml"
        s = load_scene(tpl, check_frames=False)  # its intrinsics XML ships beside it
        assert s.camera("center").intrinsics_file.name == "center.xml"
        assert s.camera("center").fx == 1400.0

    def test_template_fields_are_all_known(self, tmp_path):
        import tomllib

        tpl = Path(__file__).resolve().parents[1] / "sample_configs" / "real_rig_template.toml"
        d = tomllib.loads(tpl.read_text())
        write_xml(tmp_path / "c.xml", K=np.array([[1400.0, 0, 959.5], [0, 1400, 539.5], [0, 0, 1]]))
        cam(d, "center")["intrinsics"] = str(tmp_path / "c.xml")
        s = scene_from_dict(d, tmp_path / "t.toml", check_frames=False)
        assert s.reference == "center" and s.camera("center").fx == 1400.0
        assert [c.baseline for c in s.neighbours] == [9.35, 10.10]


class TestSceneFromDict:
    def test_same_rules_as_file(self, rig_dir):
        d = scene_dict()
        s = scene_from_dict(copy.deepcopy(d), rig_dir / "virtual.toml")
        assert s.camera("left").n_frames == N
        cam(d, "left")["fx"] = "abc"
        with pytest.raises(SceneError, match=r"virtual.toml: field camera 'left'.fx"):
            scene_from_dict(d, rig_dir / "virtual.toml")


# --------------------------------------------------------------------------- mistakes

def _del(path):
    def f(d):
        *head, last = path
        t = d
        for k in head:
            t = cam(d, k) if k in IDS else t[k]
        del t[last]
    return f


def _set(path, value):
    def f(d):
        *head, last = path
        t = d
        for k in head:
            t = cam(d, k) if k in IDS else t[k]
        t[last] = value
    return f


MISTAKES = [
    # (what, mutation, field named in the message, words of the expectation)
    ("missing fx", _del(["left", "fx"]), "camera 'left'.fx", "missing"),
    ("missing all intrinsics", lambda d: [cam(d, "left").pop(k) for k in ("fx", "fy", "cx", "cy")],
     "camera 'left'.fx", "intrinsics"),
    ("missing frames", _del(["right", "frames"]), "camera 'right'.frames", "missing"),
    ("missing id", _del(["right", "id"]), "camera[2].id", "missing"),
    ("missing reference", _del(["scene", "reference"]), "scene.reference", "missing"),
    ("missing version", _del(["scene", "version"]), "scene.version", "missing"),
    ("missing scene table", lambda d: d.pop("scene"), "scene", "missing"),
    ("missing cameras", lambda d: d.pop("camera"), "camera", "three or more"),
    ("missing baseline", _del(["right", "baseline"]), "camera 'right'.baseline", "laser-measured"),
    ("wrong type fx", _set(["left", "fx"], "abc"), "camera 'left'.fx",
     "expected a number > 0, got 'abc'"),
    ("wrong type cy", _set(["right", "cy"], [1.0]), "camera 'right'.cy", "expected a number"),
    ("bool as number", _set(["left", "fy"], True), "camera 'left'.fy", "boolean"),
    ("wrong type id", _set(["left", "id"], 3), "camera[0].id", "expected a camera id string"),
    ("wrong type lam", _set(["heightmap", "lam"], "high"), "heightmap.lam", "expected a number"),
    ("float theta_l", _set(["tracking", "theta_l"], 1.5), "tracking.theta_l", "expected an integer"),
    ("wrong type frames", _set(["left", "frames"], 5), "camera 'left'.frames", "expected a video"),
    ("NaN fx", _set(["left", "fx"], float("nan")), "camera 'left'.fx", "finite"),
    ("inf baseline", _set(["left", "baseline"], float("inf")), "camera 'left'.baseline", "finite"),
    ("NaN distortion", _set(["left", "distortion"], [0.0, float("nan"), 0.0, 0.0, 0.0]),
     "camera 'left'.distortion[1]", "finite"),
    ("NaN h_max", _set(["heightmap", "h_max"], float("nan")), "heightmap.h_max", "finite"),
    ("NaN theta_d", _set(["tracking", "theta_d"], float("nan")), "tracking.theta_d", "finite"),
    ("h_min >= h_max", _set(["heightmap", "h_min"], 2.0), "heightmap.h_min", "h_min < h_max"),
    ("dh not dividing", _set(["heightmap", "dh"], 0.07), "heightmap.dh", "divides"),
    ("dh zero", _set(["heightmap", "dh"], 0.0), "heightmap.dh", "> 0"),
    ("negative lam", _set(["heightmap", "lam"], -0.1), "heightmap.lam", ">= 0"),
    ("K zero", _set(["heightmap", "K"], 0.0), "heightmap.K", "> 0"),
    ("negative K_du", _set(["heightmap", "K_du"], -1.0), "heightmap.K_du", ">= 0"),
    ("negative theta_h", _set(["tracking", "theta_h"], -0.1), "tracking.theta_h", ">= 0"),
    ("negative theta_l", _set(["tracking", "theta_l"], -1), "tracking.theta_l", ">= 0"),
    ("negative max_gap", _set(["tracking", "max_gap"], -2), "tracking.max_gap", ">= 0"),
    ("text fill_gaps", _set(["tracking", "fill_gaps"], "yes"), "tracking.fill_gaps", "true or false"),
    ("zero bp iterations", _set(["heightmap", "bp_iterations"], 0), "heightmap.bp_iterations", ">= 1"),
    ("text ground_margin", _set(["heightmap", "ground_margin"], "on"), "heightmap.ground_margin",
     "expected a number"),
    ("body band below the ground", _set(["heightmap", "h_body"], 1.6), "heightmap.h_body",
     "at most h_min"),
    ("body band off the label grid", _set(["heightmap", "h_body"], 0.33), "heightmap.h_body",
     "multiple of dh"),
    ("negative start", _set(["frames", "start"], -1), "frames.start", ">= 0"),
    ("stop <= start", lambda d: d["frames"].update(start=2, stop=2), "frames.stop", "> 2"),
    ("zero step", _set(["frames", "step"], 0), "frames.step", ">= 1"),
    ("negative fx", _set(["left", "fx"], -5.0), "camera 'left'.fx", "> 0"),
    ("zero baseline", _set(["left", "baseline"], 0.0), "camera 'left'.baseline", "> 0"),
    ("unknown reference", _set(["scene", "reference"], "middle"), "scene.reference",
     "'middle' is not one of the camera ids"),
    ("duplicate id", _set(["right", "id"], "left"), "camera[2].id", "duplicate id 'left'"),
    ("bad id", _set(["right", "id"], "my cam"), "camera[2].id", "no spaces"),
    ("unknown field typo", _set(["heightmap", "lamda"], 0.2), "heightmap.lamda",
     "did you mean 'lam'"),
    ("unknown camera field", _set(["left", "focal"], 60.0), "camera 'left'.focal", "allowed: id, frames"),
    ("unknown scene field", _set(["scene", "refrence"], "x"), "scene.refrence", "reference"),
    ("unknown section", lambda d: d.update(tracker={"theta_d": 0.1}), "tracker", "allowed"),
    ("misplaced top-level key", lambda d: d.update(lam=0.2), "lam", "belongs inside the table [heightmap]"),
    ("version 2", _set(["scene", "version"], 2), "scene.version", "expected 1"),
    ("two cameras", lambda d: d["camera"].pop(), "camera", "three or more"),
    ("baseline on reference", _set(["center", "baseline"], 1.0), "camera 'center'.baseline",
     "not allowed on the reference"),
    ("short distortion", _set(["left", "distortion"], [0.1, 0.0]), "camera 'left'.distortion",
     "5 numbers"),
    ("inline and xml", _set(["left", "intrinsics"], "left.xml"), "camera 'left'.intrinsics",
     "not both"),
    ("section not a table", lambda d: d.update(heightmap=3), "heightmap", "expected a [heightmap] table"),
]


class TestSceneErrors:
    @pytest.mark.parametrize("what,mutate,fld,expect", MISTAKES, ids=[m[0] for m in MISTAKES])
    def test_message_names_file_field_and_expectation(self, tmp_path, what, mutate, fld, expect):
        d = scene_dict()
        mutate(d)
        p = write_scene(tmp_path, d, "bad_scene.toml")
        msg = error_of(p, check_frames=False)
        assert msg.startswith(f"{p}: "), msg
        assert f"field {fld}:" in msg or f"field {fld} " in msg, msg
        assert expect in msg, msg

    def test_error_attributes(self, tmp_path):
        d = scene_dict()
        cam(d, "left")["fx"] = "abc"
        p = write_scene(tmp_path, d)
        with pytest.raises(SceneError) as e:
            load_scene(p, check_frames=False)
        assert e.value.file == str(p) and e.value.field == "camera 'left'.fx"
        assert str(e.value) == f"{p}: field camera 'left'.fx: expected a number > 0, got 'abc'"

    def test_toml_syntax_error_gives_line(self, tmp_path):
        p = tmp_path / "s.toml"
        p.write_text('[scene]\nversion = 1\nreference = "center\n')
        msg = error_of(p)
        assert str(p) in msg and "not valid TOML" in msg and "line 3" in msg

    def test_single_camera_table_instead_of_array(self, tmp_path):
        p = tmp_path / "s.toml"
        p.write_text('[scene]\nversion = 1\nreference = "a"\n[camera]\nid = "a"\n')
        assert "write [[camera]], not [camera]" in error_of(p, check_frames=False)

    def test_missing_and_directory_scene_file(self, tmp_path):
        assert "does not exist" in error_of(tmp_path / "nope.toml")
        assert "is a folder" in error_of(tmp_path)

    def test_not_utf8(self, tmp_path):
        p = tmp_path / "s.toml"
        p.write_bytes(b"\xff\xfe[scene]")
        assert "UTF-8" in error_of(p)


class TestXmlIntrinsics:
    def _scene(self, rig_dir, xml_name="center.xml"):
        d = scene_dict()
        c = cam(d, "center")
        for k in ("fx", "fy", "cx", "cy"):
            del c[k]
        c["intrinsics"] = f"intrinsics/{xml_name}"
        (rig_dir / "intrinsics").mkdir(exist_ok=True)
        return write_scene(rig_dir, d)

    def test_good_xml(self, rig_dir):
        p = self._scene(rig_dir)
        K = np.array([[58.0, 0.0, 30.0], [0.0, 59.0, 22.0], [0.0, 0.0, 1.0]])
        write_xml(rig_dir / "intrinsics" / "center.xml", K=K, dist=np.array([[0.1, 0.01, 0, 0, 0]]))
        c = load_scene(p).camera("center")
        np.testing.assert_array_equal(c.K, K)
        np.testing.assert_allclose(c.distortion, [0.1, 0.01, 0, 0, 0])
        assert c.intrinsics_file == rig_dir.resolve() / "intrinsics" / "center.xml"

    def test_four_coefficients_padded(self, rig_dir):
        p = self._scene(rig_dir)
        write_xml(rig_dir / "intrinsics" / "center.xml", dist=np.array([0.1, 0.0, 0.0, 0.0]))
        np.testing.assert_allclose(load_scene(p).camera("center").distortion, [0.1, 0, 0, 0, 0])

    def test_missing_xml(self, rig_dir):
        msg = error_of(self._scene(rig_dir))
        assert "field camera 'center'.intrinsics" in msg and "center.xml does not exist" in msg

    def test_xml_without_nodes(self, rig_dir):
        p = self._scene(rig_dir)
        write_xml(rig_dir / "intrinsics" / "center.xml", nodes=("camera_matrix",))
        msg = error_of(p)
        assert "camera 'center'.intrinsics" in msg
        assert "no node distortion_coefficients" in msg and "image_width" in msg

    def test_unparsable_xml(self, rig_dir, capfd):
        p = self._scene(rig_dir)
        (rig_dir / "intrinsics" / "center.xml").write_text("<<< not xml")
        msg = error_of(p)
        assert "camera 'center'.intrinsics" in msg and "cannot parse" in msg

    def test_xml_wrong_shape_and_nan(self, rig_dir):
        p = self._scene(rig_dir)
        write_xml(rig_dir / "intrinsics" / "center.xml", K=np.eye(2))
        assert "expected a 3x3 matrix" in error_of(p)
        K = np.array([[60.0, 0, 31.5], [0, np.nan, 23.5], [0, 0, 1]])
        write_xml(rig_dir / "intrinsics" / "center.xml", K=K)
        assert "NaN" in error_of(p)

    def test_xml_with_inline_distortion_rejected(self, rig_dir):
        d = scene_dict()
        c = cam(d, "center")
        for k in ("fx", "fy", "cx", "cy"):
            del c[k]
        c["intrinsics"] = "c.xml"
        c["distortion"] = [0.0] * 5
        write_xml(rig_dir / "c.xml")
        msg = error_of(write_scene(rig_dir, d))
        assert "camera 'center'.distortion" in msg and "not allowed" in msg


class TestFrameChecks:
    def test_unreadable_frames_folder(self, rig_dir):
        d = scene_dict()
        cam(d, "left")["frames"] = "no_such_folder"
        p = write_scene(rig_dir, d)
        msg = error_of(p)
        assert msg.startswith(str(p)) and "field camera 'left'.frames" in msg
        assert "no_such_folder does not exist" in msg
        load_scene(p, check_frames=False)  # the file itself is fine

    def test_corrupt_frame(self, rig_dir):
        (rig_dir / "right" / "frame_0002.png").write_bytes(b"garbage")
        msg = error_of(write_scene(rig_dir, scene_dict()))
        assert "field camera 'right'.frames" in msg and "frame 2" in msg and "frame_0002.png" in msg

    def test_frame_of_other_size_within_camera(self, rig_dir):
        cv2.imwrite(str(rig_dir / "center" / "frame_0001.png"), np.zeros((H, W + 1, 3), np.uint8))
        msg = error_of(write_scene(rig_dir, scene_dict()))
        assert "field camera 'center'.frames" in msg
        assert "frame 1" in msg and "65x48" in msg and "same size" in msg

    def test_cameras_may_differ_in_size(self, rig_dir):
        import shutil

        shutil.rmtree(rig_dir / "left")
        write_frames(rig_dir / "left", w=80, h=60)
        s = load_scene(write_scene(rig_dir, scene_dict()))
        assert s.camera("left").size == (80, 60) and s.camera("right").size == (W, H)

    def test_frame_counts_differ_between_cameras(self, rig_dir):
        (rig_dir / "right" / "frame_0003.png").unlink()
        msg = error_of(write_scene(rig_dir, scene_dict()))
        assert "field camera 'right'.frames" in msg
        assert "has 3 frames" in msg and "'center' has 4" in msg

    def test_frame_range_beyond_count(self, rig_dir):
        d = scene_dict()
        d["frames"]["stop"] = 10
        msg = error_of(write_scene(rig_dir, d))
        assert "field frames.stop" in msg and "at most 4" in msg
        d["frames"] = {"start": 4}
        assert "field frames.start" in error_of(write_scene(rig_dir, d))

    def test_principal_point_outside_image(self, rig_dir):
        d = scene_dict()
        cam(d, "left")["cx"] = 959.5
        msg = error_of(write_scene(rig_dir, d))
        assert "field camera 'left'.cx" in msg and "outside the 64x48 frames" in msg

    def test_video_source(self, rig_dir):
        vw = cv2.VideoWriter(str(rig_dir / "center.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 10, (W, H))
        assert vw.isOpened()
        for i in range(N):
            vw.write(np.full((H, W, 3), 50 * i, np.uint8))
        vw.release()
        d = scene_dict()
        cam(d, "center")["frames"] = "center.avi"
        s = load_scene(write_scene(rig_dir, d))
        c = s.camera("center")
        assert c.frames == rig_dir.resolve() / "center.avi" and c.n_frames == N and c.size == (W, H)
        from crowdheads.frames import read_rig_frame

        imgs = read_rig_frame(s, 3)
        assert abs(float(imgs["center"].mean()) - 150) < 3

    def test_video_count_mismatch(self, rig_dir):
        vw = cv2.VideoWriter(str(rig_dir / "center.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 10, (W, H))
        for i in range(N + 2):
            vw.write(np.full((H, W, 3), 10, np.uint8))
        vw.release()
        d = scene_dict()
        cam(d, "center")["frames"] = "center.avi"
        msg = error_of(write_scene(rig_dir, d))
        assert "has 4 frames but the reference camera 'center' has 6" in msg


# --------------------------------------------------------------------------- dataclasses

class TestHeightmapParams:
    def test_defaults_and_labels(self):
        p = HeightmapParams()
        # the paper's search interval and step; lam, K, K_du, K_vu tuned on the synthetic scenes
        assert (p.h_min, p.h_max, p.dh) == (1.40, 2.00, 0.025)
        assert (p.lam, p.K, p.K_du, p.K_vu) == (0.45, 5.0, 0.70, 0.5)
        assert p.fine_weight == 0.5  # extension of the paper: the two-scale data term (0 = off)
        assert p.ground_margin == 0.2  # extension of the paper: ground evidence (None = off)
        # (2.00 - 1.40) / 0.025 = 24 steps -> 25 labels 1.400, 1.425, ..., 2.000, below them the
        # body band (extension) 0.700 .. 1.375 = 28 labels, above them the guard band
        # (extension) 2.025 .. 2.200 = 8 labels, then unknown
        assert p.n_labels == 25 and p.h_guard == 0.2 and p.n_guard == 8
        assert p.h_body == 0.7 and p.n_body == 28 and p.h_floor == pytest.approx(0.70)
        assert p.unknown_label == 28 + 25 + 8 == 61
        h = p.heights
        assert h.dtype == np.float32 and h.shape == (61,)
        np.testing.assert_allclose(h[[0, 1, 27, 28, 29, 52, 53, 60]],
                                   [0.70, 0.725, 1.375, 1.40, 1.425, 2.00, 2.025, 2.20], atol=1e-6)
        q = HeightmapParams(h_guard=0, h_body=0)          # the paper's label set
        assert q.n_guard == 0 and q.n_body == 0 and q.unknown_label == 25 and q.heights.shape == (25,)
        np.testing.assert_allclose(q.heights[[0, 24]], [1.40, 2.00], atol=1e-6)
        assert p.h_mid == pytest.approx(1.70)

    def test_h_body_checked(self):
        assert HeightmapParams(h_body=1.4).h_floor == 0.0 and HeightmapParams(h_body=1.4).heights[0] == 0.0
        # the default follows dh and h_min (a scene that never names h_body stays valid)
        assert HeightmapParams(dh=0.04, h_max=2.04).h_body == pytest.approx(0.68)
        assert HeightmapParams(h_min=0.6, h_max=1.2).h_body == pytest.approx(0.6)
        with pytest.raises(ParameterError, match=r"heightmap\.h_body.*multiple of dh"):
            HeightmapParams(h_body=0.71)
        with pytest.raises(ParameterError, match=r"heightmap\.h_body.*at most h_min"):
            HeightmapParams(h_body=1.5)
        with pytest.raises(ParameterError, match=r"heightmap\.h_body.*>= 0"):
            HeightmapParams(h_body=-0.1)
        with pytest.raises(ParameterError, match=r"heightmap\.h_body"):
            dataclasses.replace(HeightmapParams(), h_body="a lot")

    def test_ground_margin_negative_is_off(self):
        assert HeightmapParams(ground_margin=0.3).ground_margin == 0.3
        assert HeightmapParams(ground_margin=-1).ground_margin is None
        assert HeightmapParams(ground_margin=None).ground_margin is None
        assert dataclasses.replace(HeightmapParams(), ground_margin=-0.5).ground_margin is None

    def test_occlusion_margin_negative_is_off(self):
        assert HeightmapParams(occlusion_margin=0.1).occlusion_margin == 0.1
        assert HeightmapParams(occlusion_margin=-1).occlusion_margin is None
        assert HeightmapParams(occlusion_margin=None).occlusion_margin is None
        with pytest.raises(ParameterError, match=r"heightmap\.occlusion_margin"):
            HeightmapParams(occlusion_margin="some")

    def test_support_gamma_zero_or_negative_is_off(self):
        assert HeightmapParams().support_gamma == 3.0   # extension of the paper: on by default
        assert HeightmapParams(support_gamma=5).support_gamma == 5.0
        assert HeightmapParams(support_gamma=0).support_gamma is None
        assert HeightmapParams(support_gamma=-1).support_gamma is None
        assert HeightmapParams(support_gamma=None).support_gamma is None
        with pytest.raises(ParameterError, match=r"heightmap\.support_gamma"):
            HeightmapParams(support_gamma="wide")

    def test_contrast_sigma_zero_or_negative_is_off(self):
        p = HeightmapParams()
        assert (p.contrast_sigma, p.K_min) == (None, 0.5)   # extension of the paper: off by default
        assert HeightmapParams(contrast_sigma=3).contrast_sigma == 3.0
        assert HeightmapParams(contrast_sigma=0).contrast_sigma is None
        assert HeightmapParams(contrast_sigma=-2).contrast_sigma is None
        with pytest.raises(ParameterError, match=r"heightmap\.contrast_sigma"):
            HeightmapParams(contrast_sigma="sharp")
        with pytest.raises(ParameterError, match=r"heightmap\.K_min"):
            HeightmapParams(K_min=-0.1)

    def test_K_vu_none_means_K(self):
        assert HeightmapParams(K=3.0, K_vu=None).K_vu_effective == 3.0
        assert HeightmapParams(K=3.0, K_vu=1.0).K_vu_effective == 1.0

    def test_label_heights(self):
        p = HeightmapParams(h_min=1.5, h_max=1.6, dh=0.05, h_guard=0.0, h_body=0.0)
        out = p.label_heights(np.array([[0, 1], [2, 3]]))
        assert out.dtype == np.float32
        np.testing.assert_allclose(out[0], [1.5, 1.55], atol=1e-6)
        assert out[1, 0] == pytest.approx(1.6) and np.isnan(out[1, 1])
        b = HeightmapParams(h_min=1.5, h_max=1.6, dh=0.05, h_guard=0.05, h_body=0.1)
        out = b.label_heights(np.array([0, 1, 2, 4, 5, 6]))   # body 1.40, 1.45; 1.5 .. 1.6; guard 1.65
        np.testing.assert_allclose(out[:5], [1.4, 1.45, 1.5, 1.6, 1.65], atol=1e-6)
        assert np.isnan(out[5])

    def test_replace_is_validated(self):
        p = HeightmapParams()
        assert dataclasses.replace(p, lam=0.2).lam == 0.2
        with pytest.raises(ParameterError, match=r"heightmap.h_min: expected h_min < h_max"):
            dataclasses.replace(p, h_min=2.5)
        with pytest.raises(UserError):
            dataclasses.replace(p, dh=float("nan"))

    def test_frozen_and_hashable(self):
        p = HeightmapParams()
        with pytest.raises(dataclasses.FrozenInstanceError):
            p.lam = 1.0
        assert hash(p) == hash(HeightmapParams()) and p == HeightmapParams()

    def test_h_guard_validation(self):
        assert HeightmapParams(h_guard=0.05).n_guard == 2
        with pytest.raises(ParameterError, match=r"heightmap.h_guard: expected a multiple of dh"):
            HeightmapParams(h_guard=0.03)
        with pytest.raises(ParameterError, match=r"heightmap.h_guard"):
            HeightmapParams(h_guard=-0.1)

    def test_dh_tolerance(self):
        assert HeightmapParams(h_min=1.4, h_max=2.0, dh=0.1).n_labels == 7
        with pytest.raises(ParameterError):
            HeightmapParams(h_min=1.4, h_max=2.0, dh=0.11)


class TestTrackingParams:
    def test_defaults_and_validation(self):
        t = TrackingParams()
        assert (t.theta_d, t.theta_h, t.theta_l) == (0.20, 0.15, 1)
        assert isinstance(TrackingParams(theta_l=np.int64(2)).theta_l, int)
        with pytest.raises(ParameterError, match="tracking.theta_l: expected an integer"):
            TrackingParams(theta_l=1.0)
        with pytest.raises(ParameterError, match="tracking.theta_d"):
            TrackingParams(theta_d=-0.1)

    def test_gap_bridging_fields(self):
        t = TrackingParams(max_gap=np.int64(2), fill_gaps=np.bool_(False))
        assert t.max_gap == 2 and type(t.max_gap) is int and t.fill_gaps is False
        with pytest.raises(ParameterError, match="tracking.max_gap: expected an integer"):
            TrackingParams(max_gap=1.5)
        with pytest.raises(ParameterError, match="tracking.fill_gaps: expected true or false, got 1"):
            TrackingParams(fill_gaps=1)


class TestFrameRange:
    def test_indices(self):
        assert FrameRange().indices(5) == range(0, 5)
        assert FrameRange(1, 5, 2).indices(5) == range(1, 5, 2)
        with pytest.raises(ParameterError, match="frames.stop"):
            FrameRange(0, 6).indices(5)
        with pytest.raises(ParameterError, match="frames.start"):
            FrameRange(5).indices(5)

    @pytest.mark.parametrize("text,expected", [("0:500", FrameRange(0, 500, 1)),
                                               ("10::2", FrameRange(10, None, 2)),
                                               (":20", FrameRange(0, 20, 1)),
                                               ("7", FrameRange(7, 8, 1))])
    def test_parse(self, text, expected):
        assert FrameRange.parse(text) == expected

    @pytest.mark.parametrize("text", ["a:b", "1:2:3:4", "5:3", "0:10:0"])
    def test_parse_errors(self, text):
        with pytest.raises(ParameterError):
            FrameRange.parse(text)


class TestScene:
    def test_camera_lookup_error_lists_ids(self, rig_dir):
        s = load_scene(write_scene(rig_dir, scene_dict()), check_frames=False)
        with pytest.raises(UserError, match="cameras: left, center, right"):
            s.camera("middle")

    def test_replace_parameters(self, rig_dir):
        s = load_scene(write_scene(rig_dir, scene_dict()))
        s2 = dataclasses.replace(s, heightmap=dataclasses.replace(s.heightmap, lam=0.08))
        assert s2.heightmap.lam == 0.08 and s.heightmap.lam == 0.15
        assert s2.cameras is s.cameras
        with pytest.raises(ParameterError, match="scene.reference"):
            dataclasses.replace(s, reference="nope")

    def test_frame_indices_without_count(self, rig_dir):
        d = scene_dict()
        s = load_scene(write_scene(rig_dir, d), check_frames=False)
        with pytest.raises(ParameterError, match="unknown"):
            s.frame_indices()
        assert s.frame_indices(3) == range(3)


class TestManualVanishingGeometry:
    """Optional per-camera ``vertical_vp`` / ``horizon`` (scenes without buildings)."""

    def _scene(self, tmp_path, extra: str) -> Path:
        import cv2

        lines = ["[scene]", "version = 1", 'reference = "b"', ""]
        for i, cid in enumerate("abc"):
            d = tmp_path / cid
            d.mkdir()
            for k in range(2):
                cv2.imwrite(str(d / f"{k:03d}.png"), np.zeros((8, 10, 3), np.uint8))
            lines += ["[[camera]]", f'id = "{cid}"', f'frames = "{cid}"',
                      "fx = 10.0", "fy = 10.0", "cx = 4.5", "cy = 3.5"]
            if cid != "b":
                lines.append("baseline = 9.0")
            if cid == "a":
                lines.append(extra)
            lines.append("")
        p = tmp_path / "scene.toml"
        p.write_text("\n".join(lines))
        return p

    def test_values_are_read(self, tmp_path):
        s = load_scene(self._scene(tmp_path, "vertical_vp = [5.0, 400.0]\nhorizon = [0.0, 1.0, 20.0]"))
        a = s.camera("a")
        np.testing.assert_array_equal(a.vertical_vp, [5.0, 400.0])
        np.testing.assert_array_equal(a.horizon, [0.0, 1.0, 20.0])
        assert s.camera("b").vertical_vp is None and s.camera("b").horizon is None

    @pytest.mark.parametrize("extra, field", [
        ("vertical_vp = [1.0]", "vertical_vp"),
        ("vertical_vp = 3.0", "vertical_vp"),
        ("horizon = [0.0, 0.0, 1.0]", "horizon"),
        ('horizon = [1.0, "x", 2.0]', "horizon[1]"),
        ("vertical_vp = [nan, 1.0]", "vertical_vp[0]"),
    ])
    def test_bad_values_name_the_field(self, tmp_path, extra, field):
        p = self._scene(tmp_path, extra)
        with pytest.raises(SceneError) as e:
            load_scene(p)
        msg = str(e.value)
        assert "scene.toml" in msg and f"camera 'a'.{field}" in msg
