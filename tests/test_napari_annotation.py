"""The annotation and evaluation widget (crowdheads_napari._widgets.annotation)."""

import os

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("napari")

from crowdheads.annotations import autosave_path, read_annotations  # noqa: E402
from crowdheads_napari._testing import make_tiny_scene  # noqa: E402
from crowdheads_napari._widgets.annotation import AnnotationWidget  # noqa: E402

pytestmark = pytest.mark.gui


@pytest.fixture
def viewer_widget(tmp_path, make_napari_viewer):
    scene = make_tiny_scene(tmp_path, n_frames=4)
    viewer = make_napari_viewer()
    viewer.open(str(scene), plugin="crowdheads")
    w = AnnotationWidget(viewer)
    viewer.window.add_dock_widget(w)
    return viewer, w, scene


def test_round_trip_no_point_lost_or_moved(viewer_widget, tmp_path):
    viewer, w, scene = viewer_widget
    layer = viewer.layers["annotations"]
    orig = read_annotations(scene.parent / "annotations.csv")
    # edit like a user: add a head on frame 2, move one, delete one
    layer.add(np.array([[2, 40.25, 70.125]]))
    data = layer.data.copy()
    data[0, 1:] += (1.5, -2.0)
    layer.data = data
    layer.selected_data = {3}
    layer.remove_selected()
    expect = layer.data.copy()
    out = w.save(tmp_path / "edited.csv")
    saved = read_annotations(out)
    assert len(saved) == len(orig)  # +1 added -1 deleted
    w.load(out)
    back = viewer.layers["annotations"].data
    key = lambda a: np.lexsort((a[:, 2], a[:, 1], a[:, 0]))  # noqa: E731
    np.testing.assert_array_equal(back[key(back)], expect[key(expect)])
    # untouched heads keep their ground position and identity bit for bit
    m = saved.merge(orig, on=["frame", "u", "v"], suffixes=("", "_o"))
    assert len(m) == len(orig) - 2
    np.testing.assert_array_equal(m["x"].to_numpy(), m["x_o"].to_numpy())
    assert m["person_id"].tolist() == m["person_id_o"].tolist()
    # the new head got a ground position from the calibration, and no identity
    new = saved[(saved["frame"] == 2) & np.isclose(saved["u"], 70.125)]
    assert len(new) == 1 and np.isfinite(new["x"].iloc[0]) and new["person_id"].isna().all()


def test_failed_save_keeps_old_file(viewer_widget, tmp_path, monkeypatch):
    viewer, w, scene = viewer_widget
    target = tmp_path / "ann.csv"
    w.save(target)
    before = target.read_bytes()
    viewer.layers["annotations"].add(np.array([[1, 30.0, 60.0]]))

    def boom(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", boom)
    w.path.value = target
    w.save_button.changed.emit(True)  # the button's handler reports the error, no exception
    monkeypatch.undo()
    assert "No space left" in w.status.value
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".ann")) == []


def test_autosave_writes_sibling(viewer_widget, tmp_path, qtbot):
    viewer, w, scene = viewer_widget
    w.AUTOSAVE_MS = 10
    target = tmp_path / "mine.csv"
    w.path.value = target
    n = len(viewer.layers["annotations"].data)
    viewer.layers["annotations"].add(np.array([[0, 10.0, 20.0]]))
    qtbot.waitUntil(lambda: autosave_path(target).exists(), timeout=5000)
    assert len(read_annotations(autosave_path(target))) == n + 1
    assert not target.exists()  # autosave never writes the file itself


def test_new_layer_and_evaluation_colours(viewer_widget):
    viewer, w, scene = viewer_widget
    viewer.layers.remove("annotations")
    w.start_annotating()
    layer = viewer.layers["annotations"]
    assert layer.mode == "add" and len(layer.data) == 0
    layer.add(np.array([[1, 30.0, 60.0], [1, 50.0, 100.0]]))
    # fake detections of frame 1 (the detection widget's job): one hit, one false alarm
    from crowdheads_napari._session import session_for
    from crowdheads_napari._widgets.annotation import DETECTIONS
    from crowdheads_napari._layers import detections_to_points

    s = session_for(viewer)
    det = pd.DataFrame({"frame": [1, 1], "x": [0.0, 0.0], "y": [0.0, 0.0], "height": [1.7, 1.7],
                        "u": [61.0, 10.0], "v": [30.5, 10.0]})
    s.detections[1] = det
    data, feats = detections_to_points(det, s.layout)
    viewer.add_points(data, features=feats, name=DETECTIONS, translate=s.layout.time_translate("center"))
    w.space.value = "image (px)"
    w.radius.value = 5.0
    ev = w.evaluate_current() if s.frame() == 1 else None
    viewer.dims.set_point(0, 1)
    ev = w.evaluate_current()
    assert (ev.overall["tp"], ev.overall["fp"], ev.overall["fn"]) == (1, 1, 1)
    assert "precision 50.0 %" in w.result.value
    assert list(viewer.layers[DETECTIONS].features["status"]) == ["TP", "FP"]
    assert list(layer.features["status"]) == ["TP", "FN"]
    fc = viewer.layers[DETECTIONS].face_color
    assert not np.allclose(fc[0], fc[1])
