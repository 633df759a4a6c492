"""One frame's detections from its height maps, and the crowd-density switch.

:func:`frame_detections` is what ``crowdheads detect`` (``FrameProcessor.detect_maps``) and the
plugin's detection widget run on a frame once its height maps are made: the heads of every
reference's height map (:func:`crowdheads.detect.detect_heads`, steps 1-3 of the paper's
temporal filtering), with several references checked against the other views and fused on the
ground (:func:`crowdheads.detect.fuse_references`); then, when ``DetectParams.dense_density``
is above 0, the frame's crowd density (:func:`crowd_density`, detections per square metre of
the evaluation region) decides whether it is detected again with the dense parameters
(:meth:`crowdheads.detect.DetectParams.dense`: ``dense_ground_G`` and
``dense_free_space_window``).  The switch reads only the detections, never annotations.

Why a switch: on the synthetic scenes (``docs/method.md``) ``ground_G = 0.35`` with
``free_space_window = 4`` raises precision and recall on every dense scene and costs a sparse
one 6.5 points of recall; detections per m^2 of the region are 0.29-0.33 on the dense scenes
and 0.015-0.021 on the sparse ones, and the default ``dense_density = 0.1`` lies between.

The projection of each height map to the ground (:func:`crowdheads.detect.project_heightmap`)
is made once and used by both passes.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..errors import UserError
from ..evaluate import evaluation_region
from ..groundplane import points_in_polygon, polygon_area
from .fuse import fuse_references
from .ground import project_heightmap
from .maxima import DetectParams, detect_heads

__all__ = ["crowd_density", "density_region", "frame_detections"]


def density_region(scene_path, rig, h_max: float) -> tuple:
    """Where the density switch counts detections: the evaluation region.

    Parameters
    ----------
    scene_path : str or Path or None
        Scene file (its ``[evaluation] region`` is used when it has one).
    rig : crowdheads.rig.Rig
        Else the ground every camera sees, feet and ``h_max`` above
        (:func:`crowdheads.evaluate.evaluation_region`).
    h_max : float
        Top of the height range, metres.

    Returns
    -------
    region : (P, 2) float64 array or None
        None when the scene gives no region and the cameras share no ground: the switch
        is then off (detection itself does not need a region).
    area : float or None
        Its area, m^2.
    """
    try:
        region, _ = evaluation_region(scene_path, rig, float(h_max))
    except UserError:
        return None, None
    if region is None or len(region) < 3:
        return None, None
    return np.asarray(region, np.float64), abs(polygon_area(region))


def crowd_density(detections: pd.DataFrame, region: np.ndarray, area: float | None = None) -> float:
    """People per square metre: the detections inside ``region`` over its area.

    Parameters
    ----------
    detections : pandas.DataFrame
        One frame's detections, columns ``x, y`` (metres on the ground).
    region : (P, 2) array
        Ground polygon, metres (the evaluation region,
        :func:`crowdheads.evaluate.evaluation_region`).
    area : float, optional
        Its area in m^2 (computed when not given).

    Returns
    -------
    float
        Detections per m^2; 0 for no detection or a region of no area.

    Examples
    --------
    >>> import numpy as np, pandas as pd
    >>> square = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    >>> det = pd.DataFrame({"x": [1.0, 2.0, 50.0], "y": [1.0, 3.0, 50.0]})
    >>> crowd_density(det, square)     # 2 inside 100 m^2
    0.02
    """
    if area is None:
        area = abs(polygon_area(region))
    if len(detections) == 0 or not area > 0:
        return 0.0
    xy = detections[["x", "y"]].to_numpy(np.float64)
    return float(points_in_polygon(xy, region).sum()) / float(area)


def _detect(points, maps, geoms, params, frame, evidence, h_max, h_min) -> pd.DataFrame:
    tables = [detect_heads(h, g, params, frame=frame, points=pts, ground_evidence=e,
                           h_max=h_max, h_min=h_min)
              for h, g, pts, e in zip(maps, geoms, points, evidence)]
    if len(tables) == 1:
        return tables[0]
    return fuse_references(tables, maps, [g.camera for g in geoms], geoms[0], params)


def frame_detections(maps, geoms, params: DetectParams | None = None, frame: int = 0,
                     evidence=None, h_max: float | None = None, h_min: float | None = None,
                     region: np.ndarray | None = None, region_area: float | None = None
                     ) -> pd.DataFrame:
    """Detections of one frame from the height maps of its reference cameras.

    Parameters
    ----------
    maps : sequence of (H, W) float32 arrays
        Height map of each reference camera (metres, NaN = unknown), the main reference first.
    geoms : sequence of crowdheads.rig.CameraGeometry
        Each reference's camera geometry, same order (``rig.with_reference(r).ref``).
    params : DetectParams, optional
        Detector, fusion and density-switch parameters (default ``DetectParams()``).
    frame : int
        Frame index of the ``frame`` column.
    evidence : sequence, optional
        Each reference's ground evidence for the body check (``(G_mean, G_min)`` pairs, or
        None for no check), same order; default no check.
    h_max, h_min : float, optional
        The height-map range (``HeightmapParams``), as :func:`detect_heads` reads them.
    region : (P, 2) array, optional
        Evaluation region on the ground (metres) of the density switch; with
        ``params.dense_density > 0`` and no region the switch is off.
    region_area : float, optional
        Its area (m^2), computed when not given.

    Returns
    -------
    pandas.DataFrame
        One reference: :data:`crowdheads.detect.DETECTION_COLUMNS`; several:
        :data:`crowdheads.detect.FUSED_COLUMNS` (with ``n_refs``).
    """
    params = params or DetectParams()
    maps, geoms = list(maps), list(geoms)
    if len(maps) != len(geoms) or not maps:
        raise ValueError(f"need one camera geometry per height map, got {len(geoms)} for {len(maps)}")
    evidence = [None] * len(maps) if evidence is None else list(evidence)
    points = [project_heightmap(h, g) for h, g in zip(maps, geoms)]
    args = (points, maps, geoms)
    det = _detect(*args, params, int(frame), evidence, h_max, h_min)
    if (params.dense_density > 0 and region is not None
            and crowd_density(det, region, region_area) >= params.dense_density):
        det = _detect(*args, params.dense(), int(frame), evidence, h_max, h_min)
    return det
