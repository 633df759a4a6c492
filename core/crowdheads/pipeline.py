"""Per-frame orchestration: frames -> height map -> detections; resumable batch runs.

One frame is processed by :class:`FrameProcessor` (the three images of the rig -> the height
map of the reference view -> :func:`crowdheads.detect.detect_heads`; with
``DetectParams.references = "all"`` once per camera as the reference, fused by
:func:`crowdheads.detect.fuse.fuse_detections`).  :func:`run_detect` runs
it over a range of frames and then links the tracklets (they need all frames, so they are
computed after the per-frame work):

Output folder ``OUT`` (a user-facing contract)
    ``detections.csv``   frame, x, y, height, support, score, u, v, track_id: the detections
                         kept by the tracklet filter (``theta_l = 0`` keeps all);
    ``tracklets.csv``    track_id, frame, x, y, height;
    ``run.json``         parameters, frames, versions, timings, counts;
    ``frames/NNNNNN.csv``  per-frame detections (before tracking; ``n_refs`` too with
                         several references), written atomically as each
                         frame finishes; ``frames/key.json`` identifies the per-frame
                         parameters they were computed with;
    ``heightmaps/NNNNNN.npy``  with ``save_heightmaps``: float32 metres, NaN = unknown;
    ``tracklets_mot.txt`` and ``wildtrack/<frame:08d>.json`` on request
                         (:mod:`crowdheads.detect.export`).

Resuming
    A frame whose ``frames/NNNNNN.csv`` exists (and its height map, when asked for) is not
    computed again, provided ``frames/key.json`` matches the current per-frame parameters
    (height-map and detector parameters, the calibration, the frame sources and their lens
    distortion, the crowdheads version; not the contents of the frame files); otherwise the
    run stops with an error unless ``overwrite`` is set.  The tracking parameters and the
    frame range are not part of the key: tracklets are always relinked from the per-frame
    files, so changing ``theta_l`` or extending the range reuses every finished frame.  The
    final tables are built from the per-frame files in every run, so a run killed at any
    point and started again ends with the same files as an uninterrupted one (``run.json``
    differs only in its timings).

Parallel runs (``dask.distributed``, the optional extra ``crowdheads[dask]``)
    ``workers=N`` starts a ``LocalCluster`` of N single-threaded workers (worker processes by
    default; ``processes=False`` runs them as threads of this process, as the tests do);
    ``scheduler=ADDRESS`` uses a running cluster, whose workers must see the scene's frame
    files and the calibration at the same paths.  Workers only compute: they return each
    frame's table (and height map) and this process writes the files, so results are
    identical to a serial run.  Each worker keeps one :class:`FrameProcessor` (scene, rig,
    DAISY/BP state) per worker thread; on a local cluster each task runs its numba kernels
    with ``cpu_count // N`` threads.  ``processes=False`` needs a thread-safe numba threading
    layer (``omp`` or ``tbb``; ``workqueue`` is not).
"""

from __future__ import annotations

import dataclasses
import hashlib
import io as _io
import json
import os
import platform
import sys
import threading
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from . import __version__
from .detect import (FUSED_COLUMNS, DetectParams, crowd_density, density_region, detect_heads,
                     empty_detections, empty_fused, frame_detections, length_threshold, track)
from .detect.maxima import DETECTION_COLUMNS
from .detect.tracklets import TRACKLET_COLUMNS
from .errors import UserError
from .io import atomic_save_npy, atomic_write_csv, atomic_write_json, ensure_folder, folder_lock
from .rig import check_rig_matches_scene

__all__ = ["RUN_FORMAT", "FrameSpec", "FrameResult", "FrameProcessor", "HeightmapEstimator",
           "load_calibration", "resolve_rig", "frame_indices", "process_frame", "run_detect",
           "RunSummary", "read_frame_table", "versions", "dask_client", "run_sweep", "SweepResult",
           "prepare_annotations", "plot_sweep", "sweep_markdown", "processed_frames", "frame_file_ok"]

RUN_FORMAT = "crowdheads-run"
OUTPUT_COLUMNS = DETECTION_COLUMNS + ["track_id"]


# --------------------------------------------------------------------------- calibration

def load_calibration(path, reference: str | None = None):
    """A :class:`crowdheads.rig.Rig` from ``calibration.json`` or a ``cameras.json``.

    A ``cameras.json`` (format ``crowdheads-cameras``, e.g. a synthetic scene's
    ``gt/cameras.json``: known cameras) is turned into a rig with
    :func:`crowdheads.rig.rig_from_cameras`; ``reference`` defaults to the file's.
    """
    from .rig import RigFileError, load_cameras_json, load_rig, rig_from_cameras

    path = Path(path)
    try:
        fmt = json.loads(path.read_text()).get("format")
    except FileNotFoundError:
        raise UserError(f"{path}: calibration file not found (run `crowdheads calibrate` or give "
                        "--calibration)") from None
    except (OSError, ValueError, AttributeError):
        fmt = None  # let load_rig produce the precise message
    if fmt == "crowdheads-cameras":
        cams, ref = load_cameras_json(path)
        ref = reference or ref
        if ref not in cams:
            raise RigFileError(f"{path}: reference camera {ref!r} is not one of {sorted(cams)}")
        return rig_from_cameras(cams, ref, source="known")
    return load_rig(path)


def resolve_rig(scene, calibration=None):
    """``(rig, path)``: the calibration given, else the scene's; checked against the scene.

    Raises
    ------
    UserError
        No calibration, or cameras / reference / image sizes that do not fit the scene.
    """
    path = Path(calibration) if calibration is not None else scene.calibration
    if path is None:
        raise UserError(f"{scene.path}: no calibration: give --calibration calibration.json or set "
                        "[scene] calibration (run `crowdheads calibrate` to make one)")
    rig = load_calibration(path, scene.reference)
    check_rig_matches_scene(rig, scene, path)
    return rig, Path(path).resolve()


def frame_indices(scene, frames=None) -> list[int]:
    """Frame indices to process: ``frames`` (``"A:B[:S]"``, a FrameRange, or indices) or the scene's."""
    from .config import FrameRange, ParameterError

    if frames is None:
        return list(scene.frame_indices())
    if isinstance(frames, str):
        frames = FrameRange.parse(frames)
    if isinstance(frames, FrameRange):
        n = scene.n_frames
        try:
            return list(frames.indices(n) if n is not None else range(frames.start, frames.stop, frames.step))
        except ParameterError as e:
            raise UserError(f"--frames {frames}: {e.detail} ({scene.path})") from None
    return sorted(int(i) for i in frames)


# --------------------------------------------------------------------------- height maps

class HeightmapEstimator:
    """The one place that calls :mod:`crowdheads.heightmap` (adapt here if its API changes).

    ``solve(key, images, params)`` returns the height map (H, W) float32 metres, NaN =
    unknown.  The descriptors and cost volume of the last ``cache_size`` frames are kept by
    the underlying mapper, so solving the same ``key`` again with another ``lam`` / ``K`` /
    ``K_vu`` / ``bp_iterations`` / ``contrast_sigma`` / ``K_min`` re-runs only BP (what the
    sweep relies on).
    """

    def __init__(self, rig, params, cache_size: int = 1, shared=None):
        from .heightmap import HeightMapper

        self.rig, self.params = rig, params
        self._mapper = HeightMapper(rig, params, cache_frames=cache_size, shared=shared)

    def solve(self, key, images: dict, params=None) -> np.ndarray:
        p = params or self.params
        res = self._mapper.solve(key, images, lam=p.lam, K=p.K, K_vu=p.K_vu, K_du=p.K_du,
                                 iterations=p.bp_iterations,
                                 ground_margin=getattr(p, "ground_margin", None),
                                 contrast_sigma=getattr(p, "contrast_sigma", None),
                                 K_min=getattr(p, "K_min", None))
        return np.asarray(res.heights, dtype=np.float32)

    def ground_evidence(self, key, images: dict | None = None, reduce: str = "mean") -> np.ndarray:
        """Ground evidence (H, W) float32 of the frame (cached with its cost volume): ``G_p``
        (``reduce = "mean"``), the best neighbour's ``G_p^min`` (``"min"``) or both
        (``"both"``, a pair)."""
        return self._mapper.ground_cost(key, images, reduce=reduce)


# --------------------------------------------------------------------------- one frame

@dataclass(frozen=True)
class FrameSpec:
    """Everything needed to process frames, small and picklable (sent to Dask workers).

    ``estimator`` (tests / experiments only): a picklable callable
    ``(rig, scene, index, images, heightmap_params) -> (H, W) float32`` used instead of
    :class:`HeightmapEstimator`.
    """

    scene_path: str
    calibration_path: str
    heightmap: object
    detect: DetectParams = field(default_factory=DetectParams)
    keep_heights: bool = False
    estimator: object = None


@dataclass
class FrameResult:
    """Result of one frame: detections (DETECTION_COLUMNS, and ``n_refs`` with several
    references), height map of the main reference or None, seconds."""

    index: int
    detections: pd.DataFrame
    heights: np.ndarray | None
    seconds: float


class FrameProcessor:
    """Process single frames of one scene with one rig and one set of parameters.

    With ``detect.references = "all"`` every camera in turn is the reference
    (:meth:`crowdheads.rig.Rig.with_reference`, one estimator and cache each) and the
    detections are fused (:func:`crowdheads.detect.fuse.fuse_detections`, an ``n_refs``
    column); the height map kept is the main reference's.  The estimators share one
    :class:`crowdheads.heightmap.DescriptorCache`, so each view is described once per frame.
    """

    def __init__(self, spec: FrameSpec, scene=None, rig=None):
        from .config import load_scene

        self.spec = spec
        self.scene = scene if scene is not None else load_scene(spec.scene_path, check_frames=False)
        self.rig = rig if rig is not None else load_calibration(spec.calibration_path, self.scene.reference)
        self._estimators: dict = {}
        self._rigs = {self.rig.reference: self.rig}
        self.shared_descriptors = None    # DescriptorCache shared by the references' estimators
        self._region = None               # (evaluation region, its area), see region()
        self._warned_region = False

    @property
    def references(self) -> list[str]:
        """Reference cameras used per frame, the main one first."""
        if self.spec.detect.references == "all":
            return [self.rig.reference] + self.rig.neighbours
        return [self.rig.reference]

    def _rig(self, ref: str | None):
        ref = ref or self.rig.reference
        if ref not in self._rigs:
            self._rigs[ref] = self.rig.with_reference(ref)
        return self._rigs[ref]

    def _estimator(self, ref: str | None) -> HeightmapEstimator:
        rig = self._rig(ref)
        est = self._estimators.get(rig.reference)
        if est is None:
            if self.shared_descriptors is None and len(self.references) > 1:
                from .heightmap import DescriptorCache

                self.shared_descriptors = DescriptorCache(frames=1)
            est = self._estimators[rig.reference] = HeightmapEstimator(
                rig, self.spec.heightmap, shared=self.shared_descriptors)
        return est

    def heights(self, index: int, images: dict | None = None, params=None, ref: str | None = None
                ) -> np.ndarray:
        """Height map (H, W) float32 of frame ``index`` (``params``: height-map overrides;
        ``ref``: the reference camera, default the rig's)."""
        from .frames import read_rig_frame

        params = params or self.spec.heightmap
        if images is None:
            images = read_rig_frame(self.scene, index)
        if self.spec.estimator is not None:
            return np.asarray(self.spec.estimator(self._rig(ref), self.scene, index, images, params),
                              np.float32)
        return self._estimator(ref).solve(index, images, params)

    def ground_evidence(self, index: int, images: dict | None = None, ref: str | None = None
                        ) -> tuple | None:
        """``(G_mean, G_min)`` ground evidence of the frame for the detector's body check
        (:func:`crowdheads.detect.body.body_evidence`; None: no check).

        None when the check is off (``max_ground_seen >= 1``) or a custom ``estimator``
        makes the height maps.
        """
        if self.spec.detect.max_ground_seen >= 1.0 or self.spec.estimator is not None:
            return None
        from .frames import read_rig_frame

        est = self._estimator(ref)
        try:
            return est.ground_evidence(index, reduce="both")
        except KeyError:       # not cached (ground evidence off in the height map)
            return est.ground_evidence(index, images if images is not None
                                       else read_rig_frame(self.scene, index), reduce="both")

    def detections(self, index: int, heights: np.ndarray, images: dict | None = None,
                   ref: str | None = None) -> pd.DataFrame:
        """Detections of one reference's height map alone (no fusion, no density switch:
        :meth:`detect_maps` makes a frame's)."""
        return detect_heads(heights, self._rig(ref).ref, self.spec.detect, frame=index,
                            ground_evidence=self.ground_evidence(index, images, ref),
                            h_max=float(self.spec.heightmap.h_max),
                            h_min=float(self.spec.heightmap.h_min))

    def detect_maps(self, index: int, maps: list, evidence: list, params=None) -> pd.DataFrame:
        """Detections of one frame from the height maps and ground evidence of
        :attr:`references` (same order, as :meth:`frame_maps` gives them, or dumped ones:
        ``benchmarks/bench_detect_params.py``): the main reference's, or every reference's
        fused (with an ``n_refs`` column); :func:`crowdheads.detect.frame_detections`, with
        the density switch (``DetectParams.dense_density``) measured in the evaluation
        region (:meth:`region`).  ``params``: the :class:`crowdheads.detect.DetectParams`,
        default the spec's."""
        p = params or self.spec.detect
        region, area = self.region() if p.dense_density > 0 else (None, None)
        if p.dense_density > 0 and region is None and not self._warned_region:
            self._warned_region = True
            warnings.warn(f"{self.scene.path}: the cameras share no ground and the scene gives no "
                          "[evaluation] region, so the crowd-density switch (dense_density) is off; "
                          "give [evaluation] region to use it", stacklevel=2)
        geoms = [self._rig(None if k == 0 else r).ref for k, r in enumerate(self.references)]
        return frame_detections(maps, geoms, p, frame=index, evidence=evidence,
                                h_max=float(self.spec.heightmap.h_max),
                                h_min=float(self.spec.heightmap.h_min),
                                region=region, region_area=area)

    def region(self) -> tuple:
        """``(polygon (P, 2), area m^2)`` of the evaluation region, where the density switch
        counts detections (:func:`crowdheads.detect.density_region`: the scene's
        ``[evaluation] region``, else the ground all cameras see; ``(None, None)`` when
        there is none)."""
        if self._region is None:
            self._region = density_region(self.scene.path, self.rig, float(self.spec.heightmap.h_max))
        return self._region

    def crowd_density(self, detections: pd.DataFrame) -> float:
        """People per square metre of one frame's detections in the evaluation region
        (:func:`crowdheads.detect.crowd_density` in :meth:`region`)."""
        region, area = self.region()
        return 0.0 if region is None else crowd_density(detections, region, area)

    def frame_maps(self, index: int, images: dict, params=None) -> tuple[list, list]:
        """``(height maps, ground evidence)`` of one frame, one of each per reference of
        :attr:`references` (the main one first): what :meth:`detect_maps` reads."""
        maps, evidence = [], []
        for k, r in enumerate(self.references):
            ref = None if k == 0 else r
            maps.append(self.heights(index, images, params, ref=ref))
            evidence.append(self.ground_evidence(index, images, ref))
        return maps, evidence

    def detect_frame(self, index: int, images: dict, params=None) -> tuple[pd.DataFrame, np.ndarray]:
        """``(detections, height map of the main reference)`` of one frame: one reference,
        or every reference fused (with an ``n_refs`` column)."""
        maps, evidence = self.frame_maps(index, images, params)
        return self.detect_maps(index, maps, evidence), maps[0]

    def process(self, index: int) -> FrameResult:
        from .frames import read_rig_frame

        t0 = time.perf_counter()
        images = read_rig_frame(self.scene, index)
        det, h = self.detect_frame(index, images)
        return FrameResult(int(index), det, h if self.spec.keep_heights else None,
                           time.perf_counter() - t0)


_LOCAL = threading.local()


def process_frame(spec: FrameSpec, index: int, threads: int | None = None) -> FrameResult:
    """Process one frame with this thread's :class:`FrameProcessor` for ``spec`` (a Dask task).

    ``threads``: numba threads for this thread's parallel kernels (``numba.set_num_threads``
    is per thread), so that N workers on one machine share its cores instead of each using
    all of them.
    """
    if threads:
        import numba

        numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
    procs = getattr(_LOCAL, "procs", None)
    if procs is None:
        procs = _LOCAL.procs = {}
    p = procs.get(spec)
    if p is None:
        procs.clear()  # one processor (and its caches) per thread
        p = procs[spec] = FrameProcessor(spec)
    return p.process(index)


# --------------------------------------------------------------------------- files

def _frame_csv(out: Path, index: int) -> Path:
    return out / "frames" / f"{index:06d}.csv"


def _frame_npy(out: Path, index: int) -> Path:
    return out / "heightmaps" / f"{index:06d}.npy"


_DTYPES = {"frame": np.int64, "x": np.float64, "y": np.float64, "height": np.float64,
           "support": np.int64, "score": np.float64, "u": np.float64, "v": np.float64,
           "n_refs": np.int64}


def frame_table(df: pd.DataFrame) -> pd.DataFrame:
    """The per-frame columns of a detection table: DETECTION_COLUMNS, and ``n_refs`` (the
    number of references that saw each detection) when the run used several."""
    return df[FUSED_COLUMNS if "n_refs" in df.columns else DETECTION_COLUMNS]


def read_frame_table(path) -> pd.DataFrame:
    """Read a per-frame ``frames/NNNNNN.csv`` with the detection dtypes (:func:`frame_table`)."""
    df = pd.read_csv(path, dtype=_DTYPES)
    if len(df):
        return frame_table(df)
    return empty_fused() if "n_refs" in df.columns else empty_detections()


def frame_file_ok(path, index: int, columns=None) -> bool:
    """Whether a per-frame ``frames/NNNNNN.csv`` (or ``heightmaps/NNNNNN.npy``) can be reused.

    A file written by crowdheads is complete (atomic writes); one that is empty, truncated,
    not a table, or holds another frame's rows was damaged or put there by something else,
    and is computed again.

    Parameters
    ----------
    path : path
        The file; ``.npy`` files are checked by reading their header.
    index : int
        The frame the file should hold.
    columns : list of str, optional
        The columns a ``.csv`` must have exactly (default: those of :func:`frame_table`).

    Returns
    -------
    bool
    """
    path = Path(path)
    if not path.is_file():
        return False
    if path.suffix == ".npy":
        try:
            a = np.load(path, mmap_mode="r", allow_pickle=False)
            return a.ndim == 2 and a.dtype == np.float32
        except (OSError, ValueError, EOFError):
            return False
    try:
        data = path.read_bytes()
        if not data.endswith(b"\n"):       # a table written by pandas ends its last row
            return False
        df = pd.read_csv(_io.BytesIO(data), dtype=_DTYPES)
    except (OSError, ValueError, UnicodeDecodeError, pd.errors.ParserError, pd.errors.EmptyDataError):
        return False
    cols = list(df.columns)
    if columns is not None:
        if cols != list(columns):
            return False
    elif cols not in (DETECTION_COLUMNS, FUSED_COLUMNS):
        return False
    return bool((df["frame"] == index).all() and df[["x", "y", "height"]].notna().all().all())


def versions(extra=()) -> dict:
    """Versions of Python and of the libraries that shape the results."""
    import importlib.metadata as md

    out = {"crowdheads": __version__, "python": platform.python_version()}
    for name in ("numpy", "scipy", "pandas", "numba", "opencv-python-headless", "scikit-image", *extra):
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:
            pass
    return out


def _params_dict(p) -> dict:
    if dataclasses.is_dataclass(p):
        return {f.name: getattr(p, f.name) for f in dataclasses.fields(p)}
    return dict(p)


def _sha256_json(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()


def _detect_key(p) -> dict:
    """Detector parameters of the key: ``references``, ``fuse_radius`` and the ``free_space*``
    fields only when several references are used, ``body_evidence`` only when it is not
    ``"mean"``, the ``dense_*`` fields only when the density switch is on: a setting that
    switches an option off keeps the key the run had before the option existed, so its
    output folder can still be resumed."""
    d = _params_dict(p)
    if d.get("body_evidence") == "mean":   # the key without the option means the mean
        d.pop("body_evidence", None)
        d.pop("legs_top", None)
    elif d.get("body_evidence") == "min":
        d.pop("legs_top", None)
    if d.get("references", "reference") == "reference":
        for k in ("references", "fuse_radius", "free_space", "free_space_window", "free_space_tol"):
            d.pop(k, None)
    if not d.get("dense_density"):          # the density switch off: the key it had before
        for k in ("dense_density", "dense_ground_G", "dense_free_space_window"):
            d.pop(k, None)
    return d


def _heightmap_key(p) -> dict:
    """Height-map parameters of the key: ``fine_weight`` only when the two-scale data term is
    on, ``occlusion_margin``, ``support_gamma`` and ``contrast_sigma`` (with ``K_min``) only
    when set (a run without them keeps the key it had before they existed)."""
    d = _params_dict(p)
    if not d.get("fine_weight"):
        d.pop("fine_weight", None)
    if d.get("occlusion_margin") is None:
        d.pop("occlusion_margin", None)
    if d.get("support_gamma") is None:
        d.pop("support_gamma", None)
    if d.get("contrast_sigma") is None:          # the paper's K on every edge: K_min unused
        d.pop("contrast_sigma", None)
        d.pop("K_min", None)
    return d


def _frame_key(scene, rig, spec: FrameSpec) -> dict:
    """What per-frame results depend on (see the module docstring, Resuming)."""
    return {"crowdheads": __version__,
            "heightmap": _heightmap_key(spec.heightmap),
            "detect": _detect_key(spec.detect),
            "calibration_sha256": _sha256_json(rig.to_dict()),
            "frames": {c.id: str(c.frames) for c in scene.cameras},
            "distortion": {c.id: None if c.distortion is None else [float(x) for x in c.distortion]
                           for c in scene.cameras},
            "reference": scene.reference,
            "estimator": None if spec.estimator is None else repr(spec.estimator)}


def _check_key(out: Path, key: dict, overwrite: bool) -> None:
    kp = out / "frames" / "key.json"
    if kp.exists():
        try:
            old = json.loads(kp.read_text())
        except ValueError:
            old = None
        if old != key:
            if not overwrite:
                diff = sorted(k for k in set(key) | set(old or {}) if (old or {}).get(k) != key.get(k))
                detail = ", ".join(diff) if old is not None else "unreadable key.json"
                raise UserError(f"{out}: holds per-frame results computed with other settings "
                                f"({detail}); use another output folder, or --overwrite to "
                                "discard them")
            for sub, pat in (("frames", "*.csv"), ("heightmaps", "*.npy")):
                for p in (out / sub).glob(pat):
                    p.unlink()
    atomic_write_json(kp, key)


def dask_client(workers: int | None = None, scheduler: str | None = None, processes: bool = True):
    """A ``dask.distributed.Client``: a new ``LocalCluster`` of ``workers`` or ``scheduler``'s."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise UserError("--workers / --scheduler need dask.distributed: "
                        "pip install 'crowdheads[dask]'") from None
    if scheduler:
        try:
            return Client(scheduler, timeout="20s")
        except (OSError, TimeoutError) as e:
            raise UserError(f"--scheduler {scheduler}: cannot connect to the Dask scheduler ({e})") from None
    if not workers or workers < 1:
        raise UserError(f"--workers must be >= 1, got {workers}")
    import logging
    import signal

    # Worker processes start with Ctrl-C ignored (an ignored signal stays ignored in a new
    # process): Ctrl-C interrupts this process only, which then closes the cluster, instead
    # of every worker printing its own traceback.
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main and processes else None
    try:
        cluster = LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=processes,
                               dashboard_address=None, silence_logs=logging.ERROR)
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
    return Client(cluster)


# --------------------------------------------------------------------------- batch run

@dataclass
class RunSummary:
    """What :func:`run_detect` did."""

    out: Path
    frames: list
    computed: int
    skipped: int
    n_detections: int
    n_kept: int
    n_tracklets: int
    seconds: float
    outputs: list
    frames_seconds: float = float("nan")

    @property
    def fps(self) -> float:
        """Frames computed per second of per-frame work (NaN when none was computed)."""
        if not self.computed or not self.frames_seconds > 0:
            return float("nan")
        return self.computed / self.frames_seconds


def _progress(total, initial, enabled, desc="detect"):
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="frame", desc=desc, file=sys.stderr,
                disable=not enabled, dynamic_ncols=True, smoothing=0.1)


def run_detect(scene, out, frames=None, calibration=None, heightmap=None, detect=None, tracking=None,
               save_heightmaps: bool = False, workers: int | None = None, scheduler: str | None = None,
               processes: bool = True, exports=(), overwrite: bool = False, progress: bool = True,
               command=None, estimator=None, client=None) -> RunSummary:
    """Detect heads on a range of frames, link tracklets and write ``out`` (module docstring).

    Parameters
    ----------
    scene : Scene or path
        The scene (loaded with frame checks if a path).
    out : path
        Output folder (created).
    frames : str, FrameRange or sequence of int, optional
        Default: the scene's ``[frames]``.
    calibration : path, optional
        ``calibration.json`` or ``cameras.json``; default: the scene's.
    heightmap, detect, tracking : parameter dataclasses, optional
        Default: the scene's ``[heightmap]``, :class:`DetectParams()`, the scene's ``[tracking]``.
    save_heightmaps : bool
        Also write ``heightmaps/NNNNNN.npy``.
    workers, scheduler, processes, client
        Dask: see the module docstring (``client`` an existing ``Client``).
    exports : iterable of {"mot", "wildtrack"}
    overwrite : bool
        Discard per-frame results of other settings instead of stopping.
    progress : bool
        tqdm progress bar on stderr (frames per second and ETA).
    command : JSON-serialisable, optional
        Recorded in ``run.json`` (the CLI gives the subcommand and its parsed arguments).
    estimator : callable, optional
        See :class:`FrameSpec` (tests).
    """
    from .config import load_scene

    t_start = time.perf_counter()
    if not hasattr(scene, "cameras"):
        scene = load_scene(scene)
    if os.fspath(out) == "":
        raise UserError("-o '': expected an output folder name")
    out = Path(out)
    if workers is not None and (isinstance(workers, bool) or int(workers) != workers or workers < 1):
        raise UserError(f"--workers {workers}: expected an integer >= 1 (the number of Dask workers)")
    exports = tuple(exports or ())
    bad = [e for e in exports if e not in ("mot", "wildtrack")]
    if bad:
        raise UserError(f"unknown export format(s) {', '.join(bad)}: expected mot and/or wildtrack")
    rig, cal_path = resolve_rig(scene, calibration)
    hm_params = heightmap or scene.heightmap
    det_params = detect or DetectParams()
    trk_params = tracking or scene.tracking
    idx = frame_indices(scene, frames)
    if not idx:
        raise UserError(f"{scene.path}: the frame range selects no frames")
    _warn_short_range(scene, idx, trk_params)
    spec = FrameSpec(str(scene.path), str(cal_path), hm_params, det_params, save_heightmaps, estimator)
    ensure_folder(out)
    with folder_lock(out, _command_text(command, "crowdheads detect")):
        key = _frame_key(scene, rig, spec)
        _check_key(out, key, overwrite)

        def done(i):
            return _frame_csv(out, i).exists() and (not save_heightmaps or _frame_npy(out, i).exists())

        pending = [i for i in idx if not done(i)]
        damaged = [i for i in idx if i not in pending and not (
            frame_file_ok(_frame_csv(out, i), i)
            and (not save_heightmaps or frame_file_ok(_frame_npy(out, i), i)))]
        if damaged:
            warnings.warn(f"{out / 'frames'}: {len(damaged)} per-frame file(s) are empty, truncated or "
                          f"not crowdheads results (frame {', '.join(map(str, damaged[:5]))}"
                          f"{', ...' if len(damaged) > 5 else ''}); computing them again", UserWarning,
                          stacklevel=2)
            pending = sorted(set(pending) | set(damaged), key=idx.index)
        skipped = len(idx) - len(pending)
        run = {"format": RUN_FORMAT, "version": 1, "status": "running",
               "command": command,
               "scene": str(scene.path), "calibration": str(cal_path),
               "frames": _frames_record(idx),
               "parameters": {"heightmap": _params_dict(hm_params), "detect": _params_dict(det_params),
                              "tracking": _params_dict(trk_params)},
               "save_heightmaps": bool(save_heightmaps), "exports": list(exports),
               "parallel": ({"scheduler": scheduler} if scheduler else {"workers": workers} if workers
                            else ({"client": True} if client is not None else None)),
               "versions": versions(("dask", "distributed") if (workers or scheduler or client) else ())}
        atomic_write_json(out / "run.json", run)
        try:
            def write(res: FrameResult):
                if save_heightmaps:
                    atomic_save_npy(_frame_npy(out, res.index), res.heights.astype(np.float32))
                atomic_write_csv(_frame_csv(out, res.index), frame_table(res.detections))

            t_frames = time.perf_counter()
            bar = _progress(len(idx), skipped, progress)
            try:
                if pending and (workers or scheduler or client is not None):
                    own = client is None
                    cl = client if client is not None else dask_client(workers, scheduler, processes)
                    try:
                        from dask.distributed import as_completed

                        threads = None
                        if not scheduler and client is None:  # a local cluster: share this machine's cores
                            threads = max(1, (os.cpu_count() or 1) // int(workers))
                        futs = [cl.submit(process_frame, spec, i, threads, pure=False,
                                          key=f"crowdheads-frame-{i}-{key_token(key)}") for i in pending]
                        for fut in as_completed(futs):
                            write(fut.result())
                            fut.release()
                            bar.update(1)
                    finally:
                        if own:
                            cluster = getattr(cl, "cluster", None)
                            cl.close()
                            if cluster is not None:
                                cluster.close()
                elif pending:
                    proc = FrameProcessor(spec, scene=scene, rig=rig)
                    for i in pending:
                        write(proc.process(i))
                        bar.update(1)
            finally:
                bar.close()
            t_frames = time.perf_counter() - t_frames

            # tracklets, from the per-frame files of the whole range
            tables = [read_frame_table(_frame_csv(out, i)) for i in idx]
            tables = [t for t in tables if len(t)]
            det = pd.concat(tables, ignore_index=True) if tables else empty_detections()
            kept, tracklets = track(det, trk_params, frames=idx)
            kept = kept[OUTPUT_COLUMNS]
            outputs = [str(atomic_write_csv(out / "detections.csv", kept)),
                       str(atomic_write_csv(out / "tracklets.csv", tracklets[TRACKLET_COLUMNS]))]
            if "mot" in exports:
                from .detect.export import write_mot

                t = tracklets.merge(kept[["track_id", "frame", "score"]], on=["track_id", "frame"],
                                    how="left")
                outputs.append(str(write_mot(out / "tracklets_mot.txt", t, rig.ref.camera)))
            if "wildtrack" in exports:
                from .detect.export import write_wildtrack

                outputs.append(str(write_wildtrack(out / "wildtrack", kept, rig, frames=idx)))
            seconds = time.perf_counter() - t_start
            summary = RunSummary(out, idx, len(pending), skipped, len(det), len(kept),
                                 int(kept["track_id"].nunique()), seconds, outputs, t_frames)
            run.update(status="complete", frames_computed=len(pending), frames_skipped=skipped,
                       counts={"detections": len(det), "kept": len(kept), "tracklets": summary.n_tracklets},
                       timing={"total_s": round(seconds, 3), "frames_s": round(t_frames, 3),
                               "fps": (round(len(pending) / t_frames, 4) if pending and t_frames > 0
                                       else None)},
                       outputs=[os.path.relpath(p, out) for p in outputs])
            atomic_write_json(out / "run.json", run)
        except BaseException as e:
            _record_failure(out, run, e)
            raise
        return summary


def _command_text(command, default: str) -> str:
    """The command of a ``run.json`` record (:func:`crowdheads.cli.detect.command_record`) as
    one short string, for the lock of the output folder."""
    if isinstance(command, dict) and isinstance(command.get("command"), str):
        return command["command"]
    return default


def _record_failure(out: Path, run: dict, err: BaseException) -> None:
    """Rewrite ``run.json`` with ``status`` ``"interrupted"`` (Ctrl-C) or ``"failed"`` and the
    message, so that a run that stopped never says ``"running"``; never raises."""
    interrupted = isinstance(err, KeyboardInterrupt)
    rec = dict(run, status="interrupted" if interrupted else "failed")
    if not interrupted:
        rec["error"] = str(err).splitlines()[0] if str(err) else type(err).__name__
    try:
        atomic_write_json(out / "run.json", rec)
    except Exception:  # a full disk: the error being raised says more
        pass


def _warn_short_range(scene, idx: list, trk, theta_ls=None) -> None:
    """Warn when no tracklet of ``len(idx)`` frames can pass the length threshold, for the
    scene's ``theta_l`` or for each of ``theta_ls`` (a sweep)."""
    n, g = len(idx), int(trk.max_gap)
    tls = [int(t) for t in (theta_ls if theta_ls is not None else [trk.theta_l])]
    bad = [t for t in tls if t > 0 and n <= length_threshold(t, g)]
    if not bad:
        return
    need = ", ".join(str(length_threshold(t, g)) for t in bad)
    msg = (f"{scene.path}: {n} frame(s) selected, but a tracklet is kept only with more than "
           f"{need} detections (theta_l = {', '.join(map(str, bad))}, max_gap = {g}): no "
           f"detection will be kept; process more frames, or keep every detection with "
           f"theta_l = 0 (--theta-l 0)")
    if g > 1 and any(n > t for t in bad):
        msg += " or use the paper's length rule (more than theta_l detections) with max_gap = 1 (--max-gap 1)"
    warnings.warn(msg, stacklevel=3)


def _frames_record(idx: list) -> dict:
    """``first, last, step, count`` of a regular range of frames, else also ``indices``."""
    step = idx[1] - idx[0] if len(idx) > 1 else 1
    regular = step > 0 and idx == list(range(idx[0], idx[-1] + 1, step))
    rec = {"first": idx[0], "last": idx[-1], "step": step if regular else None, "count": len(idx)}
    if not regular:
        rec["indices"] = list(idx)
    return rec


def processed_frames(run: dict) -> list | None:
    """The frame indices a ``run.json`` (as a dict) says were processed, or None."""
    f = run.get("frames") if isinstance(run, dict) else None
    if not isinstance(f, dict):
        return None
    if f.get("indices") is not None:
        return [int(i) for i in f["indices"]]
    try:
        return list(range(int(f["first"]), int(f["last"]) + 1, int(f.get("step") or 1)))
    except (KeyError, TypeError, ValueError):
        return None


def key_token(key: dict) -> str:
    """Short hash of a frame key (Dask task names)."""
    return _sha256_json(key)[:12]


# --------------------------------------------------------------------------- sweeps

@dataclass
class SweepResult:
    """Result of :func:`run_sweep`: the table (one row per setting) and the files written."""

    table: pd.DataFrame
    outputs: list
    region_source: str


SWEEP_COLUMNS = ["lam", "theta_l", "precision", "recall", "f1", "moda", "modp", "tp", "fp", "fn",
                 "n_gt", "n_det", "ignored_gt"]


def prepare_annotations(annotations: pd.DataFrame, rig, h_default: float, space: str = "ground",
                        need_ground: bool = True) -> pd.DataFrame:
    """Annotations with the positions ``space`` needs, filled from the other pair if missing.

    Ground ``x, y`` come from ``u, v`` (the ground point below the head at ``z``, or
    ``h_default`` where ``z`` is missing) and ``u, v`` from ``x, y`` with the reference camera
    of ``rig`` (:func:`crowdheads.annotations.fill_positions`).  ``need_ground``: ``x, y``
    are needed even in image space (an evaluation region is a ground polygon).
    """
    from .annotations import fill_positions

    need = (["x", "y"] if need_ground or space == "ground" else []) + (["u", "v"] if space == "image" else [])
    if set(need) <= set(annotations.columns) and annotations[need].notna().all().all():
        return annotations
    if rig is None:
        have = "u, v" if "u" in annotations.columns else "x, y"
        raise UserError(f"the annotations give only {have} positions: a calibration is needed to "
                        "convert them (give --scene or --calibration)")
    return fill_positions(annotations, rig.ref.camera, h_default)


def run_sweep(scene, out, lams, theta_ls, frames=None, calibration=None, annotations=None,
              radius: float | None = None, detect=None, tracking=None, progress: bool = True,
              estimator=None, plot: bool = True) -> SweepResult:
    """Precision / recall over a grid of ``lam`` and ``theta_l`` (the paper's Tables 1-2).

    Per frame the images are read once and the height map is solved for every ``lam`` on the
    same cached descriptors and cost volume (:class:`HeightmapEstimator`); per ``lam`` the
    tracklets are linked once and only re-filtered for every ``theta_l``.  Per-frame
    detections are kept in ``out/sweep_frames/lam_<lam>/NNNNNN.csv`` (a rerun skips them).

    Writes ``out/sweep.csv``, ``out/sweep.md`` and, with ``plot``, ``out/sweep_pr.png``
    (matplotlib, Agg backend: one point per setting, one line per ``lam``).
    """
    from .config import load_scene
    from .evaluate import evaluate, evaluation_region, load_annotations

    if not hasattr(scene, "cameras"):
        scene = load_scene(scene)
    if os.fspath(out) == "":
        raise UserError("-o '': expected an output folder name")
    out = Path(out)
    lams = [float(x) for x in lams]
    theta_ls = [int(x) for x in theta_ls]
    if not lams or not theta_ls:
        raise UserError("sweep: give at least one value of --lam and of --theta-l")
    for tl in theta_ls:      # every value checked before any work
        try:
            dataclasses.replace(tracking or scene.tracking, theta_l=tl)
        except ValueError as e:
            raise UserError(f"--theta-l {tl}: {e}") from None
    for lam in lams:
        try:
            dataclasses.replace(scene.heightmap, lam=lam)
        except ValueError as e:
            raise UserError(f"--lam {lam:g}: {e}") from None
    rig, cal_path = resolve_rig(scene, calibration)
    ann_path = annotations if annotations is not None else scene.annotations
    if ann_path is None:
        raise UserError(f"{scene.path}: no annotations to evaluate against: give --annotations or set "
                        "[scene] annotations")
    ann = prepare_annotations(load_annotations(ann_path), rig, scene.heightmap.h_mid)
    from .evaluate import load_evaluation_settings

    radius = radius or load_evaluation_settings(scene.path).radius or 0.5
    region, region_source = evaluation_region(scene.path, rig, scene.heightmap.h_max)
    det_params = detect or DetectParams()
    trk = tracking or scene.tracking
    idx = frame_indices(scene, frames)
    if idx:
        _warn_short_range(scene, idx, trk, theta_ls)
    base = scene.heightmap
    hm = {lam: dataclasses.replace(base, lam=lam) for lam in lams}
    spec = FrameSpec(str(scene.path), str(cal_path), base, det_params, False, estimator)
    key = _frame_key(scene, rig, spec)
    key["heightmap"].pop("lam", None)
    sdir = out / "sweep_frames"
    ensure_folder(out)
    with folder_lock(out, "crowdheads sweep"):
        _check_key_dir(sdir, key)

        def path(lam, i):
            return sdir / f"lam_{lam:g}" / f"{i:06d}.csv"

        proc = None
        from .frames import read_rig_frame

        bar = _progress(len(idx), 0, progress, desc="sweep")
        try:
            for i in idx:
                todo = [lam for lam in lams if not frame_file_ok(path(lam, i), i)]
                if todo:
                    proc = proc or FrameProcessor(spec, scene=scene, rig=rig)
                    images = read_rig_frame(scene, i)
                    for lam in todo:
                        d, _ = proc.detect_frame(i, images, hm[lam])
                        atomic_write_csv(path(lam, i), frame_table(d))
                bar.update(1)
        finally:
            bar.close()

        from .detect.tracklets import link_tracklets, select_tracklets

        rows = []
        for lam in lams:
            tables = [t for t in (read_frame_table(path(lam, i)) for i in idx) if len(t)]
            det = pd.concat(tables, ignore_index=True) if tables else empty_detections()
            det = det.sort_values("frame", kind="stable").reset_index(drop=True)
            ids = link_tracklets(det, trk.theta_d, trk.theta_h, frames=idx, max_gap=trk.max_gap,
                                 predict_window=trk.predict_window)
            for tl in theta_ls:
                kept = select_tracklets(det, ids, tl, trk.min_refs,
                                        fill=trk.fill_gaps and trk.max_gap > 0, frames=idx,
                                        max_gap=trk.max_gap)
                ev = evaluate(kept, ann, radius=radius, region=region, frames=idx)
                o = ev.overall
                rows.append({"lam": lam, "theta_l": tl, **{k: o[k] for k in SWEEP_COLUMNS[2:]}})
        table = pd.DataFrame(rows, columns=SWEEP_COLUMNS)
        outputs = [str(atomic_write_csv(out / "sweep.csv", table))]
        from .io import atomic_write_text

        md = sweep_markdown(table, scene, radius, region_source, idx)
        outputs.append(str(atomic_write_text(out / "sweep.md", md)))
        if plot:
            outputs.append(str(plot_sweep(table, out / "sweep_pr.png")))
        return SweepResult(table, outputs, region_source)


def _check_key_dir(d: Path, key: dict) -> None:
    kp = d / "key.json"
    if kp.exists():
        try:
            old = json.loads(kp.read_text())
        except ValueError:
            old = None
        if old != key:
            import shutil

            shutil.rmtree(d)  # cached detections of other settings: recompute
    atomic_write_json(kp, key)


def sweep_markdown(table: pd.DataFrame, scene, radius, region_source, idx) -> str:
    """The sweep table in Markdown (percentages like the paper's Tables 1-2)."""
    lines = [f"# Sweep: {scene.name}", "",
             f"Frames {idx[0]}..{idx[-1]} ({len(idx)}), matching radius {radius:g} m, region: "
             f"{region_source}.", "",
             "| lambda | theta_l | Recall | Precision | F1 | MODA | MODP | TP | FP | FN |",
             "|---|---|---|---|---|---|---|---|---|---|"]

    def pct(v):
        return "-" if pd.isna(v) else f"{100 * v:.2f}%"

    for r in table.itertuples():
        lines.append(f"| {r.lam:g} | {r.theta_l} | {pct(r.recall)} | {pct(r.precision)} | {pct(r.f1)} | "
                     f"{pct(r.moda)} | {pct(r.modp)} | {r.tp} | {r.fp} | {r.fn} |")
    return "\n".join(lines) + "\n"


def plot_sweep(table: pd.DataFrame, path) -> Path:
    """Precision-recall plot (PNG), one point per setting; matplotlib is imported lazily."""
    try:
        import matplotlib

        matplotlib.use("Agg", force=True)
        from matplotlib.figure import Figure
    except ImportError:
        raise UserError("the sweep plot needs matplotlib: pip install matplotlib "
                        "(or use --no-plot)") from None
    import io as _io

    fig = Figure(figsize=(5.5, 4.5), dpi=120)
    ax = fig.add_subplot(1, 1, 1)
    for lam, g in table.groupby("lam", sort=True):
        g = g.sort_values("theta_l")
        ax.plot(100 * g["recall"], 100 * g["precision"], "o-", label=f"lambda = {lam:g}")
        for r in g.itertuples():
            ax.annotate(f"{r.theta_l}", (100 * r.recall, 100 * r.precision), textcoords="offset points",
                        xytext=(4, 4), fontsize=7)
    ax.set_xlabel("recall (%)")
    ax.set_ylabel("precision (%)")
    ax.set_title("precision-recall per setting (labels: theta_l)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    buf = _io.BytesIO()
    fig.savefig(buf, format="png")
    from .io import atomic_write_bytes

    return atomic_write_bytes(path, buf.getvalue())
