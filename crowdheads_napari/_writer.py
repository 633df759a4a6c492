"""Writers: the annotations Points layer -> annotations CSV; detections Points -> CSV.

Both go through the core's atomic writers (a failed save never damages the previous file).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from . import _core
from ._layers import META, Layout, points_to_annotations

__all__ = ["write_points", "annotations_table", "detections_table", "save_annotations"]


def _meta(attributes: dict) -> dict:
    return (attributes.get("metadata") or {}).get(META) or {}


def _layout(attributes: dict, data: np.ndarray) -> Layout:
    m = _meta(attributes)
    if "layout" in m:
        return Layout.from_dict(m["layout"])
    # a Points layer not made by the plugin: time = frame number (if 3D), no offset
    return Layout({}, "", 0, 1, 0)


def annotations_table(data, attributes: dict, rig=None, default_height: float = 1.7) -> pd.DataFrame:
    """Annotations table of a Points layer (``data`` (N, 3) or (N, 2), ``attributes`` its state).

    ``attributes`` holds ``features`` and ``metadata`` (``layer._get_state()`` or the dict
    napari gives a writer).  Ground positions of moved / new points are filled from ``rig``
    when one is given.
    """
    data = np.asarray(data, dtype=np.float64)
    if data.ndim == 2 and data.shape[1] == 2:
        data = np.column_stack([np.zeros(len(data)), data])
    m = _meta(attributes)
    feats = attributes.get("features")
    feats = None if feats is None else pd.DataFrame(feats)
    df = points_to_annotations(data, feats, _layout(attributes, data), m.get("hidden"))
    if rig is not None and len(df):
        df = _core.fill_positions(df, rig, default_height)
    return df


def detections_table(data, attributes: dict) -> pd.DataFrame:
    """Detections table of a detections Points layer (columns of the core, u, v from the data)."""
    data = np.asarray(data, dtype=np.float64).reshape(-1, 3)
    feats = pd.DataFrame(attributes.get("features", {})).reset_index(drop=True)
    feats = feats.drop(columns=[c for c in ("status",) if c in feats.columns])
    lay = _layout(attributes, data)
    if "frame" not in feats.columns or len(feats) != len(data):
        feats = pd.DataFrame({"frame": lay.frame_of(data[:, 0])})
    feats["u"] = data[:, 2]
    feats["v"] = data[:, 1]
    cols = [c for c in ("frame", "x", "y", "height", "support", "score", "u", "v", "track_id")
            if c in feats.columns]
    return feats[cols + [c for c in feats.columns if c not in cols]]


def _rig_of(attributes: dict):
    scene_path = _meta(attributes).get("scene")
    if not scene_path:
        return None, 1.7
    try:
        scene = _core.load_scene(scene_path, check_frames=False)
        return _core.rig_for_scene(scene), scene.heightmap.h_mid
    except (_core.UserError, ValueError, OSError):
        return None, 1.7


def save_annotations(path, data, attributes: dict, rig=None, default_height=None) -> Path:
    """Write a Points layer's annotations atomically to ``path`` (the annotations CSV)."""
    if rig is None:
        rig, h = _rig_of(attributes)
        default_height = h if default_height is None else default_height
    df = annotations_table(data, attributes, rig, 1.7 if default_height is None else default_height)
    return _core.write_annotations(df, path)


def write_points(path: str, data, attributes: dict) -> list[str]:
    """npe2 single-layer writer for Points layers to ``.csv``.

    A detections layer of the plugin (``metadata["crowdheads"]["role"] == "detections"``)
    is written as the detections table; any other Points layer as annotations.
    """
    path = str(path)
    if not path.lower().endswith(".csv"):
        path += ".csv"
    if _meta(attributes).get("role") == "detections":
        _core.write_table(detections_table(data, attributes), path)
    else:
        save_annotations(path, data, attributes)
    return [path]
