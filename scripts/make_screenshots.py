"""Generate the screenshots of the napari plugin (README, docs/) into docs/.

Renders a small synthetic sparse scene (the known cameras stand in for the calibration, the
`crowdheads calibrate --known` path), opens it in napari with the widgets, runs detection
over a few frames, clicks a head with the epipolar inspector, and saves:

* ``docs/napari_overview.png``  -- the whole window: three views side by side, the height map
  overlay on the reference view, detections, tracklets, the widgets;
* ``docs/napari_epipolar.png``  -- the canvas only, with the epipolar segments of a head pixel
  in both neighbour views, and the inspector's data-cost plot saved next to it as
  ``docs/napari_epipolar_cost.png``.

Run it with a display (or under Xvfb)::

    xvfb-run -a python scripts/make_screenshots.py [--out docs] [--size 640x360] [--frames 5]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path


def _wait(app, widget, timeout=600.0):
    t0 = time.time()
    while widget.busy:
        app.processEvents()
        time.sleep(0.01)
        if time.time() - t0 > timeout:
            raise TimeoutError("detection did not finish")
    for _ in range(20):
        app.processEvents()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs"))
    p.add_argument("--size", default="640x360")
    p.add_argument("--frames", type=int, default=5)
    p.add_argument("--preset", default="sparse", choices=["sparse", "dense"])
    p.add_argument("--seed", type=int, default=3)
    p.add_argument("--lam", type=float, default=None, help="lambda (default: the scene's)")
    args = p.parse_args(argv)
    w, h = (int(v) for v in args.size.lower().split("x"))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    import numpy as np
    from qtpy.QtWidgets import QApplication

    from crowdheads.io import atomic_write_bytes
    from crowdheads.rig import save_rig
    from crowdheads_napari import _core
    from crowdheads.cli.gui import open_viewer

    work = Path(tempfile.mkdtemp(prefix="crowdheads-shots-"))
    scene_file = _core.render_sample(args.preset, work / "scene", frames=args.frames, size=(w, h),
                                     seed=args.seed)
    scene = _core.load_scene(scene_file)
    rig = _core.rig_for_scene(scene, scene_file.parent / "gt" / "cameras.json")
    save_rig(rig, scene_file.parent / "calibration.json")
    scene_file.write_text(scene_file.read_text().replace(
        'reference = "center"', 'reference = "center"\ncalibration = "calibration.json"', 1))

    viewer, docks = open_viewer(scene_file, widgets=True, show=True)
    app = QApplication.instance()
    viewer.window._qt_window.resize(2200, 900)
    viewer.window._qt_viewer.dockLayerControls.setVisible(False)
    det, insp, ann = docks["DetectionWidget"], docks["EpipolarWidget"], docks["AnnotationWidget"]
    ann.load(scene_file.parent / "gt" / "heads.csv")
    viewer.layers["annotations"].visible = False
    det.theta_l.value = 1
    if args.lam is not None:
        det.lam.value = args.lam
    det.run_frames()
    _wait(app, det)
    last = scene.frame_indices()[-1]
    viewer.dims.set_point(0, last)
    det.run_current()  # (cached) make sure the shown frame's scores are current
    _wait(app, det)
    for name in ("geometry left", "geometry center", "geometry right"):
        if name in viewer.layers:
            viewer.layers[name].visible = False
    # the inspector on a correct detection (TP) of the shown frame, near the image centre
    d = det.session.shown_detections().reset_index(drop=True)
    st = viewer.layers["detections"].features["status"].to_numpy()
    cand = d[(d["frame"] == last) & (st == "TP")]
    if not len(cand):
        cand = d[d["frame"] == last]
    if len(cand):
        k = ((cand["u"] - w / 2) ** 2 + (cand["v"] - h / 2) ** 2).idxmin()
        u, v = float(cand.loc[k, "u"]), float(cand.loc[k, "v"])
    else:
        u, v = w / 2, h / 2
    insp.inspect(u, v)
    viewer.window._qt_window.raise_()
    viewer.reset_view()
    for _ in range(50):
        app.processEvents()
        time.sleep(0.01)

    import cv2

    def save_png(path, rgba, max_width=None):
        if max_width and rgba.shape[1] > max_width:
            f = max_width / rgba.shape[1]
            rgba = cv2.resize(rgba, (max_width, round(rgba.shape[0] * f)), interpolation=cv2.INTER_AREA)
        ok, buf = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(rgba), cv2.COLOR_RGBA2BGRA))
        if not ok:
            raise RuntimeError(f"cannot encode {path}")
        atomic_write_bytes(path, buf.tobytes())
        print(f"wrote {path} ({rgba.shape[1]}x{rgba.shape[0]})")

    save_png(out / "napari_overview.png", viewer.screenshot(canvas_only=False, flash=False))
    viewer.layers["detections"].visible = False
    if "tracklets" in viewer.layers:
        viewer.layers["tracklets"].visible = False
    save_png(out / "napari_epipolar.png", viewer.export_figure(flash=False), max_width=1600)
    insp.figure.savefig(out / "napari_epipolar_cost.png", dpi=150)
    print(f"wrote {out / 'napari_epipolar_cost.png'}")
    print(f"scores: {det.scores.value}")
    viewer.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
