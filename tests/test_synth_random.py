"""Tests of the randomized scenes (``crowdheads synth --preset random``).

The drawn values are checked against the ranges they are drawn from, the ground truth
against the rendered images (head tops on head pixels, the height map on the person's
surface, a distorted frame undistorted onto the pinhole ground truth), and the scene file
against the loader.  Scenes are tiny (320x180, 2 frames).
"""

from __future__ import annotations

import json

import cv2
import numpy as np
import pandas as pd
import pytest

from crowdheads.cli import main as cli_main
from crowdheads.config import load_scene
from crowdheads.rig import load_cameras_json
from crowdheads.synth import frame_geometry, people_state, render_scene, render_view
from crowdheads.synth.randomize import RANGES, draw_rig, footprint, make_random_scene
from crowdheads.synth.rigs import baselines, pitch_deg
from crowdheads.synth.world import in_region

SIZE = (320, 180)
SEEDS = range(1000, 1010)


def _distorted_reference_seed() -> int:
    for s in range(1000, 1100):
        _cams, ref, dist, _c, _r = draw_rig(s, SIZE)
        if dist[ref] is not None:
            return s
    raise AssertionError("no seed with a distorted reference in 1000..1099")


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    out = tmp_path_factory.mktemp("random") / "s"
    seed = _distorted_reference_seed()
    summary = render_scene("random", 2, seed=seed, size=SIZE, out=out, progress=False)
    return out, summary, seed


class TestDraw:
    def test_rigs_within_ranges(self):
        for s in SEEDS:
            cams, ref, dist, common, rec = draw_rig(s, (960, 540))
            lo, hi = RANGES["n_cameras"]
            assert lo <= len(cams) <= hi and ref in cams
            for cid, c in cams.items():
                drawn = rec["cameras"][cid]
                assert 3.0 <= c.center[2] <= 15.0
                assert np.isclose(c.center[2], drawn["height_m"])
                assert 10.0 <= pitch_deg(c) <= 60.0
                assert np.isclose(pitch_deg(c), drawn["pitch_deg"], atol=1e-6)
                assert 0.5 * 960 <= c.K[0, 0] <= 1.5 * 960
                assert -0.3 <= drawn["k1"] <= 0.0
                assert (dist[cid] is None) == (drawn["k1"] == 0.0)
            for b in baselines(cams, ref).values():
                assert 3.0 <= b <= 25.0
            assert 60.0 <= rec["overlap_area_m2"] <= 600.0
            # the common polygon is seen by every camera (pinhole test on its inner points)
            inner = common.mean(0) + 0.8 * (common - common.mean(0))
            for cid, c in cams.items():
                fp = footprint(c, dist[cid])
                assert in_region(inner, fp[::-1] if _cw(fp) else fp, -1e-3).all()

    @pytest.mark.slow
    def test_seeds_differ_every_scene_validates(self, tmp_path):
        heights, pitches, n_cams, facades, grounds = set(), set(), set(), set(), set()
        for s in SEEDS:
            out = tmp_path / str(s)
            summary = render_scene("random", 2, seed=s, size=(96, 54), out=out, progress=False)
            scene = load_scene(out / "scene.toml")  # every drawn scene is a valid scene file
            assert [c.id for c in scene.cameras] == summary["cameras"] and scene.reference == summary["reference"]
            info = json.loads((out / "gt" / "world.json").read_text())
            drawn = info["drawn"]
            ref = drawn["rig"]["cameras"][info["reference"]]
            heights.add(round(ref["height_m"], 2))
            pitches.add(round(ref["pitch_deg"], 1))
            n_cams.add(len(info["camera_ids"]))
            facades.add(len(drawn["facades"]))
            grounds.add(drawn["ground_style"])
            people = pd.read_csv(out / "gt" / "people.csv")
            assert people.height.between(1.45, 2.0).all()
            assert len(info["walls"]) == len(drawn["facades"]) <= 3
            assert all(4.0 <= w["height"] <= 25.0 for w in info["walls"])
            assert 5.0 <= info["fps"] <= 25.0
            # walkers keep the hard core (0.55 m) from each other
            f1 = people[(people.frame == 1) & ~people.standing]
            P = f1[["x", "y"]].to_numpy()
            dd = np.linalg.norm(P[:, None] - P[None], axis=2) + np.eye(len(P)) * 9
            assert dd.min() > 0.5
        assert len(heights) == len(SEEDS) and len(pitches) == len(SEEDS)
        assert len(n_cams) >= 2 and len(facades) >= 2 and len(grounds) >= 2

    def test_deterministic_and_causal(self):
        a = make_random_scene(1003, SIZE, n_frames=6)
        b = make_random_scene(1003, SIZE, n_frames=12)
        assert json.dumps(a.record, default=str) == json.dumps(b.record, default=str)
        assert np.array_equal(a.world.traj_xy[:6], b.world.traj_xy[:6])
        for cid in a.cameras:
            assert np.array_equal(a.cameras[cid].R, b.cameras[cid].R)


def _cw(poly):
    x, y = poly[:, 0], poly[:, 1]
    return np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) < 0


@pytest.mark.slow
class TestRendered:
    def test_scene_file_validates_with_distortion(self, scene):
        out, summary, _seed = scene
        sc = load_scene(out / "scene.toml")
        ids = [c.id for c in sc.cameras]
        assert ids == summary["cameras"] and sc.reference == summary["reference"]
        info = json.loads((out / "gt" / "world.json").read_text())
        ref = [c for c in sc.cameras if c.id == sc.reference][0]
        assert ref.distortion is not None
        assert np.isclose(ref.distortion[0], info["drawn"]["distortion"][sc.reference][0], atol=1e-6)
        assert "drawn" in info and info["preset"] == "random"

    def test_head_tops_on_head_pixels(self, scene):
        out, summary, _seed = scene
        ref = summary["reference"]
        heads = pd.read_csv(out / "gt" / "heads.csv")
        for k in range(2):
            f = heads[(heads.frame == k) & heads.views.fillna("").str.contains(ref)]
            assert len(f) >= 3
            pid = np.load(out / "gt" / "person_id" / f"{k:06d}.npy")
            hmap = np.load(out / "gt" / "height" / f"{k:06d}.npy")
            # one pixel below the projected top lies on the head of that person
            u = np.clip(np.round(f.u).astype(int), 0, SIZE[0] - 1)
            v = np.clip(np.round(f.v + 1).astype(int), 0, SIZE[1] - 1)
            assert np.mean(pid[v, u] == f.person_id.to_numpy()) >= 0.9
            on = pid[v, u] == f.person_id.to_numpy()
            dz = f.z.to_numpy()[on] - hmap[v, u][on]  # on the head: below its top, within the head band
            assert np.all(dz > -0.01) and np.all(dz < 0.25) and np.median(dz) < 0.1

    def test_distorted_frame_undistorts_onto_the_pinhole_truth(self, scene):
        out, summary, seed = scene
        sc = make_random_scene(seed, SIZE, n_frames=2)
        ref = sc.reference
        cams, _ = load_cameras_json(out / "gt" / "cameras.json")
        cam = cams[ref]
        st = people_state(sc.world, 0)
        geo = frame_geometry(sc.world, st)
        resp = {**sc.response[ref], "noise": 0.0, "blur": 0.0}
        pin = render_view(sc.world, st, cam, 0, 0, geo, noise=False, response=resp)
        lens = render_view(sc.world, st, cam, 0, 0, geo, noise=False, response=resp, distortion=sc.distortion[ref])
        # the height map is the geometry: the point at the pixel's depth along its ray has z = height
        H_, W_ = pin["height"].shape
        ys, xs = np.mgrid[0:H_, 0:W_]
        person = pin["person_id"] >= 0
        assert person.sum() > 50
        xh = np.column_stack([xs[person], ys[person], np.ones(person.sum())])
        rays_cam = xh @ np.linalg.inv(cam.K).T  # camera z = 1
        X = cam.center + (rays_cam * pin["depth"][person][:, None]) @ cam.R
        assert np.max(np.abs(X[:, 2] - pin["height"][person])) < 1e-3
        assert np.array_equal(pin["person_id"], lens["person_id"])
        assert np.array_equal(pin["head_visible"], lens["head_visible"])
        und = cv2.undistort(lens["image"], cam.K, np.asarray(sc.distortion[ref]))
        inner = (slice(6, -6), slice(6, -6))
        err_und = np.abs(und.astype(float) - pin["image"])[inner].mean()
        err_raw = np.abs(lens["image"].astype(float) - pin["image"])[inner].mean()
        assert err_und < 0.6 * err_raw

    def test_views_and_counts(self, scene):
        out, summary, _seed = scene
        heads = pd.read_csv(out / "gt" / "heads.csv")
        n = len(summary["cameras"])
        assert heads.n_views.between(0, n).all()
        seen = set(";".join(heads.views.fillna("")).split(";")) - {""}
        assert seen <= set(summary["cameras"])
        assert summary["heads_seen_by_all"] == int((heads.n_views == n).sum())

    def test_deterministic_files(self, scene, tmp_path):
        out, summary, seed = scene
        again = tmp_path / "again"
        render_scene("random", 2, seed=seed, size=SIZE, out=again, progress=False)
        for f in sorted(p.relative_to(out) for p in out.rglob("*") if p.is_file()):
            assert (again / f).read_bytes() == (out / f).read_bytes(), f


@pytest.mark.slow
def test_synth_command_random(tmp_path, capsys):
    rc = cli_main(["synth", "--preset", "random", "--seed", "1001", "--frames", "1", "--size", "160x90",
                   "--out", str(tmp_path / "r"), "--no-progress"])
    assert rc == 0
    txt = capsys.readouterr().out
    assert "random" in txt and "reference" in txt
    info = json.loads((tmp_path / "r" / "gt" / "world.json").read_text())
    assert info["seed"] == 1001 and len(info["camera_ids"]) >= 3
    load_scene(tmp_path / "r" / "scene.toml")
