"""Reader: a crowdheads scene file (``*.toml``) -> one image layer per camera (+ annotations).

The camera views are lazy dask arrays ``(n_frames, H, W, 3)`` over the scene's frame range
(a frame is decoded only when it is displayed), laid out side by side (see
:mod:`crowdheads_napari._layers`), each named by its camera id.  The scene's annotations
file, if it exists, becomes the ``annotations`` Points layer on the reference view.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from . import _core
from ._layers import Layout, annotations_to_points, lazy_frames, layer_meta, META

__all__ = ["napari_get_reader", "read_scene", "scene_layout", "annotation_layer_data",
           "ANNOTATIONS", "is_scene_file"]

ANNOTATIONS = "annotations"
AXES = ("frame", "y", "x")


def is_scene_file(path) -> bool:
    """True for a ``.toml`` file with a ``[scene]`` table (a cheap check, no validation)."""
    p = Path(path)
    if p.suffix.lower() != ".toml" or not p.is_file():
        return False
    try:
        import tomllib

        with open(p, "rb") as f:
            d = tomllib.load(f)
    except (OSError, ValueError):
        return False
    return isinstance(d.get("scene"), dict)


def napari_get_reader(path):
    """npe2 reader hook: a function that reads ``path`` if it is a scene file, else None."""
    if isinstance(path, (list, tuple)):
        if len(path) != 1:
            return None
        path = path[0]
    if not isinstance(path, (str, Path)) or not is_scene_file(path):
        return None
    return read_scene


def scene_layout(scene, sources: dict) -> Layout:
    """Side-by-side layout of the scene's views (``sources``: camera id -> FrameSource)."""
    idx = _core.frame_indices(scene)
    return Layout.side_by_side({c.id: tuple(sources[c.id].size) for c in scene.cameras},
                               scene.reference, idx.start, idx.step, len(idx))


def annotation_layer_data(df, layout: Layout, scene_path, source=None, rig=None,
                          default_height: float = 1.7) -> tuple:
    """LayerData tuple of an annotations table on the reference view.

    Rows with only ground positions get image positions from ``rig`` (if given); rows that
    still have none are kept in ``metadata["crowdheads"]["hidden"]`` so saving loses nothing.
    """
    if rig is not None and len(df):
        df = _core.fill_positions(df, rig, default_height)
    data, feats, hidden = annotations_to_points(df, layout)
    w = layout.ref.size[0]
    nan_defaults = {"person_id": np.nan, "x": np.nan, "y": np.nan, "z": np.nan,
                    "u0": np.nan, "v0": np.nan, "status": ""}
    kwargs = dict(
        name=ANNOTATIONS, ndim=3, features=feats, feature_defaults=nan_defaults,
        scale=layout.time_scale(layout.reference), translate=layout.time_translate(layout.reference),
        size=max(4.0, 0.015 * w), face_color="#00ffff", border_color="black", border_width=0.1,
        symbol="disc",
        metadata=layer_meta(scene_path, layout, "annotations", layout.reference,
                            source=None if source is None else str(source), hidden=hidden),
    )
    return (data, kwargs, "points")


def read_scene(path):
    """Read a scene file into LayerData tuples (images in scene order, then annotations)."""
    if isinstance(path, (list, tuple)):
        path = path[0]
    scene = _core.load_scene(path)
    sources = {c.id: _core.open_frames(c) for c in scene.cameras}
    layout = scene_layout(scene, sources)
    idx = list(_core.frame_indices(scene))
    out = []
    for c in scene.cameras:
        src = sources[c.id]
        data = lazy_frames(src.read, idx, src.size)
        role = "reference" if c.id == scene.reference else "neighbour"
        out.append((data, dict(name=c.id, rgb=True, axis_labels=AXES, scale=layout.time_scale(c.id),
                               translate=layout.time_translate(c.id), contrast_limits=(0, 255),
                               metadata=layer_meta(scene.path, layout, role, c.id)), "image"))
    ann = getattr(scene, "annotations", None)
    if ann is not None and Path(ann).is_file():
        try:  # a bad annotations file must not keep the videos from opening
            df = _core.read_annotations(ann)
        except _core.UserError as e:
            warnings.warn(f"annotations not loaded: {e}", stacklevel=2)
            return out
        try:
            rig = _core.rig_for_scene(scene)
        except (_core.UserError, ValueError):
            rig = None
        out.append(annotation_layer_data(df, layout, scene.path, ann, rig, scene.heightmap.h_mid))
    return out


def layout_of(layer) -> Layout | None:
    """The :class:`Layout` stored in a plugin layer's metadata (None for other layers)."""
    m = getattr(layer, "metadata", {}).get(META)
    return None if not m or "layout" not in m else Layout.from_dict(m["layout"])
