"""Shared widget helpers: background work with a progress bar, layer updates, messages."""

from __future__ import annotations

import traceback

from magicgui.widgets import Label, ProgressBar, PushButton

from .._layers import META

__all__ = ["Runner", "upsert_layer", "remove_layer", "notify_error", "Cancelled"]


class Cancelled(Exception):
    """Raised inside a worker's progress callback when the user pressed Cancel."""


def notify_error(exc: BaseException, status: Label | None = None):
    """Show an error: a user mistake as its message, anything else with its type."""
    from crowdheads.errors import UserError

    msg = str(exc) if isinstance(exc, UserError) else f"{type(exc).__name__}: {exc}"
    if status is not None:
        status.value = msg
    try:
        from napari.utils.notifications import show_error

        show_error(msg)
    except Exception:  # pragma: no cover - notifications are best effort
        pass
    if not isinstance(exc, UserError):
        traceback.print_exception(type(exc), exc, exc.__traceback__)


def scene_or_status(session, status: Label):
    """The session's scene, or None after saying why on ``status`` (an error, or no scene yet)."""
    from .. import _core

    try:
        scene = session.scene
    except _core.UserError as e:
        notify_error(e, status)
        return None
    if scene is None:
        status.value = "open a scene first"
    return scene


class Runner:
    """Runs one generator function at a time in a napari worker thread.

    The generator yields ``(done, total, message, payload)``; ``on_yield(payload)`` runs in
    the GUI thread for each, ``on_done(result)`` with the generator's return value.  Cancel
    quits the worker at its next yield (``on_done`` is not called then).  Between yields the
    work may set :attr:`sub` (0..1, progress within the current item, e.g. BP iterations)
    from its thread; the bar shows it (polled by a GUI timer).
    """

    STEPS = 100  # bar steps per item

    def __init__(self, progress: ProgressBar, status: Label, cancel: PushButton | None = None):
        from qtpy.QtCore import QTimer

        self.progress, self.status, self.cancel_button = progress, status, cancel
        self.worker = None
        self.cancelled = False
        self.sub = 0.0
        self._done, self._total = 0, 1
        self._poll = QTimer(progress.native)
        self._poll.setInterval(100)
        self._poll.timeout.connect(self._show)
        if cancel is not None:
            cancel.changed.connect(lambda *a: self.cancel())
            cancel.enabled = False

    @property
    def busy(self) -> bool:
        return self.worker is not None

    def start(self, gen_fn, *args, on_yield=None, on_done=None, on_finish=None, **kwargs):
        """Start ``gen_fn(*args, **kwargs)`` in a worker (refused while one runs: returns None)."""
        from napari.qt.threading import create_worker

        if self.worker is not None:
            return None
        self.cancelled = False
        worker = create_worker(gen_fn, *args, _start_thread=False, _ignore_errors=True, **kwargs)

        def _yielded(item):
            done, total, message, payload = item
            self._done, self._total, self.sub = int(done), max(int(total), 1), 0.0
            self._show()
            if message:
                self.status.value = message
            if on_yield is not None and payload is not None and not self.cancelled:
                on_yield(payload)

        def _returned(result):
            if on_done is not None and not self.cancelled:
                on_done(result)

        def _errored(exc):
            if isinstance(exc, Cancelled):
                self.status.value = "cancelled"
            else:
                notify_error(exc, self.status)

        def _finished():
            self.worker = None
            self._poll.stop()
            if self.cancel_button is not None:
                self.cancel_button.enabled = False
            if self.cancelled:
                self.status.value = "cancelled"
            if on_finish is not None:
                on_finish()

        worker.yielded.connect(_yielded)
        worker.returned.connect(_returned)
        worker.errored.connect(_errored)
        worker.finished.connect(_finished)
        self.worker = worker
        self._done, self._total, self.sub = 0, 1, 0.0
        self._show()
        self._poll.start()
        if self.cancel_button is not None:
            self.cancel_button.enabled = True
        worker.start()
        return worker

    def _show(self):
        total = max(self._total, 1)
        sub = min(max(float(self.sub), 0.0), 1.0) if self._done < total else 0.0
        self.progress.max = total * self.STEPS
        self.progress.value = min(int((self._done + sub) * self.STEPS), total * self.STEPS)

    def cancel(self):
        if self.worker is not None:
            self.cancelled = True
            self.worker.quit()

    def check(self):
        """Call from inside the work (e.g. a core progress callback): raises when cancelled."""
        if self.cancelled:
            raise Cancelled()


def remove_layer(viewer, name: str):
    if name in viewer.layers:
        viewer.layers.remove(name)


def upsert_layer(viewer, name: str, kind: str, data, meta: dict, **kwargs):
    """Update the layer ``name`` in place if it exists with the same kind, else add it.

    ``kind`` is ``"image"``, ``"points"``, ``"shapes"`` or ``"tracks"``.  The active layer (e.g.
    the annotations being edited) stays active.
    """
    active = viewer.layers.selection.active
    layer = viewer.layers[name] if name in viewer.layers else None
    if layer is not None and layer._type_string != kind:
        viewer.layers.remove(layer)
        layer = None
    if layer is not None and kind in ("image", "points", "tracks"):
        if kind == "points":
            feats = kwargs.get("features")
            layer.data = data
            if feats is not None:
                layer.features = feats
            for k in ("face_color", "border_color"):
                if k in kwargs and len(data):
                    setattr(layer, k, kwargs[k])
        elif kind == "tracks":
            if len(data):
                layer.data = data
                layer.visible = True
            else:
                layer.visible = False
        else:
            layer.data = data
        layer.metadata = meta
    else:
        if layer is not None:
            viewer.layers.remove(layer)
        if kind == "tracks" and len(data) == 0:
            return None
        add = getattr(viewer, f"add_{kind}")
        layer = add(data, name=name, metadata=meta, **kwargs)
    if active is not None and active in viewer.layers:
        viewer.layers.selection.active = active
    return layer


def is_plugin_layer(layer) -> bool:
    return isinstance(getattr(layer, "metadata", None), dict) and META in layer.metadata


class ViewerRef:
    """Mixin: keeps the viewer as a weak reference (widgets must not keep a closed viewer alive)."""

    def _set_viewer(self, viewer):
        import weakref

        self._viewer_ref = weakref.ref(unwrap_viewer(viewer))

    @property
    def viewer(self):
        v = self._viewer_ref()
        if v is None:
            raise RuntimeError("the viewer of this widget was closed")
        return v


def unwrap_viewer(viewer):
    """The real viewer behind napari's ``PublicOnlyProxy`` (a proxy dies with the call)."""
    return getattr(viewer, "__wrapped__", viewer)
