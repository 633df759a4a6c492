"""Batch runs: outputs, resuming, Dask, exports (crowdheads.pipeline).

The orchestration tests run on a tiny hand-made scene (noise frames, known cameras) with a
height-map *estimator* that renders the heads of known people (``FrameSpec.estimator``), so
they test the pipeline machinery alone and fast; the end-to-end test with the real height
map is in ``test_cli_detect.py``.
"""

import json
import warnings
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest

from crowdheads.camera import intrinsics, look_at
from crowdheads.detect import DetectParams
from crowdheads.errors import UserError
from crowdheads.pipeline import read_frame_table, run_detect
from crowdheads.rig import save_cameras_json

W, H = 320, 180
N_FRAMES = 4


def _cameras():
    K = intrinsics(270, 270, (W - 1) / 2, (H - 1) / 2)
    return {"left": look_at(K, (-8, -12, 6), (0, 4, 0), width=W, height=H, id="left"),
            "center": look_at(K, (0, -14, 7), (0, 4, 0), width=W, height=H, id="center"),
            "right": look_at(K, (8, -12, 6), (0, 4, 0), width=W, height=H, id="right")}


def _people(frame):
    """(N, 3) x, y, head height of 12 walkers at a frame (up to 0.07 m per frame: 1.2 m/s at 25 fps)."""
    rng = np.random.default_rng(5)
    gx, gy = np.meshgrid(np.arange(-3.0, 3.1, 2.0), np.arange(0.0, 6.1, 3.0))
    base = np.column_stack([gx.ravel(), gy.ravel()]) + rng.uniform(-0.3, 0.3, (gx.size, 2))
    vel = rng.uniform(-0.05, 0.05, base.shape)
    return np.column_stack([base + frame * vel, rng.uniform(1.6, 1.9, len(base))])


@dataclass(frozen=True)
class RenderedHeads:
    """Test estimator: the true height map of head spheres (radius r) of ``_people``."""

    r: float = 0.11

    def __call__(self, rig, scene, index, images, params):
        assert set(images) == {"left", "center", "right"} and images["center"].shape == (H, W, 3)
        cam = rig.ref.camera
        yy, xx = np.mgrid[0:H, 0:W]
        d = cam.rays(np.column_stack([xx.ravel(), yy.ravel()]).astype(float))
        C = cam.center
        best = np.full(len(d), np.inf)
        hz = np.full(len(d), np.nan)
        for X, Y, h in _people(index):
            oc = C - np.array([X, Y, h - self.r])
            b = d @ oc
            disc = b * b - (oc @ oc - self.r ** 2)
            t = -b - np.sqrt(np.where(disc > 0, disc, 0))
            hit = (disc > 0) & (t > 0) & (t < best)
            best[hit], hz[hit] = t[hit], (C[2] + t * d[:, 2])[hit]
        # quantise like a label map
        hz = params.h_min + params.dh * np.round((hz - params.h_min) / params.dh)
        return hz.reshape(H, W).astype(np.float32)


@pytest.fixture(scope="session")
def tiny_scene(tmp_path_factory):
    d = tmp_path_factory.mktemp("tiny_scene")
    cams = _cameras()
    rng = np.random.default_rng(0)
    for cid in cams:
        (d / "frames" / cid).mkdir(parents=True)
        for i in range(N_FRAMES):
            cv2.imwrite(str(d / "frames" / cid / f"{i:06d}.png"), rng.integers(0, 255, (H, W, 3), np.uint8))
    save_cameras_json(cams, d / "cameras.json", reference="center")
    lines = ["[scene]", "version = 1", 'name = "tiny"', 'reference = "center"',
             'calibration = "cameras.json"', "", "[heightmap]", "bp_iterations = 2", ""]
    for cid, c in cams.items():
        lines += ["[[camera]]", f'id = "{cid}"', f'frames = "frames/{cid}"',
                  f"fx = {c.K[0, 0]}", f"fy = {c.K[1, 1]}", f"cx = {c.K[0, 2]}", f"cy = {c.K[1, 2]}"]
        if cid != "center":
            lines.append(f"baseline = {np.linalg.norm(c.center - cams['center'].center):.6f}")
        lines.append("")
    (d / "scene.toml").write_text("\n".join(lines))
    gt = pd.concat([pd.DataFrame({"frame": i, "x": p[:, 0], "y": p[:, 1], "z": p[:, 2]})
                    for i in range(N_FRAMES) for p in [_people(i)]], ignore_index=True)
    gt.to_csv(d / "heads.csv", index=False)
    return d


def _run(scene_dir, out, **kw):
    kw.setdefault("estimator", RenderedHeads())
    kw.setdefault("progress", False)
    return run_detect(scene_dir / "scene.toml", out, **kw)


def _files(out):
    names = ["detections.csv", "tracklets.csv"]
    names += sorted(str(p.relative_to(out)) for p in (out / "heightmaps").glob("*.npy"))
    names += sorted(str(p.relative_to(out)) for p in (out / "frames").glob("*.csv"))
    return {n: (out / n).read_bytes() for n in names if (out / n).exists()}


@pytest.fixture(scope="module")
def full_run(tiny_scene, tmp_path_factory):
    out = tmp_path_factory.mktemp("full")
    s = _run(tiny_scene, out, save_heightmaps=True, exports=("mot", "wildtrack"),
             command={"command": "crowdheads detect"})
    return out, s


class TestRunDetect:
    def test_outputs_and_columns(self, full_run):
        out, s = full_run
        det = pd.read_csv(out / "detections.csv")
        assert list(det.columns) == ["frame", "x", "y", "height", "support", "score", "u", "v", "track_id"]
        tr = pd.read_csv(out / "tracklets.csv")
        assert list(tr.columns) == ["track_id", "frame", "x", "y", "height"]
        assert len(tr) == len(det) == s.n_kept
        assert s.computed == N_FRAMES and s.skipped == 0
        for i in range(N_FRAMES):
            hm = np.load(out / "heightmaps" / f"{i:06d}.npy")
            assert hm.dtype == np.float32 and hm.shape == (H, W) and np.isnan(hm).any()

    def test_detections_are_the_people(self, full_run):
        out, _ = full_run
        det = pd.read_csv(out / "detections.csv")
        for i in range(N_FRAMES):
            p = _people(i)
            f = det[det.frame == i]
            d = np.linalg.norm(f[["x", "y"]].to_numpy()[:, None] - p[None, :, :2], axis=2)
            assert (d.min(axis=0) < 0.2).mean() >= 0.9  # recall
            assert (d.min(axis=1) < 0.2).mean() >= 0.9  # precision
        # one tracklet per person over the 4 frames
        assert det.groupby("track_id").size().median() == N_FRAMES

    def test_run_json(self, full_run, tiny_scene):
        out, _ = full_run
        r = json.loads((out / "run.json").read_text())
        assert r["format"] == "crowdheads-run" and r["status"] == "complete"
        assert r["parameters"]["heightmap"]["bp_iterations"] == 2
        assert r["parameters"]["tracking"] == {"theta_d": 0.2, "theta_h": 0.15, "theta_l": 1,
                                                "min_refs": 2, "max_gap": 3, "fill_gaps": True,
                                                "predict_window": 5}
        assert r["parameters"]["detect"]["radius"] == 0.25
        assert {"crowdheads", "numpy", "python"} <= set(r["versions"])
        assert r["frames"] == {"first": 0, "last": N_FRAMES - 1, "step": 1, "count": N_FRAMES}
        assert r["frames_computed"] == N_FRAMES
        from crowdheads.pipeline import processed_frames

        assert processed_frames(r) == list(range(N_FRAMES))
        assert processed_frames({"frames": {"first": 2, "last": 9, "step": 3}}) == [2, 5, 8]
        assert processed_frames({"frames": {"indices": [1, 4, 5]}}) == [1, 4, 5]
        assert Path(r["scene"]) == (tiny_scene / "scene.toml").resolve()
        assert "detections.csv" in r["outputs"]

    def test_theta_l_zero_keeps_all(self, full_run, tiny_scene, tmp_path):
        out, s = full_run
        from crowdheads.config import TrackingParams

        s0 = _run(tiny_scene, out, tracking=TrackingParams(theta_l=0), save_heightmaps=True)
        assert s0.computed == 0 and s0.skipped == N_FRAMES  # only the tracklets are redone
        raw = sum(len(read_frame_table(out / "frames" / f"{i:06d}.csv")) for i in range(N_FRAMES))
        assert s0.n_kept == raw == s0.n_detections >= s.n_kept
        _run(tiny_scene, out, save_heightmaps=True)  # restore the theta_l = 1 outputs

    def test_a_range_too_short_for_the_length_rule_warns(self, tiny_scene, tmp_path):
        from crowdheads.config import TrackingParams

        # max_gap 3, theta_l 1: a kept tracklet needs 4 detections; 3 frames keep nothing
        with pytest.warns(UserWarning, match=r"3 frame\(s\) selected.*more than 3 detections"
                                             r".*--theta-l 0\) or .*--max-gap 1"):
            s = _run(tiny_scene, tmp_path / "short", frames="0:3")
        # one frame: max_gap 1 would not help either, so it is not suggested
        with pytest.warns(UserWarning, match="1 frame") as rec:
            _run(tiny_scene, tmp_path / "one", frames="0:1")
        assert "--max-gap" not in str(rec[0].message)
        assert s.n_detections > 0 and s.n_kept == 0
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            s1 = _run(tiny_scene, tmp_path / "short", frames="0:3",
                      tracking=TrackingParams(max_gap=1))   # the paper's rule: 2 detections
            assert s1.skipped == 3 and s1.n_kept > 0
            _run(tiny_scene, tmp_path / "short", frames="0:3", tracking=TrackingParams(theta_l=0))

    def test_resume_gives_identical_outputs(self, full_run, tiny_scene, tmp_path):
        ref = _files(full_run[0])
        out = tmp_path / "resumed"
        s1 = _run(tiny_scene, out, frames="0:2", save_heightmaps=True)
        assert s1.computed == 2 and len(list((out / "frames").glob("*.csv"))) == 2
        s2 = _run(tiny_scene, out, frames="0:4", save_heightmaps=True)
        assert s2.computed == 2 and s2.skipped == 2
        assert _files(out) == ref
        # a run killed after frame 2: remove a finished frame (and leave a stray temp file)
        (out / "frames" / "000002.csv").unlink()
        (out / "frames" / ".000003.csv.123.tmp").write_text("partial")
        s3 = _run(tiny_scene, out, frames="0:4", save_heightmaps=True)
        assert s3.computed == 1
        assert _files(out) == ref

    def test_other_settings_are_refused_unless_overwrite(self, full_run, tiny_scene, tmp_path):
        out = tmp_path / "o"
        _run(tiny_scene, out, frames="0:2")
        with pytest.raises(UserError, match="other settings.*detect"):
            _run(tiny_scene, out, frames="0:2", detect=DetectParams(radius=0.3))
        s = _run(tiny_scene, out, frames="0:2", detect=DetectParams(radius=0.3), overwrite=True)
        assert s.computed == 2

    def test_dask_two_workers_identical(self, full_run, tiny_scene, tmp_path):
        pytest.importorskip("dask.distributed")
        out = tmp_path / "dask"
        s = _run(tiny_scene, out, save_heightmaps=True, workers=2, processes=False)
        assert s.computed == N_FRAMES
        assert _files(out) == _files(full_run[0])
        assert json.loads((out / "run.json").read_text())["parallel"] == {"workers": 2}

    def test_exports(self, full_run):
        out, _ = full_run
        tr = pd.read_csv(out / "tracklets.csv")
        det = pd.read_csv(out / "detections.csv")
        mot = pd.read_csv(out / "tracklets_mot.txt", header=None,
                          names=["frame", "id", "l", "t", "w", "h", "conf", "x", "y", "z"])
        assert len(mot) == len(tr)
        assert mot["frame"].min() == tr["frame"].min() + 1
        assert set(mot["id"]) == set(tr["track_id"])
        assert (mot["w"] > 0).all() and (mot["h"] > 0).all()
        # the head box contains the head-top pixel u, v
        m = mot.merge(det.assign(frame=det.frame + 1), left_on=["frame", "id"], right_on=["frame", "track_id"])
        assert ((m.l <= m.u) & (m.u <= m.l + m.w) & (m.t - 1 <= m.v) & (m.v <= m.t + m.h)).all()
        files = sorted((out / "wildtrack").glob("*.json"))
        assert [f.name for f in files] == [f"{i:08d}.json" for i in range(N_FRAMES)]
        recs = json.loads(files[0].read_text())
        assert len(recs) == (det.frame == 0).sum()
        assert {"personID", "positionID", "x", "y", "views"} <= set(recs[0])
        assert len(recs[0]["views"]) == 3

    def test_bad_inputs(self, tiny_scene, tmp_path):
        with pytest.raises(UserError, match="export"):
            _run(tiny_scene, tmp_path / "x", exports=("csvx",))
        with pytest.raises(UserError, match="frames"):
            _run(tiny_scene, tmp_path / "x", frames="2:99")
        with pytest.raises(UserError, match="calibration file not found"):
            _run(tiny_scene, tmp_path / "x", calibration=tmp_path / "nope.json")


class TestMultiReference:
    """``detect.references = "all"``: one height map per camera as the reference, fused."""

    @pytest.fixture(scope="class")
    def run_all(self, tiny_scene, tmp_path_factory):
        out = tmp_path_factory.mktemp("all_refs")
        s = _run(tiny_scene, out, detect=DetectParams(references="all"))
        return out, s

    def test_outputs_keep_the_contract_and_find_the_people(self, run_all):
        out, s = run_all
        det = pd.read_csv(out / "detections.csv")
        assert list(det.columns) == ["frame", "x", "y", "height", "support", "score", "u", "v", "track_id"]
        for i in range(N_FRAMES):
            p = _people(i)
            f = det[det.frame == i]
            d = np.linalg.norm(f[["x", "y"]].to_numpy()[:, None] - p[None, :, :2], axis=2)
            assert (d.min(axis=0) < 0.2).mean() >= 0.9
            assert (d.min(axis=1) < 0.2).mean() >= 0.9

    def test_per_frame_tables_count_the_references(self, run_all):
        out, _ = run_all
        t = read_frame_table(out / "frames" / "000000.csv")
        assert "n_refs" in t.columns and t.n_refs.between(1, 3).all()
        # the rendered heads are seen from every camera: most are found by all three
        assert (t.n_refs == 3).mean() >= 0.7

    def test_resume_and_parameters_recorded(self, run_all, tiny_scene):
        out, _ = run_all
        before = _files(out)
        s2 = _run(tiny_scene, out, detect=DetectParams(references="all"))
        assert s2.computed == 0 and _files(out) == before
        r = json.loads((out / "run.json").read_text())
        assert r["parameters"]["detect"]["references"] == "all"
        # another setting in the same folder is refused (the per-frame files differ)
        with pytest.raises(UserError):
            _run(tiny_scene, out, detect=DetectParams(references="reference"))

    def test_dask_two_workers_identical(self, run_all, tiny_scene, tmp_path):
        pytest.importorskip("dask.distributed")
        out = tmp_path / "dask_all"
        s = _run(tiny_scene, out, detect=DetectParams(references="all"), workers=2, processes=False)
        assert s.computed == N_FRAMES
        assert _files(out) == _files(run_all[0])

    def test_resume_key_of_single_reference_runs_is_unchanged(self):
        """The key of a single-reference run has no ``references`` / ``fuse_radius`` (folders
        made before they existed resume), a multi-reference key has both."""
        from crowdheads.pipeline import _detect_key

        single = _detect_key(DetectParams(references="reference", fuse_radius=0.5))
        assert "references" not in single and "fuse_radius" not in single
        assert single == _detect_key(DetectParams(references="reference"))
        multi = _detect_key(DetectParams(references="all"))
        assert multi["references"] == "all" and multi["fuse_radius"] == 0.3

    def test_resume_key_without_the_fine_data_term_is_unchanged(self):
        """``fine_weight`` joins the height-map key only when it is on."""
        from crowdheads.config import HeightmapParams
        from crowdheads.pipeline import _heightmap_key

        off = _heightmap_key(HeightmapParams(fine_weight=0.0, lam=0.6))
        assert "fine_weight" not in off and off["lam"] == 0.6
        assert _heightmap_key(HeightmapParams())["fine_weight"] == 0.5  # the default is on
        # occlusion_margin joins it only when set
        assert "occlusion_margin" not in _heightmap_key(HeightmapParams(occlusion_margin=None))
        assert _heightmap_key(HeightmapParams(occlusion_margin=0.1))["occlusion_margin"] == 0.1
        # support_gamma too: a run with it off keeps the key it had before the option existed
        assert "support_gamma" not in _heightmap_key(HeightmapParams(support_gamma=0))
        assert _heightmap_key(HeightmapParams())["support_gamma"] == 3.0

    def test_sweep_with_every_reference(self, tiny_scene, tmp_path):
        from crowdheads.config import TrackingParams
        from crowdheads.pipeline import run_sweep

        kw = dict(annotations=tiny_scene / "heads.csv", estimator=RenderedHeads(), progress=False,
                  plot=False, detect=DetectParams(references="all"))
        res = run_sweep(tiny_scene / "scene.toml", tmp_path / "sw", [0.6], [0, 1], **kw)
        t = read_frame_table(tmp_path / "sw" / "sweep_frames" / "lam_0.6" / "000000.csv")
        assert "n_refs" in t.columns and (t.n_refs == 3).mean() >= 0.7
        row = res.table.set_index("theta_l").loc[1]
        # measured recall 1.0, precision 0.76 (as with the reference alone at theta_l = 0: at
        # 320x180 the detector splits some heads in two maxima 0.1 m apart, which the fusion
        # keeps apart, one detection per reference)
        assert row["recall"] >= 0.9 and row["precision"] >= 0.7
        # min_refs = 4 (more references than the rig has) drops every tracklet, except at
        # theta_l = 0, which keeps every detection
        none = run_sweep(tiny_scene / "scene.toml", tmp_path / "sw", [0.6], [0, 1],
                         tracking=TrackingParams(min_refs=4), **kw).table.set_index("theta_l")
        assert none.loc[1, "recall"] == 0.0 and none.loc[0, "recall"] >= 0.9
