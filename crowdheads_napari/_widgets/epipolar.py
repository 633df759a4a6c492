"""Epipolar inspector: click a reference pixel, see its epipolar segments and its data cost.

A click on the reference view (pan/zoom mode, no drag) draws, in every neighbour view, the
epipolar segment ``[H^{h_min} p, H^{h_max} p]`` of the clicked pixel ``p`` with ticks at a few
heights (one Shapes layer ``epipolar <camera>`` per neighbour), and plots the DAISY
dissimilarity ``D_p(l)`` along the segment (paper Fig. 3 (d)) from the cached cost volume of
the current frame, with the label chosen by BP marked.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import napari  # noqa: F401  (resolves the viewer annotation napari injects)
from magicgui.widgets import CheckBox, Container, Label, SpinBox

from .. import _core
from .._layers import epipolar_shapes, layer_meta
from .._session import session_for
from ._common import ViewerRef, notify_error, upsert_layer

__all__ = ["EpipolarWidget"]

CLICK_LAYER = "epipolar pixel"


def _layer_name(cid: str) -> str:
    return f"epipolar {cid}"


class EpipolarWidget(ViewerRef, Container):
    """The epipolar inspector (see the module docstring)."""

    def __init__(self, viewer: napari.viewer.Viewer):
        self._set_viewer(viewer)
        self.session = session_for(viewer)
        self.active = CheckBox(value=True, text="inspect on click (reference view)")
        self.n_ticks = SpinBox(value=5, min=2, max=25, label="ticks")
        self.info = Label(value="click a pixel of the reference view")
        super().__init__(widgets=[self.active, self.n_ticks, self.info], labels=False)
        self.last = None  # (u, v) of the last inspected pixel
        self.segments: dict = {}
        self._make_plot()
        self.viewer.mouse_drag_callbacks.append(self._on_mouse)
        self.session.results_changed.connect(self._on_results)
        self.viewer.dims.events.current_step.connect(lambda e: self._on_results(-1))

    # ------------------------------------------------------------------ plot
    def _make_plot(self):
        from matplotlib.backends.backend_qtagg import FigureCanvasQTAgg
        from matplotlib.figure import Figure

        self.figure = Figure(figsize=(3.5, 2.4), tight_layout=True)
        self.canvas = FigureCanvasQTAgg(self.figure)
        self.canvas.setMinimumHeight(180)
        self.axes = self.figure.add_subplot(111)
        self.native.layout().addWidget(self.canvas)
        self._plot(None)

    def _plot(self, costs, chosen=None, params=None):
        ax = self.axes
        ax.clear()
        ax.set_xlabel("height (m)")
        ax.set_ylabel("DAISY dissimilarity")
        if costs is None:
            ax.text(0.5, 0.5, "run detection on this frame\n(Detection widget) to see\nthe data cost",
                    ha="center", va="center", transform=ax.transAxes, fontsize=8)
        else:
            total, per = costs
            h = params.heights
            for cid, c in (per or {}).items():
                ax.plot(h, np.asarray(c)[: len(h)], lw=1, alpha=0.6, label=cid)
            ax.plot(h, np.asarray(total)[: len(h)], "k-", lw=2, label="mean")
            ax.axhline(float(np.asarray(total)[-1]), color="grey", ls="--", lw=1, label="K_du")
            if chosen is not None and np.isfinite(chosen):
                ax.axvline(float(chosen), color="red", lw=1.5, label=f"BP: {chosen:.3f} m")
            else:
                ax.set_title("BP: unknown", fontsize=8)
            ax.legend(fontsize=6, loc="best")
        self.canvas.draw_idle()

    # ------------------------------------------------------------------ events
    def _on_mouse(self, viewer, event):
        if not self.active.value or event.type != "mouse_press" or event.button != 1:
            return
        layer = viewer.layers.selection.active
        if layer is not None and getattr(layer, "mode", "pan_zoom") not in ("pan_zoom", "select"):
            return  # the user is drawing / adding points
        pos = np.asarray(event.position, dtype=float)
        dragged = False
        yield
        while event.type == "mouse_move":
            dragged = True
            yield
        if not dragged:
            self.inspect_world(pos)

    def _on_results(self, frame):
        if self.last is not None:
            self._update_plot(*self.last)

    # ------------------------------------------------------------------ API
    def inspect_world(self, position):
        """Inspect the reference pixel under a world position ``(..., row, col)``.

        Returns the segments (see :meth:`inspect`) or None if the position is not on the
        reference view.
        """
        lay = self.session.layout
        if lay is None:
            return None
        r, c = float(position[-2]), float(position[-1])
        if lay.view_at((r, c)) != lay.reference:
            return None
        off = lay.ref.offset
        return self.inspect(c - off[1], r - off[0])

    def inspect(self, u: float, v: float) -> dict:
        """Draw the epipolar segments of reference pixel ``(u, v)``; returns them.

        Returns
        -------
        dict of str -> (p_min, p_max)
            Per neighbour, the segment end points ``(x, y)`` in its pixels.
        """
        try:
            scene = self.session.require_scene()
            rig = self.session.require_rig()
        except _core.UserError as e:
            notify_error(e, self.info)
            return {}
        lay = self.session.layout
        hp = scene.heightmap
        x = np.array([[float(u), float(v)]])
        heights = np.linspace(hp.h_min, hp.h_max, int(self.n_ticks.value))
        self.segments = {}
        for j in rig.neighbours:
            if j not in lay.views:
                continue
            p_min, p_max = rig.epipolar_segment(j, x, hp.h_min, hp.h_max)
            from crowdheads.camera import apply_homography

            ticks = {float(h): apply_homography(rig.H(j, float(h)), x)[0] for h in heights}
            lines, labels = epipolar_shapes(p_min[0], p_max[0], ticks,
                                            tick_len=0.012 * lay.views[j].size[0])
            self.segments[j] = (p_min[0], p_max[0])
            # text only at the ends (h_min, h_max); one label for a short segment
            text = [""] * len(labels)
            if np.hypot(*(p_max[0] - p_min[0])) > 0.15 * lay.views[j].size[0]:
                text[1], text[-1] = labels[1], labels[-1]
            else:
                text[1] = f"{hp.h_min:.2f}-{hp.h_max:.2f} m"
            feats = pd.DataFrame({"label": text})
            colors = ["yellow"] + ["orange"] * (len(lines) - 1)
            upsert_layer(self.viewer, _layer_name(j), "shapes", lines,
                         layer_meta(scene.path, lay, "epipolar", j),
                         shape_type="line", edge_color=colors,
                         edge_width=max(1.0, 0.004 * lay.views[j].size[0]),
                         translate=lay.translate2d(j), features=feats,
                         text={"string": "{label}", "size": 8, "color": "orange",
                               "anchor": "upper_left"})
        upsert_layer(self.viewer, CLICK_LAYER, "points", np.array([[float(v), float(u)]]),
                     layer_meta(scene.path, lay, "epipolar-pixel", lay.reference),
                     translate=lay.translate2d(lay.reference), symbol="cross",
                     size=max(6.0, 0.03 * lay.ref.size[0]), face_color="yellow",
                     border_color="yellow")
        self.last = (float(u), float(v))
        self.info.value = (f"pixel ({u:.0f}, {v:.0f}): segment {hp.h_min:.2f}-{hp.h_max:.2f} m "
                           f"in {', '.join(self.segments)}")
        self._update_plot(u, v)
        return self.segments

    def _update_plot(self, u, v):
        scene = self.session.scene
        costs = None
        chosen = None
        if scene is not None:
            frame = self.session.frame()
            costs = _core.label_costs(self.session.costs_of(frame), int(round(u)), int(round(v)))
            hm = self.session.heightmaps.get(frame)
            if hm is not None and 0 <= int(round(v)) < hm.shape[0] and 0 <= int(round(u)) < hm.shape[1]:
                chosen = float(hm[int(round(v)), int(round(u))])
        self.plotted = costs
        self._plot(costs, chosen, scene.heightmap if scene is not None else None)
