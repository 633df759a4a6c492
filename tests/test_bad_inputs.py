"""Bad inputs across the commands: each ends with exit 2 and one line naming the file, field
or option (no traceback, no partial output); Ctrl-C ends with one line and exit 130."""

import errno
import json
from dataclasses import dataclass

import cv2
import numpy as np
import pandas as pd
import pytest

import crowdheads.cli as cli
from crowdheads import camera as cm
from crowdheads.config import TrackingParams
from crowdheads.rig import rig_from_cameras, save_cameras_json, save_rig

W, H, N = 64, 48, 3
IDS = ("left", "center", "right")
K = cm.intrinsics(60.0, 60.0, 31.5, 23.5)
EYES = {"left": (-9.0, -10.0, 6.0), "center": (0.0, -12.0, 6.5), "right": (9.5, -10.0, 5.5)}


def true_cameras():
    return {cid: cm.look_at(K, eye=EYES[cid], target=(0.0, 0.0, 0.0), width=W, height=H, id=cid)
            for cid in IDS}


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """A 3-camera, 3-frame, 64x48 scene with its cameras.json, calibration.json and heads.csv."""
    d = tmp_path_factory.mktemp("bad_inputs")
    cams = true_cameras()
    rng = np.random.default_rng(1)
    for cid in IDS:
        (d / cid).mkdir()
        for i in range(N):
            cv2.imwrite(str(d / cid / f"{i:03d}.png"), rng.integers(0, 255, (H, W, 3), np.uint8))
    text = '[scene]\nversion = 1\nname = "bad-inputs"\nreference = "center"\n\n[heightmap]\nbp_iterations = 2\n\n'
    for cid in IDS:
        text += f'[[camera]]\nid = "{cid}"\nframes = "{cid}"\nfx = 60.0\nfy = 60.0\ncx = 31.5\ncy = 23.5\n'
        if cid != "center":
            text += f"baseline = {float(np.linalg.norm(cams[cid].center - cams['center'].center))!r}\n"
        text += "\n"
    (d / "scene.toml").write_text(text)
    save_cameras_json(cams, d / "cameras.json", reference="center")
    save_rig(rig_from_cameras(cams, "center"), d / "calibration.json")
    pd.DataFrame({"frame": [0, 1], "x": [0.0, 0.1], "y": [0.0, 0.0], "z": 1.7}).to_csv(
        d / "heads.csv", index=False)
    pd.DataFrame({"frame": [0, 1], "x": [0.0, 0.1], "y": [0.0, 0.0], "height": 1.7, "support": 5,
                  "score": 1.0, "u": 30.0, "v": 20.0, "track_id": 1}).to_csv(d / "det.csv", index=False)
    return d


def run_cli(argv, capsys):
    """``(exit code, stdout, stderr)`` of ``crowdheads ARGV``; never a traceback."""
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return code, out, err


def fails(argv, capsys, *needles):
    """Assert exit 2 with one error line containing every needle; returns the line."""
    code, out, err = run_cli(argv, capsys)
    lines = [s for s in err.splitlines() if "error:" in s]
    assert code == 2, (code, out, err)
    assert len(lines) == 1, err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def detect_args(scene, out, *extra):
    return ["detect", scene / "scene.toml", "--calibration", scene / "calibration.json",
            "--frames", "0:1", "--references", "reference", "--bp-iterations", "1", "--no-progress",
            "-o", out, *extra]


# --------------------------------------------------------------------------- output paths

class TestOutputPaths:
    def test_detect_out_is_a_file(self, scene, tmp_path, capsys):
        f = tmp_path / "afile"
        f.write_text("keep me")
        fails(detect_args(scene, f), capsys, str(f), "not a folder")
        assert f.read_text() == "keep me"

    def test_detect_out_under_a_file(self, scene, tmp_path, capsys):
        f = tmp_path / "afile"
        f.write_text("x")
        fails(detect_args(scene, f / "sub"), capsys, str(f), "is a file, not a folder")

    def test_detect_out_empty_string(self, scene, tmp_path, capsys, monkeypatch):
        monkeypatch.chdir(tmp_path)
        fails(detect_args(scene, ""), capsys, "-o ''", "folder name")
        assert list(tmp_path.iterdir()) == []

    def test_sweep_out_empty_string(self, scene, tmp_path, capsys, monkeypatch):
        monkeypatch.chdir(tmp_path)
        fails(["sweep", scene / "scene.toml", "--calibration", scene / "calibration.json",
               "--annotations", scene / "heads.csv", "--frames", "0:1", "-o", ""], capsys, "-o ''")
        assert list(tmp_path.iterdir()) == []

    def test_calibrate_output_is_a_folder(self, scene, tmp_path, capsys):
        fails(["calibrate", scene / "scene.toml", "--known", scene / "cameras.json", "-o", tmp_path],
              capsys, str(tmp_path), "is a folder")
        assert list(tmp_path.iterdir()) == []

    def test_calibrate_output_under_a_file(self, scene, tmp_path, capsys):
        f = tmp_path / "afile"
        f.write_text("x")
        fails(["calibrate", scene / "scene.toml", "--known", scene / "cameras.json",
               "-o", f / "c.json"], capsys, str(f), "not a folder")

    def test_evaluate_output_is_a_folder(self, scene, tmp_path, capsys):
        fails(["evaluate", scene / "det.csv", scene / "heads.csv", "--no-region", "-o", tmp_path],
              capsys, str(tmp_path), "is a folder")

    @pytest.mark.parametrize("code, needle", [(errno.EACCES, "permissions"), (errno.EROFS, "read-only"),
                                              (errno.ENOSPC, "disk is full")])
    def test_unwritable_folder_or_full_disk_names_the_output(self, scene, tmp_path, capsys,
                                                             monkeypatch, code, needle):
        """A read-only folder or a full disk (simulated: this may run as root) names the output
        file, not the temporary file, and leaves nothing behind."""
        import os

        def refuse(fd, *a, **k):
            raise OSError(code, os.strerror(code))

        import crowdheads.io as cio

        monkeypatch.setattr(cio.os, "fsync", refuse)
        out = tmp_path / "c.json"
        line = fails(["calibrate", scene / "scene.toml", "--known", scene / "cameras.json", "-o", out],
                     capsys, str(out), needle)
        assert ".tmp" not in line
        assert list(tmp_path.iterdir()) == []

    def test_heightmap_read_only_folder(self, scene, tmp_path, capsys, monkeypatch):
        import crowdheads.io as cio

        def refuse(*a, **k):
            raise PermissionError(errno.EACCES, "Permission denied", str(tmp_path / ".h.npy.x.tmp"))

        monkeypatch.setattr(cio.tempfile, "mkstemp", refuse)
        out = tmp_path / "h.npy"
        fails(["heightmap", scene / "scene.toml", "--calibration", scene / "calibration.json",
               "--frame", "0", "--iterations", "1", "-o", out], capsys, str(out), "permissions")

    def test_os_error_anywhere_is_one_line(self, capsys, monkeypatch):
        """An OSError that no stage turned into a message still ends in exit 2 with the path."""
        import crowdheads.cli.validate as v

        def boom(args):
            raise FileExistsError(errno.EEXIST, "File exists", "/some/where")

        monkeypatch.setattr(v, "run", boom)   # add_parser binds run when the parser is built
        fails(["validate", "x.toml"], capsys, "/some/where", "File exists", "remove it")


# --------------------------------------------------------------------------- options

class TestOptions:
    def test_workers_zero(self, scene, tmp_path, capsys):
        fails(detect_args(scene, tmp_path / "o", "--workers", "0"), capsys, "--workers 0", ">= 1")
        assert not (tmp_path / "o").exists()

    def test_sweep_negative_theta_l_before_any_work(self, scene, tmp_path, capsys):
        out = tmp_path / "sw"
        fails(["sweep", scene / "scene.toml", "--calibration", scene / "calibration.json",
               "--annotations", scene / "heads.csv", "--frames", "0:1", "--theta-l", "0,-1",
               "-o", out], capsys, "--theta-l -1", ">= 0")
        assert not out.exists()

    @pytest.mark.parametrize("lam, needle", [("", "--lam"), ("nan", "--lam nan"), ("-1", "--lam -1")])
    def test_sweep_bad_lam(self, scene, tmp_path, capsys, lam, needle):
        out = tmp_path / "sw"
        fails(["sweep", scene / "scene.toml", "--calibration", scene / "calibration.json",
               "--annotations", scene / "heads.csv", "--frames", "0:1", "--lam", lam, "-o", out],
              capsys, needle)
        assert not out.exists()


# --------------------------------------------------------------------------- resuming

@dataclass(frozen=True)
class FlatHeads:
    """Test estimator: one 1.7 m block in the reference view (no BP)."""

    def __call__(self, rig, scene, index, images, params):
        h = np.full((H, W), np.nan, np.float32)
        h[20:26, 28:34] = 1.7
        return h


class TestResume:
    @pytest.mark.parametrize("damage", [b"", b"frame,x,y,hei", None, b"\x7fELF\x02\x01\x00\x00" * 40,
                                        b"frame,x,y,height,support,score,u,v\n7,1,2,1.7,3,1,2,3\n"],
                             ids=["empty", "header-cut", "row-cut", "binary", "other-frame"])
    def test_damaged_frame_file_is_computed_again(self, scene, tmp_path, damage):
        from crowdheads.pipeline import run_detect

        kw = dict(frames="0:2", calibration=scene / "calibration.json", estimator=FlatHeads(),
                  progress=False, save_heightmaps=True, tracking=TrackingParams(theta_l=0))
        out = tmp_path / "o"
        run_detect(scene / "scene.toml", out, **kw)
        good = {p.name: p.read_bytes() for p in (out / "frames").glob("0*.csv")}
        f = out / "frames" / "000001.csv"
        f.write_bytes(good["000001.csv"][:-7] if damage is None else damage)
        with pytest.warns(UserWarning, match="computing them again"):
            s = run_detect(scene / "scene.toml", out, **kw)
        assert s.computed == 1 and s.skipped == 1
        assert {p.name: p.read_bytes() for p in (out / "frames").glob("0*.csv")} == good

    def test_damaged_height_map_is_computed_again(self, scene, tmp_path):
        from crowdheads.pipeline import run_detect

        kw = dict(frames="0:1", calibration=scene / "calibration.json", estimator=FlatHeads(),
                  progress=False, save_heightmaps=True, tracking=TrackingParams(theta_l=0))
        out = tmp_path / "o"
        run_detect(scene / "scene.toml", out, **kw)
        (out / "heightmaps" / "000000.npy").write_bytes(b"\x93NUMPY")
        with pytest.warns(UserWarning, match="computing them again"):
            assert run_detect(scene / "scene.toml", out, **kw).computed == 1
        assert np.load(out / "heightmaps" / "000000.npy").shape == (H, W)


# --------------------------------------------------------------------------- calibration files

def _edit_json(src, dst, edit):
    d = json.loads(src.read_text())
    edit(d)
    dst.write_text(json.dumps(d))
    return dst


class TestCalibrationGeometry:
    @pytest.mark.parametrize("edit, needles", [
        (lambda d: d["neighbours"]["left"].update(H0=[[0, 0, 0]] * 3), ("neighbours.left.H0", "singular")),
        (lambda d: d["neighbours"]["right"].update(H0=[[1, 2, 3], [2, 4, 6], [0, 0, 1]]),
         ("neighbours.right.H0", "singular")),
        (lambda d: d["neighbours"]["left"].update(F=[[0, 0, 0]] * 3), ("neighbours.left.F", "zero")),
        (lambda d: d["cameras"]["left"].update(v=[0, 0, 0]), ("cameras.left.v", "zero")),
        (lambda d: d["cameras"]["right"].update(l=[0, 0, 0]), ("cameras.right.l", "not a line")),
        (lambda d: d["cameras"]["right"].update(l=[0, 0, 1]), ("cameras.right.l", "not a line")),
        (lambda d: d["cameras"]["right"].update(K=[[0, 0, 30], [0, 0, 20], [0, 0, 1]]),
         ("cameras.right.K", "fx is 0")),
        (lambda d: d["cameras"]["left"]["K"][0].__setitem__(0, 1e308), ("cameras.left.K", "fx is 1e+308")),
        (lambda d: d["cameras"]["left"]["K"][2].__setitem__(2, 0), ("cameras.left.K", "intrinsic matrix")),
        (lambda d: d["cameras"]["center"].update(R=[[1, 0, 0], [0, 1, 0], [0, 0, 0]]),
         ("cameras.center.R", "rotation")),
        (lambda d: d["cameras"]["left"].update(v=d["cameras"]["right"]["l"]), ("cameras.left.v", "degrees away")),
        (lambda d: d["cameras"]["left"].update(l=[1.0, 0.0, -30.0]), ("cameras.left.l", "degrees away")),
        (lambda d: d.update(reference="left"), ("'neighbours'", "another reference camera")),
        (lambda d: d["neighbours"].update(left=[1, 2]), ("neighbours.left", "F and H0")),
    ], ids=["H0-zero", "H0-rank1", "F-zero", "v-zero", "l-zero", "l-at-infinity", "K-singular",
            "fx-huge", "K-last-row", "R-singular", "v-not-vertical", "l-not-horizon", "reference-edited",
            "neighbour-not-object"])
    def test_detect_refuses_a_broken_calibration(self, scene, tmp_path, capsys, edit, needles):
        cal = _edit_json(scene / "calibration.json", tmp_path / "cal.json", edit)
        args = detect_args(scene, tmp_path / "o")
        args[args.index("--calibration") + 1] = cal
        fails(args, capsys, str(cal), *needles)
        assert not (tmp_path / "o" / "run.json").exists()

    def test_a_video_style_calibration_agrees_with_its_cameras(self, scene):
        """``v`` and ``l`` of a rig built from cameras are exactly their vertical (0 degrees)."""
        from crowdheads.rig import load_rig, vertical_angles

        rig = load_rig(scene / "calibration.json")
        for g in rig.cameras.values():
            assert max(vertical_angles(g.camera, g.v, g.l)) < 1e-6

    def test_heightmap_refuses_a_zero_vanishing_point(self, scene, tmp_path, capsys):
        cal = _edit_json(scene / "calibration.json", tmp_path / "cal.json",
                         lambda d: d["cameras"]["center"].update(v=[0, 0, 0]))
        fails(["heightmap", scene / "scene.toml", "--calibration", cal, "--frame", "0",
               "-o", tmp_path / "h.npy"], capsys, "cameras.center.v")
        assert not (tmp_path / "h.npy").exists()

    @pytest.mark.parametrize("cam, K, needle", [
        ("right", [[0, 0, 31.5], [0, 0, 23.5], [0, 0, 1]], "fx is 0"),
        ("left", [[60, 0, 31.5], [0, 1e300, 23.5], [0, 0, 1]], "fy is 1e+300"),
    ])
    def test_calibrate_known_refuses_a_singular_K(self, scene, tmp_path, capsys, cam, K, needle):
        cams = _edit_json(scene / "cameras.json", tmp_path / "cameras.json",
                          lambda d: d["cameras"][cam].update(K=K))
        out = tmp_path / "c.json"
        fails(["calibrate", scene / "scene.toml", "--known", cams, "-o", out], capsys,
              f"cameras.{cam}.K", needle)
        assert not out.exists()


# --------------------------------------------------------------------------- scene files

def _scene_variant(scene, tmp_path, edit, name="v.toml"):
    p = scene / f"{tmp_path.name}-{name}"   # beside the frames, so relative paths work
    p.write_text(edit((scene / "scene.toml").read_text()))
    return p


class TestSceneValues:
    @pytest.mark.parametrize("edit, needles", [
        (lambda t: t.replace("bp_iterations = 2", "dh = 1e-9"), ("heightmap.dh", "at most 500")),
        (lambda t: t.replace("bp_iterations = 2", "h_max = 1e6"), ("heightmap.h_max", "<= 10 m")),
        (lambda t: t.replace("bp_iterations = 2", "h_guard = 100.0"), ("heightmap.h_guard", "at most 500")),
        (lambda t: t.replace("fx = 60.0", "fx = 1e308", 1), ("camera 'left'.fx", "<= 1e+06 pixels")),
        (lambda t: t.replace("cy = 23.5", "cy = -1e300", 1), ("camera 'left'.cy", "pixels")),
        (lambda t: t.replace("baseline = ", "baseline = 1e300 #", 1), ("camera 'left'.baseline", "<= 10000 m")),
        (lambda t: t + "\n[evaluation]\nregion = [[0, 0], [10, nan], [10, 8]]\n",
         ("region point 2", "finite")),
    ], ids=["dh-tiny", "h_max-huge", "h_guard-huge", "fx-huge", "cy-huge", "baseline-huge", "region-nan"])
    def test_validate_refuses(self, scene, tmp_path, capsys, edit, needles):
        p = _scene_variant(scene, tmp_path, edit)
        fails(["validate", p], capsys, str(p), *needles)

    def test_dh_tiny_refused_by_heightmap_before_any_work(self, scene, tmp_path, capsys):
        p = _scene_variant(scene, tmp_path, lambda t: t.replace("bp_iterations = 2", "dh = 1e-9"))
        fails(["heightmap", p, "--calibration", scene / "calibration.json", "--frame", "0",
               "-o", tmp_path / "h.npy"], capsys, "heightmap.dh")
        assert not (tmp_path / "h.npy").exists()

    def test_byte_order_mark_is_accepted(self, scene, tmp_path, capsys):
        p = _scene_variant(scene, tmp_path, lambda t: "\ufeff" + t + "\n[evaluation]\nradius = 0.4\n")
        assert p.read_bytes()[:3] == b"\xef\xbb\xbf"
        code, out, err = run_cli(["validate", p], capsys)
        assert code == 0, err
        code, out, err = run_cli(["evaluate", scene / "det.csv", scene / "heads.csv", "--scene", p,
                                  "--no-region", "-o", tmp_path / "e.csv"], capsys)
        assert code == 0, err
        assert "within 0.4 m" in out

    def test_heightmap_iterations_zero_names_the_option(self, scene, tmp_path, capsys):
        line = fails(["heightmap", scene / "scene.toml", "--calibration", scene / "calibration.json",
                      "--frame", "0", "--iterations", "0", "-o", tmp_path / "h.npy"], capsys,
                     "--iterations", ">= 1")
        assert "--bp-iterations" not in line


# --------------------------------------------------------------------------- annotations

class TestAnnotationFiles:
    @pytest.mark.parametrize("content, needles", [
        (b"\x7fELF\x02\x01\x01\x00" + bytes(range(256)) * 4, ("binary file",)),
        (b"frame,x,y\n0,inf,1\n", ("column 'x', row 1", "inf is not a finite number")),
        (b"frame,x,y\n0,1,-inf\n", ("column 'y', row 1", "not a finite number")),
        (b"frame,x,y\n0,nan,1\n", ("row 1", "'x' is empty or NaN", "'y' is 1")),
        (b"password=hunter2 do-not-print\nmore\n", ("no column 'frame'", "not a header")),
    ], ids=["binary", "x-inf", "y-minus-inf", "x-nan", "not-a-table"])
    def test_evaluate_refuses(self, scene, tmp_path, capsys, content, needles):
        ann = tmp_path / "ann.csv"
        ann.write_bytes(content)
        line = fails(["evaluate", scene / "det.csv", ann, "--no-region", "-o", tmp_path / "e.csv"],
                     capsys, str(ann), *needles)
        assert "hunter2" not in line
        assert not (tmp_path / "e.csv").exists()

    def test_detections_that_are_not_a_table_are_not_echoed(self, scene, tmp_path, capsys):
        det = tmp_path / "det.csv"
        det.write_text("token: s3cr3t-value-here\n")
        line = fails(["evaluate", det, scene / "heads.csv", "--no-region", "-o", tmp_path / "e.csv"],
                     capsys, str(det), "not a header")
        assert "s3cr3t" not in line


# --------------------------------------------------------------------------- Ctrl-C

class TestInterrupt:
    def test_ctrl_c_during_a_command(self, capsys, monkeypatch):
        import crowdheads.cli.validate as v

        def interrupted(args):
            raise KeyboardInterrupt

        monkeypatch.setattr(v, "run", interrupted)
        code, out, err = run_cli(["validate", "x.toml"], capsys)
        assert code == 130
        assert err.strip() == "crowdheads validate: interrupted; run the same command again to resume"

    def test_ctrl_c_during_start_up(self, capsys, monkeypatch):
        def interrupted():
            raise KeyboardInterrupt

        monkeypatch.setattr(cli, "build_parser", interrupted)
        code, out, err = run_cli(["validate", "x.toml"], capsys)
        assert code == 130
        assert len(err.strip().splitlines()) == 1 and "interrupted" in err

    def test_local_workers_ignore_ctrl_c(self):
        """Worker processes start with SIGINT ignored (Ctrl-C reaches the terminal's whole
        process group: only the main process should react); the caller's handler is kept."""
        import signal

        pytest.importorskip("distributed")
        from crowdheads.pipeline import dask_client

        before = signal.getsignal(signal.SIGINT)
        client = dask_client(workers=1)
        try:
            assert signal.getsignal(signal.SIGINT) is before
            got = client.run(lambda: int(signal.getsignal(signal.SIGINT) == signal.SIG_IGN))
            assert list(got.values()) == [1]
        finally:
            cluster = client.cluster
            client.close()
            cluster.close()


# --------------------------------------------------------------------------- concurrency and safety

class TestOutputFolderLock:
    def test_second_run_into_a_held_folder_stops_naming_the_first(self, scene, tmp_path, capsys):
        import os

        from crowdheads.io import folder_lock

        out = tmp_path / "o"
        out.mkdir()
        with folder_lock(out, "crowdheads detect"):
            line = fails(detect_args(scene, out), capsys, str(out), "another run",
                         f"pid {os.getpid()}", "crowdheads detect", "started")
        assert "frames" not in os.listdir(out) and "run.json" not in os.listdir(out)
        assert line.count("\n") == 0
        code, _, err = run_cli(detect_args(scene, out, "--theta-l", "0"), capsys)   # released
        assert code == 0, err

    def test_lock_of_a_killed_run_is_taken_over(self, scene, tmp_path, capsys):
        """A lock file left by a process that is gone (kill -9) does not block the next run."""
        from crowdheads.io import LOCK_NAME

        out = tmp_path / "o"
        out.mkdir()
        (out / LOCK_NAME).write_text(json.dumps({"pid": 999999, "host": "x", "command": "c",
                                                  "started": "2020"}))
        code, _, err = run_cli(detect_args(scene, out, "--theta-l", "0"), capsys)
        assert code == 0, err
        assert json.loads((out / "run.json").read_text())["status"] == "complete"

    def test_sweep_takes_the_lock_too(self, scene, tmp_path, capsys):
        from crowdheads.io import folder_lock

        out = tmp_path / "sw"
        out.mkdir()
        with folder_lock(out, "crowdheads detect"):
            fails(["sweep", scene / "scene.toml", "--calibration", scene / "calibration.json",
                   "--annotations", scene / "heads.csv", "--frames", "0:1", "--no-plot", "-o", out],
                  capsys, "another run")
        assert not (out / "sweep_frames").exists()


class TestRunStatus:
    @pytest.mark.parametrize("err, status", [(RuntimeError("scheduler went away"), "failed"),
                                             (KeyboardInterrupt(), "interrupted")])
    def test_a_run_that_stops_does_not_say_running(self, scene, tmp_path, err, status):
        from crowdheads.pipeline import run_detect

        @dataclass(frozen=True)
        class Broken:
            def __call__(self, *a):
                raise err

        out = tmp_path / "o"
        with pytest.raises(type(err)):
            run_detect(scene / "scene.toml", out, frames="0:1", calibration=scene / "calibration.json",
                       estimator=Broken(), progress=False, tracking=TrackingParams(theta_l=0))
        run = json.loads((out / "run.json").read_text())
        assert run["status"] == status
        if status == "failed":
            assert run["error"] == "scheduler went away"


class TestCalibrateReplaces:
    def test_default_output_that_is_not_a_calibration_is_kept(self, scene, tmp_path, capsys):
        """The scene's calibration field may name a cameras.json: calibrate does not replace it."""
        import shutil

        cams = tmp_path / "cameras.json"
        shutil.copy(scene / "cameras.json", cams)
        before = cams.read_bytes()
        p = scene / f"{tmp_path.name}-cal.toml"
        p.write_text((scene / "scene.toml").read_text().replace(
            'reference = "center"', f'reference = "center"\ncalibration = "{cams}"', 1))
        fails(["calibrate", p, "--known", scene / "cameras.json"], capsys, str(cams),
              "'crowdheads-cameras'", "--overwrite")
        assert cams.read_bytes() == before
        code, _, err = run_cli(["calibrate", p, "--known", scene / "cameras.json", "--overwrite"], capsys)
        assert code == 0, err
        assert json.loads(cams.read_text())["format"] == "crowdheads-calibration"

    @pytest.mark.parametrize("content", [b"notes I keep\n", b"\x00\x01binary"])
    def test_output_that_is_not_a_calibration_is_kept(self, scene, tmp_path, capsys, content):
        out = tmp_path / "c.json"
        out.write_bytes(content)
        fails(["calibrate", scene / "scene.toml", "--known", scene / "cameras.json", "-o", out],
              capsys, str(out), "not a crowdheads calibration")
        assert out.read_bytes() == content

    def test_a_calibration_is_replaced(self, scene, tmp_path, capsys):
        import shutil

        out = tmp_path / "c.json"
        shutil.copy(scene / "calibration.json", out)
        code, _, err = run_cli(["calibrate", scene / "scene.toml", "--known", scene / "cameras.json",
                                "-o", out], capsys)
        assert code == 0, err


def test_scheduler_help_warns_about_trust(capsys):
    with pytest.raises(SystemExit):
        cli.main(["detect", "--help"])
    assert "scheduler you trust" in " ".join(capsys.readouterr().out.split())


def test_heightmap_full_disk_on_the_preview_leaves_nothing(scene, tmp_path, capsys, monkeypatch):
    import crowdheads.io as cio

    real = cio.atomic_write_bytes

    def full(path, data):
        if str(path).endswith(".png"):
            raise cio.OutputPathError(path, OSError(errno.ENOSPC, "No space left on device"))
        return real(path, data)

    monkeypatch.setattr(cio, "atomic_write_bytes", full)
    out = tmp_path / "h.npy"
    fails(["heightmap", scene / "scene.toml", "--calibration", scene / "calibration.json",
           "--frame", "0", "--iterations", "1", "-o", out], capsys, "h.png", "disk is full")
    assert list(tmp_path.iterdir()) == []


def test_calibrate_output_empty_string(scene, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    fails(["calibrate", scene / "scene.toml", "--known", scene / "cameras.json", "-o", ""], capsys,
          "-o ''")
    assert list(tmp_path.iterdir()) == []
