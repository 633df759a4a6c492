"""The calibration widget (crowdheads_napari._widgets.calibration)."""

import time

import numpy as np
import pytest

pytest.importorskip("napari")

from crowdheads.rig import load_rig  # noqa: E402
from crowdheads_napari import _core  # noqa: E402
from crowdheads_napari._testing import make_tiny_scene  # noqa: E402
from crowdheads_napari._widgets.calibration import CalibrationWidget, geometry_lines  # noqa: E402

pytestmark = pytest.mark.gui


@pytest.fixture
def setup(tmp_path, make_napari_viewer):
    scene = make_tiny_scene(tmp_path, n_frames=2)
    # a scene without a calibration entry: the widget must load / compute one
    scene.write_text(scene.read_text().replace('calibration = "calibration.json"\n', ""))
    viewer = make_napari_viewer()
    viewer.open(str(scene), plugin="crowdheads")
    w = CalibrationWidget(viewer)
    viewer.window.add_dock_widget(w)
    return viewer, w, tmp_path


def test_load_draws_geometry(setup):
    viewer, w, d = setup
    assert w.session.rig is None and "geometry center" not in viewer.layers
    w.file.value = d / "calibration.json"
    w.load_button.changed.emit(True)
    assert w.session.rig is not None
    for cid in ("left", "center", "right"):
        layer = viewer.layers[f"geometry {cid}"]
        assert len(layer.data) >= 10  # horizon and poles
    assert "alpha" in w.diagnostics.value
    w.show_geometry.value = False
    assert "geometry left" not in viewer.layers


def test_poles_are_vertical(tmp_path):
    make_tiny_scene(tmp_path, n_frames=1)
    rig = load_rig(tmp_path / "calibration.json")
    g = rig.cameras["left"]
    lines, colours = geometry_lines(g, (160, 90))
    cam = g.camera
    poles = [ln for ln, c in zip(lines, colours) if c == "cyan"]
    assert poles
    for ln in poles:  # foot (row, col) on the ground, top 1.8 m above the same ground point
        foot = ln[0][::-1]
        C = cam.center
        d = cam.rays(foot[None])[0]
        G = C + d * (-C[2] / d[2])
        top = cam.project((G + [0, 0, 1.8])[None])[0]
        np.testing.assert_allclose(ln[1][::-1], top, atol=1e-6)


def test_calibrate_in_worker_with_progress(setup, qtbot, monkeypatch):
    viewer, w, d = setup
    rig = load_rig(d / "calibration.json")
    seen = []

    def fake(scene, progress=None):
        for k in range(5):
            progress("matches", k / 4)
            seen.append(k)
            time.sleep(0.01)
        return rig

    monkeypatch.setattr(_core, "calibrate", fake)
    w.run_button.changed.emit(True)
    qtbot.waitUntil(lambda: not w.busy, timeout=10000)
    assert seen == [0, 1, 2, 3, 4]
    assert w.session.rig is rig
    assert w.progress.value == w.progress.max
    assert "geometry right" in viewer.layers
    out = w.save(d / "saved.json")
    assert load_rig(out).reference == "center"


def test_cancel(setup, qtbot, monkeypatch):
    viewer, w, d = setup

    def slow(scene, progress=None):
        for k in range(1000):
            progress("matches", k / 1000)
            time.sleep(0.005)
        raise AssertionError("not cancelled")

    monkeypatch.setattr(_core, "calibrate", slow)
    w.run()
    qtbot.wait(50)
    w.cancel_button.changed.emit(True)
    qtbot.waitUntil(lambda: not w.busy, timeout=10000)
    assert w.session.rig is None
    assert "cancel" in w.status.value


def test_broken_calibration_file_is_reported(tmp_path, make_napari_viewer):
    scene = make_tiny_scene(tmp_path, n_frames=1)
    (tmp_path / "calibration.json").write_text("{not json")
    viewer = make_napari_viewer()
    viewer.open(str(scene), plugin="crowdheads")  # the views open anyway
    w = CalibrationWidget(viewer)
    viewer.window.add_dock_widget(w)
    assert w.session.rig is None
    assert "calibration.json" in w.status.value and "JSON" in w.status.value
    with pytest.raises(_core.UserError, match="cannot be used"):
        w.session.require_rig()
