"""`crowdheads demo`: the README's first command runs the whole pipeline on a rendered scene."""

import pandas as pd
import pytest

from crowdheads.cli import main
from crowdheads.cli.demo import demo_commands
from crowdheads.rig import load_rig


def test_demo_commands_are_the_documented_pipeline(tmp_path):
    cmds = demo_commands(tmp_path, "sparse", 4, "480x270", 0, overwrite=False)
    assert [c[0] for c in cmds] == ["synth", "validate", "calibrate", "detect", "evaluate"]
    assert "--known" not in cmds[2]  # the demo infers the geometry from the videos


@pytest.mark.slow
def test_demo_runs_start_to_finish(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--frames", "4", "--size", "480x270"]) == 0
    text = capsys.readouterr().out
    for step in ("synth", "validate", "calibrate", "detect", "evaluate"):
        assert f"$ crowdheads {step}" in text
    rig = load_rig(out / "calibration.json")
    assert rig.source == "video" and rig.reference == "center"
    det = pd.read_csv(out / "results" / "detections.csv")
    assert list(det.columns) == ["frame", "x", "y", "height", "support", "score", "u", "v", "track_id"]
    assert len(det) > 0   # 4 frames: tracklets of 4 detections pass the default length rule
    report = pd.read_csv(out / "results" / "evaluation.csv")
    assert "precision" in report.columns and "recall" in report.columns
    assert (report["frame"].astype(str) == "all").sum() == 1


def test_demo_refuses_an_existing_folder_without_overwrite(tmp_path, capsys):
    out = tmp_path / "demo"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    rc = main(["demo", "--out", str(out), "--frames", "4", "--size", "320x180"])
    assert rc == 2
    assert (out / "keep.txt").read_text() == "mine"
    err = capsys.readouterr().err
    assert "Traceback" not in err and "folder is not empty" in err


def test_demo_refuses_too_few_frames_for_a_tracklet(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path / "d"), "--frames", "3"]) == 2
    assert "at least 4 frames" in capsys.readouterr().err
    assert not (tmp_path / "d").exists()
