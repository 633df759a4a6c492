"""Adapters: the only place the plugin calls the crowdheads core.

One small function per core entry point, so that a change of a core API is followed here
and nowhere else.  Nothing here knows napari or Qt; nothing here computes anything the core
could (the plugin holds no algorithm and no file format of its own).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

__all__ = ["load_scene", "open_frames", "frame_indices", "load_rig", "save_rig", "rig_for_scene",
           "read_annotations", "write_annotations", "autosave_annotations", "autosave_path",
           "fill_positions", "write_table", "render_sample", "make_mapper", "solve_heightmap",
           "cost_volume", "label_costs", "track", "evaluate", "evaluation_region", "calibrate",
           "with_params", "reference_rig", "reference_order", "detect_params", "density_region",
           "frame_detections", "UserError"]

from crowdheads.errors import UserError  # noqa: E402  (re-exported for the widgets)


# ------------------------------------------------------------------ scene and frames

def load_scene(path, check_frames: bool = True):
    """:func:`crowdheads.config.load_scene`."""
    from crowdheads.config import load_scene as _load

    return _load(path, check_frames=check_frames)


def open_frames(camera_spec):
    """:func:`crowdheads.frames.open_frames` (a lazy FrameSource, ``read(i)`` RGB uint8)."""
    from crowdheads.frames import open_frames as _open

    return _open(camera_spec)


def frame_indices(scene) -> range:
    """The frame numbers the scene uses (``scene.frames`` applied to the frame count)."""
    return scene.frame_indices()


def with_params(params, **changes):
    """``dataclasses.replace`` of a core parameter dataclass (validated by the core)."""
    changes = {k: v for k, v in changes.items() if hasattr(params, k)}
    return dataclasses.replace(params, **changes)


# ------------------------------------------------------------------ rig

def load_rig(path, reference: str | None = None):
    """:func:`crowdheads.pipeline.load_calibration`: a ``calibration.json`` or a ``cameras.json``."""
    from crowdheads.pipeline import load_calibration

    return load_calibration(path, reference)


def save_rig(rig, path) -> Path:
    """:func:`crowdheads.rig.save_rig` (atomic)."""
    from crowdheads.rig import save_rig as _save

    return _save(rig, path)


def rig_for_scene(scene, path=None):
    """A calibration checked against the scene (:func:`crowdheads.pipeline.resolve_rig`).

    ``path`` defaults to the scene's ``calibration``; None if that is unset or absent.
    """
    p = path if path is not None else getattr(scene, "calibration", None)
    if p is None or (path is None and not Path(p).is_file()):
        return None
    from crowdheads.pipeline import resolve_rig

    return resolve_rig(scene, p)[0]


def calibrate(scene, progress=None):
    """:func:`crowdheads.calibration.calibrate_from_video` -> Rig (``progress(step, fraction)``)."""
    from crowdheads.calibration import calibrate_from_video

    return calibrate_from_video(scene, progress=progress)


# ------------------------------------------------------------------ annotations / tables

def read_annotations(path):
    """:func:`crowdheads.annotations.read_annotations`."""
    from crowdheads.annotations import read_annotations as _read

    return _read(path)


def write_annotations(df, path) -> Path:
    """:func:`crowdheads.annotations.write_annotations` (validated, atomic)."""
    from crowdheads.annotations import write_annotations as _write

    return _write(df, path)


def autosave_annotations(df, path) -> Path:
    """:func:`crowdheads.annotations.autosave_annotations` (sibling file, atomic)."""
    from crowdheads.annotations import autosave_annotations as _auto

    return _auto(df, path)


def autosave_path(path) -> Path:
    """:func:`crowdheads.annotations.autosave_path`."""
    from crowdheads.annotations import autosave_path as _p

    return _p(path)


def fill_positions(df, rig, default_height: float):
    """:func:`crowdheads.annotations.fill_positions` with the rig's reference camera."""
    from crowdheads.annotations import fill_positions as _fill

    return _fill(df, rig.ref.camera, default_height)


def write_table(df, path) -> Path:
    """:func:`crowdheads.io.atomic_write_csv` (detections, tracklets, evaluation tables)."""
    from crowdheads.io import atomic_write_csv

    return atomic_write_csv(path, df)


# ------------------------------------------------------------------ synthetic scenes

def render_sample(preset: str, out, frames: int, size: tuple[int, int], seed: int = 0) -> Path:
    """:func:`crowdheads.synth.render_scene`; returns the scene file it wrote."""
    from crowdheads.synth import render_scene

    res = render_scene(preset, frames=frames, seed=seed, size=size, out=out, progress=False)
    for cand in (res, getattr(res, "scene", None), getattr(res, "path", None),
                 Path(out) / "scene.toml"):
        if isinstance(cand, (str, Path)) and Path(cand).is_file() and str(cand).endswith(".toml"):
            return Path(cand)
    raise UserError(f"{out}: the synthetic renderer wrote no scene.toml")


# ------------------------------------------------------------------ height map

def make_mapper(rig, params, shared=None):
    """:class:`crowdheads.heightmap.HeightMapper` (per-frame caches of descriptors and costs;
    ``shared``: a :func:`descriptor_cache` shared with the mappers of the other references)."""
    from crowdheads.heightmap import HeightMapper

    return HeightMapper(rig, params, shared=shared)


def descriptor_cache():
    """A :class:`crowdheads.heightmap.DescriptorCache` (one frame) for the mappers of every
    reference: each view is described once per frame."""
    from crowdheads.heightmap import DescriptorCache

    return DescriptorCache(frames=1)


def solve_heightmap(mapper, frame: int, images, params, callback=None) -> np.ndarray:
    """Height map (H, W) float32 metres (NaN unknown) of ``frame``; re-runs only BP if cached.

    Parameters
    ----------
    images : callable
        ``images() -> {camera id: (H, W, 3) uint8}``, called only when the mapper has no
        cost volume of this frame.
    params : HeightmapParams
        ``lam, K, K_du, K_vu, bp_iterations`` are used.
    callback : callable(iteration, labels, energy), optional
        Called after each BP iteration (raise in it to stop).
    """
    imgs = None if int(frame) in mapper.cached_frames() else images()
    res = mapper.solve(int(frame), imgs, lam=params.lam, K=params.K, K_vu=params.K_vu,
                       K_du=params.K_du, iterations=params.bp_iterations, callback=callback)
    return np.asarray(res.heights, dtype=np.float32)


def cost_volume(mapper, frame: int):
    """The cached data cost of Eq. (3) of a frame, (H, W, L + 1) float32 (column L = K_du).

    None when the mapper has no cost volume of this frame.
    """
    if int(frame) not in mapper.cached_frames():
        return None
    return mapper.cost_volume(int(frame))


def label_costs(costs, u: int, v: int):
    """``D_p(l)`` at reference pixel ``(u, v)`` of a cost volume (from :func:`cost_volume`).

    Returns
    -------
    (costs, per_neighbour) or None
        ``costs`` (L + 1,) float32: the mean DAISY dissimilarity over the neighbours for each
        height label, then ``K_du`` (unknown); ``per_neighbour`` is empty (the core keeps only
        the mean).  None outside the image.
    """
    if costs is None or not (0 <= int(v) < costs.shape[0] and 0 <= int(u) < costs.shape[1]):
        return None
    return np.array(costs[int(v), int(u)], dtype=np.float32), {}


# ------------------------------------------------------------------ detection / evaluation

def ground_evidence(mapper, frame: int, images):
    """``(G_mean, G_min)`` ground evidence (H, W) of a frame for the detector's body check
    (:func:`crowdheads.detect.body.body_evidence` picks from the pair).

    ``images() -> {camera id: image}`` is called only if the mapper has not cached it.
    """
    try:
        return mapper.ground_cost(int(frame), reduce="both")
    except KeyError:
        return mapper.ground_cost(int(frame), images(), reduce="both")


def detect_params(references: str = "reference", fuse_radius: float | None = None,
                  dense_density: float | None = None):
    """The detector parameters of ``crowdheads detect`` (``DetectParams()``) with the widget's
    ``references`` and, when given, its merge radius (metres) and density switch (people per
    m^2, 0 = off); validated by the core."""
    from crowdheads.detect import DetectParams

    p = dataclasses.replace(DetectParams(), references=references)
    if fuse_radius is not None:
        p = dataclasses.replace(p, fuse_radius=float(fuse_radius))
    if dense_density is not None:
        p = dataclasses.replace(p, dense_density=float(dense_density))
    return p


def density_region(scene, rig, h_max: float):
    """``(polygon, area)`` where the density switch counts detections
    (:func:`crowdheads.detect.density_region`, as ``crowdheads detect``); ``(None, None)``
    (the switch off) when the cameras share no ground and the scene gives no region."""
    from crowdheads.detect import density_region as _density_region

    return _density_region(scene.path, rig, h_max)


def frame_detections(maps, rigs, frame: int, evidence, h_max, h_min, params, region=None,
                     region_area=None):
    """One frame's detections from the height maps of its references (``rigs``: the rig seen
    from each, main first): :func:`crowdheads.detect.frame_detections`, as ``crowdheads detect``
    runs it (detection with the body and guard-band checks, the free-space check and the
    fusion of several references, the crowd-density switch in ``region``)."""
    from crowdheads.detect import frame_detections as _frame_detections

    return _frame_detections(maps, [r.ref for r in rigs], params, frame=int(frame),
                             evidence=evidence, h_max=h_max, h_min=h_min, region=region,
                             region_area=region_area)


def reference_rig(rig, camera: str):
    """The rig with ``camera`` as the reference (:meth:`crowdheads.rig.Rig.with_reference`;
    ``rig`` itself for its own reference)."""
    return rig if camera == rig.reference else rig.with_reference(camera)


def reference_order(rig) -> list:
    """Every camera of the rig, the rig's own reference first, then its neighbours: the order
    of ``FrameProcessor.references`` (``crowdheads detect --references all``)."""
    return [rig.reference] + list(rig.neighbours)


def tracking_params():
    """The library's default tracklet parameters (``TrackingParams()``)."""
    from crowdheads.config import TrackingParams

    return TrackingParams()


def length_threshold(theta_l: int, max_gap: int) -> int:
    """:func:`crowdheads.detect.tracklets.length_threshold`: the length a kept tracklet exceeds."""
    from crowdheads.detect.tracklets import length_threshold as _lt

    return _lt(theta_l, max_gap)


def track(detections, tracking, frames=None):
    """:func:`crowdheads.detect.track` -> (kept detections with track_id, tracklets table)."""
    from crowdheads.detect import track as _track

    return _track(detections, tracking, frames=frames)


def evaluate(detections, annotations, radius: float, space: str = "image", frames=None,
             region=None):
    """:func:`crowdheads.evaluate.evaluate` -> Evaluation (per_frame, overall, matches)."""
    from crowdheads.evaluate import evaluate as _evaluate

    return _evaluate(detections, annotations, radius=radius, region=region, space=space,
                     frames=frames)


def evaluation_region(scene, rig):
    """Ground polygon scored: the scene's ``[evaluation] region``, else the area all cameras see.

    Returns ``(region or None, default radius or None)``.
    """
    from crowdheads.evaluate import load_evaluation_settings, visible_region

    st = load_evaluation_settings(scene.path)
    region = st.region
    if region is None and rig is not None:
        region = visible_region(rig)
        region = region if len(region) >= 3 else None
    return region, st.radius
