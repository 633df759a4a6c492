"""crowdheads.rig: Rig from known cameras, calibration.json and cameras.json round trips and
the errors of malformed files."""

import json

import numpy as np
import pytest

from crowdheads import camera as cm
from crowdheads.errors import UserError
from crowdheads.rig import (FORMAT, VERSION, Rig, RigFileError, load_cameras_json, load_rig,
                            rig_from_cameras, save_cameras_json, save_rig)

K = cm.intrinsics(800.0, 800.0, 479.5, 269.5)


def cameras():
    eyes = {"left": (-9.0, -10.0, 6.0), "center": (0.0, -14.0, 7.0), "right": (10.0, -9.0, 5.5)}
    return {cid: cm.look_at(K, eye=e, target=(0.0, 2.0, 0.0), width=960, height=540, id=cid)
            for cid, e in eyes.items()}


def up_to_scale(A, B):
    A = np.asarray(A).ravel() / np.linalg.norm(A)
    B = np.asarray(B).ravel() / np.linalg.norm(B)
    return min(np.abs(A - B).max(), np.abs(A + B).max())


@pytest.fixture
def rig():
    return rig_from_cameras(cameras(), "center", diagnostics={"note": "test"})


class TestRigFromCameras:
    def test_geometry_per_camera_and_pair(self, rig):
        cams = cameras()
        assert rig.reference == "center" and rig.ref.id == "center"
        assert list(rig.cameras) == ["left", "center", "right"]
        assert rig.neighbours == ["left", "right"]
        for cid, g in rig.cameras.items():
            np.testing.assert_allclose(g.v, cm.vertical_vanishing_point(cams[cid]))
            np.testing.assert_allclose(g.l, cm.vanishing_line(cams[cid]))
            assert g.alpha == pytest.approx(cm.homology_alpha(cams[cid]))
            np.testing.assert_allclose(g.homology(1.5), cm.homology(g.v, g.l, g.alpha, 1.5))
        for j in rig.neighbours:
            assert up_to_scale(rig.F[j], cm.fundamental_matrix(cams["center"], cams[j])) < 1e-12
            assert up_to_scale(rig.H0[j], cm.plane_homography(cams["center"], cams[j], 0.0)) < 1e-12

    def test_variable_height_homography_maps_points_at_height(self, rig):
        cams = cameras()
        rng = np.random.default_rng(0)
        for j in rig.neighbours:
            for h in (0.0, 1.4, 1.7, 2.0):
                X = np.column_stack([rng.uniform(-4, 4, 10), rng.uniform(0, 8, 10), np.full(10, h)])
                x_j = cm.apply_homography(rig.H(j, h), cams["center"].project(X))
                np.testing.assert_allclose(x_j, cams[j].project(X), atol=1e-7)

    def test_epipolar_segment(self, rig):
        x = np.array([[400.0, 300.0], [600.0, 350.0]])
        p_min, p_max = rig.epipolar_segment("left", x, 1.4, 2.0)
        np.testing.assert_allclose(p_min, cm.apply_homography(rig.H("left", 1.4), x))
        np.testing.assert_allclose(p_max, cm.apply_homography(rig.H("left", 2.0), x))

    def test_ids_follow_dict_keys(self):
        cams = {"a": cameras()["left"], "b": cameras()["center"]}  # camera ids differ from keys
        r = rig_from_cameras(cams, "b")
        assert r.cameras["a"].camera.id == "a" and r.ref.camera.id == "b"

    def test_unknown_reference(self):
        with pytest.raises(RigFileError, match="reference camera 'middle' is not one of"):
            rig_from_cameras(cameras(), "middle")


class TestSaveLoadRig:
    def test_round_trip(self, rig, tmp_path):
        p = save_rig(rig, tmp_path / "calibration.json")
        d = json.loads(p.read_text())
        assert d["format"] == FORMAT and d["version"] == VERSION and d["source"] == "known"
        r2 = load_rig(p)
        assert isinstance(r2, Rig)
        assert r2.reference == rig.reference and list(r2.cameras) == list(rig.cameras)
        assert r2.diagnostics == {"note": "test"} and r2.source == "known"
        for cid, g in rig.cameras.items():
            g2 = r2.cameras[cid]
            for a in ("K", "R", "t"):
                np.testing.assert_array_equal(getattr(g2.camera, a), getattr(g.camera, a))
            assert (g2.camera.width, g2.camera.height) == (960, 540)
            np.testing.assert_array_equal(g2.v, g.v)
            np.testing.assert_array_equal(g2.l, g.l)
            assert g2.alpha == g.alpha
        for j in rig.neighbours:
            np.testing.assert_array_equal(r2.F[j], rig.F[j])
            np.testing.assert_array_equal(r2.H0[j], rig.H0[j])
            np.testing.assert_allclose(r2.H(j, 1.8), rig.H(j, 1.8), rtol=1e-12)

    def test_to_dict_is_json(self, rig):
        d = json.loads(json.dumps(rig.to_dict()))
        assert set(d["cameras"]) == {"left", "center", "right"} and set(d["neighbours"]) == {"left", "right"}
        assert np.asarray(d["cameras"]["left"]["K"]).shape == (3, 3)


def _mutated(rig, tmp_path, mutate):
    d = rig.to_dict()
    mutate(d)
    p = tmp_path / "calibration.json"
    p.write_text(json.dumps(d))
    return p


BAD_RIGS = [
    ("missing K", lambda d: d["cameras"]["left"].pop("K"), "cameras.left has no field 'K'"),
    ("missing F", lambda d: d["neighbours"]["right"].pop("F"), "neighbours.right has no field 'F'"),
    ("missing neighbour", lambda d: d["neighbours"].pop("right"), "no entry for camera 'right'"),
    ("t wrong shape", lambda d: d["cameras"]["left"].update(t=[1.0, 2.0]), "cameras.left.t has shape (2,)"),
    ("H0 wrong shape", lambda d: d["neighbours"]["left"].update(H0=[[1, 0], [0, 1]]),
     "neighbours.left.H0 has shape (2, 2)"),
    ("K not numeric", lambda d: d["cameras"]["center"].update(K="identity"), "cameras.center.K is not numeric"),
    ("NaN in v", lambda d: d["cameras"]["left"].update(v=[0.0, float("nan"), 1.0]),
     "cameras.left.v contains NaN"),
    ("NaN alpha", lambda d: d["cameras"]["left"].update(alpha=float("nan")), "cameras.left.alpha"),
    ("zero alpha", lambda d: d["cameras"]["left"].update(alpha=0), "finite non-zero"),
    ("R not rotation", lambda d: d["cameras"]["right"].update(R=np.diag([1, 1, -1.0]).tolist()),
     "cameras.right.R is not a rotation"),
    ("wrong format", lambda d: d.update(format="something-else"), "field 'format'"),
    ("wrong version", lambda d: d.update(version=7), "field 'version' is 7"),
    ("unknown reference", lambda d: d.update(reference="middle"), "field 'reference' is 'middle'"),
    ("no cameras", lambda d: d.update(cameras={}), "field 'cameras'"),
    ("camera not object", lambda d: d["cameras"].update(left=[1, 2]), "cameras.left must be an object"),
    ("width not int", lambda d: d["cameras"]["left"].update(width="wide"), "cameras.left.width"),
]


class TestLoadRigErrors:
    @pytest.mark.parametrize("what,mutate,expect", BAD_RIGS, ids=[b[0] for b in BAD_RIGS])
    def test_message_names_file_and_field(self, rig, tmp_path, what, mutate, expect):
        p = _mutated(rig, tmp_path, mutate)
        with pytest.raises(RigFileError) as e:
            load_rig(p)
        assert str(e.value).startswith(str(p)), str(e.value)
        assert expect in str(e.value), str(e.value)

    def test_is_a_user_error(self, tmp_path):
        with pytest.raises(UserError):
            load_rig(tmp_path / "missing.json")

    def test_not_json_and_not_object(self, tmp_path):
        p = tmp_path / "c.json"
        p.write_text("{\n  \"format\": oops\n}")
        with pytest.raises(RigFileError, match=r"not valid JSON \(line 2"):
            load_rig(p)
        p.write_text("[1, 2]")
        with pytest.raises(RigFileError, match="JSON object"):
            load_rig(p)
        with pytest.raises(RigFileError, match="cannot read"):
            load_rig(tmp_path / "nope.json")


class TestCamerasJson:
    def test_round_trip(self, tmp_path):
        cams = cameras()
        p = save_cameras_json(cams, tmp_path / "cameras.json", reference="center")
        loaded, ref = load_cameras_json(p)
        assert ref == "center" and list(loaded) == list(cams)
        for cid, c in cams.items():
            np.testing.assert_array_equal(loaded[cid].R, c.R)
            np.testing.assert_array_equal(loaded[cid].t, c.t)
            assert loaded[cid].id == cid and loaded[cid].width == 960

    def test_errors(self, tmp_path):
        p = tmp_path / "cameras.json"
        p.write_text(json.dumps({"format": "crowdheads-cameras", "cameras": []}))
        with pytest.raises(RigFileError, match="field 'cameras'"):
            load_cameras_json(p)
        cams = {c: v.to_dict() for c, v in cameras().items()}
        cams["left"]["R"] = [[1, 0.5, 0], [0, 1, 0], [0, 0, 1]]
        p.write_text(json.dumps({"cameras": cams}))
        with pytest.raises(RigFileError, match="cameras.left.R is not a rotation"):
            load_cameras_json(p)


class TestCheckRigMatchesScene:
    """One check, used by `validate` and by every stage that loads a calibration."""

    def _scene(self, ids=("left", "center", "right"), ref="center", size=(960, 540)):
        from types import SimpleNamespace

        cams = tuple(SimpleNamespace(id=i, size=size) for i in ids)
        return SimpleNamespace(camera_ids=tuple(ids), reference=ref, cameras=cams, path="scene.toml")

    def _rig(self):
        from crowdheads.camera import intrinsics, look_at
        from crowdheads.rig import rig_from_cameras

        K = intrinsics(800, 800, 479.5, 269.5)
        cams = {cid: look_at(K, eye=(x, -18, 6), target=(0, 0, 0), width=960, height=540, id=cid)
                for cid, x in (("left", -9), ("center", 0), ("right", 9))}
        return rig_from_cameras(cams, "center")

    def test_matching_scene_passes(self):
        from crowdheads.rig import check_rig_matches_scene

        check_rig_matches_scene(self._rig(), self._scene(), "calibration.json")

    @pytest.mark.parametrize("kw, words", [
        (dict(ids=("left", "center", "other")), "do not match"),
        (dict(ref="left"), "reference"),
        (dict(size=(640, 360)), "640x360"),
    ])
    def test_mismatch_names_the_file_and_the_problem(self, kw, words):
        from crowdheads.rig import RigFileError, check_rig_matches_scene

        with pytest.raises(RigFileError) as e:
            check_rig_matches_scene(self._rig(), self._scene(**kw), "calibration.json")
        assert "calibration.json" in str(e.value) and words in str(e.value)


class TestWithReference:
    def test_equals_the_rig_built_for_that_reference(self):
        """H0 composed from the centre rig's H0s = H0 of the rig built from the cameras with
        the left camera as reference (up to scale); v, l, alpha, F unchanged per camera."""
        cams = cameras()
        rig = rig_from_cameras(cams, "center")
        new = rig.with_reference("left")
        exp = rig_from_cameras(cams, "left")
        assert new.reference == "left" and new.neighbours == ["center", "right"]
        assert list(new.cameras) == list(rig.cameras)
        for j in ("center", "right"):
            assert up_to_scale(new.H0[j], exp.H0[j]) < 1e-9
            assert up_to_scale(new.F[j], exp.F[j]) < 1e-9
            assert np.linalg.norm(new.H0[j]) == pytest.approx(1.0)
        # the variable-height homographies agree: a point 1.7 m up maps to the same pixel
        x = np.array([[400.0, 250.0], [700.0, 300.0]])
        for j in ("center", "right"):
            a = cm.from_homogeneous(cm.to_homogeneous(x) @ new.H(j, 1.7).T)
            b = cm.from_homogeneous(cm.to_homogeneous(x) @ exp.H(j, 1.7).T)
            np.testing.assert_allclose(a, b, atol=1e-6)

    def test_ground_homographies_of_any_scale(self):
        """A calibration's H0 are known up to scale: the composed H0 do not depend on it."""
        from dataclasses import replace

        cams = cameras()
        rig = rig_from_cameras(cams, "center")
        scaled = replace(rig, H0={j: H * s for (j, H), s in zip(rig.H0.items(), (-3.7, 0.02))})
        exp = rig_from_cameras(cams, "right")
        new = scaled.with_reference("right")
        for j in ("left", "center"):
            assert up_to_scale(new.H0[j], exp.H0[j]) < 1e-9

    def test_same_reference_and_unknown_camera(self):
        rig = rig_from_cameras(cameras(), "center")
        assert rig.with_reference("center") is rig
        with pytest.raises(RigFileError, match="'top'"):
            rig.with_reference("top")
