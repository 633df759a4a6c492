"""Tests of the synthetic scene renderer (crowdheads.synth).

The ground truth is checked against the rendered images (the id map against what the
pixels show, the cameras against features matched between the views), not only against
itself.  Scenes are small (480x270, a few frames) and rendered once per module.
"""

from __future__ import annotations

import dataclasses
import json
import tomllib
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest

from crowdheads.camera import fundamental_matrix
from crowdheads.errors import UserError
from crowdheads.rig import load_cameras_json
from crowdheads.synth import (CAMERA_IDS, FPS, frame_geometry, make_rig, make_world, people_state,
                              render_scene, render_view)
from crowdheads.synth.rigs import baselines, pitch_deg
from crowdheads.synth.world import WALK_REGION, in_region
from crowdheads.synth.write import measured_baselines, overlap_area, parse_size

W, H = 480, 270


@pytest.fixture(scope="module")
def sparse(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth") / "sparse"
    summary = render_scene("sparse", 3, seed=3, size=(W, H), out=out, progress=False)
    return out, summary


@pytest.fixture(scope="module")
def dense(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth") / "dense"
    summary = render_scene("dense", 2, seed=1, size=(W, H), out=out, progress=False)
    return out, summary


def _read_rgb(path: Path) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert img is not None, path
    return img[:, :, ::-1]


def _sampson(F, x1, x2):
    a = np.column_stack([x1, np.ones(len(x1))])
    b = np.column_stack([x2, np.ones(len(x2))])
    Fa = a @ F.T
    Ftb = b @ F
    num = np.sum(b * Fa, axis=1) ** 2
    den = Fa[:, 0] ** 2 + Fa[:, 1] ** 2 + Ftb[:, 0] ** 2 + Ftb[:, 1] ** 2
    return np.sqrt(num / den)


# --------------------------------------------------------------------------- the rig

class TestMakeRig:
    @pytest.mark.parametrize("seed", [0, 1, 7])
    def test_like_the_paper(self, seed):
        cams, ref = make_rig((960, 540), seed)
        assert ref == "center" and set(cams) == set(CAMERA_IDS)
        for cid, b in baselines(cams, ref).items():
            assert 8.8 <= b <= 10.3, (cid, b)
        for cid, c in cams.items():
            assert 4.0 <= c.center[2] <= 8.0
            assert 15.0 <= pitch_deg(c) <= 35.0
            assert c.width == 960 and c.height == 540
            assert 0.8 * 960 < c.K[0, 0] < 0.9 * 960
        # cameras differ (heights, pitches)
        assert len({round(c.center[2], 3) for c in cams.values()}) == 3
        assert len({round(pitch_deg(c), 2) for c in cams.values()}) == 3
        # left is on the -x side, right on the +x side
        assert cams["left"].center[0] < cams["center"].center[0] < cams["right"].center[0]

    def test_overlap_about_400_m2(self):
        cams, _ = make_rig((960, 540), 0)
        world = make_world("sparse", 0, n_frames=1)
        assert 300.0 <= overlap_area(cams, world) <= 500.0

    def test_K_scales_with_size(self):
        big, _ = make_rig((960, 540), 5)
        small, _ = make_rig((480, 270), 5)
        for cid in CAMERA_IDS:
            assert np.allclose(big[cid].R, small[cid].R) and np.allclose(big[cid].t, small[cid].t)
            assert np.isclose(small[cid].K[0, 0], big[cid].K[0, 0] / 2)
            # continuous image coordinates scale about the pixel corner: (c + 0.5) / 2 - 0.5
            assert np.isclose(small[cid].K[0, 2], (big[cid].K[0, 2] + 0.5) / 2 - 0.5)

    def test_walk_region_seen_by_all_cameras(self):
        xs = np.linspace(-9, 9, 60)
        X, Y = np.meshgrid(xs, np.linspace(-9, 11, 60))
        P = np.column_stack([X.ravel(), Y.ravel()])
        P = P[in_region(P, WALK_REGION)]
        for seed in (0, 3):
            cams, _ = make_rig((960, 540), seed)
            for h in (0.0, 1.9):
                Q = np.column_stack([P, np.full(len(P), h)])
                for c in cams.values():
                    uv = c.project(Q)
                    inside = (uv[:, 0] >= 0) & (uv[:, 0] <= c.width - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= c.height - 1)
                    assert inside.mean() > 0.97, (seed, c.id, h, inside.mean())


# --------------------------------------------------------------------------- the world

class TestWorld:
    def test_heights_speeds_standing(self):
        w = make_world("sparse", 2, n_frames=40)
        assert np.all((w.slot_height >= 1.50) & (w.slot_height <= 1.95))
        walkers = w.slot_kind == 0
        assert np.all((w.speed[walkers] >= 0.8) & (w.speed[walkers] <= 1.5))
        n = w.n_slots
        assert 12 <= n <= 20
        assert 1 <= int((w.slot_kind == 1).sum()) <= 0.3 * n
        # actual motion per frame is 8-15 cm for walkers at 10 fps (a little less when turning / avoiding)
        assert FPS == 10.0 and w.fps == 10.0
        step = np.linalg.norm(np.diff(w.traj_xy, axis=0), axis=2)[:, walkers[: w.n_free]]
        assert 0.06 < np.median(step) < 0.16
        assert np.all(step <= 1.25 * 1.5 / w.fps + 1e-9)

    def test_dense_transit_zone(self):
        w = make_world("dense", 4, n_frames=60)
        x0, x1, y0, y1 = w.transit_zone
        assert (x1 - x0) * (y1 - y0) >= 24.0 - 1e-9
        for f in (0, 17, 33, 59):
            st = people_state(w, f)
            assert len(st) >= 80
            inz = (st.x >= x0) & (st.x <= x1) & (st.y >= y0) & (st.y <= y1)
            density = inz.sum() / ((x1 - x0) * (y1 - y0))
            assert density >= 2.0, (f, density)
            # moving mostly in one direction
            vz = st.vx[inz]
            assert np.mean(np.sign(vz) == np.sign(np.median(vz))) > 0.9

    @pytest.mark.parametrize("preset", ["sparse", "dense"])
    def test_no_interpenetration_and_inside(self, preset):
        w = make_world(preset, 5, n_frames=80)
        for f in range(0, 80, 5):
            st = people_state(w, f)
            P = np.column_stack([st.x, st.y])
            d = np.linalg.norm(P[:, None] - P[None], axis=2) + np.eye(len(P)) * 99
            if w.band is not None:  # the band is periodic: compare across the wrap too
                dx = np.abs(P[:, None, 0] - P[None, :, 0])
                dx = np.minimum(dx, 2 * w.band["half_period"] - dx)
                d = np.minimum(d, np.hypot(dx, P[:, None, 1] - P[None, :, 1]) + np.eye(len(P)) * 99)
            assert d.min() >= 0.44, (f, d.min())
            free = w.slot_kind[st.slot] != 2
            assert in_region(P[free], WALK_REGION, -0.05).mean() == 1.0
            assert np.all(st.top <= st.height + 1e-12) and np.all(st.top >= st.height - 0.016)

    def test_motion_is_causal_and_seeded(self):
        a = make_world("sparse", 9, n_frames=30)
        b = make_world("sparse", 9, n_frames=12)
        c = make_world("sparse", 10, n_frames=12)
        assert np.array_equal(a.traj_xy[:13], b.traj_xy)
        assert not np.allclose(a.traj_xy[:13], c.traj_xy)
        for k in (0, 11):  # a frame's state does not depend on how many frames are simulated
            sa, sb = people_state(a, k), people_state(b, k)
            for f in dataclasses.fields(sa):
                assert np.array_equal(getattr(sa, f.name), getattr(sb, f.name)), f.name
        with pytest.raises(ValueError):
            people_state(b, 12)

    def test_bad_preset(self):
        with pytest.raises(ValueError, match="preset"):
            make_world("crowded", 0)


# --------------------------------------------------------------------------- ground truth vs images

@pytest.mark.slow
class TestGroundTruthAgainstImages:
    def test_projected_head_lands_on_person(self, sparse, dense):
        for out, _s in (sparse, dense):
            cams, ref = load_cameras_json(out / "gt" / "cameras.json")
            heads = pd.read_csv(out / "gt" / "heads.csv", keep_default_na=False)
            seen = heads[heads["views"].str.split(";").apply(lambda v: ref in v)]
            assert len(seen) > 10
            hits = []
            for f, g in seen.groupby("frame"):
                ids = np.load(out / "gt" / "person_id" / f"{f:06d}.npy")
                assert ids.dtype == np.int32 and ids.shape == (H, W)
                # 4 cm below the top of the head: inside the head seen from above
                X = g[["x", "y", "z"]].to_numpy() - [0, 0, 0.04]
                uv = np.rint(cams[ref].project(X)).astype(int)
                ok = (uv[:, 0] >= 0) & (uv[:, 0] < W) & (uv[:, 1] >= 0) & (uv[:, 1] < H)
                got = np.full(len(g), -2)
                got[ok] = ids[uv[ok, 1], uv[ok, 0]]
                hits.append(got == g["person_id"].to_numpy())
            hits = np.concatenate(hits)
            assert hits.mean() >= 0.95, hits.mean()

    def test_id_map_matches_rendered_pixels(self):
        """Pixels that change when the people are removed are the pixels of the id map."""
        cams, ref = make_rig((W, H), 4)
        world = make_world("sparse", 4, n_frames=3)
        st = people_state(world, 2)
        geo = frame_geometry(world, st)
        geo = dataclasses.replace(geo, shadow=np.zeros_like(geo.shadow))  # shadows change the ground
        with_people = render_view(world, st, cams[ref], 2, 1, geo, noise=False)
        empty = people_state(world, 2)
        empty = dataclasses.replace(empty, **{k: getattr(empty, k)[:0] for k in (
            "person_id", "slot", "x", "y", "heading", "height", "top", "vx", "vy", "phase", "standing")})
        bg = render_view(world, empty, cams[ref], 2, 1, frame_geometry(world, empty), noise=False)
        changed = np.abs(with_people["linear"] - bg["linear"]).max(axis=2) > 1e-4
        person = with_people["person_id"] >= 0
        assert person.sum() > 500
        # every person pixel shows the person; the other changed pixels are anti-aliased
        # silhouette pixels, within one pixel of the id map
        assert (person & ~changed).sum() <= 0.005 * person.sum()
        near = cv2.dilate(person.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        assert (changed & ~near).sum() == 0
        assert (changed & ~person).sum() < 0.6 * person.sum()
        assert np.all(np.isnan(bg["height"])) and np.all(bg["person_id"] == -1)

    @pytest.mark.parametrize("other", ["left", "right"])
    def test_matches_satisfy_true_epipolar_geometry(self, sparse, other):
        out, _ = sparse
        cams, ref = load_cameras_json(out / "gt" / "cameras.json")
        F = fundamental_matrix(cams[ref], cams[other])
        errs, XA, XB = [], [], []
        for f in range(3):
            a = cv2.cvtColor(_read_rgb(out / "frames" / ref / f"{f:06d}.png"), cv2.COLOR_RGB2GRAY)
            b = cv2.cvtColor(_read_rgb(out / "frames" / other / f"{f:06d}.png"), cv2.COLOR_RGB2GRAY)
            sift = cv2.SIFT_create(3000)
            ka, da = sift.detectAndCompute(a, None)
            kb, db = sift.detectAndCompute(b, None)
            knn = cv2.BFMatcher().knnMatch(da, db, k=2)
            good = [m[0] for m in knn if len(m) == 2 and m[0].distance < 0.75 * m[1].distance]
            xa = np.array([ka[m.queryIdx].pt for m in good])
            xb = np.array([kb[m.trainIdx].pt for m in good])
            errs.append(_sampson(F, xa, xb))
            XA.append(xa)
            XB.append(xb)
        e = np.concatenate(errs)
        assert len(e) >= 30
        assert np.median(e) < 0.5, np.median(e)
        # and they would not with a slightly wrong rig: the neighbour pitched by 1 degree
        c, s_ = np.cos(np.radians(1.0)), np.sin(np.radians(1.0))
        turned = dataclasses.replace(cams[other], R=np.array([[1, 0, 0], [0, c, -s_], [0, s_, c]]) @ cams[other].R)
        e_wrong = _sampson(fundamental_matrix(cams[ref], turned), np.vstack(XA), np.vstack(XB))
        assert np.median(e_wrong) > 3 * np.median(e) and np.median(e_wrong) > 1.0

    def test_height_map_within_person_height(self, sparse, dense):
        for out, _s in (sparse, dense):
            people = pd.read_csv(out / "gt" / "people.csv")
            heads = pd.read_csv(out / "gt" / "heads.csv", keep_default_na=False)
            for f, g in people.groupby("frame"):
                hm = np.load(out / "gt" / "height" / f"{f:06d}.npy")
                ids = np.load(out / "gt" / "person_id" / f"{f:06d}.npy")
                assert hm.dtype == np.float32 and hm.shape == (H, W)
                assert np.array_equal(np.isnan(hm), ids < 0)
                h_of = dict(zip(g["person_id"], g["height"]))
                hf = heads[heads["frame"] == f]
                top_of = dict(zip(hf["person_id"], hf["z"]))
                seen_top = set(hf.loc[hf["views"].str.contains("center"), "person_id"])
                near_top = []
                for pid in np.unique(ids[ids >= 0]):
                    v = hm[ids == pid]
                    assert v.min() >= -1e-6 and v.max() <= h_of[pid] + 1e-4, (f, pid)
                    if pid in seen_top:  # its head top is visible: the map reaches it
                        near_top.append(v.max() >= top_of[pid] - 0.06)
                # (a head seen only as a sliver thinner than a pixel may have no pixel centre on it)
                assert np.mean(near_top) >= 0.95, np.mean(near_top)

    def test_photometric_difference_between_cameras(self, sparse):
        out, _ = sparse
        cams, ref = load_cameras_json(out / "gt" / "cameras.json")
        world = make_world("sparse", 3, n_frames=1)
        st = people_state(world, 0)
        geo = frame_geometry(world, st)
        g = np.stack(np.meshgrid(np.linspace(-6, 6, 70), np.linspace(-3, 9, 70)), -1).reshape(-1, 2)
        X = np.column_stack([g, np.zeros(len(g))])
        ok = np.ones(len(X), bool)
        vals = {}
        for k, cid in enumerate(CAMERA_IDS):
            r = render_view(world, st, cams[cid], 0, k, geo)
            uv = np.rint(cams[cid].project(X)).astype(int)
            ins = (uv[:, 0] >= 0) & (uv[:, 0] < W) & (uv[:, 1] >= 0) & (uv[:, 1] < H)
            uv[~ins] = 0
            ok &= ins & (np.abs(r["depth"][uv[:, 1], uv[:, 0]] - cams[cid].depth(X)) < 0.05)
            vals[cid] = _read_rgb(out / "frames" / cid / "000000.png")[uv[:, 1], uv[:, 0]].astype(float)
            assert np.array_equal(r["image"], _read_rgb(out / "frames" / cid / "000000.png"))
        assert ok.sum() > 500
        means = {c: v[ok].mean(axis=0) for c, v in vals.items()}
        lum = np.array([m.mean() for m in means.values()])
        assert lum.max() / lum.min() > 1.05, lum
        # colour balance differs too: the channel ratios are not the same in every camera
        ratios = np.array([m / m.mean() for m in means.values()])
        assert np.ptp(ratios, axis=0).max() > 0.02


# --------------------------------------------------------------------------- files

@pytest.mark.slow
class TestSceneFolder:
    def test_layout_and_tables(self, sparse):
        out, s = sparse
        for cid in CAMERA_IDS:
            files = sorted((out / "frames" / cid).glob("*.png"))
            assert [f.name for f in files] == [f"{k:06d}.png" for k in range(3)]
            img = cv2.imread(str(files[0]), cv2.IMREAD_UNCHANGED)
            assert img.shape == (H, W, 3) and img.dtype == np.uint8
        assert len(list((out / "gt" / "height").glob("*.npy"))) == 3
        heads = pd.read_csv(out / "gt" / "heads.csv", keep_default_na=False)
        assert list(heads.columns) == ["frame", "person_id", "x", "y", "z", "u", "v", "n_views", "views"]
        nv = heads["views"].apply(lambda v: len([c for c in v.split(";") if c]))
        assert np.array_equal(nv, heads["n_views"])
        assert set(";".join(heads["views"]).split(";")) <= set(CAMERA_IDS) | {""}
        assert (heads["n_views"] == 3).mean() > 0.7  # sparse: nearly everyone is seen by everyone
        people = pd.read_csv(out / "gt" / "people.csv")
        assert {"frame", "person_id", "x", "y", "height", "vx", "vy", "standing"} <= set(people.columns)
        assert len(people) == len(heads)
        cams, ref = load_cameras_json(out / "gt" / "cameras.json")
        assert ref == "center" and set(cams) == set(CAMERA_IDS)
        info = json.loads((out / "gt" / "world.json").read_text())
        assert info["preset"] == "sparse" and info["fps"] == 10.0
        assert s["people_per_frame"]["min"] >= 12

    def test_dense_is_crowded_and_occluded(self, sparse, dense):
        hs = pd.read_csv(sparse[0] / "gt" / "heads.csv", keep_default_na=False)
        hd = pd.read_csv(dense[0] / "gt" / "heads.csv", keep_default_na=False)
        assert hd.groupby("frame").size().min() >= 80
        assert (hd["n_views"] == 3).mean() < (hs["n_views"] == 3).mean() - 0.1

    def test_scene_toml(self, sparse):
        out, _ = sparse
        path = out / "scene.toml"
        d = tomllib.loads(path.read_text())
        assert d["scene"]["version"] == 1 and d["scene"]["reference"] == "center"
        assert d["frames"]["start"] == 0
        ids = [c["id"] for c in d["camera"]]
        assert ids == list(CAMERA_IDS)
        cams, ref = load_cameras_json(out / "gt" / "cameras.json")
        true = baselines(cams, ref)
        for c in d["camera"]:
            assert (out / c["frames"]).is_dir()
            assert np.isclose(c["fx"], cams[c["id"]].K[0, 0], atol=1e-3)
            assert np.isclose(c["cy"], cams[c["id"]].K[1, 2], atol=1e-3)
            if c["id"] == ref:
                assert "baseline" not in c
            else:
                err = abs(c["baseline"] - true[c["id"]])
                assert 0.004 <= err <= 0.016, err
        # no ground truth in the scene file
        assert "calibration" not in d["scene"] and "annotations" not in d["scene"]
        body = "\n".join(l.split("#")[0] for l in path.read_text().splitlines())
        assert "gt/" not in body and "cameras.json" not in body
        assert d["heightmap"]["h_min"] == 1.40 and d["tracking"]["theta_l"] == 1

    def test_scene_toml_loads_with_config(self, sparse):
        config = pytest.importorskip("crowdheads.config")
        scene = config.load_scene(sparse[0] / "scene.toml")
        assert scene.reference == "center"
        assert [c.id for c in scene.cameras] == list(CAMERA_IDS)
        assert scene.calibration is None and scene.annotations is None

    def test_deterministic(self, tmp_path):
        a = render_scene("sparse", 1, seed=11, size=(160, 90), out=tmp_path / "a", progress=False)
        b = render_scene("sparse", 1, seed=11, size=(160, 90), out=tmp_path / "b", progress=False)
        c = render_scene("sparse", 1, seed=12, size=(160, 90), out=tmp_path / "c", progress=False)
        fa = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*") if p.is_file())
        fb = sorted(p.relative_to(tmp_path / "b") for p in (tmp_path / "b").rglob("*") if p.is_file())
        assert fa == fb and len(fa) >= 10
        for rel in fa:
            assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes(), rel
        for rel in (Path("frames/center/000000.png"), Path("gt/cameras.json"), Path("gt/heads.csv")):
            assert (tmp_path / "a" / rel).read_bytes() != (tmp_path / "c" / rel).read_bytes(), rel
        assert a["seed"] == 11 and c["seed"] == 12 and b["frames"] == 1

    def test_out_folder_rules(self, tmp_path):
        (tmp_path / "busy").mkdir()
        (tmp_path / "busy" / "notes.txt").write_text("mine")
        with pytest.raises(UserError, match="not empty"):
            render_scene("sparse", 1, seed=0, size=(64, 36), out=tmp_path / "busy", progress=False)
        with pytest.raises(UserError, match="not written by"):
            render_scene("sparse", 1, seed=0, size=(64, 36), out=tmp_path / "busy", progress=False, overwrite=True)
        assert (tmp_path / "busy" / "notes.txt").read_text() == "mine"
        render_scene("sparse", 2, seed=0, size=(64, 36), out=tmp_path / "s", progress=False)
        with pytest.raises(UserError, match="--overwrite"):
            render_scene("sparse", 1, seed=0, size=(64, 36), out=tmp_path / "s", progress=False)
        render_scene("sparse", 1, seed=0, size=(64, 36), out=tmp_path / "s", progress=False, overwrite=True)
        assert [p.name for p in (tmp_path / "s" / "frames" / "left").iterdir()] == ["000000.png"]

    def test_bad_arguments(self, tmp_path):
        with pytest.raises(UserError, match="--preset"):
            render_scene("medium", 1, out=tmp_path / "x", progress=False)
        with pytest.raises(UserError, match="--frames"):
            render_scene("sparse", 0, out=tmp_path / "x", progress=False)
        for bad in ("960", "960x", "axb", "10x10", "960*540"):
            with pytest.raises(UserError, match="--size"):
                parse_size(bad)
        assert parse_size(" 320X180 ") == (320, 180)

    def test_measured_baselines_seeded(self):
        cams, ref = make_rig((960, 540), 3)
        m1, m2 = measured_baselines(cams, ref, 3), measured_baselines(cams, ref, 3)
        assert m1 == m2
        true = baselines(cams, ref)
        assert all(0.005 <= abs(m1[c] - true[c]) <= 0.015 for c in m1)


class TestSampleConfigs:
    @pytest.mark.parametrize("preset", ["sparse", "dense"])
    def test_truthful_and_loadable(self, preset):
        from crowdheads.synth.write import sample_config_text

        path = Path(__file__).resolve().parents[1] / "sample_configs" / f"synthetic_{preset}.toml"
        # the file is exactly what the renderer writes for seed 0 at 960x540 (regenerate with
        # crowdheads.synth.write.sample_config_text if the rig changes)
        assert path.read_text() == sample_config_text(preset)
        d = tomllib.loads(path.read_text())
        assert [c["frames"] for c in d["camera"]] == [f"synthetic_{preset}/frames/{c}" for c in CAMERA_IDS]
        config = pytest.importorskip("crowdheads.config")
        scene = config.load_scene(path, check_frames=False)
        assert scene.reference == "center"


class TestCli:
    def test_synth_command(self, tmp_path, capsys):
        from crowdheads.cli import main

        rc = main(["synth", "--preset", "sparse", "--frames", "2", "--seed", "1", "--size", "96x54",
                   "--out", str(tmp_path / "cli"), "--no-progress"])
        assert rc == 0
        text = capsys.readouterr().out
        assert "scene.toml" in text and "people per frame" in text and "frames/center" in text
        assert (tmp_path / "cli" / "frames" / "right" / "000001.png").is_file()

    def test_bad_size_is_exit_2(self, tmp_path, capsys):
        from crowdheads.cli import main

        rc = main(["synth", "--size", "big", "--out", str(tmp_path / "x")])
        assert rc == 2
        assert "--size" in capsys.readouterr().err


def test_truth_scores_by_hand():
    """head_top_accuracy / ground_unknown of crowdheads.synth.truth on hand-made masks."""
    from crowdheads.synth.truth import ground_unknown, head_top_accuracy

    gt = np.array([[1.70, 1.72, np.nan], [1.60, np.nan, np.nan]], np.float32)
    head = np.array([[True, True, False], [True, False, False]])
    ground = np.array([[False, False, True], [False, True, True]])
    est = np.array([[1.74, 1.80, np.nan], [np.nan, np.nan, 1.5]], np.float32)
    # 1.74 within 5 cm of 1.70, 1.80 not within 5 cm of 1.72, unknown counts as wrong
    assert head_top_accuracy(est, (gt, head, ground)) == pytest.approx(1 / 3)
    assert ground_unknown(est, (gt, head, ground)) == pytest.approx(2 / 3)
    # of the two labelled head-top pixels (coverage 2 / 3) one is within 5 cm
    from crowdheads.synth.truth import head_top_estimates
    acc, cov = head_top_estimates(est, (gt, head, ground))
    assert acc == pytest.approx(1 / 2) and cov == pytest.approx(2 / 3)
    assert acc * cov == pytest.approx(head_top_accuracy(est, (gt, head, ground)))
