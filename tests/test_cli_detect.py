"""The `crowdheads detect`, `evaluate` and `sweep` commands."""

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

    def test_region_from_the_scene_file_counts_ignored(self, main, files, capsys):
        det, ann, d = files
        scene = d / "scene.toml"
        scene.write_text("[evaluation]\nregion = [[-10, -10], [10, -10], [10, 10], [-10, 10]]\n"
                         "radius = 0.3\n")
        # only the [evaluation] section is read when the scene is not a full scene file:
        # use the evaluation settings directly through --scene of a scene without cameras
        from crowdheads.evaluate import evaluate, load_annotations, load_detections, load_evaluation_settings

        s = load_evaluation_settings(scene)
        ev = evaluate(load_detections(det), load_annotations(ann), radius=s.radius, region=s.region)
        assert ev.overall["ignored_gt"] == 1 and ev.overall["fn"] == 1 and ev.overall["tp"] == 3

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
