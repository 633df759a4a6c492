"""``crowdheads gui scene.toml``: open napari with the scene and the crowdheads widgets.

napari is an optional dependency (``pip install 'crowdheads[napari]'``); it is imported only
when this command runs, so the rest of the CLI works without it.
"""

from __future__ import annotations

from pathlib import Path

from ..errors import UserError

__all__ = ["add_parser", "run", "WIDGETS"]

#: (module, class, dock area) of the widgets opened with the scene
WIDGETS = (
    ("crowdheads_napari._widgets.calibration", "CalibrationWidget", "right"),
    ("crowdheads_napari._widgets.detection", "DetectionWidget", "right"),
    ("crowdheads_napari._widgets.epipolar", "EpipolarWidget", "right"),
    ("crowdheads_napari._widgets.annotation", "AnnotationWidget", "right"),
)
_TITLES = {"CalibrationWidget": "Calibration", "DetectionWidget": "Detection and tuning",
           "EpipolarWidget": "Epipolar inspector", "AnnotationWidget": "Annotation and evaluation"}


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "gui", help="open the scene in napari with the crowdheads widgets",
        description="Open the three camera views of a scene in napari (lazily, one time axis "
                    "over the frames) with the calibration, detection / tuning, epipolar "
                    "inspector and annotation widgets.  Needs the napari extra: "
                    "pip install 'crowdheads[napari]'.")
    p.add_argument("scene", help="scene file (.toml)")
    p.add_argument("--no-widgets", action="store_true", help="open only the layers")
    p.set_defaults(func=run)


def _import_napari():
    try:
        import napari  # noqa: F401
        import crowdheads_napari  # noqa: F401
    except ImportError as e:
        raise UserError(f"the gui needs napari ({e}); install it with: "
                        f"pip install 'crowdheads[napari]'") from None
    return napari


def open_viewer(scene_path, widgets: bool = True, show: bool = True):
    """A napari viewer with the scene opened by the crowdheads reader and the widgets docked."""
    import importlib

    napari = _import_napari()
    from ..config import load_scene

    scene = load_scene(scene_path)  # clear errors before any window appears
    viewer = napari.Viewer(title=f"crowdheads: {scene.name}", show=show)
    viewer.open(str(Path(scene_path)), plugin="crowdheads")
    idx = scene.frame_indices()
    if viewer.dims.ndim >= 3 and len(idx):
        viewer.dims.set_point(0, idx.start)  # start at the first frame, not the middle one
    docks = {}
    if widgets:
        qdocks = {}
        for mod, cls, area in WIDGETS:
            w = getattr(importlib.import_module(mod), cls)(viewer)
            docks[cls] = w
            qdocks[cls] = viewer.window.add_dock_widget(w, name=_TITLES[cls], area=area, tabify=True)
        qdocks["DetectionWidget"].raise_()
    return viewer, docks


def run(args) -> int:
    napari = _import_napari()
    open_viewer(args.scene, widgets=not args.no_widgets)
    napari.run()
    return 0
