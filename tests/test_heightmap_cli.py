"""Tests of ``crowdheads heightmap`` (crowdheads.cli.heightmap)."""

import cv2
import numpy as np
import pytest

from crowdheads.cli import main

pytestmark = pytest.mark.slow    # renders a scene and runs the height map


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    from crowdheads.synth import render_scene

    out = tmp_path_factory.mktemp("hm_cli") / "scene"
    render_scene("sparse", 1, seed=1, size=(320, 180), out=out, progress=False)
    assert main(["calibrate", str(out / "scene.toml"), "--known", str(out / "gt" / "cameras.json"),
                 "-o", str(out / "calibration.json")]) == 0
    return out


def test_writes_heights_and_preview(scene, tmp_path, capsys):
    out = tmp_path / "hm" / "f0.npy"
    rc = main(["heightmap", str(scene / "scene.toml"), "--frame", "0", "--calibration",
               str(scene / "calibration.json"), "-o", str(out), "--iterations", "3", "--lam", "0.1",
               "--K", "4", "--K-du", "0.45", "--K-vu", "1"])
    assert rc == 0
    h = np.load(out)
    assert h.shape == (180, 320) and h.dtype == np.float32
    known = np.isfinite(h)
    assert known.any() and (~known).any()
    # the 0.7 m body band below h_min and the 0.2 m guard band above h_max
    assert np.nanmin(h) >= 0.7 - 1e-6 and np.nanmax(h) <= 2.2 + 1e-6
    png = cv2.imread(str(out.with_suffix(".png")))
    assert png.shape == (180, 320, 3)
    ref = cv2.imread(str(scene / "frames" / "center" / "000000.png"))
    # unknown pixels show the reference image, known ones the colour map
    assert np.array_equal(png[~known], ref[~known]) and not np.array_equal(png[known], ref[known])
    assert "wrote" in capsys.readouterr().out


def test_missing_calibration_is_a_user_error(scene, tmp_path, capsys):
    rc = main(["heightmap", str(scene / "scene.toml"), "--frame", "0", "-o", str(tmp_path / "x.npy")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "crowdheads calibrate" in err and "--known gt/cameras.json" in err
    rc = main(["heightmap", str(scene / "scene.toml"), "--frame", "0", "--calibration",
               str(tmp_path / "nope.json"), "-o", str(tmp_path / "x.npy")])
    assert rc == 2 and "not found" in capsys.readouterr().err


def test_bad_frame_and_parameter(scene, tmp_path, capsys):
    cal = str(scene / "calibration.json")
    assert main(["heightmap", str(scene / "scene.toml"), "--frame", "5", "--calibration", cal,
                 "-o", str(tmp_path / "x.npy")]) == 2
    assert "--frame 5" in capsys.readouterr().err
    assert main(["heightmap", str(scene / "scene.toml"), "--frame", "0", "--calibration", cal,
                 "--lam", "-1", "-o", str(tmp_path / "x.npy")]) == 2
    assert "lam" in capsys.readouterr().err
    assert main(["heightmap", str(scene / "scene.toml"), "--frame", "0", "--calibration", cal,
                 "-o", str(tmp_path / "x.txt")]) == 2


def test_guard_band_flag(scene, tmp_path, capsys):
    """--h-guard 0 gives the paper's label set (no height above h_max); a step that is not a
    multiple of dh is a one-line user error naming the field."""
    out = tmp_path / "g0.npy"
    base = ["heightmap", str(scene / "scene.toml"), "--frame", "0", "--calibration",
            str(scene / "calibration.json"), "--iterations", "3", "--lam", "0.05", "--K-du", "0.9"]
    assert main(base + ["-o", str(out), "--h-guard", "0"]) == 0
    h0 = np.load(out)
    assert np.nanmax(h0) <= 2.0 + 1e-6
    assert main(base + ["-o", str(tmp_path / "g2.npy"), "--h-guard", "0.2"]) == 0
    h2 = np.load(tmp_path / "g2.npy")
    assert np.nanmax(h2) > 2.0 + 1e-6 and np.nanmax(h2) <= 2.2 + 1e-6   # the band is used
    capsys.readouterr()
    assert main(base + ["-o", str(tmp_path / "bad.npy"), "--h-guard", "0.03"]) == 2
    err = capsys.readouterr().err
    assert "h_guard" in err and "multiple of dh" in err and "Traceback" not in err


@pytest.mark.parametrize("solver, name", [("icm", "ICM"), ("trws", "TRW-S")])
def test_other_solvers(scene, tmp_path, capsys, solver, name):
    out = tmp_path / f"{solver}.npy"
    rc = main(["heightmap", str(scene / "scene.toml"), "--frame", "0", "--calibration",
               str(scene / "calibration.json"), "-o", str(out), "--iterations", "3",
               "--solver", solver])
    assert rc == 0
    h = np.load(out)
    assert h.shape == (180, 320) and np.isfinite(h).any()
    assert f"{name} iterations" in capsys.readouterr().err


def test_contrast_flags(scene, tmp_path, capsys):
    """--contrast-sigma turns the contrast-sensitive truncation on (other pixels come out
    unknown); a negative --K-min is a user error naming the field."""
    base = ["heightmap", str(scene / "scene.toml"), "--frame", "0", "--calibration",
            str(scene / "calibration.json"), "--iterations", "5"]
    assert main(base + ["-o", str(tmp_path / "off.npy")]) == 0
    assert main(base + ["-o", str(tmp_path / "on.npy"), "--contrast-sigma", "6", "--K-vu", "0.8",
                        "--K-min", "0.5"]) == 0
    off, on = np.load(tmp_path / "off.npy"), np.load(tmp_path / "on.npy")
    assert not np.array_equal(np.isnan(off), np.isnan(on))
    capsys.readouterr()
    assert main(base + ["-o", str(tmp_path / "bad.npy"), "--contrast-sigma", "6", "--K-min", "-1"]) == 2
    err = capsys.readouterr().err
    assert "K_min" in err and "Traceback" not in err
