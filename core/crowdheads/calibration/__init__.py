"""Scene and camera geometry from the videos alone (paper section 2).

One module per step, each a function from plain data to plain data:

=====================  ==========================================================
:mod:`.matches`        SIFT features of every frame; unguided matches (RootSIFT,
                       ratio test, mutual check) and matches guided by the current
                       geometry (epipolar band, cheirality, above the ground);
                       the static ground matched in bird's-eye views
:mod:`.fundamental`    ``F_ij`` by PROSAC + MAGSAC++ and its inlier set ``S_ij``
:mod:`.pose`           ``E = K_j^T F K_i``, SVD, cheirality, refinement, laser scale
:mod:`.bootstrap`      first poses: ``F`` or the calibrated decomposition of the
                       dominant-plane homography, the candidates whose grounds agree
:mod:`.bundle`         common scale from triple matches, bundle adjustment
:mod:`.plane`          the ground plane of the metric reconstruction: the vertical,
                       the horizon and the camera height without any line
:mod:`.vanishing`      ``v`` and ``l`` per view from LSD segments (Manhattan),
                       one vertical fused over the views, or refined on the vertical
                       segments alone
:mod:`.ground`         camera-height labels, robust EM, ``H_ij^0``
:mod:`.alpha`          Eq. (1) votes and LMedS for ``alpha``
:mod:`.world`          world frame (z up, ground z = 0) from poses and ground
:mod:`.quality`        quality figures, their limits, the weakest link
:mod:`.accuracy`       errors against known cameras (tests, benchmarks only)
=====================  ==========================================================

:func:`calibrate_from_video` runs them on a scene and returns a
:class:`crowdheads.rig.Rig` (``source="video"``) with a diagnostics block;
:func:`calibrate_from_images` is the same on frames already in memory.

Order of the steps:

1. SIFT features of every selected frame (kept), unguided matches accumulated over the
   frames; a few frames kept for the static background.
2. Line segments of each view's background and its own Manhattan frame, where there are
   enough lines (optional: a scene without facades has none).
3. When every view has a vertical already (lines or ``vertical_vp``), the static ground of
   the backgrounds matched in bird's-eye views.
4. First poses (:mod:`.bootstrap`): per pair the pose of ``F`` and those of the
   dominant-plane homography, the candidates whose ground planes agree over the pairs; a
   pair whose ground disagrees with the others' is adjusted alone; scale and bundle
   adjustment.
5. The ground plane of the reconstruction (:mod:`.plane`) and the vertical: the ground
   plane's normal and the line segments' vertical, averaged when they agree, the ground's
   kept when they do not (``diagnostics.vertical`` gives each source and their
   disagreement).
6. Guided matching of every frame along the epipolar lines of the first poses, and of the
   bird's-eye ground views around the ground-plane homography; bundle adjustment again; the
   ground plane and the vertical again.
7. Ground identification (camera-height labels, robust EM) and ``H0``; the world frame
   (ground from the common ground plane); ``alpha`` from the votes (LMedS).
8. Quality figures and their limits (:mod:`.quality`, ``diagnostics.quality``).

The rig's ``v, l`` come from that vertical (``v ~ K_c R_c up``, ``l ~ K_c^-T R_c up``),
``H0`` from the ground cluster, ``alpha`` from the votes (the paper's path); ``K, R, t`` are
the bundle-adjusted poses in the world frame of :mod:`.world`; ``F`` is computed from those
poses (``F = K_j^-T [t]_x R K_i^-1``).  Where the paper's path has too little to work on,
the metric reconstruction takes over, and the diagnostics say so: ``H0`` of a pair whose
ground cluster is not found, or is more than ``h0_max_deviation_px`` from the metric ground
plane's homography (a periodic pavement), is that homography; ``alpha`` is that of the
metric cameras when too few matches vote.

Manual vanishing geometry: ``manual={camera_id: {"vertical_vp": [x, y], "horizon": [a, b,
c]}}`` (or the scene's per-camera fields ``vertical_vp`` / ``horizon`` when the scene file
has them) is kept for that camera; the reference camera's gives the world's vertical.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from itertools import combinations
from typing import Callable, Iterable

import numpy as np

from .. import camera as cm
from ..errors import UserError
from ..rig import CameraGeometry, Rig
from .alpha import alpha_votes, lmeds_alpha, refine_alphas
from .bundle import ScaleReport, bundle_adjust, propagate_scale
from .bootstrap import pair_candidates, select_candidates
from .fundamental import sampson_distance
from .ground import below_horizon, camera_height_labels, fit_ground_homography, identify_ground
from .matches import concat_tracks, frame_features, match_frames, match_ground_views, to_gray
from .plane import ground_plane, plane_homography
from .plane import transfer_errors as plane_transfer
from .quality import assess
from .pose import RelativePose, triangulate_pair
from .vanishing import (VanishingGeometry, detect_segments, from_up, fuse_vertical, manual_vanishing,
                        refine_vertical, static_background, vanishing_geometry)
from .world import world_cameras, world_frame

__all__ = ["CalibrationOptions", "calibrate_from_images", "calibrate_from_video", "select_frames"]

WORLD_RULE = ("z up = reference camera's K^-1 v; ground z = 0 at the median height of the ground "
              "cluster points; origin = ground point below the reference camera centre; x = the "
              "reference camera's x axis projected on the ground; y = z cross x")


@dataclass(frozen=True)
class CalibrationOptions:
    """Parameters of the calibration from video (defaults used by ``crowdheads calibrate``).

    Attributes
    ----------
    max_frames : int
        At most this many frames of the scene's range are matched (evenly spaced).
    max_features : int
        SIFT features per image and frame (the strongest).
    sift_contrast : float
        SIFT's contrast threshold of the frames' features.
    ground_view_features : int
        SIFT features of each bird's-eye view of the static ground (0: no such matching).
    ground_view_size : int
        Longer side of the bird's-eye views, pixels.
    ratio : float
        Lowe's ratio test.
    f_threshold : float
        Inlier threshold of ``F`` (pixels).
    ba_loss : str
        ``"soft_l1"`` or ``"huber"`` (scale ``ba_f_scale`` pixels).
    ba_max_points : int
        Tracks in the bundle adjustment (all triples first).
    sigma_baseline : float
        Laser distance standard deviation, metres (weight of the baseline priors).
    background_frames : int
        Frames in the temporal median used for the line segments.
    segment_min_length : float
        Shortest LSD segment used, pixels.
    vp_threshold_px : float
        Segment / vanishing point consistency threshold, pixels.
    fuse_vertical : bool
        Refine one vertical for all views with the bundle-adjusted rotations
        (:func:`.vanishing.fuse_vertical`); False keeps each view's own estimate.
    h0_threshold : float
        RANSAC threshold of the ground homography, pixels.
    h0_max_deviation_px : float
        A ground-cluster homography further than this (median over its matches, pixels) from
        the homography of the metric ground plane is replaced by the latter.
    em_components : int
        Gaussian components of the ground clustering.
    max_votes : int
        Non-ground matches solving Eq. (1), per pair.
    min_vote_height : float
        Matches lower than this (m) above the ground do not vote for alpha.
    root_sift : bool
        Match RootSIFT descriptors (:func:`.matches.root_sift`) instead of SIFT.
    guided : bool
        Second pass: match every frame again along the epipolar lines of the first pass's
        poses, and the bird's-eye ground views around its ground-plane homography.
    guided_bands_px : tuple of float
        One guided pass per entry: the search distance (pixels) of the matching to the epipolar
        lines of the previous pass, each pass followed by a bundle adjustment (a wide band
        first, so that a first pose a little off does not lock its own error in).
    guided_ground_px : float
        Search distance of the guided ground-view matching to the transferred ground point.
    rejoin_ground_matches : int
        A pair adjusted alone in the first pass joins the others when at least this many of its
        matches (and a tenth of them) lie on the common ground plane.
    guided_ratio : float
        Ratio test of the guided matching (among the candidates only).
    bootstrap_min_inliers : int
        Fewest inliers of ``F`` in the first (unguided) pass, per pair.
    h_threshold_px : float
        Inlier threshold of the dominant-plane homography of the first pass, pixels.
    bootstrap_inlier_px : float
        Sampson distance (pixels) of the first pass's matches to a candidate pose for the
        first bundle adjustment.
    bootstrap_agree_deg, bootstrap_agree_height : float
        Two pairs' candidate grounds agree when their normals are this close (degrees) and
        their reference camera heights within this fraction (:func:`.bootstrap.agree`).
    pair_plane_agree_deg, pair_height_agree : float
        After each pair's own bundle adjustment, pairs whose own ground planes differ by more
        than this (degrees, fraction of the height) from the others' are adjusted alone and
        reported (``diagnostics["pairs"]``).
    min_inliers : int
        Fewest inliers of ``F`` in the final pass, per pair.
    min_vertical_segments : int
        Fewest segments on a view's vertical direction for its own Manhattan frame, and in all
        views together for a vertical from segments alone.
    plane_threshold_px : float
        Transfer error threshold of the ground plane (:func:`.plane.ground_plane`), pixels.
    plane_min_inliers : int
        Fewest ground-plane inliers over all pairs.
    vertical_agree_deg : float
        The ground plane's and the segments' verticals are averaged when they differ by less
        than this or three combined standard deviations; otherwise the ground plane's is kept.
    vertical_ground_sigma_floor_deg, vertical_lines_sigma_floor_deg : float
        Smallest standard deviation given to the ground plane's and to the segments' vertical in
        that average (the ground plane's own spread leaves out the error of the poses it is
        measured with, a few hundredths to tenths of a degree).
    seed : int
        Seed of every random choice (reproducible results).
    """

    max_frames: int = 60
    max_features: int = 4000
    sift_contrast: float = 0.01
    ground_view_features: int = 8000
    ground_view_size: int = 1200
    ratio: float = 0.8
    f_threshold: float = 1.0
    ba_loss: str = "soft_l1"
    ba_f_scale: float = 1.0
    ba_max_points: int = 2000
    sigma_baseline: float = 0.01
    background_frames: int = 15
    segment_min_length: float = 25.0
    vp_threshold_px: float = 1.0
    fuse_vertical: bool = True
    h0_threshold: float = 1.5
    h0_max_deviation_px: float = 0.5
    em_components: int = 3
    max_votes: int = 1500
    min_vote_height: float = 0.3
    root_sift: bool = True
    guided: bool = True
    guided_bands_px: tuple = (3.0,)
    rejoin_ground_matches: int = 30
    guided_ratio: float = 0.8
    guided_ground_px: float = 4.0
    bootstrap_min_inliers: int = 25
    h_threshold_px: float = 2.0
    bootstrap_inlier_px: float = 3.0
    bootstrap_agree_deg: float = 3.0
    bootstrap_agree_height: float = 0.1
    pair_plane_agree_deg: float = 2.0
    pair_height_agree: float = 0.05
    min_inliers: int = 50
    min_vertical_segments: int = 8
    plane_threshold_px: float = 1.5
    plane_min_inliers: int = 20
    vertical_agree_deg: float = 0.5
    vertical_ground_sigma_floor_deg: float = 0.1
    vertical_lines_sigma_floor_deg: float = 0.02
    seed: int = 0


def select_frames(indices, max_frames: int) -> list[int]:
    """At most ``max_frames`` evenly spaced items of ``indices`` (first and last kept)."""
    idx = list(indices)
    if len(idx) <= max_frames:
        return idx
    pos = np.unique(np.round(np.linspace(0, len(idx) - 1, max_frames)).astype(int))
    return [idx[p] for p in pos]


def _clean(o):
    """JSON-ready copy (numpy scalars/arrays -> Python; NaN -> None)."""
    if isinstance(o, dict):
        return {str(k): _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, np.ndarray):
        return _clean(o.tolist())
    if isinstance(o, (np.bool_, bool)):
        return bool(o)
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (float, np.floating)):
        return float(o) if np.isfinite(o) else None
    return o


def _angle(a, b) -> float:
    a = np.asarray(a, float) / np.linalg.norm(a)
    b = np.asarray(b, float) / np.linalg.norm(b)
    return float(np.degrees(np.arccos(np.clip(a @ b, -1.0, 1.0))))


def _pair_plane(tracks, inl: dict, K: dict, reference: str, j: str, pose, opt):
    """Ground plane of one pair's inliers alone (None if not found)."""
    m = inl[j]
    if m.sum() < opt.plane_min_inliers:
        return None
    return ground_plane({j: tracks.x[reference][m]}, {j: tracks.x[j][m]}, K, {j: pose}, reference,
                        threshold_px=opt.plane_threshold_px, min_inliers=opt.plane_min_inliers, seed=opt.seed)


def _consistent_pairs(planes: dict, support: dict, opt, max_deg: float | None = None,
                      max_height: float | None = None) -> tuple[set, dict]:
    """The largest set of pairs whose own ground planes agree (normal and reference height).

    Pairs without a plane of their own cannot be checked and are kept.  Returns the set of
    pairs left out and, per pair, the angle (degrees) and relative height difference to the
    mean plane of the kept pairs.
    """
    max_deg = opt.pair_plane_agree_deg if max_deg is None else max_deg
    max_height = opt.pair_height_agree if max_height is None else max_height
    have = [j for j in planes if planes[j] is not None]
    best, best_key = set(have[:1]), None
    for r in range(len(have), 0, -1):
        for sub in combinations(have, r):
            ok = all(_angle(planes[a].normal, planes[b].normal) <= max_deg and
                     abs(planes[a].height - planes[b].height) <= max_height * max(planes[a].height, planes[b].height)
                     for a, b in combinations(sub, 2))
            if ok:
                key = (len(sub), sum(support[j] for j in sub))
                if best_key is None or key > best_key:
                    best, best_key = set(sub), key
        if best_key is not None:
            break
    out = set(have) - best
    rep = {}
    if best:
        n = np.sum([planes[j].normal for j in best], axis=0)
        n /= np.linalg.norm(n)
        h = float(np.mean([planes[j].height for j in best]))
        for j in planes:
            if planes[j] is None:
                rep[j] = {"status": "no ground plane of its own"}
                continue
            rep[j] = {"plane_vs_common_deg": _angle(planes[j].normal, n),
                      "height_vs_common": float(planes[j].height / h - 1.0),
                      "plane_inliers": planes[j].n_inliers,
                      "status": "left out" if j in out else "consistent"}
    return out, rep


def _adjust(tracks, inl: dict, K: dict, reference: str, nbs: list, baselines: dict, opt, poses: dict,
            report: dict, T: dict, isolate: set) -> dict:
    """Common scale and bundle adjustment of the pairs not in ``isolate`` (jointly), of each pair of
    ``isolate`` alone (so that a wrong pose does not pull the others), ``F`` of the adjusted poses
    and its inliers (Sampson distance below ``2 f_threshold``)."""
    t0 = time.perf_counter()
    joint = [j for j in nbs if j not in isolate]
    adj, srep_all, ba = {}, None, None
    if joint:
        metric, srep_all = propagate_scale(tracks, {j: inl[j] for j in joint}, K, {j: poses[j] for j in joint},
                                           baselines)
        ba = bundle_adjust(tracks, {j: inl[j] for j in joint}, K, metric, baselines, loss=opt.ba_loss,
                           f_scale=opt.ba_f_scale, sigma_baseline=opt.sigma_baseline,
                           max_points=opt.ba_max_points, seed=opt.seed)
        adj.update(ba.poses)
    src = dict(srep_all.source) if srep_all else {}
    ntr = dict(srep_all.n_triples) if srep_all else {}
    rat = dict(srep_all.laser_ratio) if srep_all else {}
    spr = dict(srep_all.spread or {}) if srep_all else {}
    for j in nbs:
        if j in joint:
            continue
        p = poses[j]
        b1 = bundle_adjust(tracks, {j: inl[j]}, K, {j: (p.R, baselines[j] * p.t / np.linalg.norm(p.t))},
                           baselines, loss=opt.ba_loss, f_scale=opt.ba_f_scale, sigma_baseline=opt.sigma_baseline,
                           max_points=opt.ba_max_points, seed=opt.seed)
        adj[j] = b1.poses[j]
        src[j], ntr[j], rat[j], spr[j] = "laser (adjusted alone)", 0, float("nan"), float("nan")
        if ba is None:
            ba = b1
    ba = replace(ba, poses={j: adj[j] for j in nbs})
    T["bundle"] = T.get("bundle", 0.0) + time.perf_counter() - t0
    Fba, final = {}, {}
    for j in nbs:
        R, t = ba.poses[j]
        F = np.linalg.inv(K[j]).T @ cm._skew(np.asarray(t, float)) @ R @ np.linalg.inv(K[reference])
        Fba[j] = F / np.linalg.norm(F)
        ok = tracks.has(j)
        d = np.full(len(tracks), np.inf)
        d[ok] = sampson_distance(Fba[j], tracks.x[reference][ok], tracks.x[j][ok])
        final[j] = ok & (d < 2 * opt.f_threshold)
        e = d[final[j]]
        report[j]["inliers"] = int(final[j].sum())
        report[j]["sampson_rms_px"] = float(np.sqrt(np.mean(e ** 2))) if e.size else float("nan")
    return {"tracks": tracks, "inliers": final, "poses": poses, "scale": ScaleReport(src, ntr, rat, spr), "ba": ba,
            "Fba": Fba, "report": report, "isolated": set(isolate)}


def _on_ground(geo: dict, j: str, opt) -> bool:
    """Whether enough of pair ``j``'s inliers lie on the common ground plane (its pose agrees)."""
    n = int(geo.get("on_plane", {}).get(j, np.zeros(0, bool)).sum())
    return n >= opt.rejoin_ground_matches and n >= 0.1 * max(geo["report"][j].get("inliers", 0), 1)


def _with_candidate(boot: dict, j: str, c, K: dict, reference: str, opt) -> dict:
    """A copy of the first-pass geometry with pair ``j``'s pose replaced by candidate ``c``."""
    tr = boot["tracks"]
    F = c.F(K[reference], K[j])
    ok = tr.has(j)
    d = np.full(len(tr), np.inf)
    d[ok] = sampson_distance(F, tr.x[reference][ok], tr.x[j][ok])
    ba = replace(boot["ba"], poses={**boot["ba"].poses, j: (c.R, c.t)})
    return {**boot, "ba": ba, "Fba": {**boot["Fba"], j: F}, "inliers": {**boot["inliers"], j: d < opt.bootstrap_inlier_px},
            "isolated": set(boot["isolated"]) | {j}}


def _bootstrap_geometry(tracks, K: dict, reference: str, nbs: list, baselines: dict, opt, T: dict) -> dict:
    """First pass: candidate poses of every pair (:mod:`.bootstrap`), the ones whose grounds agree,
    each pair adjusted alone, the pairs whose ground planes agree adjusted together."""
    t0 = time.perf_counter()
    cands, report = {}, {}
    for j in nbs:
        xi, xj, _ = tracks.pair(j)
        pair = f"{reference}-{j}"
        if len(xi) < 15:
            raise UserError(f"calibration: only {len(xi)} matches between cameras {pair}; need at least 15: "
                            f"more frames, or frames with more motion of the crowd, give more matches; check "
                            f"that the cameras overlap and are synchronized")
        cands[j], report[j] = pair_candidates(xi, xj, tracks.pair_ratio(j), K[reference], K[j], baselines[j],
                                              opt.f_threshold, opt.h_threshold_px, opt.bootstrap_min_inliers,
                                              opt.plane_threshold_px, pair=pair, seed=opt.seed)
        if not cands[j]:
            why = report[j].get("fundamental", {}).get("error", "")
            raise UserError(f"calibration: cameras {pair}: no relative pose from the {len(xi)} matches ({why}; "
                            f"the dominant plane of the matches, {report[j]['homography']['inliers']} of them, "
                            f"is not a ground both cameras look down on); more frames, frames with people "
                            f"walking in the common view, or a larger image size give more matches")
    T["fundamental"] = T.get("fundamental", 0.0) + time.perf_counter() - t0
    t0 = time.perf_counter()
    chosen, sel = select_candidates(cands, opt.bootstrap_agree_deg, opt.bootstrap_agree_height)
    inl, poses = {}, {}
    for j in nbs:
        c = chosen[j]
        report[j]["source"] = c.source
        report[j]["candidates"] = len(cands[j])
        ok = tracks.has(j)
        d = np.full(len(tracks), np.inf)
        d[ok] = sampson_distance(c.F(K[reference], K[j]), tracks.x[reference][ok], tracks.x[j][ok])
        inl[j] = d < opt.bootstrap_inlier_px
        poses[j] = RelativePose(c.R, c.t / np.linalg.norm(c.t), int(inl[j].sum()), int(ok.sum()))
    planes = {j: _pair_plane(tracks, inl, K, reference, j, (chosen[j].R, chosen[j].t), opt) for j in nbs}
    out, cons = _consistent_pairs(planes, {j: int(inl[j].sum()) for j in nbs}, opt,
                                  opt.bootstrap_agree_deg, opt.bootstrap_agree_height)
    T["pose"] = T.get("pose", 0.0) + time.perf_counter() - t0
    geo = _adjust(tracks, inl, K, reference, nbs, baselines, opt, poses, report, T, out)
    geo["selection"] = sel
    geo["consistency"] = cons
    geo["candidates"] = cands
    geo["chosen"] = chosen
    return geo


def _guided_geometry(tracks, K: dict, reference: str, nbs: list, baselines: dict, opt, prev: dict,
                     T: dict, band: float) -> dict:
    """Second pass: the bundle adjustment again, from the first pass's poses, on the guided matches."""
    inl, poses, report = {}, {}, {}
    for j in nbs:
        ok = tracks.has(j)
        d = np.full(len(tracks), np.inf)
        d[ok] = sampson_distance(prev["Fba"][j], tracks.x[reference][ok], tracks.x[j][ok])
        inl[j] = d < band
        R, t = prev["ba"].poses[j]
        poses[j] = RelativePose(R, t / np.linalg.norm(t), int(inl[j].sum()), int(ok.sum()))
        report[j] = {"source": "guided"}
    geo = _adjust(tracks, inl, K, reference, nbs, baselines, opt, poses, report, T, prev["isolated"])
    geo["consistency"] = prev["consistency"]
    return geo


def _plane_of(geo: dict, K: dict, reference: str, nbs: list, opt):
    """:func:`.plane.ground_plane` of the inliers of the pairs adjusted together (or None), and per
    pair (all of them) the rows of ``geo["tracks"]`` on that plane."""
    tr, inl, ba = geo["tracks"], geo["inliers"], geo["ba"]
    use = [j for j in nbs if j not in geo["isolated"]] or list(nbs)
    xr = {j: tr.x[reference][inl[j]] for j in use}
    xn = {j: tr.x[j][inl[j]] for j in use}
    gp = ground_plane(xr, xn, K, {j: ba.poses[j] for j in use}, reference, threshold_px=opt.plane_threshold_px,
                      min_inliers=opt.plane_min_inliers, seed=opt.seed)
    on = {}
    for j in nbs:
        m = np.zeros(len(tr), bool)
        if gp is not None:
            rows = np.flatnonzero(inl[j])
            R, t = ba.poses[j]
            e = plane_transfer(tr.x[reference][rows], tr.x[j][rows], K[reference], K[j], R, t, gp.normal[None],
                               np.array([gp.height]))[:, 0]
            m[rows[e < opt.plane_threshold_px]] = True
        on[j] = m
    return gp, on


def _sigma_deg(cov) -> float:
    cov = np.asarray(cov, float)
    if not np.all(np.isfinite(cov)):
        return float("nan")
    return float(np.degrees(np.sqrt(max(np.trace(cov), 0.0) / 2)))


def _vertical_sources(plane, segs: dict, single: dict, K: dict, Rrel: dict, reference: str, opt) -> dict:
    """Estimates of the up direction (reference frame) with their spread, by source.

    ``"ground"``: the ground plane's normal.  ``"lines"``: the segments of all views, a
    Manhattan frame fused over the views (:func:`.vanishing.fuse_vertical`) from a view's own
    frame, or, when no view has one, the vertical segments alone around the ground's vertical
    (:func:`.vanishing.refine_vertical`).
    """
    out = {}
    if plane is not None:
        out["ground"] = {"up": plane.normal, "sigma_deg": plane.sigma_deg, "n_inliers": plane.n_inliers,
                         "rms_px": plane.rms_px, "spread_m": plane.spread_m, "camera_height_m": plane.height}
    auto = [c for c in segs if len(segs[c])]
    have = [c for c in auto if single.get(c) is not None]
    views = [(segs[c], K[c], Rrel[c]) for c in auto]
    if have and opt.fuse_vertical:
        c0 = reference if reference in have else have[0]
        D0 = single[c0].directions @ Rrel[c0]              # rows back to the reference frame
        D, info = fuse_vertical(views, D0, opt.vp_threshold_px)
        nseg = sum(info["views"][k]["n_segments"][0] for k in range(len(auto)))
        out["lines"] = {"up": D[0], "sigma_deg": _sigma_deg(info["up_cov"]), "method": "manhattan",
                        "from_view": c0, "vertical_segments": int(nseg), "D": D, "views": auto,
                        "per_view": info["views"]}
    elif have:
        c0 = reference if reference in have else have[0]
        out["lines"] = {"up": Rrel[c0].T @ single[c0].up, "sigma_deg": float("nan"), "method": "single view",
                        "from_view": c0, "vertical_segments": int(single[c0].n_segments[0])}
    elif plane is not None and views:
        up, info = refine_vertical(views, plane.normal, opt.vp_threshold_px)
        nseg = int(sum(info["n_segments"]))
        if nseg >= opt.min_vertical_segments:
            out["lines"] = {"up": up, "sigma_deg": _sigma_deg(info["up_cov"]), "method": "vertical segments",
                            "vertical_segments": nseg, "views": auto,
                            "per_view": {k: {"n_segments": [info["n_segments"][k]],
                                             "residual_px": [info["residual_px"][k]]} for k in range(len(auto))}}
    return out


def _choose_vertical(src: dict, opt) -> tuple:
    """Fused up (reference frame) and a report: inverse-variance mean of the agreeing sources."""
    rep = {"sources": {k: {kk: vv for kk, vv in v.items() if kk not in ("D", "per_view", "views")}
                       for k, v in src.items()}}
    if not src:
        return None, rep
    if "ground" in src and "lines" in src:
        g, ln = src["ground"], src["lines"]
        ang = _angle(g["up"], ln["up"])
        rep["disagreement_deg"] = ang
        sg = g["sigma_deg"] if np.isfinite(g["sigma_deg"]) else 1.0
        sl = ln["sigma_deg"] if np.isfinite(ln["sigma_deg"]) else 1.0
        sg, sl = max(sg, opt.vertical_ground_sigma_floor_deg), max(sl, opt.vertical_lines_sigma_floor_deg)
        if ang <= max(3.0 * np.hypot(sg, sl), opt.vertical_agree_deg):
            u = g["up"] / sg ** 2 + ln["up"] / sl ** 2
            rep["chosen"] = "ground+lines"
            rep["sigma_deg"] = float(1.0 / np.sqrt(1.0 / sg ** 2 + 1.0 / sl ** 2))
            return u / np.linalg.norm(u), rep
        rep["chosen"] = "ground"
        rep["rejected"] = "lines"
        rep["sigma_deg"] = g["sigma_deg"]
        return np.asarray(g["up"], float), rep
    k = "ground" if "ground" in src else "lines"
    rep["chosen"] = k
    rep["sigma_deg"] = src[k]["sigma_deg"]
    return np.asarray(src[k]["up"], float), rep


def calibrate_from_images(frames: Iterable, reference: str, K: dict, baselines: dict,
                          ids: list | None = None, sizes: dict | None = None,
                          manual: dict | None = None, options: CalibrationOptions | None = None,
                          progress: Callable | None = None, n_frames: int | None = None,
                          diagnostics: dict | None = None) -> Rig:
    """Infer the rig from synchronized frames (paper section 2).

    Parameters
    ----------
    frames : iterable of (int, dict of str -> image)
        ``(frame_index, {camera_id: (H, W, 3) uint8 RGB})``, already undistorted.
    reference : str
        Reference camera id.
    K : dict of str -> (3, 3)
        Intrinsics per camera.
    baselines : dict of str -> float
        Laser distances reference -> neighbour, metres.
    ids : list of str, optional
        Camera order (default: the order of ``K``).
    sizes : dict of str -> (width, height), optional
        Image sizes (default: from the first frame).
    manual : dict of str -> dict, optional
        Per camera ``{"vertical_vp": [x, y] or [x, y, w], "horizon": [a, b, c]}`` given by
        hand (either or both); those cameras keep them.
    options : CalibrationOptions
    progress : callable, optional
        ``progress(step: str, fraction: float)``.
    n_frames : int, optional
        Number of frames in ``frames`` (for progress).
    diagnostics : dict, optional
        Extra entries for the diagnostics block.

    Returns
    -------
    Rig
        ``source="video"``; cameras in ``ids`` order; ``diagnostics["quality"]`` holds the
        figures of :func:`.quality.assess` (checked by ``crowdheads calibrate``).

    Raises
    ------
    UserError
        Too few matches, no vertical direction, missing baseline, degenerate geometry.
    """
    opt = options or CalibrationOptions()
    ids = list(ids) if ids is not None else list(K)
    if reference not in ids:
        raise UserError(f"calibration: reference camera {reference!r} is not one of {ids}")
    nbs = [c for c in ids if c != reference]
    if not nbs:
        raise UserError("calibration: at least one camera besides the reference is needed")
    for j in nbs:
        if not baselines.get(j):
            raise UserError(f"calibration: camera {j!r} has no `baseline`: give the laser-measured "
                            f"distance from camera {j!r} to the reference camera {reference!r} "
                            f"(metres) in its [[camera]] table")
    manual = manual or {}
    prog = progress or (lambda step, frac: None)
    T = {}
    diag = {"method": "video", "reference": reference}
    warnings: list[str] = []

    # -- step 1: features of every frame (kept for the guided matching), a few gray frames for
    #    the static background, unguided matches
    t0 = time.perf_counter()
    keep_every = max(1, int(np.ceil((n_frames or opt.max_frames) / max(opt.background_frames, 1))))
    bg_frames = {c: [] for c in ids}
    seen_sizes = {}
    used = []

    def wrapped():
        for k, (fi, views) in enumerate(frames):
            used.append(int(fi))
            for c in ids:
                if c not in views:
                    raise UserError(f"calibration: frame {fi} has no image for camera {c!r}")
                seen_sizes.setdefault(c, (views[c].shape[1], views[c].shape[0]))
            if k % keep_every == 0 and len(bg_frames[ids[0]]) < opt.background_frames:
                for c in ids:
                    bg_frames[c].append(to_gray(views[c]))
            yield fi, views

    feats = frame_features(wrapped(), ids, opt.max_features, progress=lambda f: prog("matches", f),
                           n_total=n_frames, contrast=opt.sift_contrast)
    sizes = dict(sizes or seen_sizes)
    if not feats:
        raise UserError("calibration: no frames to match (check the [frames] range of the scene file)")
    tracks = match_frames(feats, reference, ids, opt.ratio, True, opt.root_sift)
    T["matches"] = time.perf_counter() - t0
    diag["frames_used"] = used
    diag["frame_matches"] = {j: tracks.n_pair(j) for j in nbs}

    # -- step 5 (first part): line segments and each view's own Manhattan frame (optional)
    t0 = time.perf_counter()
    single: dict = {}
    segs: dict[str, np.ndarray] = {}
    line_errors = {}
    backgrounds = {c: static_background(bg_frames[c]) for c in ids}
    man_vg = {}
    for c in ids:
        m = manual.get(c) or {}
        if m.get("vertical_vp") is not None or m.get("horizon") is not None:
            man_vg[c] = manual_vanishing(K[c], m.get("vertical_vp"), m.get("horizon"))
            continue
        segs[c] = detect_segments(backgrounds[c], opt.segment_min_length)
        try:
            single[c] = vanishing_geometry(segs[c], K[c], opt.vp_threshold_px, camera=c, seed=opt.seed,
                                           min_vertical=opt.min_vertical_segments)
        except UserError as e:
            single[c] = None
            line_errors[c] = str(e).replace("calibration: ", "")
    T["vanishing"] = time.perf_counter() - t0
    up_pass1 = {c: (man_vg[c].up if c in man_vg else single[c].up if single.get(c) is not None else None)
                for c in ids}

    # -- step 1b: the static ground in bird's-eye views, when every view has a vertical already
    t0 = time.perf_counter()
    all_tracks = tracks
    if opt.ground_view_features > 0 and all(u is not None for u in up_pass1.values()):
        gt = match_ground_views(backgrounds, K, up_pass1, reference, opt.ground_view_features, opt.ratio,
                                max_side=opt.ground_view_size, root=opt.root_sift)
        diag["ground_view_matches"] = {j: gt.n_pair(j) for j in nbs}
        all_tracks = concat_tracks(tracks, gt)
    T["ground_views"] = time.perf_counter() - t0
    prog("ground_views", 1.0)

    # -- steps 2-4, first pass (unguided matches): candidate poses, bundle adjustment
    geo = _bootstrap_geometry(all_tracks, K, reference, nbs, baselines, opt, T)
    prog("pose", 1.0)
    passes = [{"matches": {j: all_tracks.n_pair(j) for j in nbs}, "selection": geo["selection"],
               "pairs": geo["report"]}]

    def vertical_now(geo):
        t0 = time.perf_counter()
        plane, on_plane = _plane_of(geo, K, reference, nbs, opt)
        geo["on_plane"] = on_plane
        Rrel = {c: (np.eye(3) if c == reference else geo["ba"].poses[c][0]) for c in ids}
        src = _vertical_sources(plane, segs, single, K, Rrel, reference, opt)
        up, rep = _choose_vertical(src, opt)
        T["vertical"] = T.get("vertical", 0.0) + time.perf_counter() - t0
        return plane, src, up, rep, Rrel

    plane, src, up_ref, vrep, Rrel = vertical_now(geo)

    # -- pass 2: guided matching with the first geometry (frames along the epipolar lines, the
    #    ground views around the ground-plane homography), then steps 2-4 again
    gt_cache = {}

    def guided_passes(geo, plane, up_ref, Rrel, record=True):
        state = (geo, plane, None, up_ref, None, Rrel)
        for k, band in enumerate(opt.guided_bands_px if opt.guided else ()):
            geo, plane, _, up_ref, _, Rrel = state
            t0 = time.perf_counter()
            gpose = {j: (K[reference], K[j], *geo["ba"].poses[j]) for j in nbs}
            tr = match_frames(feats, reference, ids, opt.ratio, True, opt.root_sift, guide=geo["Fba"],
                              guide_px=band, guide_ratio=opt.guided_ratio, guide_pose=gpose,
                              guide_plane=None if plane is None else (plane.normal, plane.height))
            all_tr = tr
            if record:
                diag["frame_matches_guided"] = {j: tr.n_pair(j) for j in nbs}
            T["guided"] = T.get("guided", 0.0) + time.perf_counter() - t0
            prog("guided", (k + 1) / len(opt.guided_bands_px))
            t0 = time.perf_counter()
            ups = {c: (man_vg[c].up if c in man_vg else Rrel[c] @ up_ref if up_ref is not None else None)
                   for c in ids}
            if "gt" not in gt_cache and opt.ground_view_features > 0 and all(u is not None for u in ups.values()):
                guide = None
                if plane is not None:
                    guide = {j: plane_homography(K[reference], K[j], *geo["ba"].poses[j], plane.normal,
                                                 plane.height) for j in nbs}
                gt_cache["gt"] = match_ground_views(backgrounds, K, ups, reference, opt.ground_view_features,
                                                    opt.ratio, max_side=opt.ground_view_size, root=opt.root_sift,
                                                    guide=guide, guide_px=opt.guided_ground_px)
                diag["ground_view_matches"] = {j: gt_cache["gt"].n_pair(j) for j in nbs}
            if "gt" in gt_cache:
                all_tr = concat_tracks(tr, gt_cache["gt"])
            T["ground_views"] += time.perf_counter() - t0
            geo = _guided_geometry(all_tr, K, reference, nbs, baselines, opt, geo, T, band)
            if record:
                passes.append({"matches": {j: all_tr.n_pair(j) for j in nbs}, "band_px": band,
                               "pairs": geo["report"]})
            state = (geo, *vertical_now(geo))
        geo, plane, src, up_ref, vrep, Rrel = state if state[2] is not None else (geo, *vertical_now(geo))
        # a pair adjusted alone whose matches lie on the common ground after all joins the others
        if geo["isolated"] and plane is not None:
            back = {j for j in geo["isolated"] if _on_ground(geo, j, opt)}
            if back:
                poses = {j: RelativePose(R, t / np.linalg.norm(t)) for j, (R, t) in geo["ba"].poses.items()}
                cons = geo["consistency"]
                geo = _adjust(geo["tracks"], geo["inliers"], K, reference, nbs, baselines, opt, poses,
                              {j: dict(geo["report"][j]) for j in nbs}, T, geo["isolated"] - back)
                geo["consistency"] = cons
                for j in back:
                    geo["consistency"].setdefault(j, {})["status"] = "joined (its matches lie on the common ground)"
                plane, src, up_ref, vrep, Rrel = vertical_now(geo)
        return geo, plane, src, up_ref, vrep, Rrel

    boot = geo
    geo, plane, src, up_ref, vrep, Rrel = guided_passes(geo, plane, up_ref, Rrel)
    # a pair whose matches miss the common ground has a wrong first pose: its other candidates
    # are tried (guided passes again from each), the one with most matches on the ground kept
    retried = {}
    if opt.guided and plane is not None and len(nbs) > 1:
        for j in nbs:
            if _on_ground(geo, j, opt) or len(boot["candidates"][j]) < 2:
                continue
            best_n = int(geo["on_plane"][j].sum())
            retried[j] = {"ground_matches_before": best_n, "tried": []}
            for c in boot["candidates"][j]:
                if c is boot["chosen"][j]:
                    continue
                trial = _with_candidate(boot, j, c, K, reference, opt)
                res = guided_passes(trial, plane, up_ref, Rrel, record=False)
                n = int(res[0]["on_plane"][j].sum()) if res[1] is not None else 0
                retried[j]["tried"].append({"source": c.source, "ground_matches": n})
                if _on_ground(res[0], j, opt) and n > best_n:
                    best_n = n
                    geo, plane, src, up_ref, vrep, Rrel = res
                    retried[j]["kept"] = c.source
    diag["first_pose_retried"] = retried
    prog("bundle", 1.0)
    tracks, inl, ba, Fba, srep = geo["tracks"], geo["inliers"], geo["ba"], geo["Fba"], geo["scale"]
    diag["passes"] = passes
    diag["pairs"] = geo["consistency"]
    diag["pairs_left_out"] = geo.get("left_out", sorted(geo["isolated"]))
    diag["matches"] = {j: tracks.n_pair(j) for j in nbs}
    diag["inliers"] = {j: geo["report"][j]["inliers"] for j in nbs}
    diag["fundamental"] = {j: {"sampson_rms_px": geo["report"][j]["sampson_rms_px"]} for j in nbs}
    n_tri = int(np.sum(sum(inl[j].astype(int) for j in nbs) >= 2))
    diag["triple_matches"] = n_tri
    diag["scale"] = {j: {"source": srep.source[j], "n_triples": srep.n_triples[j],
                         "propagated_over_laser": srep.laser_ratio[j]} for j in nbs}
    diag["bundle"] = {"rms_before_px": ba.rms_before, "rms_after_px": ba.rms_after,
                      "median_after_px": ba.median_after, "points": ba.n_points,
                      "observations": ba.n_observations, "points_in_3_views": ba.n_triples,
                      "evaluations": ba.nfev, "loss": opt.ba_loss, "gross_outliers_left_out": ba.n_gross}
    for j in nbs:
        r = srep.laser_ratio[j]
        sp = (srep.spread or {}).get(j, float("nan"))
        if np.isfinite(r) and abs(r - 1) > 0.02 and srep.n_triples[j] >= 50 and not sp > 0.05:
            warnings.append(f"camera {j!r}: the scale propagated by triple matches gives a baseline "
                            f"{100 * (r - 1):+.1f}% from the laser distance {baselines[j]:g} m; check "
                            f"that measurement")

    # -- step 5 (second part): the vertical of every view
    if up_ref is None and reference not in man_vg:
        why = "; ".join(f"camera {c!r}: {m}" for c, m in line_errors.items())
        raise UserError(f"calibration: no vertical direction: no ground plane was found in the matches "
                        f"and the line segments give none ({why}); give `vertical_vp = [x, y]` (pixels, "
                        f"the image of the vertical direction) in the reference [[camera]] of the scene file")
    if reference in man_vg:
        up_ref = man_vg[reference].up
        vrep["chosen"] = "manual"
    vg: dict[str, VanishingGeometry] = {}
    for c in ids:
        if c in man_vg:
            vg[c] = man_vg[c]
            continue
        d = src.get("lines", {}).get("D")
        vg[c] = from_up(K[c], Rrel[c] @ up_ref, "video: " + vrep.get("chosen", ""),
                        None if d is None else d @ Rrel[c].T)
    vrep["line_errors"] = line_errors
    diag["vertical"] = vrep
    diag["vanishing"] = {"fused": src.get("lines", {}).get("method")}
    for c in ids:
        e = {"source": vg[c].source}
        s1 = single.get(c)
        if s1 is not None:
            e["segments"] = {"vertical": int(s1.n_segments[0]), "horizontal_1": int(s1.n_segments[1]),
                             "horizontal_2": int(s1.n_segments[2])}
            e["residual_px"] = {"vertical": s1.residual_px[0], "horizontal_1": s1.residual_px[1],
                                "horizontal_2": s1.residual_px[2]}
            e["single_view_vs_final_deg"] = _angle(s1.up, vg[c].up)
        elif c in line_errors:
            e["single_view"] = line_errors[c]
        if plane is not None:
            e["ground_plane_vs_final_deg"] = _angle(Rrel[c] @ plane.normal, vg[c].up)
        diag["vanishing"][c] = e

    # -- step 6: ground identification (camera-height labels, robust EM) and H0; a pair whose
    #    ground cluster cannot be found takes H0 from the metric ground plane (after the world frame)
    t0 = time.perf_counter()
    ground, H0, gpts, h0_source = {}, {}, [], {}
    for j in nbs:
        R, t = ba.poses[j]
        rows = np.flatnonzero(inl[j])
        xi, xj = tracks.x[reference][rows], tracks.x[j][rows]
        below = below_horizon(xi, vg[reference].l, 2.0) & below_horizon(xj, vg[j].l, 2.0)
        lab = np.full(rows.size, np.nan)
        lab[below] = camera_height_labels(xi[below], xj[below], Fba[j], vg[reference].v, vg[reference].l,
                                          vg[j].v, K[reference], K[j], R, t)
        try:
            gc = identify_ground(lab, opt.em_components, pair=f"{reference}-{j}")
            H, hin = fit_ground_homography(xi[gc.mask], xj[gc.mask], opt.h0_threshold, pair=f"{reference}-{j}")
        except UserError as e:
            if plane is None:
                raise
            h0_source[j] = "metric ground plane (" + str(e).replace("calibration: ", "") + ")"
            ground[j] = (None, np.zeros(len(tracks), bool), None)
            continue
        H0[j] = H
        h0_source[j] = "ground cluster"
        gmask = np.zeros(len(tracks), bool)
        gmask[rows[gc.mask]] = True
        ground[j] = (gc, gmask, hin)
        gi = rows[gc.mask][hin]
        gpts.append(triangulate_pair(K[reference], K[j], R, t, tracks.x[reference][gi], tracks.x[j][gi]))
    if plane is not None:                   # the common ground plane's matches place the ground
        gpts = []
        for j in nbs:
            if j in geo["isolated"]:
                continue
            R, t = ba.poses[j]
            gi = np.flatnonzero(geo["on_plane"][j])
            gpts.append(triangulate_pair(K[reference], K[j], R, t, tracks.x[reference][gi], tracks.x[j][gi]))
    T["ground"] = time.perf_counter() - t0
    diag["ground"] = {}
    for j in nbs:
        gc, gmask, hin = ground[j]
        if gc is None:
            diag["ground"][j] = {"h0_source": h0_source[j]}
            continue
        rows = np.flatnonzero(gmask)
        e = np.linalg.norm(cm.apply_homography(H0[j], tracks.x[reference][rows]) - tracks.x[j][rows], axis=1)
        diag["ground"][j] = {"cluster_size": gc.size, "labelled": int(np.isfinite(gc.labels).sum()),
                             "camera_height_m": gc.camera_height, "sigma_m": gc.sigma,
                             "h0_inliers": int(hin.sum()), "h0_rms_px": float(np.sqrt(np.mean(e[hin] ** 2))),
                             "h0_source": h0_source[j]}
    prog("ground", 1.0)

    # -- world frame and cameras
    t0 = time.perf_counter()
    wf = world_frame(up_ref, np.vstack(gpts))
    cams = world_cameras(wf, K, ba.poses, reference, sizes)
    for j in nbs:
        Hm = cm.plane_homography(cams[reference], cams[j], 0.0)
        Hm = Hm / Hm[2, 2]
        if j not in H0:
            H0[j] = Hm
            continue
        rows = np.flatnonzero(ground[j][1] | geo["on_plane"].get(j, ground[j][1]))
        xr = tracks.x[reference][rows]
        dev = float(np.median(np.linalg.norm(cm.apply_homography(H0[j], xr) - cm.apply_homography(Hm, xr), axis=1)))
        if plane is not None and dev > opt.h0_max_deviation_px:
            H0[j] = Hm
            h0_source[j] = (f"metric ground plane (the ground cluster's homography is {dev:.1f} px from it: "
                            f"a periodic ground or another plane)")
            diag["ground"][j]["h0_source"] = h0_source[j]
    T["world"] = time.perf_counter() - t0

    # -- step 7: alpha votes, LMedS, joint refinement; alpha of the metric cameras when too few
    #    matches above the ground vote
    t0 = time.perf_counter()
    lm, pairs, alpha_note = {}, [], None
    gi_, li_ = vg[reference].v, vg[reference].l
    try:
        for j in nbs:
            R, t = ba.poses[j]
            rows = np.flatnonzero(inl[j] & ~ground[j][1])
            vt = alpha_votes(tracks.x[reference][rows], tracks.x[j][rows], H0[j], Fba[j], gi_, li_,
                             vg[j].v, vg[j].l, K[reference], K[j], R, t, opt.min_vote_height,
                             max_votes=opt.max_votes, seed=opt.seed)
            est = lmeds_alpha(vt, H0[j], gi_, li_, vg[j].v, vg[j].l, seed=opt.seed, pair=f"{reference}-{j}")
            lm[j] = est
            pairs.append((j, vt, est.inliers, H0[j], vg[j].v, vg[j].l))
        a_i0 = float(np.median([lm[j].alpha_i for j in nbs]))
        a_i, a_j, rms_alpha = refine_alphas(pairs, gi_, li_, a_i0, {j: lm[j].alpha_j for j in nbs})
        alphas = {reference: a_i, **a_j}
    except UserError as e:
        alpha_note = str(e).replace("calibration: ", "")
        alphas = {c: cm.homology_alpha(cams[c], vg[c].v, vg[c].l) for c in ids}
        rms_alpha = float("nan")
    T["alpha"] = time.perf_counter() - t0
    prog("alpha", 1.0)
    geo_c = {c: CameraGeometry(cams[c], vg[c].v, vg[c].l, alphas[c]) for c in ids}
    Fout = {j: cm.fundamental_matrix(cams[reference], cams[j]) for j in nbs}

    diag["alpha"] = {j: {"votes": lm[j].n_votes, "lmeds_residual_px": lm[j].median_residual_px,
                         "lmeds_sigma_px": lm[j].sigma_px, "inliers": int(lm[j].inliers.sum()),
                         "lmeds_alpha_reference": lm[j].alpha_i, "lmeds_alpha": lm[j].alpha_j}
                     for j in lm}
    diag["alpha"]["source"] = "votes (LMedS)" if alpha_note is None else "metric cameras"
    if alpha_note is not None:
        diag["alpha"]["votes_failed"] = alpha_note
    diag["alpha"]["refined_rms_px"] = rms_alpha
    diag["alpha"]["from_metric_cameras"] = {c: cm.homology_alpha(cams[c], vg[c].v, vg[c].l) for c in ids}
    diag["h0_vs_metric_ground_px"] = {}
    for j in nbs:
        Hm = cm.plane_homography(cams[reference], cams[j], 0.0)
        rows = np.flatnonzero(ground[j][1])
        if rows.size == 0:
            continue
        xr = tracks.x[reference][rows]
        diag["h0_vs_metric_ground_px"][j] = float(np.median(np.linalg.norm(
            cm.apply_homography(H0[j], xr) - cm.apply_homography(Hm, xr), axis=1)))
    diag["world"] = {"rule": WORLD_RULE, "reference_camera_height_m": wf.camera_height,
                     "ground_normal_vs_vertical_deg": wf.ground_normal_angle_deg}
    ref_c = cams[reference].center
    diag["baselines"] = {j: {"cameras_m": float(np.linalg.norm(cams[j].center - ref_c)),
                             "laser_m": float(baselines[j])} for j in nbs}
    diag["F_source"] = "bundle-adjusted poses"
    diag["time_s"] = T
    diag["time_s"]["total"] = float(sum(T.values()))
    diag["warnings"] = warnings
    # -- quality figures (diagnostics.quality; see crowdheads.calibration.quality)
    qf = {"pairs": {}, "ground_inliers": int(plane.n_inliers) if plane is not None else 0,
          "vertical_disagreement_deg": vrep.get("disagreement_deg")}
    for j in nbs:
        c = geo["consistency"].get(j, {})
        gm = int(geo["on_plane"][j].sum()) if "on_plane" in geo else 0
        qf["pairs"][j] = {"inliers": geo["report"][j]["inliers"], "ground_matches": gm,
                          "ground_fraction": gm / max(geo["report"][j]["inliers"], 1),
                          "adjusted_alone": j in geo["isolated"],
                          "sampson_rms_px": geo["report"][j]["sampson_rms_px"],
                          "ground_vs_others_deg": c.get("plane_vs_common_deg"),
                          "height_vs_others": c.get("height_vs_common"),
                          "scale_vs_laser": (srep.laser_ratio[j] - 1.0) if np.isfinite(srep.laser_ratio[j]) else None,
                          "n_triples": srep.n_triples[j],
                          "scale_spread": (srep.spread or {}).get(j, float("nan")),
                          "baseline_vs_laser": float(np.linalg.norm(cams[j].center - ref_c) / baselines[j] - 1.0)}
    diag["quality_figures"] = qf
    if diagnostics:
        diag.update(diagnostics)
    diag["quality"] = assess(_clean(diag))
    return Rig(reference, geo_c, Fout, H0, "video", _clean(diag))


def _manual_from_spec(spec) -> dict:
    out = {}
    for name in ("vertical_vp", "horizon"):
        val = getattr(spec, name, None)
        if val is not None:
            out[name] = np.asarray(val, float)
    return out


def calibrate_from_video(scene, progress: Callable | None = None,
                         options: CalibrationOptions | None = None, manual: dict | None = None,
                         **overrides) -> Rig:
    """Infer the rig of a scene from its videos (paper section 2).

    Parameters
    ----------
    scene : crowdheads.config.Scene
    progress : callable, optional
        ``progress(step: str, fraction: float)``.
    options : CalibrationOptions, optional
        Keyword ``overrides`` replace single fields (e.g. ``max_frames=20``).
    manual : dict, optional
        Per camera id ``{"vertical_vp": [x, y], "horizon": [a, b, c]}``; by default taken
        from the scene's camera fields ``vertical_vp`` / ``horizon`` when they exist.

    Returns
    -------
    Rig
        ``source="video"``, diagnostics filled (see :func:`calibrate_from_images`).
    """
    from ..frames import open_rig

    opt = options or CalibrationOptions()
    if overrides:
        opt = replace(opt, **overrides)
    for c in scene.neighbours:
        if not c.baseline:
            raise UserError(f"{scene.path}: field camera {c.id!r}.baseline: missing; give the "
                            f"laser-measured distance to the reference camera {scene.reference!r}, metres")
    sources = open_rig(scene)
    n = min(len(s) for s in sources.values())
    sel = select_frames(scene.frame_indices(n), opt.max_frames)
    if manual is None:
        manual = {c.id: _manual_from_spec(c) for c in scene.cameras}

    def frames():
        for i in sel:
            yield i, {cid: src.read(i) for cid, src in sources.items()}

    try:
        rig = calibrate_from_images(
            frames(), scene.reference, {c.id: np.asarray(c.K) for c in scene.cameras},
            {c.id: c.baseline for c in scene.neighbours}, ids=list(scene.camera_ids),
            sizes={cid: s.size for cid, s in sources.items()}, manual=manual, options=opt,
            progress=progress, n_frames=len(sel),
            diagnostics={"scene_file": str(scene.path)})
    finally:
        for s in sources.values():
            s.close()
    return rig
