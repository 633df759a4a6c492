"""The one-call height map of paper section 3, with per-rig and per-frame caches.

:class:`HeightMapper` holds what depends only on the rig (the label homographies
``H_ij^{h_k}``, the pairwise term of Eqs. 4-7) and, per frame index, the DAISY descriptors
and the cost volume of Eq. (3), so that :meth:`HeightMapper.solve` with another ``lam``,
``K``, ``K_vu`` or ``K_du`` re-runs only loopy BP (the GUI relies on this).

Examples
--------
>>> from crowdheads.heightmap import HeightMapper            # doctest: +SKIP
>>> hm = HeightMapper(rig, scene.heightmap)                   # doctest: +SKIP
>>> res = hm.solve(0, images)          # descriptors + cost volume + BP  # doctest: +SKIP
>>> res2 = hm.solve(0, lam=0.2)        # BP only                          # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

from ..config import HeightmapParams
from .bp import bp_solve
from .contrast import colour_differences, edge_truncation
from .cost import cost_volume, label_heights, label_homographies
from .daisy import DaisyParams, daisy_maps, default_radius, prefix_histograms
from .ground import check_reduce, ground_cost, reduced, unknown_shift
from .icm import icm_solve
from .pairwise import PairwiseTerm, pairwise_term
from .support import support_colour
from .trws import trws_solve

__all__ = ["HeightMapResult", "HeightMapper", "DescriptorCache", "compute_heightmap",
           "labels_to_heights", "DEFAULTS"]

#: parameters tuned on the synthetic scenes (960x540, true cameras, DAISY radius 4 / 2 rings);
#: used for every field ``params`` lacks (``docs/method.md``).
DEFAULTS = dataclasses.asdict(HeightmapParams())
_PARAMS = object()     # "take the value of params" marker for optional overrides


@dataclass(frozen=True, eq=False)
class HeightMapResult:
    """A dense pedestrian height map on the reference pixel grid.

    Attributes
    ----------
    labels : (H, W) int16
        ``0 .. L-1`` for ``h_min - h_body + k dh``, ``L`` for unknown.
    heights : (H, W) float32
        Metres, NaN for unknown.
    energies : (n_iter,) float64
        Energy of Eq. (2) of the MAP labelling after each BP iteration.
    iterations : int
        BP iterations run.
    converged : bool
        Whether the stopping rule fired before ``bp_iterations``.
    timings : dict
        Seconds per stage of this call (``descriptors``, ``cost``, ``ground``,
        ``colour_edges``, ``bp``; 0 or absent when cached).
    params : dict
        The parameters used (``lam, K, K_vu, K_du, ...``).
    """

    labels: np.ndarray
    heights: np.ndarray
    energies: np.ndarray
    iterations: int
    converged: bool
    timings: dict = field(default_factory=dict)
    params: dict = field(default_factory=dict)

    @property
    def energy(self) -> float:
        """Lowest energy reached (that of :attr:`labels`)."""
        return float(self.energies.min()) if self.energies.size else float("nan")


def labels_to_heights(labels: np.ndarray, heights: np.ndarray) -> np.ndarray:
    """(H, W) labels -> float32 metres, NaN for the unknown label ``len(heights)``."""
    table = np.append(np.asarray(heights, np.float32), np.float32(np.nan))
    return table[np.clip(np.asarray(labels), 0, len(heights))]


def _get(params, name):
    if params is None:
        return DEFAULTS[name]
    v = getattr(params, name, None)
    if name in ("K_vu", "ground_margin"):
        return v      # None = K (the paper's K_vu = K) / no ground evidence when params are given
    if name in ("occlusion_margin", "support_gamma", "contrast_sigma"):
        # None = off (the paper's); absent = the default
        return v if hasattr(params, name) else DEFAULTS[name]
    return DEFAULTS[name] if v is None else v


class DescriptorCache:
    """DAISY descriptors of the views of the last ``frames`` frames, shared by several mappers.

    With every camera in turn as the reference (``crowdheads detect --references all``) the
    three mappers of a frame need the same three descriptor maps; given one cache, each view
    is described once per frame instead of once per reference.  Keyed by
    ``(frame index, camera id, DaisyParams)``; thread-safe.

    Examples
    --------
    >>> import numpy as np
    >>> from crowdheads.heightmap.daisy import DaisyParams
    >>> c = DescriptorCache()
    >>> img = np.zeros((20, 30), np.float32)
    >>> a = c.get(0, "left", img, DaisyParams(radius=2))
    >>> c.get(0, "left", img, DaisyParams(radius=2)) is a, c.computed
    (True, 1)
    """

    def __init__(self, frames: int = 1):
        self.frames = max(1, int(frames))
        self.computed = 0          #: descriptor maps computed so far (not read from the cache)
        self._maps: OrderedDict = OrderedDict()
        self._lock = threading.RLock()

    def get(self, frame_index, camera: str, image: np.ndarray, params: DaisyParams):
        """DAISY maps of ``camera``'s ``image`` in frame ``frame_index`` (computed once)."""
        with self._lock:
            per = self._maps.get(frame_index)
            if per is None:
                per = self._maps[frame_index] = {}
                while len(self._maps) > self.frames:
                    self._maps.popitem(last=False)
            else:
                self._maps.move_to_end(frame_index)
            key = (camera, params)
            if key not in per:
                per[key] = daisy_maps(image, params)
                self.computed += 1
            return per[key]

    def clear(self) -> None:
        with self._lock:
            self._maps.clear()


class HeightMapper:
    """Height maps of one rig, frame after frame, with caches.

    Parameters
    ----------
    rig : crowdheads.rig.Rig
        Calibrated rig; only ``v, l, alpha`` of each camera and ``H0`` per neighbour are used.
    params : crowdheads.config.HeightmapParams or any object with its fields, optional
        ``h_min, h_max, dh, lam, K, K_du, K_vu (None = K), head_length, bp_iterations,
        ground_margin, h_guard, h_body, fine_weight, occlusion_margin, support_gamma,
        contrast_sigma, K_min``
        (labels run from ``h_min - h_body`` to ``h_max + h_guard``);
        without it, :data:`DEFAULTS` (the values tuned on the synthetic scenes).
    daisy : DaisyParams, optional
        Descriptor layout; default 2 rings of 8 histograms of 8 orientations, radius 4 px
        at 960 px width, scaled with the width (:func:`.daisy.default_radius`).
    sampling : {"nearest", "bilinear"}
        How the cost of Eq. (3) is read at the non-integer ``H p`` (:mod:`.cost`).
    cache_frames : int
        Number of frames whose cost volumes are kept (least recently used dropped).
    keep_descriptors : bool
        Keep the descriptors of the last frame too (three views: 100 MB at 960x540).
    shared : DescriptorCache, optional
        Descriptors shared with the mappers of the other references of the same rig (the
        same frame indices must mean the same images for all of them).
    """

    def __init__(self, rig, params=None, daisy: DaisyParams | None = None,
                 sampling: str = "nearest", cache_frames: int = 4, keep_descriptors: bool = False,
                 shared: DescriptorCache | None = None):
        self.rig = rig
        self.shared = shared
        self.params = params
        self.h_min = float(_get(params, "h_min"))
        self.h_max = float(_get(params, "h_max"))
        self.dh = float(_get(params, "dh"))
        self.head_length = float(_get(params, "head_length"))
        self.fine_weight = float(_get(params, "fine_weight") or 0.0)
        occ = _get(params, "occlusion_margin")
        self.occlusion_margin = None if occ is None or occ < 0 else float(occ)
        g = _get(params, "support_gamma")
        self.support_gamma = None if g is None or g <= 0 else float(g)
        c = _get(params, "contrast_sigma")
        self.contrast_sigma = None if c is None or c <= 0 else float(c)
        self.K_min = float(_get(params, "K_min"))
        # the body band from h_min - h_body, labels h_min .. h_max, then the guard band up to
        # h_max + h_guard: counted and checked by config.HeightmapParams (h_body None = its
        # default for this dh and h_min)
        grid = HeightmapParams(h_min=self.h_min, h_max=self.h_max, dh=self.dh,
                               h_guard=float(_get(params, "h_guard")),
                               h_body=getattr(params, "h_body", None))
        self.n_guard, self.n_body = grid.n_guard, grid.n_body
        self.heights = label_heights(grid.h_floor, self.h_max + self.n_guard * self.dh, self.dh)
        self.n_labels = len(self.heights)
        self.neighbours = list(rig.neighbours)
        ref = rig.ref.camera
        self.shape = (int(ref.height), int(ref.width)) if ref.width and ref.height else None
        self.daisy = daisy
        self.sampling = sampling
        self.cache_frames = max(1, int(cache_frames))
        self.keep_descriptors = bool(keep_descriptors)
        self._homographies = label_homographies(rig, self.neighbours, self.heights)
        self._pairwise: PairwiseTerm | None = None
        self._costs: OrderedDict = OrderedDict()
        self._grounds: dict = {}
        self._contrast: dict = {}
        self._descs: OrderedDict = OrderedDict()
        self._messages: dict = {}
        self._lock = threading.RLock()

    # ------------------------------------------------------------------ per rig
    @property
    def homographies(self) -> np.ndarray:
        """``H_ij^{h_k}`` (J, L, 3, 3), neighbours in :attr:`neighbours` order."""
        return self._homographies

    def pairwise(self, shape=None) -> PairwiseTerm:
        """The pairwise term of Eqs. (4)-(7) on the reference grid (computed once)."""
        with self._lock:
            shape = tuple(shape) if shape is not None else self.shape
            if shape is None:
                raise ValueError("image size unknown: the rig's reference camera has no width/height")
            if self._pairwise is None or self._pairwise.grad.shape != shape:
                self._pairwise = pairwise_term(self.rig.ref, shape, self.h_min, self.h_max, self.dh,
                                               self.head_length)
                self.shape = shape
            return self._pairwise

    def _daisy_params(self, width: int) -> DaisyParams:
        return self.daisy or DaisyParams(radius=default_radius(width))

    def _fine_daisy_params(self, width: int) -> DaisyParams:
        """The fine layout of the two-scale data term: half the radius, one ring."""
        p = self._daisy_params(width)
        return DaisyParams(radius=max(1, int(round(p.radius / 2))), rings=1,
                           histograms=p.histograms, orientations=p.orientations)

    # ------------------------------------------------------------------ per frame
    def _check_images(self, images: dict) -> None:
        missing = [c for c in [self.rig.reference] + self.neighbours if c not in images]
        if missing:
            raise ValueError(f"frame images lack cameras {missing} (have {sorted(images)})")

    def descriptors(self, frame_index, images: dict | None = None) -> dict:
        """DAISY descriptors of every view of a frame, ``{camera id: DaisyMaps}`` (cached)."""
        with self._lock:
            if frame_index in self._descs:
                self._descs.move_to_end(frame_index)
                return self._descs[frame_index]
            if images is None:
                raise KeyError(f"frame {frame_index} is not cached: pass its images")
            self._check_images(images)
            ref_img = images[self.rig.reference]
            p = self._daisy_params(ref_img.shape[1])
            cams = [self.rig.reference] + self.neighbours
            if self.shared is not None:
                out = {c: self.shared.get(frame_index, c, images[c], p) for c in cams}
            else:
                out = {c: daisy_maps(images[c], p) for c in cams}
            if self.keep_descriptors:
                self._descs[frame_index] = out
                while len(self._descs) > 1:
                    self._descs.popitem(last=False)
            return out

    def cost_volume(self, frame_index, images: dict | None = None, timings: dict | None = None
                    ) -> np.ndarray:
        """Data cost of Eq. (3), (H, W, L + 1) float32 (cached per frame index)."""
        with self._lock:
            if frame_index in self._costs:
                self._costs.move_to_end(frame_index)
                return self._costs[frame_index]
            t0 = time.perf_counter()
            descs = self.descriptors(frame_index, images)
            t1 = time.perf_counter()
            w = self.fine_weight
            width = descs[self.rig.reference].shape[1]
            # the default fine layout is the main one's centre and inner ring: read it there
            n_pre = prefix_histograms(self._daisy_params(width), self._fine_daisy_params(width)) \
                if w > 0 else 0
            fine = self._fine_descriptors(images) if w > 0 and n_pre == 0 else None
            support = self._support(images, descs[self.rig.reference])
            D = cost_volume(descs[self.rig.reference], [descs[j] for j in self.neighbours],
                            self._homographies, self.rig.ref,
                            [self.rig.cameras[j] for j in self.neighbours], self.heights,
                            float(_get(self.params, "K_du")), self.sampling, fine=fine,
                            fine_weight=w, occlusion_margin=self.occlusion_margin,
                            fine_prefix=n_pre, support=support)
            del fine, support
            t2 = time.perf_counter()
            if _get(self.params, "ground_margin") is not None and images is not None:
                self._grounds[frame_index] = self._ground_cost(images, descs[self.rig.reference])
            t3 = time.perf_counter()
            if self.contrast_sigma is not None and images is not None:    # ~20 ms
                self._contrast[frame_index] = colour_differences(images[self.rig.reference])
            t4 = time.perf_counter()
            if timings is not None:
                timings["descriptors"] = t1 - t0
                timings["cost"] = t2 - t1
                timings["ground"] = t3 - t2
                timings["colour_edges"] = t4 - t3
            del descs
            self._costs[frame_index] = D
            while len(self._costs) > self.cache_frames:
                old, _ = self._costs.popitem(last=False)
                self._messages.pop(old, None)
                self._grounds.pop(old, None)
                self._contrast.pop(old, None)
            return D

    def _support(self, images: dict | None, ref_maps):
        """The reference colour for the adaptive support weights (:mod:`.support`), or None
        when ``support_gamma`` is off."""
        if self.support_gamma is None:
            return None
        if images is None:
            raise KeyError("the adaptive support weights need the frame's images")
        self._check_images(images)
        return support_colour(images[self.rig.reference], ref_maps, self.support_gamma)

    def _fine_descriptors(self, images: dict | None) -> tuple:
        """``(reference, [neighbours])`` DAISY maps of the fine layout (two-scale data term,
        ``fine_weight`` of :class:`crowdheads.config.HeightmapParams`): the cost kernel mixes
        ``(1 - w) c + w c_fine`` per neighbour pixel in one pass."""
        if images is None:
            raise KeyError("the two-scale data term needs the frame's images")
        self._check_images(images)
        p = self._fine_daisy_params(images[self.rig.reference].shape[1])
        return (daisy_maps(images[self.rig.reference], p),
                [daisy_maps(images[j], p) for j in self.neighbours])

    def _ground_cost(self, images: dict, ref_maps=None) -> tuple[np.ndarray, np.ndarray]:
        """``(mean, min)`` ground evidence over the neighbours (:func:`.ground.ground_cost`)."""
        self._check_images(images)
        ref_img = images[self.rig.reference]
        return ground_cost(ref_img, [images[j] for j in self.neighbours],
                           [self.rig.H(j, 0.0) for j in self.neighbours], self.rig.ref,
                           [self.rig.cameras[j] for j in self.neighbours],
                           self._daisy_params(ref_img.shape[1]), ref_maps, reduce="both")

    def ground_cost(self, frame_index, images: dict | None = None, reduce: str = "mean"
                    ) -> np.ndarray:
        """Ground evidence of :mod:`.ground`, (H, W) float32 (cached with the cost volume).

        ``reduce = "mean"``: ``G_p``, the mean over the neighbours (the unknown label's
        evidence); ``"min"``: ``G_p^min``, the best neighbour; ``"both"``: the pair
        ``(mean, min)`` (the body check's evidence, :func:`crowdheads.detect.body.body_evidence`).
        """
        check_reduce(reduce)
        with self._lock:
            pair = self._grounds.get(frame_index)
            if pair is None:
                if images is None:
                    raise KeyError(f"ground cost of frame {frame_index} is not cached: pass its images")
                pair = self._ground_cost(images)
                if frame_index in self._costs:
                    self._grounds[frame_index] = pair
            return reduced(pair, reduce)

    def edge_truncation(self, frame_index, images: dict | None = None, K: float | None = None,
                        contrast_sigma=_PARAMS, K_min: float | None = None):
        """Per-edge truncations ``(K_right, K_down)`` (H, W) float32 of a frame
        (:mod:`.contrast`; the colour edges are cached with the cost volume), or None when
        ``contrast_sigma`` is off (the paper's ``K`` on every edge).  ``K``, ``contrast_sigma``
        and ``K_min`` default to the mapper's."""
        sigma, K_min = self._contrast_setting(contrast_sigma, K_min)
        if sigma is None:
            return None
        K = float(_get(self.params, "K") if K is None else K)
        with self._lock:
            d = self._contrast.get(frame_index)
            if d is None:
                if images is None:
                    raise KeyError(f"colour edges of frame {frame_index} are not cached: pass its images")
                self._check_images(images)
                d = colour_differences(images[self.rig.reference])
                if frame_index in self._costs:
                    self._contrast[frame_index] = d
        return edge_truncation(d[0], d[1], K, K_min, sigma)

    def _contrast_setting(self, contrast_sigma=_PARAMS, K_min=None) -> tuple:
        """``(sigma or None, K_min)``: the overrides of a call, else the mapper's."""
        sigma = self.contrast_sigma if contrast_sigma is _PARAMS else contrast_sigma
        sigma = None if sigma is None or sigma <= 0 else float(sigma)
        return sigma, self.K_min if K_min is None else float(K_min)

    def edges(self, frame_index, images: dict | None = None, K: float | None = None,
              contrast_sigma=_PARAMS, K_min: float | None = None) -> tuple:
        """The pairwise term BP gets for a frame: :attr:`.PairwiseTerm.edges` ``(m_right,
        g_right, m_down, g_down)``, followed by :meth:`edge_truncation` when the
        contrast-sensitive truncation is on (:func:`.bp.bp_solve`)."""
        pw = self.pairwise()
        kt = self.edge_truncation(frame_index, images, K, contrast_sigma, K_min)
        return tuple(pw.edges) if kt is None else tuple(pw.edges) + tuple(kt)

    def cached_frames(self) -> list:
        """Frame indices whose cost volume is cached."""
        return list(self._costs)

    def clear(self) -> None:
        """Drop every per-frame cache."""
        with self._lock:
            self._costs.clear()
            self._grounds.clear()
            self._contrast.clear()
            self._descs.clear()
            self._messages.clear()

    def solve(self, frame_index, images: dict | None = None, *, lam=None, K=None, K_vu=None,
              K_du=None, iterations=None, ground_margin=_PARAMS, contrast_sigma=_PARAMS,
              K_min=None, warm_start: bool = False, callback=None, solver: str = "bp"
              ) -> HeightMapResult:
        """Height map of a frame; only BP runs when the frame's cost volume is cached.

        Parameters
        ----------
        frame_index : hashable
            Cache key (the frame number).
        images : dict of str -> (H, W, 3) uint8 RGB, optional
            The frame of every camera; needed unless the frame is cached.
        lam, K, K_vu, K_du, iterations : optional overrides of ``params``
            (``K_vu=None`` means ``K`` unless ``params.K_vu`` is set).
        ground_margin : float or None, optional
            Ground evidence (:mod:`.ground`): the unknown label costs
            ``min(K_du, G_p + ground_margin)``; None = the paper's constant ``K_du``; not
            given = ``params.ground_margin``.
        contrast_sigma, K_min : optional
            The contrast-sensitive truncation (:mod:`.contrast`): None (or ``<= 0``) = the
            paper's ``K`` on every edge; not given = the mapper's.  Turning it on for a mapper
            whose parameters have it off needs the frame's images (the colour edges are cached
            only when it is on).
        warm_start : bool
            Start BP from the messages of the previous solve of this frame.
        callback : callable(iteration, labels, energy), optional
            Called after each BP (or TRW-S) iteration.
        solver : {"bp", "icm", "trws"}
            Loopy BP (:mod:`.bp`, the paper's), the ICM baseline (:mod:`.icm`, from
            winner-take-all; its ``energies`` start with that of the start labelling) or
            sequential TRW-S (:mod:`.trws`, one core, to compare energies).
        """
        if solver not in ("bp", "icm", "trws"):
            raise ValueError(f"solver must be 'bp', 'icm' or 'trws', got {solver!r}")
        timings = {"descriptors": 0.0, "cost": 0.0}
        D = self.cost_volume(frame_index, images, timings)
        H, W = D.shape[:2]
        self.pairwise((H, W))          # the per-rig term on this grid (edges() reads it)
        lam = float(_get(self.params, "lam") if lam is None else lam)
        K = float(_get(self.params, "K") if K is None else K)
        if K_vu is None:
            K_vu = _get(self.params, "K_vu")
        K_vu = float(K if K_vu is None else K_vu)
        K_du = float(_get(self.params, "K_du") if K_du is None else K_du)
        iterations = int(_get(self.params, "bp_iterations") if iterations is None else iterations)
        if ground_margin is _PARAMS:
            ground_margin = _get(self.params, "ground_margin")
        shift = 0.0
        if ground_margin is not None:
            ground_margin = float(ground_margin)
            delta = unknown_shift(self.ground_cost(frame_index, images), K_du, ground_margin)
            # D_p(u) = K_du - delta_p  <=>  every height label of p + delta_p (same MAP labels);
            # one pass into a new array (the cached volume stays as it is); the unknown column
            # gets delta too, which BP ignores (it uses K_du)
            D = np.add(D, delta[..., None])
            shift = float(delta.sum(dtype=np.float64))
            del delta
        contrast_sigma, K_min = self._contrast_setting(contrast_sigma, K_min)
        edges = self.edges(frame_index, images, K, contrast_sigma, K_min)
        msg = self._messages.get(frame_index) if warm_start else None
        t0 = time.perf_counter()
        if solver == "icm":
            labels, energies, converged = icm_solve(D, edges, lam, K, K_vu, K_du, iterations)
            msg = None
            warm_start = False
        elif solver == "trws":
            labels, energies, converged = trws_solve(D, edges, lam, K, K_vu, K_du, iterations,
                                                     callback=callback)
            msg = None
            warm_start = False
        else:
            labels, energies, converged, msg = bp_solve(D, edges, lam, K, K_vu, K_du, iterations,
                                                        messages=msg, callback=callback)
        energies = np.asarray(energies, np.float64) - shift
        timings["bp"] = time.perf_counter() - t0
        if warm_start:
            self._messages[frame_index] = msg
        del msg
        lab = labels.astype(np.int16)
        return HeightMapResult(lab, labels_to_heights(lab, self.heights), energies, len(energies),
                               bool(converged), timings,
                               dict(lam=lam, K=K, K_vu=K_vu, K_du=K_du, iterations=iterations,
                                    ground_margin=ground_margin,
                                    h_min=self.h_min, h_max=self.h_max, dh=self.dh,
                                    h_guard=self.n_guard * self.dh,
                                    h_body=self.n_body * self.dh,
                                    head_length=self.head_length, sampling=self.sampling,
                                    fine_weight=self.fine_weight,
                                    occlusion_margin=self.occlusion_margin,
                                    support_gamma=self.support_gamma,
                                    contrast_sigma=contrast_sigma, K_min=K_min,
                                    solver=solver))

    __call__ = solve


def compute_heightmap(rig, images: dict, params=None, **kw) -> HeightMapResult:
    """One call: descriptors, cost volume and BP for one rig frame (no caching kept)."""
    return HeightMapper(rig, params, cache_frames=1).solve(0, images, **kw)
