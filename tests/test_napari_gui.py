"""`crowdheads gui`, the npe2 manifest and the widget contributions."""

import builtins
import sys

import pytest

from crowdheads.cli import main

pytest.importorskip("napari")

from crowdheads_napari._testing import make_tiny_scene  # noqa: E402


def test_gui_without_napari_is_a_user_error(tmp_path, monkeypatch, capsys):
    scene = make_tiny_scene(tmp_path, n_frames=1)
    real_import = builtins.__import__

    def no_napari(name, *a, **k):
        if name == "napari" or name.startswith("napari."):
            raise ImportError("No module named 'napari'")
        return real_import(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_napari)
    monkeypatch.delitem(sys.modules, "napari", raising=False)
    assert main(["gui", str(scene)]) == 2
    assert "pip install 'crowdheads[napari]'" in capsys.readouterr().err


def test_gui_bad_scene_is_a_user_error(tmp_path, capsys):
    assert main(["gui", str(tmp_path / "missing.toml")]) == 2
    assert "missing.toml" in capsys.readouterr().err


def test_manifest_valid():
    import npe2

    pm = npe2.PluginManager.instance()
    pm.discover()
    m = pm.get_manifest("crowdheads")
    assert {w.display_name for w in m.contributions.widgets} == {
        "Calibration", "Detection and tuning", "Epipolar inspector", "Annotation and evaluation"}
    assert {s.key for s in m.contributions.sample_data} == {"sparse", "dense"}
    import importlib

    for c in m.contributions.commands:  # every python_name resolves to a callable
        mod, attr = c.python_name.split(":")
        assert callable(getattr(importlib.import_module(mod), attr)), c.python_name


@pytest.mark.gui
def test_open_viewer_with_widgets(tmp_path, make_napari_viewer):
    from crowdheads.cli.gui import open_viewer

    make_napari_viewer  # the fixture checks that no viewer leaks
    scene = make_tiny_scene(tmp_path, n_frames=2)
    viewer, docks = open_viewer(scene, show=False)
    try:
        assert [ly.name for ly in viewer.layers][:3] == ["left", "center", "right"]
        assert set(docks) == {"CalibrationWidget", "DetectionWidget", "EpipolarWidget",
                              "AnnotationWidget"}
    finally:
        viewer.close()


@pytest.mark.gui
def test_plain_napari_open_and_plugin_widgets(tmp_path, make_napari_viewer):
    scene = make_tiny_scene(tmp_path, n_frames=2)
    viewer = make_napari_viewer()
    viewer.open(str(scene), plugin=None)  # as `napari scene.toml` does: no plugin named
    assert "center" in viewer.layers
    for name in ("Calibration", "Detection and tuning", "Epipolar inspector",
                 "Annotation and evaluation"):
        dock, widget = viewer.window.add_plugin_dock_widget("crowdheads", name)
        assert widget is not None
