"""Annotation and evaluation: ground-truth heads as a Points layer; save, load, autosave, score.

Heads are added, moved and deleted with napari's own Points tools on the ``annotations``
layer (reference view, one point per head per frame).  Saving writes the annotations CSV of
the core atomically (:func:`crowdheads.annotations.write_annotations`); every edit is also
autosaved, a second after the last change, to the sibling file ``NAME.autosave.csv``, so a
crash loses at most a second of work and never the saved file.  Evaluation matches the
detections of the computed frames to the annotations (:func:`crowdheads.evaluate.evaluate`)
and colours the points: true positives green, false positives red, missed heads orange.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import napari  # noqa: F401  (resolves the viewer annotation napari injects)
from magicgui.widgets import CheckBox, ComboBox, Container, FileEdit, FloatSpinBox, Label, PushButton

from .. import _core
from .._layers import status_colors
from .._reader import ANNOTATIONS, annotation_layer_data
from .._session import session_for
from .._writer import annotations_table
from ._common import ViewerRef, notify_error

__all__ = ["AnnotationWidget", "annotations_from_viewer", "evaluate_viewer", "DETECTIONS"]

DETECTIONS = "detections"
_SPACES = {"ground (m)": "ground", "image (px)": "image"}


def _layer_state(layer) -> dict:
    return {"features": layer.features, "metadata": layer.metadata}


def annotations_from_viewer(viewer, fill: bool = True) -> pd.DataFrame | None:
    """The annotations table of the viewer's ``annotations`` layer (None if there is none).

    A column ``_point`` gives each row's point index in the layer (-1 for rows without an
    image position).  With ``fill`` and a rig, ground positions of new points are filled.
    """
    layer = viewer.layers[ANNOTATIONS] if ANNOTATIONS in viewer.layers else None
    if layer is None:
        return None
    s = session_for(viewer)
    df = annotations_table(layer.data, _layer_state(layer))
    n = len(layer.data)
    df["_point"] = np.r_[np.arange(n), np.full(len(df) - n, -1)].astype(np.int64)
    rig = s.rig if fill else None
    if rig is not None and len(df):
        h = s.scene.heightmap.h_mid if s.scene is not None else 1.7
        df = _core.fill_positions(df, rig, h)
    return df


def evaluate_viewer(viewer, frames=None, radius: float | None = None, space: str | None = None,
                    colour: bool = True):
    """Evaluate the shown detections against the annotations layer; colour both layers.

    Parameters
    ----------
    frames : sequence of int, optional
        Frames to score; default: the annotated frames that have detections.
    radius : float, optional
        Matching radius (default 0.5 m on the ground, 10 px in the image).
    space : {"ground", "image"}, optional
        Default: ground if a rig is known, else image.  On the ground only heads inside the
        scene's evaluation region (``[evaluation] region``, else the area every camera sees)
        count, as in ``crowdheads evaluate``.

    Returns
    -------
    crowdheads.evaluate.Evaluation or None
        None if there are no annotations or no computed frame to score.
    """
    s = session_for(viewer)
    ann = annotations_from_viewer(viewer)
    if ann is None or len(ann) == 0:
        return None
    if space is None:
        space = "ground" if s.rig is not None else "image"
    if radius is None:
        radius = 0.5 if space == "ground" else 10.0
    done = set(s.detections)
    if frames is None:
        frames = sorted(set(ann["frame"].tolist()) & done)
    frames = [int(f) for f in frames if int(f) in done]
    if not frames:
        return None
    det = s.shown_detections().reset_index(drop=True)
    cols = ["x", "y"] if space == "ground" else ["u", "v"]
    a = ann[ann[cols].notna().all(axis=1)].reset_index(drop=True)
    region = None
    if space == "ground" and s.scene is not None:
        region, _ = _core.evaluation_region(s.scene, s.rig)
    ev = _core.evaluate(det, a, radius, space, frames=frames, region=region)
    if colour:
        _colour_layers(viewer, ev, det, a)
    return ev


def _colour_layers(viewer, ev, det: pd.DataFrame, ann: pd.DataFrame):
    m = ev.matches
    dl = viewer.layers[DETECTIONS] if DETECTIONS in viewer.layers else None
    if dl is not None and len(dl.data) == len(det):
        st = np.array(["detection"] * len(det), dtype=object)
        dm = m[m["kind"] == "det"]
        st[dm["index"].to_numpy(int)] = dm["status"].to_numpy()
        dl.features["status"] = pd.Series(st, dtype=object).to_numpy()
        dl.face_color = status_colors(st)
    al = viewer.layers[ANNOTATIONS] if ANNOTATIONS in viewer.layers else None
    if al is not None and len(al.data):
        st = np.array([""] * len(al.data), dtype=object)
        gm = m[m["kind"] == "gt"]
        pts = ann["_point"].to_numpy(int)[gm["index"].to_numpy(int)]
        ok = pts >= 0
        st[pts[ok]] = gm["status"].to_numpy()[ok]
        al.features["status"] = st
        cols = status_colors(np.where(st == "", "annotation", st))
        al.face_color = cols


def _fmt(v) -> str:
    return "n/a" if v is None or (isinstance(v, float) and not np.isfinite(v)) else f"{100 * v:.1f} %"


class AnnotationWidget(ViewerRef, Container):
    """Annotate heads, save / load / autosave them, evaluate (see the module docstring)."""

    AUTOSAVE_MS = 1000

    def __init__(self, viewer: napari.viewer.Viewer):
        self._set_viewer(viewer)
        self.session = session_for(viewer)
        self.annotate_button = PushButton(text="Annotate heads (add mode)")
        self.path = FileEdit(mode="w", filter="*.csv", label="file")
        self.save_button = PushButton(text="Save")
        self.load_button = PushButton(text="Load")
        self.autosave = CheckBox(value=True, text="autosave to NAME.autosave.csv")
        self.space = ComboBox(choices=list(_SPACES), label="match in")
        self.radius = FloatSpinBox(value=0.5, min=0.01, max=1000.0, step=0.05, label="radius")
        self.eval_frame_button = PushButton(text="Evaluate current frame")
        self.eval_all_button = PushButton(text="Evaluate all annotated frames")
        self.status = Label(value="")
        self.result = Label(value="")
        super().__init__(widgets=[
            self.annotate_button, self.path,
            Container(widgets=[self.save_button, self.load_button], layout="horizontal", labels=False),
            self.autosave, self.space, self.radius, self.eval_frame_button, self.eval_all_button,
            self.status, self.result])
        self.last_evaluation = None
        self.last_autosave = None
        self._watched = None
        from qtpy.QtCore import QTimer

        self._timer = QTimer(self.native)  # dies with the widget
        self._timer.setSingleShot(True)
        self._timer.timeout.connect(self._autosave_now)
        self.annotate_button.changed.connect(lambda *a: self.start_annotating())
        self.save_button.changed.connect(lambda *a: self._guard(self.save))
        self.load_button.changed.connect(lambda *a: self._guard(self.load))
        self.eval_frame_button.changed.connect(lambda *a: self._guard(self.evaluate_current))
        self.eval_all_button.changed.connect(lambda *a: self._guard(self.evaluate_all))
        self.space.changed.connect(self._on_space)
        self.viewer.layers.events.inserted.connect(lambda e: self._watch())
        self.viewer.layers.events.removed.connect(lambda e: self._watch())
        self._init_defaults()
        self._watch()

    # ------------------------------------------------------------------ set-up
    def _init_defaults(self):
        scene = None
        try:
            scene = self.session.scene
        except _core.UserError:
            pass
        layer = self.layer
        src = None if layer is None else layer.metadata.get("crowdheads", {}).get("source")
        if src:
            self.path.value = Path(src)
        elif scene is not None:
            self.path.value = Path(scene.annotations or scene.directory / "annotations.csv")
        if self.session.rig is None:
            self.space.value = "image (px)"

    def _on_space(self, value):
        self.radius.value = 0.5 if _SPACES[value] == "ground" else 10.0

    def _guard(self, fn):
        try:
            return fn()
        except (_core.UserError, OSError, ValueError) as e:
            notify_error(e, self.status)
            return None

    @property
    def layer(self):
        return self.viewer.layers[ANNOTATIONS] if ANNOTATIONS in self.viewer.layers else None

    def _watch(self):
        try:
            layer = self.layer
        except RuntimeError:  # the viewer is closing
            return
        if layer is self._watched:
            return
        if self._watched is not None:
            try:
                self._watched.events.data.disconnect(self._on_edit)
            except (TypeError, ValueError, RuntimeError):
                pass
        self._watched = layer
        if layer is not None:
            layer.events.data.connect(self._on_edit)

    # ------------------------------------------------------------------ annotate / save
    def ensure_layer(self):
        """The annotations layer (an empty one on the reference view if there is none)."""
        if self.layer is not None:
            return self.layer
        scene = self.session.require_scene()
        data, kwargs, _ = annotation_layer_data(
            pd.DataFrame({"frame": pd.Series([], dtype="int64"), "u": [], "v": []}),
            self.session.layout, scene.path, None)
        layer = self.viewer.add_points(data, **kwargs)
        self._watch()
        return layer

    def start_annotating(self):
        try:
            layer = self.ensure_layer()
        except _core.UserError as e:
            notify_error(e, self.status)
            return
        self.viewer.layers.selection.active = layer
        layer.mode = "add"
        self.status.value = "click heads on the reference view; select mode moves / deletes"

    def _target(self) -> Path:
        p = self.path.value
        if p is None or str(p) in ("", "."):
            scene = self.session.require_scene()
            p = scene.annotations or scene.directory / "annotations.csv"
        p = Path(p)
        return p if p.suffix else p.with_suffix(".csv")

    def table(self) -> pd.DataFrame:
        df = annotations_from_viewer(self.viewer)
        if df is None:
            raise _core.UserError("no annotations layer: press 'Annotate heads' first")
        return df.drop(columns=["_point"])

    def save(self, path=None) -> Path:
        """Write the annotations atomically to ``path`` (default: the file box)."""
        target = Path(path) if path is not None else self._target()
        df = self.table()
        out = _core.write_annotations(df, target)
        self.path.value = out
        layer = self.layer
        layer.metadata = {**layer.metadata, "crowdheads": {**layer.metadata["crowdheads"],
                                                           "source": str(out)}}
        self.status.value = f"saved {len(df)} heads to {out}"
        return out

    def load(self, path=None):
        """Replace the annotations layer by the file ``path`` (default: the file box)."""
        target = Path(path) if path is not None else self._target()
        df = _core.read_annotations(target)
        scene = self.session.require_scene()
        data, kwargs, _ = annotation_layer_data(df, self.session.layout, scene.path, target,
                                                self.session.rig, scene.heightmap.h_mid)
        old = self.layer
        if old is not None:
            self.viewer.layers.remove(old)
        layer = self.viewer.add_points(data, **kwargs)
        self._watch()
        self.path.value = target
        self.status.value = f"loaded {len(df)} heads from {target}"
        return layer

    def _on_edit(self, event=None):
        if self.autosave.value:
            self._timer.start(self.AUTOSAVE_MS)

    def _autosave_now(self):
        try:
            self.last_autosave = _core.autosave_annotations(self.table(), self._target())
        except (_core.UserError, OSError, ValueError) as e:
            notify_error(e, self.status)

    # ------------------------------------------------------------------ evaluate
    def _evaluate(self, frames):
        ev = evaluate_viewer(self.viewer, frames, float(self.radius.value), _SPACES[self.space.value])
        self.last_evaluation = ev
        if ev is None:
            self.result.value = "nothing to evaluate: annotate heads and run detection on those frames"
            return None
        o = ev.overall
        unit = "m" if ev.space == "ground" else "px"
        self.result.value = (f"{len(ev.per_frame)} frame(s), radius {ev.radius:g} {unit}: "
                             f"precision {_fmt(o['precision'])}, recall {_fmt(o['recall'])}, "
                             f"F1 {_fmt(o['f1'])}  (TP {o['tp']}, FP {o['fp']}, FN {o['fn']})"
                             + (f"; {o['ignored_gt']} heads outside the evaluation region ignored"
                                if o.get("ignored_gt") else ""))
        return ev

    def evaluate_current(self):
        """Score the current frame (detections of that frame must have been computed)."""
        return self._evaluate([self.session.frame()])

    def evaluate_all(self):
        """Score every annotated frame that has detections."""
        return self._evaluate(None)
