"""The epipolar inspector (crowdheads_napari._widgets.epipolar)."""

from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("napari")

from crowdheads.camera import to_homogeneous  # noqa: E402
from crowdheads.rig import load_rig  # noqa: E402
from crowdheads_napari._testing import make_tiny_scene  # noqa: E402
from crowdheads_napari._widgets.epipolar import EpipolarWidget  # noqa: E402

pytestmark = pytest.mark.gui


def _click(widget, viewer, world):
    """Drive the widget's mouse callback like a press + release without motion."""
    ev = SimpleNamespace(type="mouse_press", button=1, position=tuple(world))
    gen = widget._on_mouse(viewer, ev)
    next(gen)
    ev.type = "mouse_release"
    with pytest.raises(StopIteration):
        next(gen)


def test_click_draws_segments_in_both_neighbours(tmp_path, make_napari_viewer):
    scene = make_tiny_scene(tmp_path, n_frames=3)
    rig = load_rig(tmp_path / "calibration.json")
    viewer = make_napari_viewer()
    viewer.open(str(scene), plugin="crowdheads")
    w = EpipolarWidget(viewer)
    viewer.window.add_dock_widget(w)
    lay = w.session.layout
    u, v = 83.0, 40.0
    _click(w, viewer, (0, v + lay.ref.offset[0], u + lay.ref.offset[1]))
    for j in ("left", "right"):
        layer = viewer.layers[f"epipolar {j}"]
        assert len(layer.data) == 1 + 5  # the segment and its ticks
        seg = layer.data[0]  # (row, col) in neighbour pixels
        want_min, want_max = rig.epipolar_segment(j, np.array([[u, v]]), 1.4, 2.0)
        np.testing.assert_allclose(seg[:, ::-1], np.vstack([want_min, want_max]), atol=1e-3)
        # the end points lie on the epipolar line of (u, v)
        line = rig.F[j] @ np.array([u, v, 1.0])
        assert np.all(np.abs(to_homogeneous(seg[:, ::-1]) @ line) / np.hypot(*line[:2]) < 1e-2)
        # drawn on that neighbour's view of the side-by-side layout
        world_cols = seg[:, 1] + layer.translate[-1]
        x0 = lay.views[j].offset[1]
        assert np.all((world_cols >= x0) & (world_cols < x0 + lay.views[j].size[0]))
    assert viewer.layers["epipolar pixel"].data.tolist() == [[v, u]]
    assert "left" in w.info.value and "right" in w.info.value


def test_clicks_elsewhere_do_nothing(tmp_path, make_napari_viewer):
    scene = make_tiny_scene(tmp_path, n_frames=2)
    viewer = make_napari_viewer()
    viewer.open(str(scene), plugin="crowdheads")
    w = EpipolarWidget(viewer)
    viewer.window.add_dock_widget(w)
    _click(w, viewer, (0, 40.0, 20.0))  # on the left view, not the reference
    assert "epipolar left" not in viewer.layers
    ev = SimpleNamespace(type="mouse_press", button=1, position=(0, 40.0, 250.0))
    gen = w._on_mouse(viewer, ev)
    next(gen)
    ev.type = "mouse_move"  # a drag (panning) is not a click
    next(gen)
    ev.type = "mouse_release"
    with pytest.raises(StopIteration):
        next(gen)
    assert "epipolar left" not in viewer.layers
