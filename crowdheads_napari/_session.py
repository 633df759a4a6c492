"""Per-viewer state shared by the widgets: the scene, its layout, the rig, the results.

One :class:`Session` per viewer (:func:`session_for`).  It finds the scene from the layers the
reader made (``metadata["crowdheads"]``), keeps the calibrated rig (set by the calibration
widget or read from the scene's calibration file), the height-map mapper with its per-frame
caches, and the results per frame, and tells the widgets when the rig or the results change.
No computation happens here: it only calls :mod:`crowdheads_napari._core`.
"""

from __future__ import annotations

import threading
import weakref
from collections import OrderedDict
from pathlib import Path

import numpy as np
import pandas as pd
from psygnal import Signal

from . import _core
from ._layers import META, Layout

__all__ = ["Session", "session_for", "find_layer", "plugin_layers", "current_frame"]

_SESSIONS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def plugin_layers(viewer, role: str | None = None, camera: str | None = None) -> list:
    """The viewer's layers made by this plugin, optionally of one role / camera."""
    out = []
    for layer in viewer.layers:
        m = layer.metadata.get(META) if isinstance(layer.metadata, dict) else None
        if not m:
            continue
        if role is not None and m.get("role") != role:
            continue
        if camera is not None and m.get("camera") != camera:
            continue
        out.append(layer)
    return out


def find_layer(viewer, role: str, camera: str | None = None):
    """The first plugin layer of ``role`` (and ``camera``), or None."""
    found = plugin_layers(viewer, role, camera)
    return found[0] if found else None


def current_frame(viewer, layout: Layout) -> int:
    """Video frame number shown by the viewer (nearest frame of the scene's range)."""
    t = float(viewer.dims.point[0]) if viewer.dims.ndim >= 3 else float(layout.start)
    k = int(np.clip(np.rint((t - layout.start) / layout.step), 0, max(layout.n_frames - 1, 0)))
    return int(layout.start + k * layout.step)


class Session:
    """State of one viewer (see the module docstring).

    Signals
    -------
    rig_changed(object)
        A new rig (or None).
    results_changed(int)
        New results for a frame (-1: several frames / tracklets).
    """

    rig_changed = Signal(object)
    results_changed = Signal(int)

    def __init__(self, viewer):
        self._viewer = weakref.ref(viewer)
        self._scene = None
        self._scene_path = None
        self._rig = None
        self._rig_checked = False
        self._sources = None
        self._mappers: dict = {}       # reference camera -> HeightMapper
        self._descriptors = None       # their shared DescriptorCache
        self._mapper_key = None
        self._rigs_for, self._rigs = None, {}
        self._lock = threading.RLock()
        self.heightmaps: dict[int, np.ndarray] = {}
        self.detections: dict[int, pd.DataFrame] = {}
        self.tracked: pd.DataFrame | None = None
        self.tracklets: pd.DataFrame | None = None
        # cost volumes (H, W, L+1) of the last frames run (the mapper's cached arrays, no copy)
        self.costs: OrderedDict[int, np.ndarray] = OrderedDict()

    # ---------------------------------------------------------------- scene
    @property
    def viewer(self):
        return self._viewer()

    def _reference_layer(self):
        v = self.viewer
        return None if v is None else find_layer(v, "reference")

    @property
    def scene_path(self) -> Path | None:
        layer = self._reference_layer()
        return None if layer is None else Path(layer.metadata[META]["scene"])

    @property
    def layout(self) -> Layout | None:
        layer = self._reference_layer()
        return None if layer is None else Layout.from_dict(layer.metadata[META]["layout"])

    @property
    def scene(self):
        """The scene of the viewer's reference layer (loaded once), or None."""
        p = self.scene_path
        if p is None:
            return None
        if self._scene is None or self._scene_path != p:
            self.reset()
            self._scene = _core.load_scene(p, check_frames=True)
            self._scene_path = p
        return self._scene

    def require_scene(self):
        s = self.scene
        if s is None:
            raise _core.UserError("no crowdheads scene in the viewer: open a scene file "
                                  "(File > Open, a *.toml scene) or a sample (File > Open Sample)")
        return s

    def reset(self):
        """Forget everything computed (a new scene or a new rig)."""
        with self._lock:
            self._rig, self._rig_checked, self.rig_error = None, False, None
            self._mappers, self._mapper_key = {}, None
            self._rigs_for, self._rigs = None, {}
            self._sources = None
            self.clear_results()

    COSTS_KEPT = 4

    def clear_results(self):
        self.costs.clear()
        self.heightmaps.clear()
        self.detections.clear()
        self.tracked = None
        self.tracklets = None

    def frame(self) -> int:
        lay = self.layout
        return 0 if lay is None else current_frame(self.viewer, lay)

    # ---------------------------------------------------------------- rig
    @property
    def rig(self):
        """The rig: set by :meth:`set_rig`, else the scene's calibration file, else None.

        A calibration file that cannot be used (malformed, or for other cameras) gives None;
        :attr:`rig_error` keeps its message and :meth:`require_rig` raises it.
        """
        if self._rig is None and not self._rig_checked and self.scene is not None:
            self._rig_checked = True
            try:
                self._rig = _core.rig_for_scene(self.scene)
            except (_core.UserError, ValueError) as e:
                self.rig_error = e
        return self._rig

    rig_error = None

    def require_rig(self):
        r = self.rig
        if r is None:
            if self.rig_error is not None:
                raise _core.UserError(f"the scene's calibration cannot be used: {self.rig_error}")
            raise _core.UserError("no calibration: load a calibration file or run the calibration "
                                  "in the Calibration widget")
        return r

    def set_rig(self, rig):
        with self._lock:
            self._rig, self._rig_checked, self.rig_error = rig, True, None
            self._mappers, self._mapper_key = {}, None
            self._rigs_for, self._rigs = None, {}
            self.clear_results()
        self.rig_changed.emit(rig)

    # ---------------------------------------------------------------- computing
    def sources(self) -> dict:
        """FrameSources for computing (separate from the ones the image layers read)."""
        with self._lock:
            if self._sources is None:
                self._sources = {c.id: _core.open_frames(c) for c in self.require_scene().cameras}
            return self._sources

    def images(self, frame: int) -> dict:
        """``{camera id: (H, W, 3) uint8}`` of one frame."""
        with self._lock:
            return {cid: src.read(int(frame)) for cid, src in self.sources().items()}

    def mapper(self, params, reference: str | None = None):
        """The height mapper for the rig and the parameters that need new cost volumes.

        ``reference``: another camera as the reference (multi-reference detection); each
        reference keeps its own mapper and caches.
        """
        rig = self.require_rig()
        key = (id(rig), params.h_min, params.h_max, params.dh, params.head_length,
               params.h_body, params.h_guard)   # the label set; K_du etc. only re-run BP
        ref = rig.reference if reference is None else reference
        with self._lock:
            if self._mapper_key != key:
                self._mappers = {}
                self._mapper_key = key
                self._descriptors = _core.descriptor_cache()   # shared by this key's mappers
            m = self._mappers.get(ref)
            if m is None:
                m = self._mappers[ref] = _core.make_mapper(self.reference_rig(ref), params,
                                                           shared=self._descriptors)
            return m

    def drop_mappers(self, keep_main: bool = True) -> None:
        """Forget the mappers (and their cost-volume caches) of the other references; with
        ``keep_main=False`` the main reference's too."""
        with self._lock:
            main = self._rig.reference if self._rig is not None else None
            self._mappers = {k: v for k, v in self._mappers.items() if keep_main and k == main}

    def reference_rig(self, reference: str):
        """The rig with ``reference`` as the reference camera (cached)."""
        rig = self.require_rig()
        with self._lock:
            if self._rigs_for is not rig:
                self._rigs_for, self._rigs = rig, {}
            r = self._rigs.get(reference)
            if r is None:
                r = self._rigs[reference] = _core.reference_rig(rig, reference)
            return r

    @property
    def has_mapper(self) -> bool:
        return bool(self._mappers)

    def all_detections(self) -> pd.DataFrame:
        """Per-frame detections of every computed frame, concatenated (sorted by frame)."""
        frames = sorted(self.detections)
        if not frames:
            return pd.DataFrame(columns=["frame", "x", "y", "height", "support", "score", "u", "v"])
        return pd.concat([self.detections[f] for f in frames], ignore_index=True)

    def keep_costs(self, frame: int, costs) -> None:
        """Remember a frame's cost volume (the last :attr:`COSTS_KEPT` frames)."""
        if costs is None:
            return
        self.costs[int(frame)] = costs
        self.costs.move_to_end(int(frame))
        while len(self.costs) > self.COSTS_KEPT:
            self.costs.popitem(last=False)

    def costs_of(self, frame: int):
        """The cost volume of ``frame`` if it is one of the last frames computed, else None."""
        return self.costs.get(int(frame))

    def shown_detections(self) -> pd.DataFrame:
        """The tracklet-filtered detections after a multi-frame run, else all detections."""
        return self.tracked if self.tracked is not None else self.all_detections()


def session_for(viewer) -> Session:
    """The :class:`Session` of ``viewer`` (created on first use)."""
    viewer = getattr(viewer, "__wrapped__", viewer)  # napari's PublicOnlyProxy
    s = _SESSIONS.get(viewer)
    if s is None:
        s = Session(viewer)
        _SESSIONS[viewer] = s
    return s
