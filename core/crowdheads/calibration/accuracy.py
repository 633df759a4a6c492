"""Accuracy of an inferred rig against known cameras (tests, benchmarks; never a stage).

:func:`rig_errors` compares a :class:`crowdheads.rig.Rig` with true cameras (e.g. a
rendered scene's ``gt/cameras.json``):

* per neighbour ``j``: relative rotation error (deg), translation direction error (deg),
  metric baseline error (%), from ``R_ij = R_j R_i^T``, ``t_ij = t_j - R_ij t_i``;
* per camera: vertical vanishing point direction error (deg; angle between ``K^-1 v`` of
  both, i.e. the vertical directions seen from the camera centre), horizon angle error (deg;
  angle between the two lines in the image), ``alpha`` relative error (%; the true ``alpha``
  of the true ``v, l``);
* per neighbour and height ``h``: transfer error of ``rig.H(j, h)`` against the true plane
  homography ``z = h``, median (and 90th percentile) over a grid of reference pixels whose
  ground point (below the point seen at height ``h``) is seen by every camera and whose point
  at height ``h`` is inside view ``j``.

Examples
--------
>>> from crowdheads.calibration.synthetic import synthetic_rig
>>> from crowdheads.rig import rig_from_cameras
>>> cams, ref = synthetic_rig()
>>> e = rig_errors(rig_from_cameras(cams, ref), cams)
>>> e["pairs"]["left"]["rotation_deg"] < 1e-5, e["transfer"]["left"][1.7]["median_px"] < 1e-6
(True, True)
"""

from __future__ import annotations

import numpy as np

from .. import camera as cm

__all__ = ["rig_errors", "common_ground_pixels", "format_errors", "HEIGHTS"]

HEIGHTS = (0.0, 1.4, 1.7, 2.0)


def _rot_deg(A, B) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(A @ B.T) - 1.0) / 2.0, -1.0, 1.0))))


def _dir_deg(a, b) -> float:
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    return float(np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1.0, 1.0))))


def _line_deg(l1, l2) -> float:
    d = abs(np.degrees(np.arctan2(l1[1], l1[0]) - np.arctan2(l2[1], l2[0]))) % 180.0
    return float(min(d, 180.0 - d))


def common_ground_pixels(cameras: dict, reference: str, neighbour: str, h: float,
                         step: int = 10) -> np.ndarray:
    """Reference pixels (N, 2) of a ``step`` grid seeing the common ground area at height ``h``.

    A pixel is kept when the point of the plane ``z = h`` it sees is in front of the
    reference, projects into the neighbour, and the ground point below it projects into
    every camera.
    """
    ci = cameras[reference]
    W, H = ci.width, ci.height
    xs, ys = np.meshgrid(np.arange(0, W, step, dtype=float), np.arange(0, H, step, dtype=float))
    px = np.column_stack([xs.ravel(), ys.ravel()])
    C = ci.center
    d = ci.rays(px)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (h - C[2]) / d[:, 2]
    ok = s > 0
    X = C + s[:, None] * d
    G = X.copy()
    G[:, 2] = 0.0

    def inside(cam, P):
        p = cam.project(P)
        return ((cam.depth(P) > 0) & (p[:, 0] >= 0) & (p[:, 0] <= cam.width - 1)
                & (p[:, 1] >= 0) & (p[:, 1] <= cam.height - 1))

    ok &= inside(cameras[neighbour], X)
    for cam in cameras.values():
        ok &= inside(cam, G)
    return px[ok]


def rig_errors(rig, true_cameras: dict, heights=HEIGHTS, step: int = 10) -> dict:
    """Errors of ``rig`` against ``true_cameras`` (dict id -> Camera), see the module doc."""
    ref = rig.reference
    ti = true_cameras[ref]
    ei = rig.cameras[ref].camera
    out = {"pairs": {}, "cameras": {}, "transfer": {}}
    for j in rig.neighbours:
        tj, ej = true_cameras[j], rig.cameras[j].camera
        Rt = tj.R @ ti.R.T
        Re = ej.R @ ei.R.T
        tt = tj.t - Rt @ ti.t
        te = ej.t - Re @ ei.t
        bt = np.linalg.norm(tj.center - ti.center)
        be = np.linalg.norm(ej.center - ei.center)
        out["pairs"][j] = {"rotation_deg": _rot_deg(Re, Rt), "translation_dir_deg": _dir_deg(te, tt),
                           "baseline_err_pct": float(100.0 * abs(be / bt - 1.0)),
                           "baseline_m": float(be), "baseline_true_m": float(bt)}
    for c, g in rig.cameras.items():
        tc = true_cameras[c]
        vt, lt = cm.vertical_vanishing_point(tc), cm.vanishing_line(tc)
        at = cm.homology_alpha(tc, vt, lt)
        up_e = np.linalg.solve(tc.K, g.v)
        up_t = np.linalg.solve(tc.K, vt)
        out["cameras"][c] = {"vertical_deg": _dir_deg(up_e, up_t), "horizon_deg": _line_deg(g.l, lt),
                             "v_sign_ok": bool(g.v @ vt > 0), "l_sign_ok": bool(g.l @ lt > 0),
                             "alpha_err_pct": float(100.0 * abs(g.alpha / at - 1.0)),
                             "alpha": float(g.alpha), "alpha_true": float(at),
                             "height_m": float(g.camera.center[2]), "height_true_m": float(tc.center[2])}
    for j in rig.neighbours:
        out["transfer"][j] = {}
        for h in heights:
            px = common_ground_pixels(true_cameras, ref, j, h, step)
            Ht = cm.plane_homography(ti, true_cameras[j], h)
            He = rig.H(j, h)
            e = (np.linalg.norm(cm.apply_homography(He, px) - cm.apply_homography(Ht, px), axis=1)
                 if len(px) else np.array([np.nan]))
            out["transfer"][j][float(h)] = {"median_px": float(np.median(e)),
                                            "p90_px": float(np.percentile(e, 90)),
                                            "n_pixels": int(len(px))}
    return out


def format_errors(err: dict, times: dict | None = None) -> str:
    """Plain-text tables of :func:`rig_errors` (and the time of each step, seconds)."""
    L = ["pair            rotation(deg)  t-direction(deg)  baseline err(%)  baseline(m)  true(m)"]
    for j, e in err["pairs"].items():
        L.append(f"ref-{j:<11} {e['rotation_deg']:13.4f}  {e['translation_dir_deg']:16.4f}  "
                 f"{e['baseline_err_pct']:15.3f}  {e['baseline_m']:11.4f}  {e['baseline_true_m']:7.4f}")
    L.append("")
    L.append("camera     vertical vp(deg)  horizon(deg)  alpha err(%)  height(m)  true(m)")
    for c, e in err["cameras"].items():
        L.append(f"{c:<10} {e['vertical_deg']:16.4f}  {e['horizon_deg']:12.4f}  {e['alpha_err_pct']:12.3f}  "
                 f"{e['height_m']:9.4f}  {e['height_true_m']:7.4f}")
    L.append("")
    hs = list(next(iter(err["transfer"].values())).keys()) if err["transfer"] else []
    L.append("transfer error of H^h, median (p90) px: " + "  ".join(f"h={h:g}" for h in hs))
    for j, d in err["transfer"].items():
        L.append(f"ref-{j:<11} " + "  ".join(f"{d[h]['median_px']:.3f} ({d[h]['p90_px']:.3f})" for h in hs))
    if times:
        L.append("")
        L.append("step          time (s)")
        for k, v in times.items():
            L.append(f"{k:<13} {v:8.2f}")
    return "\n".join(L)
