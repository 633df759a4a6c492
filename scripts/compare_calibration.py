#!/usr/bin/env python
"""Compare an inferred ``calibration.json`` with a known one (e.g. a dataset's own cameras).

Usage::

    python scripts/compare_calibration.py KNOWN.json INFERRED.json [--heights 0,1.4,1.7,2.0]
                                          [--step 8] [--csv table.csv]

``KNOWN.json`` is typically what ``crowdheads import-wildtrack`` (or ``calibrate --known``)
wrote, ``INFERRED.json`` what ``crowdheads calibrate`` inferred from the videos of the same
scene.  The two world frames differ (the inferred one fixes the ground origin and x axis by
its own rule), so only frame-invariant quantities are compared, per neighbour ``j`` of the
reference ``i``:

* **rotation**: the angle (degrees) of ``R_ij^inf (R_ij^known)^T``, with ``R_ij = R_j R_i^T``
  the relative rotation from camera ``i`` to camera ``j``;
* **translation direction**: the angle (degrees) between the unit relative translations
  ``t_ij = t_j - R_ij t_i`` (and both baselines ``|t_ij|``, metres);
* **H^h transfer error**: for reference pixels on a grid (every ``step`` pixels) whose
  viewing ray meets the plane ``z = h`` in front of the reference camera, in front of camera
  ``j`` and inside its image (all judged with the *known* cameras), the distance in pixels
  between ``H_ij^h x`` of the two rigs (``Rig.H``: ``B_j^h H_ij^0 (B_i^h)^-1``, the paper's
  path that every stage uses); median and 90th percentile, at h = 0, 1.4, 1.7, 2.0 m;

and per camera: the tilt of the optical axis from the vertical and the camera height above
the ground (both frame invariant for a z-up, ground z = 0 frame).

Prints a table; ``--csv`` also writes it.  Importable: :func:`compare_rigs` returns the
tables as DataFrames.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
import pandas as pd

HEIGHTS = (0.0, 1.4, 1.7, 2.0)


def rotation_angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """Angle (degrees) of the rotation ``Ra Rb^T``."""
    c = (np.trace(Ra @ Rb.T) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def angle_between_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Angle (degrees) between two vectors (3,)."""
    c = float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def relative_pose(rig, j: str) -> tuple[np.ndarray, np.ndarray]:
    """``(R_ij, t_ij)``: camera ``j`` coordinates ``= R_ij X_i + t_ij`` for reference coordinates ``X_i``."""
    ci, cj = rig.ref.camera, rig.cameras[j].camera
    R = cj.R @ ci.R.T
    return R, cj.t - R @ ci.t


def _valid_pixels(known, j: str, h: float, step: int) -> np.ndarray:
    """Reference pixels (N, 2) whose ray meets z = h in front of both known cameras, inside view j."""
    ci, cj = known.ref.camera, known.cameras[j].camera
    W = ci.width or int(round(2 * ci.K[0, 2] + 1))
    H = ci.height or int(round(2 * ci.K[1, 2] + 1))
    xs, ys = np.meshgrid(np.arange(0, W, step, dtype=np.float64),
                         np.arange(0, H, step, dtype=np.float64))
    x = np.column_stack([xs.ravel(), ys.ravel()])
    C = ci.center
    d = ci.rays(x)
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = (h - C[2]) / d[:, 2]
    ok = np.isfinite(lam) & (lam > 0)
    X = C[None, :] + lam[:, None] * d
    X[~ok] = 0.0
    ok &= cj.depth(X) > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        p = cj.project(X)
    Wj = cj.width or int(round(2 * cj.K[0, 2] + 1))
    Hj = cj.height or int(round(2 * cj.K[1, 2] + 1))
    ok &= (p[:, 0] >= 0) & (p[:, 0] <= Wj - 1) & (p[:, 1] >= 0) & (p[:, 1] <= Hj - 1)
    return x[ok]


def transfer_error(known, inferred, j: str, h: float, step: int = 8) -> dict:
    """Pixel distance between ``H_ij^h x`` of the two rigs over the valid reference pixels.

    Returns
    -------
    dict
        ``median``, ``p90``, ``max`` (pixels) and ``n`` (pixels compared; NaNs if none).
    """
    from crowdheads.camera import apply_homography

    x = _valid_pixels(known, j, h, step)
    if len(x) == 0:
        return {"median": float("nan"), "p90": float("nan"), "max": float("nan"), "n": 0}
    a = apply_homography(known.H(j, h), x)
    b = apply_homography(inferred.H(j, h), x)
    e = np.linalg.norm(a - b, axis=1)
    e = np.where(np.isfinite(e), e, np.inf)
    return {"median": float(np.median(e)), "p90": float(np.percentile(e, 90)),
            "max": float(e.max()), "n": int(len(e))}


def compare_rigs(known, inferred, heights=HEIGHTS, step: int = 8) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Frame-invariant comparison of two rigs of the same cameras.

    Parameters
    ----------
    known, inferred : crowdheads.rig.Rig
        Same reference id and camera ids.
    heights : sequence of float
        Plane heights of the transfer errors, metres.
    step : int
        Reference pixel grid step.

    Returns
    -------
    pairs : DataFrame
        One row per neighbour: ``camera, rot_err_deg, tdir_err_deg, baseline_known,
        baseline_inferred`` and ``H{h}_median_px``, ``H{h}_p90_px`` per height.
    cameras : DataFrame
        One row per camera: ``camera, tilt_known_deg, tilt_inferred_deg, height_known,
        height_inferred`` (metres).
    """
    if known.reference != inferred.reference:
        raise ValueError(f"reference cameras differ: known {known.reference!r}, inferred "
                         f"{inferred.reference!r}")
    if set(known.cameras) != set(inferred.cameras):
        raise ValueError(f"camera ids differ: known {sorted(known.cameras)}, inferred "
                         f"{sorted(inferred.cameras)}")
    rows = []
    for j in known.neighbours:
        Rk, tk = relative_pose(known, j)
        Ri, ti = relative_pose(inferred, j)
        row = {"camera": j, "rot_err_deg": rotation_angle_deg(Ri, Rk),
               "tdir_err_deg": angle_between_deg(ti, tk),
               "baseline_known": float(np.linalg.norm(tk)),
               "baseline_inferred": float(np.linalg.norm(ti))}
        for h in heights:
            e = transfer_error(known, inferred, j, float(h), step)
            row[f"H{h:g}_median_px"] = e["median"]
            row[f"H{h:g}_p90_px"] = e["p90"]
        rows.append(row)
    cams = []
    for cid in known.cameras:
        ck, ci = known.cameras[cid].camera, inferred.cameras[cid].camera
        cams.append({"camera": cid,
                     "tilt_known_deg": angle_between_deg(ck.R[2], np.array([0.0, 0.0, -1.0])),
                     "tilt_inferred_deg": angle_between_deg(ci.R[2], np.array([0.0, 0.0, -1.0])),
                     "height_known": float(ck.center[2]), "height_inferred": float(ci.center[2])})
    return pd.DataFrame(rows), pd.DataFrame(cams)


def format_table(df: pd.DataFrame) -> str:
    """Fixed-width text table (4 significant decimals)."""
    cols = list(df.columns)
    cells = [[f"{v:.4g}" if isinstance(v, float) else str(v) for v in r] for r in df.itertuples(index=False)]
    w = [max(len(c), *(len(r[k]) for r in cells)) if cells else len(c) for k, c in enumerate(cols)]
    lines = ["  ".join(c.rjust(w[k]) for k, c in enumerate(cols)),
             "  ".join("-" * w[k] for k in range(len(cols)))]
    lines += ["  ".join(v.rjust(w[k]) for k, v in enumerate(r)) for r in cells]
    return "\n".join(lines)


def main(argv=None) -> int:
    from crowdheads.io import atomic_write_csv
    from crowdheads.rig import RigFileError, load_rig

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("known", help="known calibration.json (e.g. from import-wildtrack)")
    p.add_argument("inferred", help="inferred calibration.json (crowdheads calibrate)")
    p.add_argument("--heights", default=",".join(f"{h:g}" for h in HEIGHTS),
                   help="plane heights of the transfer error, metres (default 0,1.4,1.7,2)")
    p.add_argument("--step", type=int, default=8, help="reference pixel grid step (default 8)")
    p.add_argument("--csv", help="also write the per-neighbour table as CSV")
    a = p.parse_args(argv)
    try:
        heights = [float(h) for h in a.heights.split(",") if h.strip()]
    except ValueError:
        print(f"--heights: expected numbers separated by commas, got {a.heights!r}", file=sys.stderr)
        return 2
    try:
        known, inferred = load_rig(a.known), load_rig(a.inferred)
        pairs, cams = compare_rigs(known, inferred, heights, max(1, a.step))
    except (RigFileError, ValueError) as e:
        print(f"compare_calibration: error: {e}", file=sys.stderr)
        return 2
    print(f"known: {a.known}  ({known.source})\ninferred: {a.inferred}  ({inferred.source})\n")
    print("relative poses (reference -> neighbour) and H^h transfer errors (pixels):")
    print(format_table(pairs))
    print("\ncameras (tilt of the optical axis from straight down, height above the ground):")
    print(format_table(cams))
    if a.csv:
        atomic_write_csv(a.csv, pairs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
