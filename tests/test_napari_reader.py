"""The plugin's reader, writer and manifest (crowdheads_napari._reader / _writer / napari.yaml)."""

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("napari")

from crowdheads.annotations import read_annotations  # noqa: E402
from crowdheads_napari import _reader, _writer  # noqa: E402
from crowdheads_napari._layers import Layout, line_in_rect, points_to_annotations  # noqa: E402
from crowdheads_napari._testing import make_tiny_scene  # noqa: E402

N_FRAMES = 12


@pytest.fixture(scope="module")
def scene_file(tmp_path_factory):
    return make_tiny_scene(tmp_path_factory.mktemp("tiny"), n_frames=N_FRAMES)


class TestGetReader:
    def test_scene_file(self, scene_file):
        assert _reader.napari_get_reader(str(scene_file)) is _reader.read_scene

    def test_other_toml_and_files(self, tmp_path):
        (tmp_path / "pyproject.toml").write_text("[project]\nname='x'\n")
        (tmp_path / "a.csv").write_text("frame,u,v\n")
        assert _reader.napari_get_reader(str(tmp_path / "pyproject.toml")) is None
        assert _reader.napari_get_reader(str(tmp_path / "a.csv")) is None
        assert _reader.napari_get_reader(["a", "b"]) is None


class TestReadScene:
    def test_layers(self, scene_file):
        out = _reader.read_scene(str(scene_file))
        names = [k["name"] for _, k, _ in out]
        types = [t for _, _, t in out]
        assert names == ["left", "center", "right", "annotations"]
        assert types == ["image", "image", "image", "points"]
        for data, kw, t in out[:3]:
            assert data.shape == (N_FRAMES, 90, 160, 3) and data.dtype == np.uint8
            assert kw["rgb"]
        # side by side, no overlap, in scene order
        xs = [kw["translate"][2] for _, kw, _ in out[:3]]
        assert xs[0] == 0 and xs[1] >= 160 and xs[2] >= xs[1] + 160
        # the annotations sit on the reference view, one point per head
        pts, kw, _ = out[3]
        assert kw["translate"] == out[1][1]["translate"]
        assert len(pts) == len(read_annotations(scene_file.parent / "annotations.csv"))

    def test_frames_match_files(self, scene_file):
        import cv2

        data = _reader.read_scene(str(scene_file))[2][0]
        want = cv2.imread(str(scene_file.parent / "right" / "f0007.png"))[..., ::-1]
        np.testing.assert_array_equal(np.asarray(data[7]), want)

    def test_frame_range(self, tmp_path):
        p = make_tiny_scene(tmp_path, n_frames=8)
        p.write_text(p.read_text().replace("[heightmap]", "[frames]\nstart = 2\nstep = 3\n\n[heightmap]"))
        out = _reader.read_scene(str(p))
        assert out[0][0].shape[0] == 2  # frames 2 and 5
        assert out[0][1]["scale"][0] == 3 and out[0][1]["translate"][0] == 2
        pts = out[3][0]
        lay = _reader.layout_of(type("L", (), {"metadata": out[3][1]["metadata"]})())
        assert set(lay.frame_of(pts[:, 0])) == set(range(8))  # nothing dropped


@pytest.mark.gui
class TestInViewer:
    def test_lazy_open(self, scene_file, make_napari_viewer, monkeypatch):
        from crowdheads.frames import FrameSource

        reads = []
        orig = FrameSource.read

        def spy(self, i):
            reads.append((self.camera_id, int(i)))
            return orig(self, i)

        monkeypatch.setattr(FrameSource, "read", spy)
        viewer = make_napari_viewer()
        layers = viewer.open(str(scene_file), plugin="crowdheads")
        assert [ly.name for ly in layers] == ["left", "center", "right", "annotations"]
        viewer.dims.set_point(0, 5)
        distinct = set(reads)
        assert len({i for _, i in distinct}) <= 3, distinct  # a frame or two, not all 12
        assert len(distinct) < 3 * N_FRAMES
        # the three views are visible together (side by side, in the world extent)
        ext = viewer.layers.extent.world
        assert ext[1][-1] - ext[0][-1] >= 3 * 160


class TestWriter:
    def test_annotations_round_trip(self, scene_file, tmp_path):
        data, kw, _ = _reader.read_scene(str(scene_file))[3]
        out = _writer.write_points(str(tmp_path / "a.csv"), data, kw)
        back = read_annotations(out[0])
        orig = read_annotations(scene_file.parent / "annotations.csv")
        pd.testing.assert_frame_equal(back[orig.columns], orig)

    def test_detections(self, tmp_path):
        lay = Layout.side_by_side({"c": (100, 50)}, "c")
        meta = {"crowdheads": {"role": "detections", "layout": lay.to_dict()}}
        feats = pd.DataFrame({"frame": [3, 4], "x": [1.0, 2.0], "y": [0.5, 0.25], "height": [1.7, 1.8],
                              "status": ["TP", "FP"]})
        data = np.array([[3, 10.0, 20.0], [4, 11.0, 21.0]])
        out = _writer.write_points(str(tmp_path / "d.csv"), data, {"features": feats, "metadata": meta})
        df = pd.read_csv(out[0])
        assert list(df.columns) == ["frame", "x", "y", "height", "u", "v"]
        assert df["u"].tolist() == [20.0, 21.0] and df["v"].tolist() == [10.0, 11.0]


class TestLayers:
    def test_moved_points_lose_ground_position(self):
        lay = Layout.side_by_side({"c": (100, 50)}, "c")
        feats = pd.DataFrame({"person_id": [1.0, 2.0], "x": [1.0, 2.0], "y": [3.0, 4.0],
                              "z": [np.nan, np.nan], "u0": [10.0, 20.0], "v0": [5.0, 6.0]})
        data = np.array([[0, 5.0, 10.0], [0, 6.0, 25.0]])  # second point moved
        df = points_to_annotations(data, feats, lay)
        assert df["x"].tolist()[0] == 1.0 and np.isnan(df["x"].tolist()[1])
        assert df["person_id"].tolist() == [1, 2]

    def test_line_in_rect(self):
        seg = line_in_rect([0.0, 1.0, -10.0], 100, 50)  # y = 10
        assert np.allclose(sorted(seg[:, 1]), [0, 99]) and np.allclose(seg[:, 0], 10)
        assert line_in_rect([0.0, 1.0, 100.0], 100, 50) is None  # y = -100


def test_bad_annotations_still_open_the_views(tmp_path):
    p = make_tiny_scene(tmp_path, n_frames=2)
    (tmp_path / "annotations.csv").write_text("frame,u\n0,1\n")
    with pytest.warns(UserWarning, match="annotations not loaded.*'u' without column 'v'"):
        out = _reader.read_scene(str(p))
    assert [k["name"] for _, k, _ in out] == ["left", "center", "right"]
