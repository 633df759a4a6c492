"""Tests of crowdheads.annotations (the annotations CSV)."""

import os

import numpy as np
import pandas as pd
import pytest

from crowdheads import annotations as an
from crowdheads.camera import intrinsics, look_at
from crowdheads.errors import UserError


def _table(n=50, seed=0):
    rng = np.random.default_rng(seed)
    return pd.DataFrame({
        "frame": np.sort(rng.integers(0, 10, n)),
        "x": rng.normal(0, 5, n), "y": rng.normal(0, 5, n),
        "z": rng.uniform(1.5, 1.9, n),
        "u": rng.uniform(0, 960, n) / 3.0, "v": rng.uniform(0, 540, n) / 7.0,
        "person_id": rng.integers(0, 20, n),
    })


class TestRoundTrip:
    def test_bit_exact(self, tmp_path):
        df = _table()
        p = an.write_annotations(df, tmp_path / "a.csv")
        back = an.read_annotations(p)
        assert len(back) == len(df)
        for c in ("x", "y", "z", "u", "v"):
            np.testing.assert_array_equal(back[c].to_numpy(), df[c].to_numpy())
        np.testing.assert_array_equal(back["frame"].to_numpy(), df["frame"].to_numpy())
        assert back["person_id"].tolist() == df["person_id"].tolist()

    def test_uv_only_and_missing_person(self, tmp_path):
        df = pd.DataFrame({"frame": [3, 1], "u": [1.5, 2.5], "v": [3.5, 4.5],
                           "person_id": pd.array([7, None], dtype="Int64")})
        back = an.read_annotations(an.write_annotations(df, tmp_path / "a.csv"))
        assert back["frame"].tolist() == [1, 3]  # sorted by frame
        assert back["u"].tolist() == [2.5, 1.5]
        assert back["person_id"].isna().tolist() == [True, False]
        assert "x" not in back.columns

    def test_extra_columns_kept(self, tmp_path):
        df = _table(5).assign(visible="yes")
        back = an.read_annotations(an.write_annotations(df, tmp_path / "a.csv"))
        assert back["visible"].tolist() == ["yes"] * 5

    def test_mixed_rows(self, tmp_path):
        df = pd.DataFrame({"frame": [0, 0], "x": [1.0, np.nan], "y": [2.0, np.nan],
                           "u": [np.nan, 5.0], "v": [np.nan, 6.0]})
        back = an.read_annotations(an.write_annotations(df, tmp_path / "a.csv"))
        assert back["x"].isna().tolist() == [False, True]
        assert back["u"].isna().tolist() == [True, False]

    def test_empty_table(self, tmp_path):
        back = an.read_annotations(an.write_annotations(an.empty_annotations(), tmp_path / "a.csv"))
        assert len(back) == 0 and "frame" in back.columns


class TestValidate:
    def test_aliases(self):
        df = an.validate_annotations(pd.DataFrame({"frame": [0], "x": [1], "y": [2], "height": [1.7]}))
        assert df["z"].tolist() == [1.7]

    @pytest.mark.parametrize("df, word", [
        (pd.DataFrame({"x": [1.0], "y": [2.0]}), "frame"),
        (pd.DataFrame({"frame": [0], "x": [1.0]}), "'y'"),
        (pd.DataFrame({"frame": [0.5], "u": [1.0], "v": [1.0]}), "frame"),
        (pd.DataFrame({"frame": [-1], "u": [1.0], "v": [1.0]}), "frame"),
        (pd.DataFrame({"frame": [0], "u": ["a"], "v": [1.0]}), "'u'"),
        (pd.DataFrame({"frame": [0, 1], "u": [1.0, np.nan], "v": [1.0, np.nan]}), "row 2"),
        (pd.DataFrame({"frame": [0], "u": [1.0], "v": [np.nan]}), "only one"),
        (pd.DataFrame({"frame": [0], "foo": [1.0]}), "position"),
    ])
    def test_errors(self, df, word):
        with pytest.raises(an.AnnotationsError, match=word):
            an.validate_annotations(df, "f.csv")

    def test_is_user_error(self):
        assert issubclass(an.AnnotationsError, UserError)


class TestRead:
    def test_missing_file(self, tmp_path):
        with pytest.raises(an.AnnotationsError, match="not found"):
            an.read_annotations(tmp_path / "nope.csv")

    def test_empty_file(self, tmp_path):
        (tmp_path / "a.csv").write_text("")
        with pytest.raises(an.AnnotationsError, match="empty"):
            an.read_annotations(tmp_path / "a.csv")

    def test_spaces_after_commas(self, tmp_path):
        (tmp_path / "a.csv").write_text("frame, u, v\n2, 1.5, 3\n")
        df = an.read_annotations(tmp_path / "a.csv")
        assert df[["frame", "u", "v"]].values.tolist() == [[2, 1.5, 3.0]]


class TestWriteFailure:
    def test_failed_replace_keeps_old_file(self, tmp_path, monkeypatch):
        p = tmp_path / "a.csv"
        an.write_annotations(_table(10), p)
        before = p.read_bytes()

        def boom(*a, **k):
            raise OSError(28, "No space left on device")

        monkeypatch.setattr(os, "replace", boom)
        with pytest.raises(OSError):
            an.write_annotations(_table(20, seed=1), p)
        monkeypatch.undo()
        assert p.read_bytes() == before
        assert sorted(x.name for x in tmp_path.iterdir()) == ["a.csv"]  # no temporary left

    def test_invalid_table_keeps_old_file(self, tmp_path):
        p = tmp_path / "a.csv"
        an.write_annotations(_table(10), p)
        before = p.read_bytes()
        with pytest.raises(an.AnnotationsError):
            an.write_annotations(pd.DataFrame({"frame": [0], "u": [1.0]}), p)
        assert p.read_bytes() == before


class TestAutosave:
    def test_sibling(self, tmp_path):
        p = tmp_path / "ann.csv"
        assert an.autosave_path(p) == tmp_path / "ann.autosave.csv"
        an.write_annotations(_table(3), p)
        before = p.read_bytes()
        q = an.autosave_annotations(_table(8, seed=2), p)
        assert q == an.autosave_path(p) and p.read_bytes() == before
        assert len(an.read_annotations(q)) == 8


class TestFillPositions:
    def test_project_and_back(self):
        cam = look_at(intrinsics(800, 800, 479.5, 269.5), eye=(0, -12, 6), target=(0, 0, 0),
                      width=960, height=540)
        X = np.array([[0.5, 0.0, 1.7], [-1.0, 2.0, 1.5]])
        uv = cam.project(X)
        df = pd.DataFrame({"frame": [0, 0], "x": X[:, 0], "y": X[:, 1], "z": X[:, 2]})
        out = an.fill_positions(df, cam, default_height=1.7)
        np.testing.assert_allclose(out[["u", "v"]].to_numpy(), uv, atol=1e-9)
        df2 = pd.DataFrame({"frame": [0, 0], "u": uv[:, 0], "v": uv[:, 1]})
        out2 = an.fill_positions(df2, cam, default_height=1.7)
        # first point was at the default height: exact; the second was not: different
        np.testing.assert_allclose(out2[["x", "y"]].to_numpy()[0], X[0, :2], atol=1e-9)
        assert np.linalg.norm(out2[["x", "y"]].to_numpy()[1] - X[1, :2]) > 0.05

    def test_above_horizon_has_no_ground_point(self):
        cam = look_at(intrinsics(800, 800, 479.5, 269.5), eye=(0, -12, 3), target=(0, 0, 2.9),
                      width=960, height=540)
        df = pd.DataFrame({"frame": [0], "u": [480.0], "v": [0.0]})
        out = an.fill_positions(df, cam, default_height=1.7)
        assert out["x"].isna().all()


class TestFileMode:
    def test_readable_by_others_and_mode_kept(self, tmp_path):
        p = an.write_annotations(_table(2), tmp_path / "a.csv")
        assert os.stat(p).st_mode & 0o777 == 0o644  # not mkstemp's 0600
        os.chmod(p, 0o640)
        an.write_annotations(_table(3), p)
        assert os.stat(p).st_mode & 0o777 == 0o640
