"""The `crowdheads detect`, `evaluate` and `sweep` commands."""

import dataclasses
import json

import numpy as np
import pandas as pd
import pytest

import crowdheads.cli as cli


@pytest.fixture
def main(monkeypatch):
    """``crowdheads.cli.main`` with this file's commands only (independent of the others')."""
    monkeypatch.setattr(cli, "COMMANDS", ["detect", "evaluate", "sweep"])
    return cli.main


def _write(path, df):
    df.to_csv(path, index=False)
    return str(path)


class TestEvaluateCommand:
    @pytest.fixture
    def files(self, tmp_path):
        ann = pd.DataFrame({"frame": [0, 0, 0, 1, 1], "x": [0.0, 2.0, 40.0, 0.0, 2.0],
                            "y": [0.0, 0.0, 0.0, 0.1, 0.0], "z": 1.7, "person_id": [1, 2, 3, 1, 2]})
        det = pd.DataFrame({"frame": [0, 0, 1, 1], "x": [0.1, 5.0, 0.0, 2.2], "y": [0.0, 5.0, 0.0, 0.0],
                            "height": 1.7, "support": 10, "score": 0.5, "u": 0.0, "v": 0.0,
                            "track_id": [1, 2, 1, 3]})
        return _write(tmp_path / "det.csv", det), _write(tmp_path / "ann.csv", ann), tmp_path

    def test_prints_table_and_writes_csv(self, main, files, capsys):
        det, ann, d = files
        assert main(["evaluate", det, ann, "--no-region", "--per-frame", "-o", str(d / "r.csv")]) == 0
        out = capsys.readouterr().out
        assert "precision" in out and "MODA".lower() in out
        rep = pd.read_csv(d / "r.csv")
        assert rep["frame"].astype(str).tolist() == ["0", "1", "all"]
        allrow = rep[rep.frame.astype(str) == "all"].iloc[0]
        assert (allrow.tp, allrow.fp, allrow.fn) == (3, 1, 2)
        assert allrow.precision == pytest.approx(0.75)

    def test_only_frames_processed_by_the_run_count(self, main, files, capsys):
        det, ann, d = files
        (d / "run.json").write_text(json.dumps({"format": "crowdheads-run", "scene": None,
                                                "frames": {"first": 0, "last": 0, "step": 1, "count": 1}}))
        assert main(["evaluate", det, ann, "--no-region", "-o", str(d / "r.csv")]) == 0
        assert "1 annotated frames were not processed" in capsys.readouterr().out
        rep = pd.read_csv(d / "r.csv")
        assert rep["frame"].astype(str).tolist() == ["0", "all"]

    def test_image_space_with_pixel_annotations(self, main, tmp_path, capsys):
        det = _write(tmp_path / "d.csv", pd.DataFrame({"frame": [0, 0], "x": 0.0, "y": 0.0,
                                                       "u": [10.0, 50.0], "v": [10.0, 10.0]}))
        ann = _write(tmp_path / "a.csv", pd.DataFrame({"frame": [0, 0], "u": [12.0, 90.0], "v": [10.0, 10.0]}))
        assert main(["evaluate", det, ann, "--space", "image", "--radius", "5", "--no-region",
                     "-o", str(tmp_path / "r.csv")]) == 0
        assert "within 5 px" in capsys.readouterr().out
        allrow = pd.read_csv(tmp_path / "r.csv").iloc[-1]
        assert (allrow.tp, allrow.fp, allrow.fn) == (1, 1, 1)

    def test_default_radius_and_output(self, main, files, capsys):
        det, ann, d = files
        assert main(["evaluate", det, ann, "--no-region"]) == 0
        assert (d / "evaluation.csv").exists()
        assert "within 0.5 m" in capsys.readouterr().out

    def test_user_errors_exit_2(self, main, files, tmp_path, capsys):
        det, ann, d = files
        assert main(["evaluate", str(tmp_path / "missing.csv"), ann]) == 2
        assert "not found" in capsys.readouterr().err
        bad = tmp_path / "bad.csv"
        bad.write_text("frame,x\n0,1\n")
        assert main(["evaluate", det, str(bad), "--no-region"]) == 2
        assert "bad.csv" in capsys.readouterr().err
        assert main(["evaluate", det, ann, "--space", "image"]) == 2


@pytest.fixture(scope="module")
def sparse(sparse_320):
    """A tiny rendered sparse scene (320x180, 3 frames) with its true cameras (shared,
    ``tests/conftest.py``)."""
    return sparse_320


@pytest.fixture(scope="module")
def detected(sparse, tmp_path_factory):
    out = tmp_path_factory.mktemp("detect_out")
    argv = ["detect", str(sparse / "scene.toml"), "--calibration", str(sparse / "gt" / "cameras.json"),
            "-o", str(out), "--bp-iterations", "3", "--save-heightmaps", "--export", "mot,wildtrack",
            "--theta-l", "0", "--no-progress"]
    cli.COMMANDS, old = ["detect", "evaluate", "sweep"], cli.COMMANDS
    try:
        rc = cli.main(argv)
    finally:
        cli.COMMANDS = old
    return rc, out


class TestDetectCommand:
    def test_writes_the_documented_files(self, detected):
        rc, out = detected
        assert rc == 0
        det = pd.read_csv(out / "detections.csv")
        assert list(det.columns) == ["frame", "x", "y", "height", "support", "score", "u", "v", "track_id"]
        assert set(det["frame"]) <= {0, 1, 2}
        assert list(pd.read_csv(out / "tracklets.csv").columns) == ["track_id", "frame", "x", "y", "height"]
        for i in range(3):
            hm = np.load(out / "heightmaps" / f"{i:06d}.npy")
            assert hm.dtype == np.float32 and hm.shape == (180, 320)
            finite = hm[np.isfinite(hm)]
            # [h_min, h_max], the body band below it (HeightmapParams.h_body, 0.7 m) and the
            # guard band above it (h_guard, 0.2 m)
            assert finite.size == 0 or (finite.min() >= 0.7 - 1e-6 and finite.max() <= 2.2 + 1e-6)
        assert (out / "tracklets_mot.txt").exists() and len(list((out / "wildtrack").glob("*.json"))) == 3
        run = json.loads((out / "run.json").read_text())
        assert run["command"]["command"] == "crowdheads detect"
        assert run["command"]["arguments"]["theta_l"] == 0
        assert run["parameters"]["heightmap"]["bp_iterations"] == 3
        assert run["parameters"]["tracking"]["theta_l"] == 0

    def test_theta_l_zero_keeps_every_detection(self, detected):
        _, out = detected
        raw = sum(len(pd.read_csv(p)) for p in (out / "frames").glob("*.csv"))
        det = pd.read_csv(out / "detections.csv")
        # every detection, plus the interpolated ones (support 0) of the gaps that max_gap
        # (the scene's) bridged
        assert (det["support"] > 0).sum() == raw
        filled = det[det["support"] == 0]
        for _, r in filled.iterrows():   # each one between two detections of its tracklet
            t = det[(det.track_id == r.track_id) & (det.support > 0)]
            assert (t.frame < r.frame).any() and (t.frame > r.frame).any()

    def test_rerun_skips_finished_frames(self, main, detected, sparse, capsys):
        _, out = detected
        before = (out / "detections.csv").read_bytes()
        argv = ["detect", str(sparse / "scene.toml"), "--calibration", str(sparse / "gt" / "cameras.json"),
                "-o", str(out), "--bp-iterations", "3", "--save-heightmaps", "--theta-l", "0", "--no-progress"]
        assert main(argv) == 0
        assert "0 computed, 3 already done" in capsys.readouterr().out
        assert (out / "detections.csv").read_bytes() == before

    def test_two_dask_workers_give_identical_files(self, main, detected, sparse, tmp_path):
        pytest.importorskip("dask.distributed")
        _, ref = detected
        out = tmp_path / "dask"
        argv = ["detect", str(sparse / "scene.toml"), "--calibration", str(sparse / "gt" / "cameras.json"),
                "-o", str(out), "--bp-iterations", "3", "--save-heightmaps", "--export", "mot,wildtrack",
                "--theta-l", "0", "--no-progress", "--workers", "2"]
        assert main(argv) == 0  # a LocalCluster of 2 worker processes
        names = ["detections.csv", "tracklets.csv", "tracklets_mot.txt"] + \
            [f"heightmaps/{i:06d}.npy" for i in range(3)] + [f"wildtrack/{i:08d}.json" for i in range(3)]
        for n in names:
            assert (out / n).read_bytes() == (ref / n).read_bytes(), n
        assert json.loads((out / "run.json").read_text())["parallel"] == {"workers": 2}

    def test_evaluate_finds_scene_and_region_from_run_json(self, main, detected, sparse, capsys):
        _, out = detected
        assert main(["evaluate", str(out / "detections.csv"), str(sparse / "gt" / "heads.csv")]) == 0
        txt = capsys.readouterr().out
        assert "ground seen by all 3 cameras" in txt and "ignored:" in txt
        rep = pd.read_csv(out / "evaluation.csv")
        assert rep["frame"].astype(str).tolist() == ["0", "1", "2", "all"]

    def test_no_calibration_is_a_user_error(self, main, sparse, tmp_path, capsys):
        assert main(["detect", str(sparse / "scene.toml"), "-o", str(tmp_path / "o"), "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert "calibration" in err and "\n" == err[-1] and "Traceback" not in err

    def test_bad_override_is_a_user_error(self, main, sparse, tmp_path, capsys):
        assert main(["detect", str(sparse / "scene.toml"), "-o", str(tmp_path / "o"), "--lam", "-1",
                     "--calibration", str(sparse / "gt" / "cameras.json")]) == 2
        assert "lam" in capsys.readouterr().err


class TestSweepCommand:
    def test_table_markdown_plot_and_cached_cost_volumes(self, main, sparse, tmp_path, monkeypatch, capsys):
        import crowdheads.heightmap.solve as solve_mod

        if not hasattr(solve_mod, "cost_volume"):
            pytest.skip("crowdheads.heightmap.solve has no cost_volume to count")
        calls = []
        real = solve_mod.cost_volume
        monkeypatch.setattr(solve_mod, "cost_volume", lambda *a, **k: calls.append(1) or real(*a, **k))
        out = tmp_path / "sw"
        argv = ["sweep", str(sparse / "scene.toml"), "--calibration", str(sparse / "gt" / "cameras.json"),
                "--annotations", str(sparse / "gt" / "heads.csv"), "--lam", "0.08,0.3", "--theta-l", "0,1,2",
                "--frames", "0:2", "--bp-iterations", "2", "-o", str(out), "--no-progress",
                "--max-gap", "1"]  # 2 frames: the paper's length rule (max_gap 3 keeps nothing)
        assert main(argv) == 0
        # one cost volume per frame and reference (every camera, the default), re-used for
        # both values of lam
        assert len(calls) == 2 * 3
        t = pd.read_csv(out / "sweep.csv")
        assert len(t) == 6 and t[["lam", "theta_l"]].drop_duplicates().shape[0] == 6
        assert {"precision", "recall", "moda", "modp"} <= set(t.columns)
        # raising theta_l only removes detections
        for _, g in t.groupby("lam"):
            assert g.sort_values("theta_l")["n_det"].is_monotonic_decreasing
            assert g.loc[g["theta_l"] == 1, "n_det"].iloc[0] > 0
        md = (out / "sweep.md").read_text()
        assert "| lambda | theta_l | Recall | Precision" in md and md.count("\n| 0.") == 6
        png = (out / "sweep_pr.png").read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000
        # a rerun reuses the per-frame detections (no new cost volume); with the scene's
        # max_gap (3) 2 frames are too few for a tracklet, which the command says
        calls.clear()
        with pytest.warns(UserWarning, match=r"2 frame\(s\) selected.*more than 3, 4 detections "
                                             r"\(theta_l = 1, 2, max_gap = 3\).*--max-gap 1"):
            assert main(argv[:-2]) == 0
        assert len(calls) == 0

    def test_bad_lists(self, main, sparse, capsys):
        assert main(["sweep", str(sparse / "scene.toml"), "--lam", "0.1,abc"]) == 2
        assert "--lam" in capsys.readouterr().err


class TestDetectorOptions:
    def test_min_head_px_and_peak_radius_override_the_defaults(self):
        import argparse

        from crowdheads.cli.detect import parameters_from_args
        from crowdheads.config import HeightmapParams, TrackingParams
        from crowdheads.detect import DetectParams

        scene = argparse.Namespace(heightmap=HeightmapParams(), tracking=TrackingParams())
        _, det, _ = parameters_from_args(argparse.Namespace(min_head_px=0.0, peak_radius=0.3), scene)
        assert det.min_head_px == 0.0 and det.radius == 0.3
        _, det, _ = parameters_from_args(argparse.Namespace(), scene)
        assert det == DetectParams()

    def test_body_check_options(self):
        import argparse

        from crowdheads.cli import main
        from crowdheads.cli.detect import parameters_from_args
        from crowdheads.config import HeightmapParams, TrackingParams
        from crowdheads.errors import UserError
        from crowdheads.pipeline import _detect_key

        scene = argparse.Namespace(heightmap=HeightmapParams(), tracking=TrackingParams())
        _, det, _ = parameters_from_args(argparse.Namespace(ground_G=0.2, body_evidence="mean",
                                                            max_ground_seen=0.5), scene)
        assert (det.ground_G, det.body_evidence, det.max_ground_seen) == (0.2, "mean", 0.5)
        _, det, _ = parameters_from_args(argparse.Namespace(), scene)
        assert det.body_evidence == "split" and det.legs_top == 0.4
        with pytest.raises(UserError, match="body_evidence"):
            parameters_from_args(argparse.Namespace(body_evidence="max"), scene)
        with pytest.raises(SystemExit):
            main(["detect", "scene.toml", "-o", "out", "--body-evidence", "max"])
        # a run with the earlier mean evidence keeps the resume key it had; the others are in it
        old = _detect_key(dataclasses.replace(det, body_evidence="mean"))
        assert "body_evidence" not in old and "legs_top" not in old
        assert "legs_top" not in _detect_key(dataclasses.replace(det, body_evidence="min"))
        assert _detect_key(det)["body_evidence"] == "split" and _detect_key(det)["legs_top"] == 0.4

    def test_references_options(self):
        import argparse

        from crowdheads.cli import main
        from crowdheads.cli.detect import parameters_from_args
        from crowdheads.config import HeightmapParams, ParameterError, TrackingParams
        from crowdheads.errors import UserError

        scene = argparse.Namespace(heightmap=HeightmapParams(), tracking=TrackingParams())
        _, det, tr = parameters_from_args(argparse.Namespace(references="all", fuse_radius=0.4,
                                                             min_refs=3), scene)
        assert det.references == "all" and det.fuse_radius == 0.4 and tr.min_refs == 3
        _, det, tr = parameters_from_args(argparse.Namespace(), scene)
        assert det.references == "all" and tr.min_refs == 2          # the default
        _, det, _ = parameters_from_args(argparse.Namespace(references="reference"), scene)
        assert det.references == "reference"
        with pytest.raises(UserError, match="fuse_radius"):
            parameters_from_args(argparse.Namespace(fuse_radius=0.0), scene)
        with pytest.raises(ParameterError, match="tracking.min_refs"):
            parameters_from_args(argparse.Namespace(min_refs=0), scene)
        with pytest.raises(SystemExit):
            main(["detect", "scene.toml", "-o", "out", "--references", "some"])

    def test_free_space_options(self):
        import argparse

        from crowdheads.cli import build_parser
        from crowdheads.cli.detect import parameters_from_args
        from crowdheads.config import HeightmapParams, TrackingParams
        from crowdheads.detect import DetectParams
        from crowdheads.errors import UserError
        from crowdheads.pipeline import _detect_key

        scene = argparse.Namespace(heightmap=HeightmapParams(), tracking=TrackingParams())
        a = build_parser().parse_args(["detect", "scene.toml", "-o", "out", "--free-space-window", "4",
                                       "--free-space-tol", "0.15"])
        _, det, _ = parameters_from_args(a, scene)
        assert (det.free_space_window, det.free_space_tol) == (4.0, 0.15)
        # part of the per-frame key: a run with another window does not resume this one's frames
        assert (_detect_key(det)["free_space_window"], _detect_key(det)["free_space_tol"]) == (4.0, 0.15)
        a = build_parser().parse_args(["sweep", "scene.toml", "-o", "out", "--free-space-window", "2"])
        assert a.free_space_window == 2.0          # the sweep shares the detector options
        _, det, _ = parameters_from_args(argparse.Namespace(), scene)
        assert (det.free_space_window, det.free_space_tol) == (DetectParams.free_space_window,
                                                               DetectParams.free_space_tol)
        with pytest.raises(UserError, match="free_space_window"):
            parameters_from_args(argparse.Namespace(free_space_window=-1.0), scene)
        with pytest.raises(UserError, match="free_space_tol"):
            parameters_from_args(argparse.Namespace(free_space_tol=0.0), scene)

    def test_gap_options(self):
        import argparse

        from crowdheads.cli import main
        from crowdheads.cli.detect import parameters_from_args
        from crowdheads.config import HeightmapParams, ParameterError, TrackingParams

        scene = argparse.Namespace(heightmap=HeightmapParams(), tracking=TrackingParams())
        _, _, tr = parameters_from_args(argparse.Namespace(max_gap=2, fill_gaps=False), scene)
        assert tr.max_gap == 2 and tr.fill_gaps is False
        _, _, tr = parameters_from_args(argparse.Namespace(), scene)
        assert (tr.max_gap, tr.fill_gaps) == (TrackingParams().max_gap, TrackingParams().fill_gaps)
        with pytest.raises(ParameterError, match="tracking.max_gap"):
            parameters_from_args(argparse.Namespace(max_gap=-1), scene)
        with pytest.raises(SystemExit):
            main(["detect", "scene.toml", "-o", "out", "--max-gap", "one"])
        _, _, tr = parameters_from_args(argparse.Namespace(predict_window=2), scene)
        assert tr.predict_window == 2
        assert parameters_from_args(argparse.Namespace(), scene)[2].predict_window == 5
        with pytest.raises(ParameterError, match="tracking.predict_window"):
            parameters_from_args(argparse.Namespace(predict_window=0), scene)

    def test_fine_weight_option(self):
        import argparse

        from crowdheads.cli.detect import parameters_from_args
        from crowdheads.config import HeightmapParams, ParameterError, TrackingParams

        scene = argparse.Namespace(heightmap=HeightmapParams(), tracking=TrackingParams())
        hm, _, _ = parameters_from_args(argparse.Namespace(fine_weight=0.0, lam=0.6), scene)
        assert hm.fine_weight == 0.0 and hm.lam == 0.6
        assert parameters_from_args(argparse.Namespace(), scene)[0].fine_weight == 0.5
        with pytest.raises(ParameterError, match="heightmap.fine_weight"):
            parameters_from_args(argparse.Namespace(fine_weight=1.5), scene)

    def test_occlusion_margin_option(self):
        import argparse

        from crowdheads.cli import main
        from crowdheads.cli.detect import parameters_from_args
        from crowdheads.config import HeightmapParams, TrackingParams

        scene = argparse.Namespace(heightmap=HeightmapParams(), tracking=TrackingParams())
        assert parameters_from_args(argparse.Namespace(occlusion_margin=0.15), scene)[0].occlusion_margin == 0.15
        assert parameters_from_args(argparse.Namespace(occlusion_margin=-1), scene)[0].occlusion_margin is None
        with pytest.raises(SystemExit):
            main(["detect", "scene.toml", "-o", "out", "--occlusion-margin", "x"])

    def test_support_gamma_option(self):
        import argparse

        from crowdheads.cli.detect import parameters_from_args
        from crowdheads.config import HeightmapParams, TrackingParams

        scene = argparse.Namespace(heightmap=HeightmapParams(), tracking=TrackingParams())
        assert parameters_from_args(argparse.Namespace(), scene)[0].support_gamma == 3.0
        assert parameters_from_args(argparse.Namespace(support_gamma=5.0), scene)[0].support_gamma == 5.0
        assert parameters_from_args(argparse.Namespace(support_gamma=0.0), scene)[0].support_gamma is None

    def test_contrast_options(self):
        import argparse

        from crowdheads.cli import main
        from crowdheads.cli.detect import parameters_from_args
        from crowdheads.config import HeightmapParams, ParameterError, TrackingParams

        scene = argparse.Namespace(heightmap=HeightmapParams(), tracking=TrackingParams())
        assert parameters_from_args(argparse.Namespace(), scene)[0].contrast_sigma is None
        hp = parameters_from_args(argparse.Namespace(contrast_sigma=6.0, K_min=0.25), scene)[0]
        assert (hp.contrast_sigma, hp.K_min) == (6.0, 0.25)
        assert parameters_from_args(argparse.Namespace(contrast_sigma=0.0), scene)[0].contrast_sigma is None
        with pytest.raises(ParameterError, match="heightmap.K_min"):
            parameters_from_args(argparse.Namespace(K_min=-1.0), scene)
        with pytest.raises(SystemExit):
            main(["detect", "scene.toml", "-o", "out", "--contrast-sigma", "x"])
