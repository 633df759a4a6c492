"""Detections against annotations: one-to-one matching, precision / recall / MODA / MODP.

Matching (per frame)
    Detections and annotations are matched one-to-one by the Hungarian algorithm
    (``scipy.optimize.linear_sum_assignment``) on their Euclidean distance, only pairs
    closer than or at ``radius`` being admissible; the assignment maximises the number of
    matches, then minimises their summed distance.  ``space="ground"`` compares ground
    coordinates ``x, y`` (metres, default radius 0.5 m as in WILDTRACK-style benchmarks);
    ``space="image"`` compares reference-image positions ``u, v`` (pixels).

    Annotated positions may be heads or feet: a detection is the ground point below a head
    top, which is within a body radius (about 0.15 m) of the feet of an upright person, so the
    0.5 m radius absorbs the difference.

Evaluation region
    Only annotations inside a ground polygon count (by default the ground area seen by all
    cameras, :func:`visible_region`; or ``[evaluation] region`` of the scene file).  All
    detections are matched to all annotations of the frame; then an annotation outside the
    region is *ignored*, and so is a detection matched to it or an unmatched detection
    outside the region.  Inside: a matched annotation is a true positive (TP), an unmatched
    one a false negative (FN), an unmatched detection a false positive (FP).

Scores (per frame and over all frames, sums of counts)
    ``precision = TP / (TP + FP)``, ``recall = TP / (TP + FN)``, ``F1`` their harmonic mean,
    ``MODA = 1 - (FN + FP) / N_gt`` (CLEAR MOT, N_gt = annotations counted) and
    ``MODP = mean over TP of (1 - d / radius)`` (CLEAR MOT's overlap for points: 1 for a
    perfect position, 0 at the radius).

Scene file section read here (optional)::

    [evaluation]
    region = [[-5.0, 0.0], [5.0, 0.0], [5.0, 12.0], [-5.0, 12.0]]   # ground polygon, metres
    radius = 0.5                                                    # matching radius

Annotations files (CSV): a ``frame`` column and ``x, y`` (ground, metres) and/or ``u, v``
(reference pixels); other columns (``z``, ``person_id``, ...) are ignored.  A synthetic
scene's ``gt/heads.csv`` is one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment

from .errors import UserError
from .groundplane import (camera_footprint, clip_polygon, points_in_polygon, polygon_area,
                          visible_region)

__all__ = ["Evaluation", "EvaluationSettings", "match_points", "evaluate", "scores",
           "visible_region", "camera_footprint", "clip_polygon", "polygon_area", "points_in_polygon",
           "load_annotations", "load_detections", "load_evaluation_settings", "format_report",
           "evaluation_region",
           "SCORE_COLUMNS"]

SCORE_COLUMNS = ["precision", "recall", "f1", "moda", "modp"]


# --------------------------------------------------------------------------- matching

def match_points(det: np.ndarray, gt: np.ndarray, radius: float):
    """One-to-one matching within ``radius`` (Hungarian algorithm).

    Parameters
    ----------
    det : (N, 2) array
    gt : (M, 2) array
    radius : float
        Largest admissible distance (inclusive), same unit as the points.

    Returns
    -------
    di, gi : (K,) int64
        Indices of the matched detections and annotations.
    dist : (K,) float64
        Their distances.

    Examples
    --------
    >>> di, gi, d = match_points(np.array([[0., 0], [1, 0]]), np.array([[0.9, 0], [0.2, 0]]), 0.5)
    >>> sorted(zip(di.tolist(), gi.tolist()))
    [(0, 1), (1, 0)]
    """
    det = np.asarray(det, dtype=np.float64).reshape(-1, 2)
    gt = np.asarray(gt, dtype=np.float64).reshape(-1, 2)
    e = np.zeros(0, np.int64)
    if len(det) == 0 or len(gt) == 0:
        return e, e.copy(), np.zeros(0)
    d = np.linalg.norm(det[:, None, :] - gt[None, :, :], axis=2)
    ok = d <= radius
    if not ok.any():
        return e, e.copy(), np.zeros(0)
    # only rows / columns with an admissible pair take part
    rows, cols = np.nonzero(ok.any(axis=1))[0], np.nonzero(ok.any(axis=0))[0]
    sub, sok = d[np.ix_(rows, cols)], ok[np.ix_(rows, cols)]
    big = radius * (min(sub.shape) + 1) + 1.0  # any admissible match beats any inadmissible one
    r, c = linear_sum_assignment(np.where(sok, sub, big))
    keep = sok[r, c]
    di, gi = rows[r[keep]], cols[c[keep]]
    return di.astype(np.int64), gi.astype(np.int64), d[di, gi]


def scores(tp, fp, fn, sum_overlap) -> dict:
    """Precision, recall, F1, MODA, MODP from counts (NaN where undefined)."""
    tp, fp, fn = int(tp), int(fp), int(fn)
    ngt = tp + fn
    nan = float("nan")
    p = tp / (tp + fp) if tp + fp else nan
    r = tp / ngt if ngt else nan
    f1 = 2 * tp / (2 * tp + fp + fn) if (2 * tp + fp + fn) else nan
    moda = 1.0 - (fn + fp) / ngt if ngt else nan
    modp = float(sum_overlap) / tp if tp else nan
    return {"precision": p, "recall": r, "f1": f1, "moda": moda, "modp": modp}


@dataclass
class Evaluation:
    """Result of :func:`evaluate`.

    Attributes
    ----------
    per_frame : pandas.DataFrame
        ``frame, n_gt, n_det, tp, fp, fn, ignored_gt, ignored_det, precision, recall, f1,
        moda, modp`` (``n_gt`` and ``n_det`` count what is evaluated, not the ignored ones).
    overall : dict
        The same keys over all frames (``frame`` = ``"all"``).
    matches : pandas.DataFrame
        One row per detection and annotation of the evaluated frames: ``frame, kind``
        (``"det"`` or ``"gt"``), ``index`` (row in the input table), ``status`` (``TP``,
        ``FP``, ``FN``, ``ignored``), ``partner`` (matched row of the other table or -1),
        ``distance``.
    radius, space : float, str
    region : (P, 2) array or None
    """

    per_frame: pd.DataFrame
    overall: dict
    matches: pd.DataFrame
    radius: float
    space: str
    region: np.ndarray | None = None
    notes: list = field(default_factory=list)

    def table(self) -> pd.DataFrame:
        """Per-frame rows followed by the overall row (``frame == "all"``)."""
        pf = self.per_frame.copy()
        pf["frame"] = pf["frame"].astype(object)
        return pd.concat([pf, pd.DataFrame([self.overall])], ignore_index=True)


def _coords(df: pd.DataFrame, space: str, what: str) -> np.ndarray:
    cols = ["x", "y"] if space == "ground" else ["u", "v"]
    missing = [c for c in cols if c not in df.columns]
    if missing:
        raise UserError(f"{what} has no column(s) {', '.join(missing)} needed to evaluate in "
                        f"{space} space" + (" (try --space ground)" if space == "image" else
                                            " (try --space image, or give --scene to convert u, v)"))
    return df[cols].to_numpy(dtype=np.float64)


def _partner(other_index, partner: np.ndarray) -> np.ndarray:
    out = np.full(len(partner), -1, dtype=np.int64)
    m = partner >= 0
    if m.any():
        out[m] = np.asarray(other_index)[partner[m]]
    return out


def evaluate(detections: pd.DataFrame, annotations: pd.DataFrame, radius: float = 0.5,
             region: np.ndarray | None = None, space: str = "ground", frames=None) -> Evaluation:
    """Match detections to annotations per frame and score them.

    Parameters
    ----------
    detections : pandas.DataFrame
        ``frame`` and ``x, y`` (ground, m) or ``u, v`` (pixels) per ``space``; ``x, y`` are
        also needed when a ``region`` is given.
    annotations : pandas.DataFrame
        Same columns.
    radius : float
        Matching radius (metres on the ground, pixels in the image).
    region : (P, 2) array, optional
        Ground polygon (metres); annotations outside are ignored (see the module docstring).
    space : {"ground", "image"}
    frames : sequence of int, optional
        Frames evaluated.  Default: the frames of ``annotations`` (a frame with annotations
        and no detections counts all its annotations as missed).

    Returns
    -------
    Evaluation
    """
    if space not in ("ground", "image"):
        raise ValueError(f"space must be 'ground' or 'image', got {space!r}")
    if not radius > 0:
        raise UserError(f"matching radius must be > 0, got {radius}")
    det_p = _coords(detections, space, "the detections")
    gt_p = _coords(annotations, space, "the annotations")
    det_f = detections["frame"].to_numpy(dtype=np.int64)
    gt_f = annotations["frame"].to_numpy(dtype=np.int64)
    use_region = region is not None and len(region) >= 3
    if use_region:
        det_in = points_in_polygon(_coords(detections, "ground", "the detections"), region)
        gt_in = points_in_polygon(_coords(annotations, "ground", "the annotations"), region)
    else:
        det_in = np.ones(len(det_f), bool)
        gt_in = np.ones(len(gt_f), bool)
    fr_list = np.unique(gt_f) if frames is None else np.unique(np.asarray(list(frames), dtype=np.int64))

    rows, mrows = [], []
    det_order, gt_order = np.argsort(det_f, kind="stable"), np.argsort(gt_f, kind="stable")
    det_sorted, gt_sorted = det_f[det_order], gt_f[gt_order]
    tot = dict(tp=0, fp=0, fn=0, ig_gt=0, ig_det=0, ov=0.0)
    for f in fr_list:
        di_all = det_order[np.searchsorted(det_sorted, f, "left"):np.searchsorted(det_sorted, f, "right")]
        gi_all = gt_order[np.searchsorted(gt_sorted, f, "left"):np.searchsorted(gt_sorted, f, "right")]
        di, gi, dist = match_points(det_p[di_all], gt_p[gi_all], radius)
        d_partner = np.full(len(di_all), -1, np.int64)
        g_partner = np.full(len(gi_all), -1, np.int64)
        d_dist = np.full(len(di_all), np.nan)
        g_dist = np.full(len(gi_all), np.nan)
        d_partner[di], g_partner[gi] = gi, di
        d_dist[di], g_dist[gi] = dist, dist
        g_in = gt_in[gi_all]
        d_in = det_in[di_all]
        g_status = np.where(~g_in, "ignored", np.where(g_partner >= 0, "TP", "FN"))
        d_matched = d_partner >= 0
        d_partner_in = np.zeros(len(di_all), bool)
        d_partner_in[d_matched] = g_in[d_partner[d_matched]]
        d_status = np.where(d_matched, np.where(d_partner_in, "TP", "ignored"),
                            np.where(d_in, "FP", "ignored"))
        tp = int(np.count_nonzero(g_status == "TP"))
        fn = int(np.count_nonzero(g_status == "FN"))
        fp = int(np.count_nonzero(d_status == "FP"))
        ov = float(np.sum(1.0 - g_dist[g_status == "TP"] / radius))
        ig_gt = int(np.count_nonzero(g_status == "ignored"))
        ig_det = int(np.count_nonzero(d_status == "ignored"))
        rows.append({"frame": int(f), "n_gt": tp + fn, "n_det": tp + fp, "tp": tp, "fp": fp, "fn": fn,
                     "ignored_gt": ig_gt, "ignored_det": ig_det, **scores(tp, fp, fn, ov)})
        for k, v in (("tp", tp), ("fp", fp), ("fn", fn), ("ig_gt", ig_gt), ("ig_det", ig_det), ("ov", ov)):
            tot[k] += v
        nd, ng = len(di_all), len(gi_all)
        mrows.append((np.full(nd + ng, int(f), np.int64), np.array(["det"] * nd + ["gt"] * ng, dtype=object),
                      np.concatenate([np.asarray(detections.index[di_all]),
                                      np.asarray(annotations.index[gi_all])]),
                      np.concatenate([d_status, g_status]).astype(object),
                      np.concatenate([_partner(annotations.index[gi_all], d_partner),
                                      _partner(detections.index[di_all], g_partner)]),
                      np.concatenate([d_dist, g_dist])))
    cols = ["frame", "n_gt", "n_det", "tp", "fp", "fn", "ignored_gt", "ignored_det"] + SCORE_COLUMNS
    per_frame = pd.DataFrame(rows, columns=cols)
    overall = {"frame": "all", "n_gt": tot["tp"] + tot["fn"], "n_det": tot["tp"] + tot["fp"],
               "tp": tot["tp"], "fp": tot["fp"], "fn": tot["fn"], "ignored_gt": tot["ig_gt"],
               "ignored_det": tot["ig_det"], **scores(tot["tp"], tot["fp"], tot["fn"], tot["ov"])}
    mcols = ["frame", "kind", "index", "status", "partner", "distance"]
    matches = (pd.DataFrame({c: np.concatenate([m[k] for m in mrows]) for k, c in enumerate(mcols)})
               if mrows else pd.DataFrame(columns=mcols))
    return Evaluation(per_frame, overall, matches, float(radius), space,
                      np.asarray(region) if use_region else None)


# --------------------------------------------------------------------------- files

def _read_csv(path, what: str) -> pd.DataFrame:
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: {what} file not found")
    try:
        return pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as e:
        raise UserError(f"{path}: not a readable CSV {what} file ({str(e).strip()})") from None


def _check_numeric(df: pd.DataFrame, cols, path, what: str) -> pd.DataFrame:
    for c in cols:
        vals = pd.to_numeric(df[c], errors="coerce")
        bad = vals.isna()
        if bad.any():
            row = int(np.nonzero(bad.to_numpy())[0][0])
            from .annotations import _short

            raise UserError(f"{path}: {what} column '{c}' has a missing or non-numeric value "
                            f"{_short(df[c].iloc[row])} on data row {row + 1}")
        df[c] = vals
    return df


def load_annotations(path) -> pd.DataFrame:
    """Read an annotations CSV with :func:`crowdheads.annotations.read_annotations`."""
    from .annotations import read_annotations

    return read_annotations(path)


def load_detections(path) -> pd.DataFrame:
    """Read a ``detections.csv`` written by ``crowdheads detect`` (needs ``frame, x, y``)."""
    df = _read_csv(path, "detections")
    cols = set(df.columns)
    if "frame" not in cols or not ({"x", "y"} <= cols or {"u", "v"} <= cols):
        from .annotations import describe_columns

        raise UserError(f"{path}: a detections file needs columns 'frame' and 'x, y' (or 'u, v'); it has "
                        f"{describe_columns(df.columns)}")
    num = ["frame"] + [c for c in ("x", "y", "u", "v") if c in cols]
    df = _check_numeric(df, num, path, "detections")
    df["frame"] = df["frame"].astype(np.int64)
    return df


@dataclass(frozen=True)
class EvaluationSettings:
    """The scene file's optional ``[evaluation]`` section."""

    region: np.ndarray | None = None
    radius: float | None = None


def load_evaluation_settings(scene_path) -> EvaluationSettings:
    """Read ``[evaluation]`` (``region``, ``radius``) from a scene file's raw TOML."""
    import tomllib

    path = Path(scene_path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8-sig"))   # a byte-order mark is fine
    except UnicodeDecodeError:
        raise UserError(f"{path}: is not UTF-8 text; expected a TOML scene file") from None
    except OSError as e:
        raise UserError(f"{path}: cannot read the scene file ({e.strerror})") from None
    except tomllib.TOMLDecodeError as e:
        raise UserError(f"{path}: not valid TOML ({e})") from None
    sec = data.get("evaluation")
    if sec is None:
        return EvaluationSettings()
    if not isinstance(sec, dict):
        raise UserError(f"{path}: 'evaluation' must be a table [evaluation]")
    unknown = set(sec) - {"region", "radius"}
    if unknown:
        raise UserError(f"{path}: [evaluation] has unknown field(s) {', '.join(sorted(unknown))}; "
                        "expected 'region' and/or 'radius'")
    region = None
    if "region" in sec:
        try:
            region = np.array(sec["region"], dtype=np.float64)
        except (TypeError, ValueError):
            region = None
        if region is not None and region.ndim == 2 and region.shape[1] == 2 and len(region) >= 3 \
                and not np.all(np.isfinite(region)):
            k = int(np.flatnonzero(~np.all(np.isfinite(region), axis=1))[0])
            raise UserError(f"{path}: [evaluation] region point {k + 1} is {region[k].tolist()}: "
                            f"expected finite [x, y] ground coordinates in metres")
        if region is None or region.ndim != 2 or region.shape[1] != 2 or len(region) < 3:
            raise UserError(f"{path}: [evaluation] region must be a list of at least 3 [x, y] ground "
                            "points in metres, e.g. region = [[0, 0], [10, 0], [10, 8]]")
        if abs(polygon_area(region)) <= 0:
            raise UserError(f"{path}: [evaluation] region has zero area")
    radius = None
    if "radius" in sec:
        r = sec["radius"]
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not math.isfinite(r) or r <= 0:
            raise UserError(f"{path}: [evaluation] radius must be a positive number (metres), got {r!r}")
        radius = float(r)
    return EvaluationSettings(region, radius)


def _fmt(v) -> str:
    if isinstance(v, float):
        return "-" if math.isnan(v) else f"{v:.4f}"
    return str(v)


def format_report(ev: Evaluation, per_frame: bool = False) -> str:
    """A plain-text table of an evaluation (overall row, per-frame rows on request)."""
    cols = ["frame", "n_gt", "n_det", "tp", "fp", "fn", "ignored_gt", "ignored_det"] + SCORE_COLUMNS
    recs = (ev.per_frame.to_dict("records") if per_frame else []) + [ev.overall]
    cells = [[_fmt(r[c]) for c in cols] for r in recs]
    w = [max(len(c), *(len(row[k]) for row in cells)) for k, c in enumerate(cols)]
    line = "  ".join(c.rjust(w[k]) for k, c in enumerate(cols))
    out = [line, "-" * len(line)]
    out += ["  ".join(v.rjust(w[k]) for k, v in enumerate(row)) for row in cells]
    return "\n".join(out)


def evaluation_region(scene_path=None, rig=None, h_max: float = 2.0):
    """The evaluation region and where it comes from.

    ``[evaluation] region`` of the scene file if it has one, else the ground seen by every
    camera of ``rig`` (:func:`visible_region` at heights 0 and ``h_max``), else none.

    Returns
    -------
    region : (P, 2) array or None
    source : str
        A one-line description for reports.
    """
    if scene_path is not None:
        s = load_evaluation_settings(scene_path)
        if s.region is not None:
            return s.region, (f"[evaluation] region of {scene_path} ({len(s.region)} vertices, "
                              f"{abs(polygon_area(s.region)):.1f} m^2)")
    if rig is not None:
        region = visible_region(rig, heights=(0.0, float(h_max)))
        if len(region) < 3:
            raise UserError("the cameras of the calibration share no ground area: give "
                            "[evaluation] region in the scene file")
        return region, (f"ground seen by all {len(rig.cameras)} cameras (feet and {h_max:g} m "
                        f"above), {abs(polygon_area(region)):.1f} m^2")
    return None, "none (no scene or calibration given): every annotation counts"
