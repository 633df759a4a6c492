"""Calibration: load a calibration file or infer the rig from the videos; see its geometry.

* **Load**: a ``calibration.json`` (or a ``cameras.json`` of known cameras, e.g. a synthetic
  scene's ``gt/cameras.json``), checked against the scene.
* **Calibrate from the videos**: :func:`crowdheads.calibration.calibrate_from_video` in a
  worker thread with a progress bar (Cancel stops it at its next progress report).
* **Save**: the rig as ``calibration.json`` (atomic).
* The diagnostics block of the rig is shown, and each view gets a Shapes layer
  ``geometry <camera>``: the ground vanishing line (yellow, where it crosses the image or
  the band above it) and 1.8 m vertical poles standing on the ground at a grid of points
  (cyan: foot to head through the homology ``B^h``, so they point along the vertical
  direction, towards / away from the vertical vanishing point ``v``).
"""

from __future__ import annotations

import json
import queue
import threading
from pathlib import Path

import numpy as np
import napari  # noqa: F401  (resolves the viewer annotation napari injects)
from magicgui.widgets import (CheckBox, Container, FileEdit, Label, ProgressBar, PushButton,
                              TextEdit)

from .. import _core
from .._layers import layer_meta, line_in_rect, vertical_poles
from .._session import session_for
from ._common import (Cancelled, Runner, ViewerRef, notify_error, remove_layer, scene_or_status,
                      upsert_layer)

__all__ = ["CalibrationWidget", "geometry_lines"]

POLE_HEIGHT = 1.8


def geometry_lines(geom, size) -> tuple[list, list]:
    """Vanishing line and vertical poles of one camera of a rig, in its pixels (row, col).

    Returns ``(lines, colours)``.
    """
    w, h = size
    lines, colours = [], []
    seg = line_in_rect(geom.l, w, h, margin=0.0)
    if seg is None:  # horizon outside the image: show it in a band above / below
        seg = line_in_rect(geom.l, w, h, margin=0.5 * h)
    if seg is not None:
        lines.append(seg)
        colours.append("yellow")
    for pole in vertical_poles(geom.homology, geom.l, w, h, pole=POLE_HEIGHT, n=5):
        lines.append(pole)
        colours.append("cyan")
    return lines, colours


def _describe(rig) -> str:
    out = [f"source: {rig.source}, reference: {rig.reference}"]
    for cid, g in rig.cameras.items():
        v = np.asarray(g.v, float)
        vp = (f"({v[0] / v[2]:.0f}, {v[1] / v[2]:.0f}) px" if abs(v[2]) > 1e-9
              else "at infinity")
        out.append(f"{cid}: alpha {g.alpha:.4g}, vertical vanishing point {vp}")
    if rig.diagnostics:
        text = json.dumps(rig.diagnostics, indent=1, default=str)
        out.append("diagnostics:\n" + (text if len(text) < 6000 else text[:6000] + "\n..."))
    return "\n".join(out)


def _calibrate_gen(scene, runner: Runner):
    """Worker: run the core calibration in a thread, yielding its progress reports."""
    q: queue.Queue = queue.Queue()
    result = {}

    def progress(step, fraction):
        runner.check()
        q.put((str(step), float(fraction)))

    def target():
        try:
            result["rig"] = _core.calibrate(scene, progress=progress)
        except BaseException as e:  # noqa: BLE001 - handed to the GUI thread
            result["error"] = e
        finally:
            q.put(None)

    t = threading.Thread(target=target, name="crowdheads-calibrate", daemon=True)
    t.start()
    yield (0, 1000, "calibrating from the videos...", None)
    while True:
        item = q.get()
        if item is None:
            break
        step, frac = item
        yield (int(1000 * min(max(frac, 0.0), 1.0)), 1000, f"{step}: {100 * frac:.0f} %", None)
    t.join()
    err = result.get("error")
    if isinstance(err, Cancelled):
        return None  # the Runner knows it was cancelled and ignores the result
    if err is not None:
        raise err
    return result["rig"]


class CalibrationWidget(ViewerRef, Container):
    """Load / infer / save the rig and draw its geometry (see the module docstring)."""

    def __init__(self, viewer: napari.viewer.Viewer):
        self._set_viewer(viewer)
        self.session = session_for(viewer)
        self.file = FileEdit(mode="r", filter="*.json", label="calibration")
        self.load_button = PushButton(text="Load")
        self.run_button = PushButton(text="Calibrate from the videos")
        self.cancel_button = PushButton(text="Cancel")
        self.progress = ProgressBar(value=0, min=0, max=1, label="progress")
        self.save_file = FileEdit(mode="w", filter="*.json", label="save as")
        self.save_button = PushButton(text="Save calibration")
        self.show_geometry = CheckBox(value=True, text="draw vanishing lines and verticals")
        self.status = Label(value="")
        self.diagnostics = TextEdit(value="", label="diagnostics")
        self.diagnostics.native.setReadOnly(True)
        super().__init__(widgets=[
            self.file, self.load_button,
            Container(widgets=[self.run_button, self.cancel_button], layout="horizontal", labels=False),
            self.progress, self.save_file, self.save_button, self.show_geometry, self.status,
            self.diagnostics])
        self.runner = Runner(self.progress, self.status, self.cancel_button)
        self.load_button.changed.connect(lambda *a: self.load())
        self.run_button.changed.connect(lambda *a: self.run())
        self.save_button.changed.connect(lambda *a: self.save())
        self.show_geometry.changed.connect(lambda *a: self.draw())
        self.session.rig_changed.connect(self._on_rig)
        self._defaults()

    def _defaults(self):
        scene = scene_or_status(self.session, self.status)
        if scene is None:
            return
        target = scene.calibration or scene.directory / "calibration.json"
        if scene.calibration is not None:
            self.file.value = scene.calibration
        self.save_file.value = target
        try:
            rig = self.session.rig
        except (_core.UserError, ValueError) as e:
            notify_error(e, self.status)
            rig = None
        if rig is not None:
            self._on_rig(rig)
        elif self.session.rig_error is not None:
            notify_error(self.session.rig_error, self.status)
        else:
            self.status.value = "no calibration yet: load one or calibrate from the videos"

    @property
    def busy(self) -> bool:
        return self.runner.busy

    # ------------------------------------------------------------------ actions
    def load(self, path=None):
        """Load a calibration (or cameras) file, checked against the scene; returns the rig."""
        try:
            scene = self.session.require_scene()
            p = Path(path if path is not None else self.file.value)
            rig = _core.rig_for_scene(scene, p)
        except (_core.UserError, ValueError, OSError) as e:
            notify_error(e, self.status)
            return None
        self.session.set_rig(rig)
        self.status.value = f"loaded {p}"
        return rig

    def run(self):
        """Start the calibration from the videos (worker thread)."""
        try:
            scene = self.session.require_scene()
        except _core.UserError as e:
            notify_error(e, self.status)
            return None
        return self.runner.start(_calibrate_gen, scene, self.runner, on_done=self._calibrated)

    def _calibrated(self, rig):
        self.session.set_rig(rig)
        self.status.value = "calibrated from the videos (not saved yet)"

    def save(self, path=None):
        rig = self.session.rig
        if rig is None:
            notify_error(_core.UserError("nothing to save: load or compute a calibration first"),
                         self.status)
            return None
        try:
            out = _core.save_rig(rig, Path(path if path is not None else self.save_file.value))
        except (OSError, ValueError) as e:
            notify_error(e, self.status)
            return None
        self.status.value = f"saved {out}"
        return out

    # ------------------------------------------------------------------ display
    def _on_rig(self, rig):
        self.diagnostics.value = "" if rig is None else _describe(rig)
        self.draw()

    def draw(self):
        """(Re)draw the geometry layers of every view (or remove them)."""
        s = self.session
        lay = s.layout
        if lay is None:
            return
        rig = s.rig
        for cid, view in lay.views.items():
            name = f"geometry {cid}"
            if rig is None or not self.show_geometry.value or cid not in rig.cameras:
                remove_layer(self.viewer, name)
                continue
            lines, colours = geometry_lines(rig.cameras[cid], view.size)
            if not lines:
                remove_layer(self.viewer, name)
                continue
            upsert_layer(self.viewer, name, "shapes", lines, layer_meta(s.scene_path, lay, "geometry", cid),
                         shape_type="line", edge_color=colours,
                         edge_width=max(1.0, 0.004 * view.size[0]), translate=lay.translate2d(cid))

