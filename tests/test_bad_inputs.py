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
