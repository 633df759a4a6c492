"""Detection and tuning: parameters, height map overlay, detections, tracklets, live scores.

Every change of ``lam``, ``K``, ``K_du``, ``K_vu`` or the BP iterations re-runs the current
frame in a worker thread (the viewer never freezes; Cancel stops at the next frame); the
height mapper keeps each frame's descriptors and cost volume, so such a change re-runs only
BP.  Results of other frames, computed with the old parameters, are dropped, so what is shown
always matches the parameters.  Changing ``theta_d``, ``theta_h``, ``theta_l``, ``min refs``,
``max gap`` or the gap filling only relinks the tracklets.

``references``: ``reference`` (the paper's method; the widget's start value, so that live
tuning re-runs one BP) or ``all`` (the default of ``crowdheads detect``): every camera in
turn as the reference, the per-reference detections fused on the ground (three height maps
per frame, each mapper with its own cost-volume caches and one shared descriptor cache, so a
``lam`` change re-runs three BPs).  With ``all``, ``min refs`` keeps a tracklet only if one
of its heads was seen by that many references (the scene's ``[tracking] min_refs``).
Detections are made as ``crowdheads detect`` makes them (:func:`crowdheads.detect.frame_detections`,
default detector parameters): a frame with at least ``dense density`` detections per m^2 of
the evaluation region (``DetectParams.dense_density`` to start with) is detected again with the
dense body check and free-space window (the crowd-density switch; 0 turns it off).  Changing
it re-runs the current frame as a ``lam`` change does.

Layers (all on the reference view):

* ``height map`` -- the current frame's height map (metres, NaN = unknown is transparent),
  colour map and opacity from napari's layer controls;
* ``detections`` -- heads of every computed frame (once two frames or more are computed: the
  heads kept by the tracklet filter, none while the frames are too few for a tracklet to be
  longer than ``theta_l + max gap - 1``, which the status line says);
* ``tracklets`` -- napari Tracks over the frames (after a run over two frames or more).

With an ``annotations`` layer, the current frame's precision and recall are shown.
"""

from __future__ import annotations

import numpy as np
import napari  # noqa: F401  (resolves the viewer annotation napari injects)
from magicgui.widgets import (CheckBox, ComboBox, Container, FloatSlider, FloatSpinBox, Label,
                              ProgressBar, PushButton, SpinBox)

from .. import _core
from .._layers import detections_to_points, detections_to_tracks, layer_meta
from .._session import session_for
from ._common import Cancelled, Runner, ViewerRef, notify_error, scene_or_status, upsert_layer

__all__ = ["DetectionWidget", "HEIGHTMAP", "DETECTIONS", "TRACKLETS"]

HEIGHTMAP = "height map"
DETECTIONS = "detections"
TRACKLETS = "tracklets"
_BP_FIELDS = ("lam", "K", "K_du", "K_vu", "bp_iterations")


def _work(session, frames, params, runner, references="reference", fuse_radius=None,
          dense_density=None):
    """Worker: height map + detections per frame (yields progress and each frame's result).

    Detections as ``crowdheads detect`` makes them (:func:`crowdheads.detect.frame_detections`,
    the crowd-density switch included); ``references = "all"``: a height map and detections
    with every camera as the reference, checked against the other views and fused (an
    ``n_refs`` column), as ``crowdheads detect --references all``; the height map shown is the
    main reference's.
    ``dense_density`` (None: the default) sets the switch.  Cancel takes effect after the
    current BP iteration (the BP callback raises).
    """
    rig = session.require_rig()
    refs = _core.reference_order(rig) if references == "all" else [rig.reference]
    # taken once: a rig changed during the run cancels it, and nothing of the new rig is mixed in
    mappers = [session.mapper(params, ref) for ref in refs]
    rigs = [session.reference_rig(ref) for ref in refs]
    n = len(frames)
    detect = _core.detect_params(references, fuse_radius, dense_density)
    region, area = (_core.density_region(session.scene, rig, params.h_max)
                    if detect.dense_density > 0 else (None, None))
    iters = max(int(params.bp_iterations), 1)
    state = {"r": 0}

    def bp_callback(iteration, labels, energy):
        runner.check()
        done = 0.2 + 0.8 * (int(iteration) + 1) / iters  # descriptors + costs ~ first 20 %
        runner.sub = (state["r"] + done) / len(refs)

    yield (0, n, f"computing {n} frame(s)...", None)
    for k, f in enumerate(frames):
        maps, evidence = [], []
        for r, mapper in enumerate(mappers):
            state["r"] = r
            try:
                h = _core.solve_heightmap(mapper, f, lambda: session.images(f), params, bp_callback)
            except Cancelled:
                return None
            maps.append(h)
            evidence.append(_core.ground_evidence(mapper, f, lambda: session.images(f)))
            if r == 0:
                costs = _core.cost_volume(mapper, f)  # for the epipolar inspector's plot
        det = _core.frame_detections(maps, rigs, f, evidence, params.h_max, params.h_min, detect,
                                     region, area)
        yield (k + 1, n, f"frame {f}: {len(det)} heads ({k + 1}/{n})", (f, maps[0], det, costs))
    return list(frames)


class DetectionWidget(ViewerRef, Container):
    """Tune the height map / detector / tracklets and see the results (module docstring)."""

    DEBOUNCE_MS = 150

    def __init__(self, viewer: napari.viewer.Viewer):
        self._set_viewer(viewer)
        self.session = session_for(viewer)
        self.lam = FloatSlider(value=0.15, min=0.0, max=1.0, step=0.01, label="lam")
        self.K = FloatSpinBox(value=5.0, min=0.1, max=100.0, step=0.5, label="K")
        self.K_du = FloatSpinBox(value=0.35, min=0.0, max=10.0, step=0.05, label="K_du")
        self.K_vu_is_K = CheckBox(value=True, text="K_vu = K")
        self.K_vu = FloatSpinBox(value=5.0, min=0.0, max=100.0, step=0.5, label="K_vu")
        self.bp_iterations = SpinBox(value=30, min=1, max=500, label="BP iterations")
        self.theta_d = FloatSpinBox(value=0.20, min=0.0, max=5.0, step=0.05, label="theta_d (m)")
        self.theta_h = FloatSpinBox(value=0.15, min=0.0, max=2.0, step=0.05, label="theta_h (m)")
        tp0 = _core.tracking_params()
        self.theta_l = SpinBox(value=tp0.theta_l, min=0, max=100, label="theta_l")
        self.theta_l.tooltip = ("drop tracklets of length <= theta_l, or <= theta_l + max gap - 1 "
                                "when max gap > 1 (0 keeps every detection)")
        self.references = ComboBox(choices=["reference", "all"], value="reference",
                                   label="references")
        self.references.tooltip = ("all: every camera as the reference, detections fused, as "
                                   "crowdheads detect does by default (3x the time); the widget "
                                   "starts with the reference alone so that live tuning re-runs "
                                   "one BP")
        self.dense_density = FloatSpinBox(value=_core.detect_params().dense_density, min=0.0,
                                          max=10.0, step=0.05, label="dense density (/m²)")
        self.dense_density.tooltip = ("crowd-density switch: a frame with at least this many "
                                      "detections per m² of the evaluation region is detected "
                                      "again with the dense body check and free-space window "
                                      "(as crowdheads detect --dense-density; 0 = off)")
        self.min_refs = SpinBox(value=tp0.min_refs, min=1, max=16, label="min refs")
        self.min_refs.tooltip = ("references = all: keep a tracklet only if one of its heads "
                                 "was seen by this many references")
        self.max_gap = SpinBox(value=tp0.max_gap, min=0, max=100, label="max gap")
        self.max_gap.tooltip = ("processed frames a tracklet may miss and still be extended "
                                "(0 = the paper: a tracklet not extended ends); above 1 a kept "
                                "tracklet needs more than theta_l + max gap - 1 detections")
        self.predict_window = SpinBox(value=tp0.predict_window, min=1, max=100, label="predict window")
        self.predict_window.tooltip = ("the predicted tracklet position is the least-squares line "
                                       "through its last N detections (2 = the last two)")
        self.fill_gaps = CheckBox(value=tp0.fill_gaps, text="fill the gaps (interpolated heads)")
        self.auto = CheckBox(value=True, text="update the current frame on change")
        self.first = SpinBox(value=0, min=0, max=10**7, label="from frame")
        self.last = SpinBox(value=0, min=0, max=10**7, label="to frame")
        self.run_button = PushButton(text="Run current frame")
        self.run_all_button = PushButton(text="Run frames")
        self.cancel_button = PushButton(text="Cancel")
        self.progress = ProgressBar(value=0, min=0, max=1, label="progress")
        self.status = Label(value="")
        self.scores = Label(value="")
        super().__init__(widgets=[
            self.lam, self.K, self.K_du, self.K_vu_is_K, self.K_vu, self.bp_iterations,
            self.theta_d, self.theta_h, self.theta_l, self.references, self.dense_density, self.min_refs,
            self.max_gap, self.predict_window, self.fill_gaps, self.auto, self.first, self.last,
            Container(widgets=[self.run_button, self.run_all_button, self.cancel_button],
                      layout="horizontal", labels=False),
            self.progress, self.status, self.scores])
        self.runner = Runner(self.progress, self.status, self.cancel_button)
        self._pending = None
        self._ran_with = None
        from qtpy.QtCore import QTimer

        self._timer = QTimer(self.native)
        self._timer.setSingleShot(True)
        self._timer.timeout.connect(self._rerun_current)
        self._load_scene_defaults()
        for w in (self.lam, self.K, self.K_du, self.K_vu, self.bp_iterations):
            w.changed.connect(self._on_bp_param)
        self.K_vu_is_K.changed.connect(self._on_bp_param)
        self.references.changed.connect(self._on_bp_param)
        self.dense_density.changed.connect(self._on_bp_param)
        for w in (self.theta_d, self.theta_h, self.theta_l, self.min_refs, self.max_gap,
                  self.predict_window, self.fill_gaps):
            w.changed.connect(self._on_tracking_param)
        self.run_button.changed.connect(lambda *a: self.run_current())
        self.run_all_button.changed.connect(lambda *a: self.run_frames())
        self.viewer.dims.events.current_step.connect(self._on_frame)
        self.session.rig_changed.connect(self._on_rig)

    # ------------------------------------------------------------------ parameters
    def _load_scene_defaults(self):
        scene = scene_or_status(self.session, self.status)
        if scene is None:
            return
        hp, tp = scene.heightmap, scene.tracking
        widgets = [self.lam, self.K, self.K_du, self.K_vu, self.bp_iterations, self.theta_d,
                   self.theta_h, self.theta_l, self.K_vu_is_K, self.first, self.last, self.min_refs,
                   self.max_gap, self.predict_window, self.fill_gaps]
        import contextlib

        with contextlib.ExitStack() as stack:
            for w in widgets:
                stack.enter_context(w.changed.blocked())
            self.lam.max = max(self.lam.max, hp.lam)
            self.lam.value, self.K.value, self.K_du.value = hp.lam, hp.K, hp.K_du
            self.K_vu_is_K.value = hp.K_vu is None
            self.K_vu.value = hp.K_vu_effective
            self.bp_iterations.value = hp.bp_iterations
            self.theta_d.value, self.theta_h.value, self.theta_l.value = tp.theta_d, tp.theta_h, tp.theta_l
            self.min_refs.value = tp.min_refs
            self.max_gap.value, self.fill_gaps.value = tp.max_gap, tp.fill_gaps
            self.predict_window.value = tp.predict_window
            idx = _core.frame_indices(scene)
            self.first.value, self.last.value = idx.start, idx[-1]
        self.K_vu.enabled = not self.K_vu_is_K.value

    def params(self):
        """The scene's height-map parameters with the widget's values (validated by the core)."""
        scene = self.session.require_scene()
        return _core.with_params(scene.heightmap, lam=float(self.lam.value), K=float(self.K.value),
                                 K_du=float(self.K_du.value),
                                 K_vu=None if self.K_vu_is_K.value else float(self.K_vu.value),
                                 bp_iterations=int(self.bp_iterations.value))

    def tracking(self):
        scene = self.session.require_scene()
        return _core.with_params(scene.tracking, theta_d=float(self.theta_d.value),
                                 theta_h=float(self.theta_h.value), theta_l=int(self.theta_l.value),
                                 min_refs=int(self.min_refs.value), max_gap=int(self.max_gap.value),
                                 fill_gaps=bool(self.fill_gaps.value),
                                 predict_window=int(self.predict_window.value))

    @property
    def busy(self) -> bool:
        return self.runner.busy or self._pending is not None or self._timer.isActive()

    # ------------------------------------------------------------------ running
    def run_current(self):
        """Compute the current frame (height map, detections)."""
        return self._start([self.session.frame()])

    def run_frames(self, frames=None):
        """Compute a range of frames (default: the widget's from / to, in the scene's steps)."""
        if frames is None:
            lay = self.session.layout
            if lay is None:
                notify_error(_core.UserError("open a scene first"), self.status)
                return None
            a, b = int(self.first.value), int(self.last.value)
            frames = [f for f in range(a, b + 1) if (f - lay.start) % lay.step == 0
                      and 0 <= (f - lay.start) // lay.step < lay.n_frames]
        return self._start([int(f) for f in frames])

    def _start(self, frames):
        self._timer.stop()  # an explicit run supersedes a pending automatic one
        try:
            params = self.params()
            self.session.require_rig()
        except (_core.UserError, ValueError) as e:
            notify_error(e, self.status)
            return None
        if self.runner.busy:
            self._pending = frames
            self.runner.cancel()
            return None
        references = str(self.references.value)
        dense = float(self.dense_density.value)
        key = tuple(getattr(params, f) for f in _BP_FIELDS) + (params.K_vu_effective, references, dense)
        if self._ran_with is not None and key != self._ran_with:
            self._drop_results(keep=())
        self._ran_with = key
        self._pending = None
        if references == "reference":
            self.session.drop_mappers(keep_main=True)   # free the other references' caches
        return self.runner.start(_work, self.session, frames, params, self.runner, references,
                                 dense_density=dense, on_yield=self._on_result,
                                 on_done=self._on_done, on_finish=self._on_finish)

    def _on_finish(self):
        if self._pending is not None:
            frames, self._pending = self._pending, None
            self._start(frames)

    def _on_bp_param(self, *args):
        self.K_vu.enabled = not self.K_vu_is_K.value
        s = self.session
        if not self.auto.value or s.scene is None or s.rig is None:
            return
        if s.detections or self.runner.busy:  # only once something is shown
            self._timer.start(self.DEBOUNCE_MS)

    def _rerun_current(self):
        self._start([self.session.frame()])

    def _on_rig(self, rig):
        self.runner.cancel()  # results of the old rig must not arrive after the change
        self._ran_with = None
        self._drop_results(keep=())

    def _drop_results(self, keep=()):
        s = self.session
        for f in list(s.detections):
            if f not in keep:
                s.detections.pop(f, None)
                s.heightmaps.pop(f, None)
        s.tracked, s.tracklets = None, None
        self._show_detections()
        self._show_tracks()
        self._show_heightmap()

    # ------------------------------------------------------------------ results -> layers
    def _on_result(self, payload):
        f, hm, det, costs = payload
        s = self.session
        s.heightmaps[f] = hm
        s.keep_costs(f, costs)
        s.detections[f] = det
        if not self._can_track():
            s.tracked, s.tracklets = None, None
        self._show_heightmap()
        self._show_detections()
        self._show_scores()
        s.results_changed.emit(int(f))

    def _on_done(self, frames):
        if self._can_track():
            self.retrack()
        else:
            self._show_tracks()
        s = self.session
        self.status.value = (f"done: {len(frames)} frame(s) run; {len(s.shown_detections())} heads "
                             f"over the {len(s.detections)} computed frame(s){self._short_note()}")
        self._show_scores()
        self.session.results_changed.emit(-1)

    def retrack(self):
        """Link the tracklets of all computed frames with the current theta_d, theta_h, theta_l."""
        s = self.session
        det = s.all_detections()
        if not self._can_track():
            s.tracked, s.tracklets = None, None
        else:
            s.tracked, s.tracklets = _core.track(det, self.tracking(), frames=sorted(s.detections))
        self._show_detections()
        self._show_tracks()

    def _can_track(self) -> bool:
        """Two frames computed at least (one frame shows every detection)."""
        return len(self.session.detections) >= 2

    def _short_note(self) -> str:
        """A status note when the computed frames are too few for any tracklet to pass the
        length threshold (so nothing is kept), else ''."""
        tp = self.tracking()
        n_min = _core.length_threshold(tp.theta_l, tp.max_gap)
        if self._can_track() and n_min and len(self.session.detections) <= n_min:
            return (f" (a kept tracklet needs more than {n_min} detections, theta_l {tp.theta_l}, "
                    f"max gap {tp.max_gap}: compute more frames, or theta_l 0 keeps all)")
        return ""

    def _on_tracking_param(self, *args):
        try:
            self.retrack()
        except (_core.UserError, ValueError) as e:
            notify_error(e, self.status)
            return
        note = self._short_note()
        if note:
            self.status.value = f"no tracklet kept{note}"
        self._show_scores()

    def _on_frame(self, event=None):
        self._show_heightmap()
        self._show_scores()

    def _meta(self, role):
        s = self.session
        return layer_meta(s.scene_path, s.layout, role, s.layout.reference)

    def _show_heightmap(self):
        s = self.session
        lay = s.layout
        if lay is None or s.scene is None:
            return
        hm = s.heightmaps.get(s.frame())
        w, h = lay.ref.size
        if hm is None:
            if HEIGHTMAP not in self.viewer.layers:
                return
            hm = np.full((h, w), np.nan, np.float32)
        hp = s.scene.heightmap
        layer = self.viewer.layers[HEIGHTMAP] if HEIGHTMAP in self.viewer.layers else None
        if layer is not None:
            layer.data = hm
            return
        upsert_layer(self.viewer, HEIGHTMAP, "image", hm, self._meta("heightmap"),
                     translate=lay.translate2d(lay.reference), colormap="turbo",
                     # the whole label range: the body band (below h_min) in the cold colours,
                     # the heads above it, the guard band (above h_max) in the hottest
                     contrast_limits=(hp.h_floor, float(hp.heights[-1])), opacity=0.6,
                     blending="translucent")

    def _show_detections(self):
        s = self.session
        lay = s.layout
        if lay is None:
            return
        det = s.shown_detections()
        if len(det) == 0 and DETECTIONS not in self.viewer.layers:
            return
        data, feats = detections_to_points(det, lay)
        from .._layers import status_colors

        upsert_layer(self.viewer, DETECTIONS, "points", data, self._meta("detections"),
                     features=feats, face_color=status_colors(["detection"] * len(data)),
                     ndim=3, scale=lay.time_scale(lay.reference),
                     translate=lay.time_translate(lay.reference), size=max(4.0, 0.015 * lay.ref.size[0]),
                     border_color="black", border_width=0.1)

    def _show_tracks(self):
        s = self.session
        lay = s.layout
        if lay is None:
            return
        tracks = detections_to_tracks(s.tracked, lay) if s.tracked is not None else np.zeros((0, 4))
        if len(tracks) == 0:
            if TRACKLETS in self.viewer.layers:
                self.viewer.layers.remove(TRACKLETS)
            return
        upsert_layer(self.viewer, TRACKLETS, "tracks", tracks, self._meta("tracklets"),
                     scale=lay.time_scale(lay.reference), translate=lay.time_translate(lay.reference),
                     tail_length=10, tail_width=2)

    def _show_scores(self):
        if "annotations" not in self.viewer.layers:
            self.scores.value = ""
            return
        from .annotation import evaluate_viewer

        f = self.session.frame()
        try:
            ev = evaluate_viewer(self.viewer, [f])
        except (_core.UserError, ValueError) as e:
            self.scores.value = str(e)
            return
        if ev is None:
            self.scores.value = f"frame {f}: not computed or not annotated"
            return
        o = ev.overall

        def pct(v):
            return "n/a" if not np.isfinite(v) else f"{100 * v:.1f} %"

        self.scores.value = (f"frame {f}: precision {pct(o['precision'])}, recall {pct(o['recall'])}"
                             f" (TP {o['tp']}, FP {o['fp']}, FN {o['fn']})")
