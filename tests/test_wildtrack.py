"""WILDTRACK-layout import / export, frame fixes, calibration comparison.

The hand-made datasets here are written file by file (XML by hand, boxes from a small local
projection), so the parser and the importer are tested independently of the exporter.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import tomllib
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest

from crowdheads.camera import Camera, intrinsics, look_at
from crowdheads.datasets import wildtrack as wt
from crowdheads.datasets.export_wildtrack import (export_wildtrack, extrinsics_xml, grid_for,
                                                  intrinsics_xml, person_boxes)
from crowdheads.errors import UserError

W, H = 320, 180
REPO = Path(__file__).resolve().parents[1]


# --------------------------------------------------------------------------- helpers

def true_cameras(ids=("C1", "C2", "C3")) -> dict:
    K = intrinsics(300.0, 301.0, 159.5, 89.5)
    cams = {}
    for cid, az in zip(ids, (-40.0, 0.0, 35.0)):
        a = np.radians(az)
        eye = (12 * np.sin(a), -12 * np.cos(a), 6.0 + 0.3 * np.sin(a))
        cams[cid] = look_at(K, eye, (0.2, 0.1, 0.0), width=W, height=H, id=cid)
    return cams


def true_people(n_frames: int, grid: wt.Grid, seed: int = 0) -> list:
    """Per frame a list of (person_id, x, y), positions on grid cells, around the origin."""
    rng = np.random.default_rng(seed)
    start = rng.uniform(-2.5, 2.5, (7, 2))
    vel = rng.uniform(-0.3, 0.3, (7, 2))
    frames = []
    for f in range(n_frames):
        xy = start + f * vel
        pid = grid.position_id(xy)
        xy = grid.position(pid)
        frames.append([(10 + k, float(x), float(y)) for k, (x, y) in enumerate(xy)])
    return frames


def boxes_for(cam: Camera, xy: np.ndarray, head: float = 1.75) -> np.ndarray:
    """Local box model (independent of the exporter): feet..head, +-0.25 m, clipped; -1 if unseen."""
    out = np.full((len(xy), 4), -1.0)
    for k, (x, y) in enumerate(xy):
        pts = np.array([[x - 0.25, y, 0], [x + 0.25, y, 0], [x - 0.25, y, head], [x + 0.25, y, head],
                        [x, y - 0.25, 0], [x, y + 0.25, head]])
        if np.any(cam.depth(pts) <= 0):
            continue
        p = cam.project(pts)
        x0, y0 = p.min(axis=0)
        x1, y1 = p.max(axis=0)
        if x1 < 0 or y1 < 0 or x0 > W - 1 or y0 > H - 1:
            continue
        out[k] = [max(x0, 0), max(y0, 0), min(x1, W - 1), min(y1, H - 1)]
    return out


def rvec_of(R):
    r, _ = cv2.Rodrigues(np.asarray(R, dtype=np.float64))
    return r.ravel()


def bare_xml(R, t_m, unit):
    t = np.asarray(t_m) * (100.0 if unit == "cm" else 1.0)
    r = rvec_of(R)
    return ('<?xml version="1.0" encoding="UTF-8"?>\n<opencv_storage>\n'
            f"<rvec>{' '.join(repr(float(v)) for v in r)} </rvec>\n"
            f"<tvec>{' '.join(repr(float(v)) for v in t)} </tvec>\n</opencv_storage>\n")


def matrix_xml(R, t_m, unit):
    t = np.asarray(t_m) * (100.0 if unit == "cm" else 1.0)
    r = rvec_of(R)

    def node(name, v):
        return (f'<{name} type_id="opencv-matrix">\n  <rows>3</rows>\n  <cols>1</cols>\n  <dt>d</dt>\n'
                f"  <data>\n    {' '.join(repr(float(x)) for x in v)}</data></{name}>\n")

    return '<?xml version="1.0"?>\n<opencv_storage>\n' + node("rvec", r) + node("tvec", t) + "</opencv_storage>\n"


def intr_xml(K, dist=(0, 0, 0, 0, 0)):
    k = " ".join(repr(float(v)) for v in np.asarray(K).ravel())
    d = " ".join(repr(float(v)) for v in dist)
    return ('<?xml version="1.0"?>\n<opencv_storage>\n'
            '<camera_matrix type_id="opencv-matrix">\n  <rows>3</rows>\n  <cols>3</cols>\n'
            f'  <dt>d</dt>\n  <data>\n    {k}</data></camera_matrix>\n'
            '<distortion_coefficients type_id="opencv-matrix">\n  <rows>1</rows>\n  <cols>5</cols>\n'
            f'  <dt>d</dt>\n  <data>\n    {d}</data></distortion_coefficients>\n</opencv_storage>\n')


# dataset world X_D = M X (true world X) and the annotation grid frame used for each variant
WORLDS = {
    # name: (M such that X_D = M X, depth sign c, annotation grid (x, y) from true (x, y))
    "normal": (np.diag([1.0, 1, 1]), 1, lambda x, y: (x, y)),
    "yflip": (np.diag([1.0, 1, 1]), 1, lambda x, y: (x, -y)),       # grid mirrored (left-handed)
    "zdown": (np.diag([1.0, -1, -1]), 1, lambda x, y: (x, -y)),     # world z down (rotation)
    "negdepth": (np.diag([1.0, 1, -1]), -1, lambda x, y: (x, y)),   # people at negative depth
}


def make_dataset(root: Path, *, world="normal", variant="bare", unit="cm",
                 folders=("C1", "C2", "C3"), names=("CVLab1", "CVLab2", "IDIAP1"),
                 numbers=(0, 5, 10), ann_numbers=None, grid=wt.DEFAULT_GRID, seed=0,
                 intr_dir="intrinsic_zero", dist=(0.0, 0.0, 0.0, 0.0, 0.0)):
    """Write a WILDTRACK-layout dataset by hand; returns (true cameras, true people per frame)."""
    cams = true_cameras(folders)
    people = true_people(len(numbers), grid, seed)
    M, c, ann_map = WORLDS[world]
    (root / "calibrations" / intr_dir).mkdir(parents=True)
    (root / "calibrations" / "extrinsic").mkdir(parents=True)
    (root / "annotations_positions").mkdir(parents=True)
    writer = bare_xml if variant == "bare" else matrix_xml
    for cid, name in zip(folders, names):
        cam = cams[cid]
        R_D = c * cam.R @ M   # x ~ K (R X + t) = K (c R M X_D + c t) up to the sign
        t_D = c * cam.t
        (root / "calibrations" / "extrinsic" / f"extr_{name}.xml").write_text(writer(R_D, t_D, unit))
        (root / "calibrations" / intr_dir / f"intr_{name}.xml").write_text(intr_xml(cam.K, dist))
        d = root / "Image_subsets" / cid
        d.mkdir(parents=True)
        for n in numbers:
            cv2.imwrite(str(d / f"{n:08d}.png"), np.full((H, W, 3), 40, np.uint8))
    ann_numbers = numbers if ann_numbers is None else ann_numbers
    order = sorted(folders, key=wt.natural_key)
    for f, n in enumerate(ann_numbers):
        xy = np.array([[x, y] for _, x, y in people[f]])
        boxes = {cid: boxes_for(cams[cid], xy) for cid in order}
        entries = []
        for k, (pid, x, y) in enumerate(people[f]):
            gx, gy = ann_map(x, y)
            pos = int(grid.position_id(np.array([[gx, gy]]))[0])
            assert pos >= 0
            views = [dict(zip(("xmin", "ymin", "xmax", "ymax"), map(float, boxes[cid][k])), viewNum=v)
                     for v, cid in enumerate(order)]
            entries.append({"personID": pid, "positionID": pos, "views": views})
        (root / "annotations_positions" / f"{n:08d}.json").write_text(json.dumps(entries))
    return cams, people


def assert_same_cameras(got: dict, want: dict, tol=1e-6):
    assert list(got) == list(want)
    for cid in want:
        np.testing.assert_allclose(got[cid].K, want[cid].K, atol=tol)
        np.testing.assert_allclose(got[cid].R, want[cid].R, atol=tol)
        np.testing.assert_allclose(got[cid].t, want[cid].t, atol=tol)
        assert (got[cid].width, got[cid].height) == (want[cid].width, want[cid].height)


def assert_same_people(ann: pd.DataFrame, people: list, cell: float):
    got = ann.sort_values(["frame", "person_id"]).reset_index(drop=True)
    want = pd.DataFrame([(f, pid, x, y) for f, ps in enumerate(people) for pid, x, y in ps],
                        columns=["frame", "person_id", "x", "y"]).sort_values(["frame", "person_id"])
    assert got["frame"].tolist() == want["frame"].tolist()
    assert got["person_id"].tolist() == want["person_id"].tolist()
    err = np.abs(got[["x", "y"]].to_numpy() - want[["x", "y"]].to_numpy())
    assert err.max() <= cell / 2 + 1e-9


# --------------------------------------------------------------------------- grid, names

class TestGrid:
    def test_position_formula(self):
        g = wt.Grid(-3.0, -9.0, 0.025, 480)
        xy = g.position(np.array([0, 1, 480, 480 * 3 + 7]))
        np.testing.assert_allclose(xy, [[-3.0, -9.0], [-2.975, -9.0], [-3.0, -8.975],
                                        [-3.0 + 7 * 0.025, -9.0 + 3 * 0.025]])

    def test_position_id_inverts_and_quantises(self):
        g = wt.Grid(0.0, 0.0, 0.025, 1000)
        ids = np.array([0, 999, 1000, 123456])
        assert g.position_id(g.position(ids)).tolist() == ids.tolist()
        assert g.position_id(np.array([[0.026, 0.011]])).tolist() == [1]
        assert g.position_id(np.array([[-0.1, 0.0], [25.1, 0.0], [0.0, -1.0]])).tolist() == [-1, -1, -1]

    def test_parse_and_str_round_trip(self):
        g = wt.Grid.parse("-3.0, -9.0, 0.025, 480")
        assert g == wt.DEFAULT_GRID
        assert wt.Grid.parse(str(g)) == g

    @pytest.mark.parametrize("text", ["1,2,3", "a,b,c,d", "0,0,0,10", "0,0,0.1,0", "0,0,0.1,2.5"])
    def test_parse_errors(self, text):
        with pytest.raises(UserError, match="--grid"):
            wt.Grid.parse(text)


class TestPairing:
    def test_wildtrack_pairing_sorted(self):
        folders = [f"C{k}" for k in range(1, 8)]
        names = ["IDIAP2", "CVLab3", "CVLab1", "IDIAP1", "CVLab4", "IDIAP3", "CVLab2"]
        pairs = wt.pair_calibration_names(folders, sorted(names, key=wt.natural_key))
        assert pairs == {"C1": "CVLab1", "C2": "CVLab2", "C3": "CVLab3", "C4": "CVLab4",
                         "C5": "IDIAP1", "C6": "IDIAP2", "C7": "IDIAP3"}

    def test_natural_order(self):
        assert sorted(["C10", "C2", "c1"], key=wt.natural_key) == ["c1", "C2", "C10"]

    def test_explicit_pairs_and_lists(self):
        folders, names = ["C1", "C2", "C3"], ["Camera1", "Camera2", "Camera3"]
        assert wt.pair_calibration_names(folders, names, "C1=Camera3,C3=Camera1") == \
            {"C1": "Camera3", "C3": "Camera1"}
        assert wt.pair_calibration_names(folders, names, "Camera2,Camera1", cameras=["C1", "C3"]) == \
            {"C1": "Camera2", "C3": "Camera1"}
        assert wt.pair_calibration_names(folders, names, "Camera3,Camera2,Camera1") == \
            {"C1": "Camera3", "C2": "Camera2", "C3": "Camera1"}

    def test_errors(self):
        with pytest.raises(UserError, match="--calibration-names"):
            wt.pair_calibration_names(["C1", "C2"], ["A", "B", "C"])
        with pytest.raises(UserError, match="no calibration 'Z'"):
            wt.pair_calibration_names(["C1", "C2"], ["A", "B"], "C1=Z")
        with pytest.raises(UserError, match="not an image folder"):
            wt.pair_calibration_names(["C1", "C2"], ["A", "B"], "C9=A")


# --------------------------------------------------------------------------- XML parsing

class TestXml:
    R = cv2.Rodrigues(np.array([1.759099006652832, 0.46710100769996643, -0.331699013710022]))[0]
    t = np.array([-5.258941650390625, 0.4540763473510742, 9.867235107421875])

    @pytest.mark.parametrize("variant", ["bare", "matrix"])
    @pytest.mark.parametrize("unit", ["cm", "m"])
    def test_extrinsics_variants_and_units(self, tmp_path, variant, unit):
        p = tmp_path / "extr.xml"
        p.write_text((bare_xml if variant == "bare" else matrix_xml)(self.R, self.t, unit))
        R, t = wt.read_extrinsics(p, unit)
        np.testing.assert_allclose(R, self.R, atol=1e-12)
        np.testing.assert_allclose(t, self.t, atol=1e-12)
        # the wrong unit is off by exactly 100
        other = "m" if unit == "cm" else "cm"
        _, t2 = wt.read_extrinsics(p, other)
        np.testing.assert_allclose(t2 / t, 100.0 if unit == "cm" else 0.01)

    def test_wildtrack_file_verbatim(self, tmp_path):
        p = tmp_path / "extr_CVLab1.xml"
        p.write_text('<?xml version="1.0" encoding="UTF-8"?>\n<opencv_storage>\n'
                     "<rvec>1.759099006652832 0.46710100769996643 -0.331699013710022 </rvec>\n"
                     "<tvec>-525.8941650390625 45.40763473510742 986.7235107421875 </tvec>\n"
                     "</opencv_storage>\n")
        R, t = wt.read_extrinsics(p, "cm")
        np.testing.assert_allclose(t, [-5.258941650390625, 0.4540763473510742, 9.867235107421875])
        C = -R.T @ t
        assert C[2] > 1.0  # WILDTRACK's CVLab1 is ~2.9 m above the ground, z up

    def test_exporter_xml_reads_back(self, tmp_path):
        p = tmp_path / "e.xml"
        for variant in ("bare", "matrix"):
            p.write_text(extrinsics_xml(self.R, self.t, "cm", variant))
            R, t = wt.read_extrinsics(p, "cm")
            np.testing.assert_allclose(R, self.R, atol=1e-12)
            np.testing.assert_allclose(t, self.t, atol=1e-12)
        K = intrinsics(1743.4, 1744.2, 934.5, 444.4)
        p.write_text(intrinsics_xml(K))
        K2, d = wt.read_intrinsics(p)
        np.testing.assert_array_equal(K2, K)
        assert d.tolist() == [0.0] * 5

    def test_intrinsics_with_distortion(self, tmp_path):
        p = tmp_path / "intr.xml"
        K = intrinsics(1000, 1000, 959.5, 539.5)
        p.write_text(intr_xml(K, (-0.2, 0.05, 0.001, -0.002, 0.0)))
        K2, d = wt.read_intrinsics(p)
        np.testing.assert_allclose(K2, K)
        np.testing.assert_allclose(d, [-0.2, 0.05, 0.001, -0.002, 0.0])

    def test_errors_name_the_file(self, tmp_path):
        p = tmp_path / "bad.xml"
        p.write_text('<?xml version="1.0"?>\n<opencv_storage>\n<rvec>1 2</rvec>\n<tvec>1 2 3</tvec>\n'
                     "</opencv_storage>\n")
        with pytest.raises(UserError, match=r"bad\.xml.*rvec.*3 finite numbers"):
            wt.read_extrinsics(p)
        p.write_text('<?xml version="1.0"?>\n<opencv_storage>\n<tvec>1 2 3</tvec>\n</opencv_storage>\n')
        with pytest.raises(UserError, match=r"bad\.xml: no <rvec>"):
            wt.read_extrinsics(p)
        p.write_text("<opencv_storage><rvec>1 2 x</rvec>")
        with pytest.raises(UserError, match=r"bad\.xml"):
            wt.read_extrinsics(p)
        with pytest.raises(UserError, match="does not exist"):
            wt.read_intrinsics(tmp_path / "nope.xml")
        p.write_text('<?xml version="1.0"?>\n<opencv_storage>\n<other>1</other>\n</opencv_storage>\n')
        with pytest.raises(UserError, match="camera_matrix"):
            wt.read_intrinsics(p)


# --------------------------------------------------------------------------- import

class TestImport:
    @pytest.mark.parametrize("variant,unit", [("bare", "cm"), ("matrix", "m")])
    def test_round_trip_cameras_and_people(self, tmp_path, variant, unit):
        ds = tmp_path / "ds"
        cams, people = make_dataset(ds, variant=variant, unit=unit)
        res = wt.import_wildtrack(ds, tmp_path / "out" / "scene.toml", cameras="C1,C2,C3",
                                  reference="C2", unit=unit)
        assert_same_cameras(res.cameras, cams)
        assert_same_people(res.annotations, people, wt.DEFAULT_GRID.cell)
        assert res.fix.is_identity and res.fix.score > 0.95
        assert "used as given" in res.summary
        assert res.pairs == {"C1": "CVLab1", "C2": "CVLab2", "C3": "IDIAP1"}

    def test_written_files(self, tmp_path):
        from crowdheads.annotations import read_annotations
        from crowdheads.config import load_scene
        from crowdheads.rig import load_rig

        ds = tmp_path / "ds"
        cams, people = make_dataset(ds)
        out = tmp_path / "out" / "scene.toml"
        res = wt.import_wildtrack(ds, out, cameras="C3,C2,C1", reference="C2")
        scene = load_scene(out)  # checks the frames too
        assert scene.reference == "C2" and scene.camera_ids == ("C3", "C2", "C1")
        for spec in scene.cameras:
            assert Path(spec.frames).resolve() == (ds / "Image_subsets" / spec.id).resolve()
            assert spec.n_frames == 3 and spec.size == (W, H)
            np.testing.assert_allclose(spec.K, cams[spec.id].K)
            if spec.id != "C2":
                assert spec.baseline == pytest.approx(
                    np.linalg.norm(cams[spec.id].center - cams["C2"].center), rel=1e-9)
        raw = tomllib.loads(out.read_text())
        assert not Path(raw["camera"][0]["frames"]).is_absolute()  # relative to the scene file
        rig = load_rig(res.calibration_path)
        assert rig.source == "known" and rig.reference == "C2"
        assert_same_cameras({c: rig.cameras[c].camera for c in ("C3", "C2", "C1")},
                            {c: cams[c] for c in ("C3", "C2", "C1")})
        ann = read_annotations(res.annotations_path)
        assert {"frame", "person_id", "x", "y"} <= set(ann.columns)
        assert_same_people(ann, people, wt.DEFAULT_GRID.cell)
        assert scene.annotations == res.annotations_path.resolve()

    def test_annotation_offset_and_frame_indices(self, tmp_path):
        ds = tmp_path / "ds"
        _, people = make_dataset(ds, numbers=(10, 15, 20), ann_numbers=(0, 5, 10))
        res = wt.import_wildtrack(ds, tmp_path / "s.toml", reference="C2", annotation_offset=10)
        assert_same_people(res.annotations, people, 0.025)  # frame = index 0, 1, 2
        with pytest.raises(UserError, match="--annotation-offset"):
            wt.import_wildtrack(ds, tmp_path / "s2.toml", reference="C2", annotation_offset=1000)

    def test_distortion_goes_to_the_scene(self, tmp_path):
        from crowdheads.config import load_scene

        ds = tmp_path / "ds"
        dist = (-0.05, 0.01, 0.0, 0.0, 0.0)
        make_dataset(ds, intr_dir="intrinsic", dist=dist)
        res = wt.import_wildtrack(ds, tmp_path / "s.toml", reference="C2")
        assert "intrinsics from intrinsic/" in res.summary and "undistorted on load" in res.summary
        scene = load_scene(tmp_path / "s.toml", check_frames=False)
        for spec in scene.cameras:
            np.testing.assert_allclose(spec.distortion, dist)

    def test_other_grid(self, tmp_path):
        ds = tmp_path / "ds"
        g = wt.Grid(-5.0, -5.0, 0.025, 1000)
        _, people = make_dataset(ds, grid=g, unit="m")
        res = wt.import_wildtrack(ds, tmp_path / "s.toml", unit="m", grid="-5,-5,0.025,1000")
        assert_same_people(res.annotations, people, g.cell)
        assert res.info["grid"] == str(g)


class TestFrameFix:
    @pytest.mark.parametrize("world", ["yflip", "zdown", "negdepth"])
    def test_fixed_to_right_handed_z_up(self, tmp_path, world):
        ds = tmp_path / "ds"
        cams, people = make_dataset(ds, world=world)
        res = wt.import_wildtrack(ds, tmp_path / "s.toml", reference="C2")
        assert not res.fix.is_identity and res.fix.score > 0.95
        assert_same_cameras(res.cameras, cams)
        assert_same_people(res.annotations, people, wt.DEFAULT_GRID.cell)
        for cam in res.cameras.values():
            assert np.linalg.det(cam.R) == pytest.approx(1.0)
            assert cam.center[2] > 0
        said = res.summary
        assert {"yflip": "left-handed", "zdown": "z axis points down",
                "negdepth": "behind the cameras"}[world] in said

    def test_identity_wins_on_symmetric_scene(self, tmp_path):
        """Mirrored candidates also put people in view; the boxes break the tie."""
        ds = tmp_path / "ds"
        make_dataset(ds)
        layout = wt.scan_dataset(ds)
        table, boxes = wt.read_annotation_files(layout.annotations_dir, 3)
        cams = {cid: Camera(c.K, *wt.read_extrinsics(layout.extrinsic_file(n)), W, H, cid)
                for cid, n, c in zip(("C1", "C2", "C3"), layout.calibration_names,
                                     true_cameras().values())}
        xy = wt.DEFAULT_GRID.position(table["position_id"])
        fixes = wt.score_frame_fixes(cams, xy, {c: boxes[:, k] for k, c in enumerate(cams)})
        ident = fixes[0]
        assert ident.is_identity and ident.score > 0.95 and ident.bbox_error < 0.3
        # mirrored candidates pass the in-view test too (people around the origin) ...
        mirrored = [f for f in fixes[1:] if f.score > 0.95]
        assert len(mirrored) >= 2
        # ... but only the identity puts the feet on the boxes
        assert all(f.bbox_error > 5 * ident.bbox_error for f in mirrored)
        # the same pixels with heads below the feet, or at negative depth, fail the test
        assert all(f.score < 0.05 for f in fixes[1:] if f.bbox_error <= ident.bbox_error + 1e-9)
        assert wt.detect_frame_fix(cams, xy, {c: boxes[:, k] for k, c in enumerate(cams)}).is_identity

    def test_camera_only_fallback(self):
        cams = true_cameras()
        M = np.diag([1.0, -1, -1])
        down = {cid: Camera(c.K, c.R @ M, c.t, W, H, cid) for cid, c in cams.items()}
        fix = wt.detect_frame_fix(down)
        assert fix.method == "cameras" and fix.S[2] == -1
        for cid, c in down.items():
            assert fix.camera(c).center[2] > 0
        assert wt.detect_frame_fix(cams).is_identity

    def test_frame_fix_algebra(self):
        cam = true_cameras()["C1"]
        for c, S, F in wt._hypotheses():
            fix = wt.FrameFix(c, S, F)
            X_G = np.array([[1.0, 2.0, 0.0], [0.5, -1.0, 1.7]])
            X_D = X_G * np.asarray(S)
            Rd = Camera(cam.K, cam.R, cam.t, W, H)
            fixed = fix.camera(Rd)
            assert np.linalg.det(fixed.R) == pytest.approx(1.0)
            X_P = np.column_stack([fix.ground(X_G[:, :2]), X_G[:, 2]])
            np.testing.assert_allclose(fixed.project(X_P), Rd.project(X_D), atol=1e-9)
            np.testing.assert_allclose(fixed.depth(X_P), c * Rd.depth(X_D), atol=1e-9)


class TestImportErrors:
    @pytest.fixture()
    def ds(self, tmp_path):
        d = tmp_path / "ds"
        make_dataset(d)
        return d

    def test_camera_not_in_dataset(self, ds, tmp_path):
        with pytest.raises(UserError, match=r"no camera 'C9'.*C1, C2, C3"):
            wt.import_wildtrack(ds, tmp_path / "s.toml", cameras="C1,C9,C3")
        with pytest.raises(UserError, match="--reference: 'C7' is not a camera"):
            wt.import_wildtrack(ds, tmp_path / "s.toml", reference="C7")

    def test_missing_camera_file(self, ds, tmp_path):
        (ds / "calibrations" / "intrinsic_zero" / "intr_CVLab2.xml").unlink()
        with pytest.raises(UserError, match=r"camera 'C2': intrinsics file .*intr_CVLab2\.xml does not exist"):
            wt.import_wildtrack(ds, tmp_path / "s.toml")
        (ds / "calibrations" / "extrinsic" / "extr_IDIAP1.xml").unlink()
        with pytest.raises(UserError, match="2 calibrations"):
            wt.import_wildtrack(ds, tmp_path / "s.toml")

    def test_frames_missing_in_one_camera(self, ds, tmp_path):
        (ds / "Image_subsets" / "C3" / "00000005.png").unlink()
        with pytest.raises(UserError, match=r"camera 'C3'.*has no frame 00000005"):
            wt.import_wildtrack(ds, tmp_path / "s.toml", reference="C2")
        assert not (tmp_path / "s.toml").exists()

    def test_mismatched_sizes(self, ds, tmp_path):
        cv2.imwrite(str(ds / "Image_subsets" / "C1" / "00000005.png"), np.zeros((90, 160, 3), np.uint8))
        with pytest.raises(UserError, match=r"camera 'C1': frames of different sizes.*320x180.*160x90"):
            wt.import_wildtrack(ds, tmp_path / "s.toml")

    def test_intrinsics_for_another_resolution(self, ds, tmp_path):
        for f in (ds / "Image_subsets" / "C2").iterdir():
            cv2.imwrite(str(f), np.zeros((60, 100, 3), np.uint8))
        with pytest.raises(UserError, match=r"camera 'C2'.*principal point.*100x60"):
            wt.import_wildtrack(ds, tmp_path / "s.toml")

    def test_wrong_unit_is_refused_with_a_hint(self, ds, tmp_path):
        with pytest.raises(UserError, match="extrinsics are in cm; try --unit cm"):
            wt.import_wildtrack(ds, tmp_path / "s.toml", unit="m")
        assert not (tmp_path / "calibration.json").exists()
        dm = tmp_path / "dm"
        make_dataset(dm, unit="m", variant="matrix")
        with pytest.raises(UserError, match="try --unit m"):
            wt.import_wildtrack(dm, tmp_path / "s.toml", unit="cm")
        assert not (tmp_path / "s.toml").exists()

    def test_wrong_grid_is_refused(self, ds, tmp_path):
        with pytest.raises(UserError, match="--grid"):
            wt.import_wildtrack(ds, tmp_path / "s.toml", grid="20,20,0.025,480")

    def test_not_a_dataset(self, tmp_path):
        with pytest.raises(UserError, match="Image_subsets"):
            wt.import_wildtrack(tmp_path, tmp_path / "s.toml")


# --------------------------------------------------------------------------- export

def fake_rendered_scene(root: Path, n_frames: int = 2, seed: int = 1) -> tuple[dict, pd.DataFrame]:
    """A folder shaped like crowdheads.synth.render_scene output (scene.toml, frames/, gt/)."""
    from crowdheads.rig import save_cameras_json

    ids = ("left", "center", "right")
    cams = true_cameras(ids)
    rng = np.random.default_rng(seed)
    rows = []
    for f in range(n_frames):
        for k in range(6):
            x, y = rng.uniform(-3, 3, 2)
            rows.append((f, k, x, y, rng.uniform(1.55, 1.9), 3, "left;center;right"))
    heads = pd.DataFrame(rows, columns=["frame", "person_id", "x", "y", "z", "n_views", "views"])
    (root / "gt").mkdir(parents=True)
    save_cameras_json(cams, root / "gt" / "cameras.json", reference="center")
    heads.to_csv(root / "gt" / "heads.csv", index=False)
    tables = []
    for cid in ids:
        d = root / "frames" / cid
        d.mkdir(parents=True)
        for f in range(n_frames):
            cv2.imwrite(str(d / f"{f:06d}.png"), rng.integers(0, 255, (H, W, 3), dtype=np.uint8))
        K = cams[cid].K
        tables.append({"id": cid, "frames": f"frames/{cid}", "fx": K[0, 0], "fy": K[1, 1],
                       "cx": K[0, 2], "cy": K[1, 2], "distortion": [0.0] * 5,
                       "baseline": None if cid == "center" else
                       float(np.linalg.norm(cams[cid].center - cams["center"].center))})
    (root / "scene.toml").write_text(wt.scene_toml("fake", "center", tables, None, None))
    return cams, heads


class TestExport:
    @pytest.mark.parametrize("unit,fmt", [("cm", "bare"), ("m", "matrix")])
    def test_export_import_round_trip(self, tmp_path, unit, fmt):
        cams, heads = fake_rendered_scene(tmp_path / "synth")
        res = export_wildtrack(tmp_path / "synth", tmp_path / "wt", unit=unit, extrinsic_format=fmt)
        assert res.cameras == ("center", "left", "right") and res.n_frames == 2
        assert res.n_people == len(heads) and res.n_outside == 0
        f0 = tmp_path / "wt" / "Image_subsets" / "left" / "00000001.png"
        assert f0.is_file() and not f0.is_symlink()
        assert f0.read_bytes() == (tmp_path / "synth" / "frames" / "left" / "000001.png").read_bytes()
        imp = wt.import_wildtrack(tmp_path / "wt", tmp_path / "imp" / "scene.toml",
                                  cameras="left,center,right", reference="center")
        assert_same_cameras(imp.cameras, cams, tol=1e-6)
        assert imp.fix.is_identity and imp.fix.score > 0.9
        got = imp.annotations.sort_values(["frame", "person_id"]).reset_index(drop=True)
        want = heads.sort_values(["frame", "person_id"]).reset_index(drop=True)
        assert got["person_id"].tolist() == want["person_id"].tolist()
        err = np.abs(got[["x", "y"]].to_numpy() - want[["x", "y"]].to_numpy())
        assert err.max() <= res.grid.cell / 2 + 1e-9
        assert f"grid {res.grid} from {wt.EXPORT_INFO}" in imp.summary

    def test_symlink_and_distorted_frames(self, tmp_path):
        from crowdheads.config import load_scene
        from crowdheads.frames import open_frames

        fake_rendered_scene(tmp_path / "synth")
        text = (tmp_path / "synth" / "scene.toml").read_text()
        # give the left camera lens distortion: its frames must be undistorted, not copied
        lines, out, cam = text.splitlines(), [], None
        for line in lines:
            if line.startswith("id = "):
                cam = line.split('"')[1]
            if line.startswith("distortion") and cam == "left":
                line = "distortion = [-0.1, 0.0, 0.0, 0.0, 0.0]"
            out.append(line)
        (tmp_path / "synth" / "scene.toml").write_text("\n".join(out) + "\n")
        export_wildtrack(tmp_path / "synth", tmp_path / "wt", symlink=True)
        right = tmp_path / "wt" / "Image_subsets" / "right" / "00000000.png"
        assert right.is_symlink() and right.read_bytes() == \
            (tmp_path / "synth" / "frames" / "right" / "000000.png").read_bytes()
        left = tmp_path / "wt" / "Image_subsets" / "left" / "00000000.png"
        assert not left.is_symlink()
        spec = load_scene(tmp_path / "synth" / "scene.toml", check_frames=False).camera("left")
        want = open_frames(spec).read(0)
        got = cv2.imread(str(left))[..., ::-1]
        np.testing.assert_array_equal(got, want)
        raw = cv2.imread(str(tmp_path / "synth" / "frames" / "left" / "000000.png"))[..., ::-1]
        assert np.any(got != raw)

    def test_boxes_contain_projected_person(self):
        cam = true_cameras()["C2"]
        xy = np.array([[0.0, 0.0], [1.0, -1.0], [50.0, 0.0], [0.0, -20.0]])
        b = person_boxes(cam, xy, np.array([1.8, 1.6, 1.7, 1.7]))
        for k in range(2):
            feet = cam.project(np.array([[*xy[k], 0.0]]))[0]
            head = cam.project(np.array([[*xy[k], 1.8 if k == 0 else 1.6]]))[0]
            assert b[k, 0] <= feet[0] <= b[k, 2] and b[k, 1] - 1 <= head[1] and feet[1] <= b[k, 3] + 1
            assert abs(feet[1] - b[k, 3]) <= 1 and abs(head[1] - b[k, 1]) <= 1
        assert b[2].tolist() == [-1] * 4  # outside the view
        assert b[3].tolist() == [-1] * 4  # behind the camera

    def test_grid_covers_points(self):
        xy = np.array([[-3.3, 2.0], [4.9, -7.2]])
        g = grid_for(xy)
        assert g.origin_x == -5.0 and g.origin_y == -9.0
        assert np.all(g.position_id(xy) >= 0)
        np.testing.assert_allclose(g.position(g.position_id(xy)), xy, atol=g.cell / 2)


# --------------------------------------------------------------------------- CLI

def _parser(module):
    p = argparse.ArgumentParser(prog="crowdheads")
    sub = p.add_subparsers(dest="command")
    module.add_parser(sub)
    return p


class TestCli:
    def test_import_and_export_commands(self, tmp_path, capsys):
        from crowdheads.cli import export_wildtrack as ecli
        from crowdheads.cli import import_wildtrack as icli

        fake_rendered_scene(tmp_path / "synth")
        a = _parser(ecli).parse_args(["export-wildtrack", str(tmp_path / "synth"), "-o",
                                      str(tmp_path / "wt")])
        assert a.func(a) == 0
        out = capsys.readouterr().out
        assert "import-wildtrack" in out and "12 annotated people" in out
        a = _parser(icli).parse_args(["import-wildtrack", str(tmp_path / "wt"), "--cameras",
                                      "left,center,right", "--reference", "center", "-o",
                                      str(tmp_path / "s" / "scene.toml")])
        assert a.func(a) == 0
        assert "used as given" in capsys.readouterr().out
        assert (tmp_path / "s" / "calibration.json").is_file()

    def test_registered_in_main(self, tmp_path, capsys):
        import crowdheads.cli as cli

        assert "import_wildtrack" in cli.COMMANDS and "export_wildtrack" in cli.COMMANDS
        try:
            cli.build_parser()
        except ImportError as e:  # another subcommand module has not landed yet
            pytest.skip(f"CLI frame incomplete: {e}")
        ds = tmp_path / "ds"
        make_dataset(ds)
        assert cli.main(["import-wildtrack", str(ds), "-o", str(tmp_path / "s.toml"),
                         "--cameras", "C1,C9,C3"]) == 2
        assert "no camera 'C9'" in capsys.readouterr().err
        assert cli.main(["import-wildtrack", str(ds), "-o", str(tmp_path / "s.toml"),
                         "--grid=-3,-9,0.025,480"]) == 0


# --------------------------------------------------------------------------- compare script

def _compare_module():
    spec = importlib.util.spec_from_file_location("compare_calibration",
                                                  REPO / "scripts" / "compare_calibration.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


class TestCompareCalibration:
    def _rigs(self):
        from crowdheads.rig import rig_from_cameras

        cams = true_cameras(("left", "center", "right"))
        known = rig_from_cameras(cams, "center")
        # the same cameras in another ground frame: rotation about z by 30 deg, shift on the ground
        a = np.radians(30)
        Q = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
        s = np.array([3.0, -2.0, 0.0])  # X' = Q X + s
        moved = {cid: Camera(c.K, c.R @ Q.T, c.t - c.R @ Q.T @ s, W, H, cid) for cid, c in cams.items()}
        return cams, known, rig_from_cameras(moved, "center")

    def test_same_geometry_other_frame_gives_zero(self):
        mod = _compare_module()
        _, known, moved = self._rigs()
        pairs, cams = mod.compare_rigs(known, moved)
        assert len(pairs) == 2
        assert pairs["rot_err_deg"].max() < 1e-5 and pairs["tdir_err_deg"].max() < 1e-5
        for h in (0, 1.4, 1.7, 2):
            assert pairs[f"H{h:g}_median_px"].max() < 1e-6
        np.testing.assert_allclose(cams["height_known"], cams["height_inferred"], atol=1e-9)

    def test_perturbed_geometry_is_measured(self):
        from crowdheads.rig import rig_from_cameras

        mod = _compare_module()
        cams, known, _ = self._rigs()
        c = cams["right"]
        d = np.radians(1.0)
        Rx = np.array([[1, 0, 0], [0, np.cos(d), -np.sin(d)], [0, np.sin(d), np.cos(d)]])
        R2 = Rx @ c.R  # tilt by 1 degree about the camera centre
        bad = dict(cams, right=Camera(c.K, R2, -R2 @ c.center, W, H, "right"))
        pairs, _ = mod.compare_rigs(known, rig_from_cameras(bad, "center"))
        r = pairs.set_index("camera")
        assert r.loc["right", "rot_err_deg"] == pytest.approx(1.0, abs=1e-6)
        assert r.loc["left", "rot_err_deg"] < 1e-6
        # a 1 degree camera rotation moves the transfer by about f * 1 deg ~ 5 px
        assert 2.0 < r.loc["right", "H1.7_median_px"] < 10.0
        assert r.loc["left", "H1.7_median_px"] < 1e-6

    def test_script_prints_table(self, tmp_path, capsys):
        from crowdheads.rig import save_rig

        mod = _compare_module()
        _, known, moved = self._rigs()
        save_rig(known, tmp_path / "k.json")
        save_rig(moved, tmp_path / "i.json")
        assert mod.main([str(tmp_path / "k.json"), str(tmp_path / "i.json"), "--csv",
                         str(tmp_path / "t.csv")]) == 0
        out = capsys.readouterr().out
        assert "rot_err_deg" in out and "H1.4_median_px" in out and "tilt_known_deg" in out
        assert len(pd.read_csv(tmp_path / "t.csv")) == 2
        assert mod.main([str(tmp_path / "k.json"), str(tmp_path / "missing.json")]) == 2


# --------------------------------------------------------------------------- rendered scenes

@pytest.fixture(scope="module")
def rendered(rendered_scene, tmp_path_factory):
    """A tiny rendered synthetic scene (shared, ``tests/conftest.py``), exported to the
    WILDTRACK layout and imported back."""
    synth = rendered_scene("sparse", 3, 0, (W, H))
    base = tmp_path_factory.mktemp("wt_rendered")
    exp = export_wildtrack(synth, base / "wt")
    imp = wt.import_wildtrack(base / "wt", base / "imp" / "scene.toml",
                              cameras="left,center,right", reference="center")
    return synth, exp, imp


class TestRenderedRoundTrip:
    def test_cameras_and_positions(self, rendered):
        from crowdheads.rig import load_cameras_json

        synth, exp, imp = rendered
        cams, ref = load_cameras_json(synth / "gt" / "cameras.json")
        assert ref == "center" and imp.fix.is_identity
        assert_same_cameras(imp.cameras, {c: cams[c] for c in ("left", "center", "right")})
        heads = pd.read_csv(synth / "gt" / "heads.csv")
        got = imp.annotations.sort_values(["frame", "person_id"]).reset_index(drop=True)
        want = heads.sort_values(["frame", "person_id"]).reset_index(drop=True)
        assert exp.n_outside == 0 and len(got) == len(want)
        assert got["person_id"].tolist() == want["person_id"].tolist()
        err = np.abs(got[["x", "y"]].to_numpy() - want[["x", "y"]].to_numpy())
        assert err.max() <= exp.grid.cell / 2 + 1e-9

    def test_detect_and_evaluate_give_the_same_numbers(self, rendered, tmp_path):
        """The known-calibration path on the imported scene reproduces the original run.

        The imported cameras equal the rendered ones to ~1e-13 (Rodrigues round trip), not bit
        for bit, so a rare height label may flip between the runs: counts may differ by a
        detection or two, scores by a hair; positions of the matched detections are equal.
        """
        from crowdheads.config import load_scene
        from crowdheads.evaluate import evaluate, evaluation_region, load_annotations
        from crowdheads.evaluate import match_points
        from crowdheads.pipeline import load_calibration, run_detect

        synth, exp, imp = rendered
        orig = load_scene(synth / "scene.toml")
        # 2 frames: the paper's length rule (the default max_gap 3 wants 4 detections)
        tracking = dataclasses.replace(orig.tracking, max_gap=1)
        run_detect(orig, tmp_path / "o", frames="0:2", calibration=synth / "gt" / "cameras.json",
                   heightmap=orig.heightmap, tracking=tracking, progress=False)
        # the imported scene's own calibration.json: no calibrate step
        run_detect(imp.scene_path, tmp_path / "i", frames="0:2", heightmap=orig.heightmap,
                   tracking=tracking, progress=False)
        a = pd.read_csv(tmp_path / "o" / "detections.csv")
        b = pd.read_csv(tmp_path / "i" / "detections.csv")
        assert len(a) > 0 and abs(len(a) - len(b)) <= 2 + 0.005 * len(a)
        same = 0
        for f in sorted(set(a["frame"])):
            pa = a.loc[a["frame"] == f, ["x", "y"]].to_numpy()
            pb = b.loc[b["frame"] == f, ["x", "y"]].to_numpy()
            ia, ib = match_points(pa, pb, 1e-6)[:2]
            same += len(ia)
        # a flipped label moves a detection or two (measured: 87 of 88 equal)
        assert same >= 0.99 * len(a) - 2
        scores = []
        for det, ann, cal in ((a, synth / "gt" / "heads.csv", synth / "gt" / "cameras.json"),
                              (b, imp.annotations_path, imp.calibration_path)):
            rig = load_calibration(cal, "center")
            region, _ = evaluation_region(None, rig, h_max=orig.heightmap.h_max)
            scores.append(evaluate(det, load_annotations(ann), 0.5, region, frames=[0, 1]).overall)
        so, si = scores
        assert so["n_gt"] == si["n_gt"] and so["ignored_gt"] == si["ignored_gt"]
        for k in ("tp", "fn"):
            assert abs(so[k] - si[k]) <= 1, k
        for k in ("precision", "recall"):
            assert so[k] == pytest.approx(si[k], abs=0.02), k
        assert so["moda"] == pytest.approx(si["moda"], abs=0.05)
