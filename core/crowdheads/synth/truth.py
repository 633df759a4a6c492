"""Ground-truth masks of a rendered scene, for scoring height maps (tests and benchmarks).

Only scoring reads these: the pipeline never looks at ``gt/``.

``truth_masks(scene_dir, frame)`` returns, on the reference pixel grid,

* ``heights`` (H, W) float32: the true height of the surface seen at each pixel (NaN where
  no person is seen: ground, facades, sky);
* ``head_tops`` (H, W) bool: person surface within 0.25 m of the top of a person whose head
  every view sees (``gt/heads.csv`` ``n_views`` equal to the number of cameras);
* ``ground`` (H, W) bool: no person seen, and the pixel's ray meets the ground plane in front of
  the camera, 0.1 m or more inside the walls of the world.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

__all__ = ["truth_masks", "head_top_accuracy", "head_top_estimates", "ground_unknown", "HEAD_TOP_BAND"]

#: head-top pixels: within this many metres of the top of the person
HEAD_TOP_BAND = 0.25


def truth_masks(scene_dir, frame: int = 0, cameras=None, reference: str | None = None):
    """``(heights, head_tops, ground)`` of one frame of a rendered scene (module docstring).

    Parameters
    ----------
    scene_dir : path
        A folder written by ``crowdheads synth`` (with ``gt/``).
    frame : int
    cameras, reference : optional
        ``{id: Camera}`` and the reference id; default ``gt/cameras.json``.
    """
    from crowdheads.rig import load_cameras_json

    out = Path(scene_dir)
    if cameras is None:
        cameras, ref = load_cameras_json(out / "gt" / "cameras.json")
        reference = reference or ref or "center"
    gt = np.load(out / "gt" / "height" / f"{frame:06d}.npy")
    pid = np.load(out / "gt" / "person_id" / f"{frame:06d}.npy")
    heads = pd.read_csv(out / "gt" / "heads.csv")
    info = json.loads((out / "gt" / "world.json").read_text())
    n_cams = len(info.get("camera_ids", ())) or 3
    heads = heads[(heads.frame == frame) & (heads.n_views == n_cams)]
    ztop = np.full(max(int(pid.max()), int(heads.person_id.to_numpy().max(initial=0))) + 2, np.nan)
    ztop[heads.person_id.to_numpy()] = heads.z.to_numpy()
    zt = np.where(pid >= 0, ztop[np.clip(pid, 0, None)], np.nan)
    head = np.isfinite(gt) & np.isfinite(zt) & (gt >= zt - HEAD_TOP_BAND)
    cam = cameras[reference]
    H, W = gt.shape
    ys, xs = np.mgrid[0:H, 0:W]
    d = cam.rays(np.stack([xs.ravel(), ys.ravel()], 1).astype(float))
    s = -cam.center[2] / d[:, 2]
    X = cam.center + s[:, None] * d
    inside = s > 0
    for w in info["walls"]:  # 0.1 m or more on the inner side of every wall
        inside &= (X[:, :2] - np.asarray(w["origin"])) @ np.asarray(w["normal"]) > 0.1
    ground = ~np.isfinite(gt) & inside.reshape(H, W)
    return gt, head, ground


def head_top_accuracy(heights, masks, tol: float = 0.05) -> float:
    """Fraction of head-top pixels whose estimated height is within ``tol`` m of the truth
    (unknown counts as wrong)."""
    gt, head, _ = masks
    e = np.asarray(heights)[head]
    return float(np.mean(np.isfinite(e) & (np.abs(e - gt[head]) <= tol)))


def head_top_estimates(heights, masks, tol: float = 0.05) -> tuple[float, float]:
    """``(accuracy, coverage)`` of the height *estimates* on head-top pixels.

    ``coverage`` is the fraction of head-top pixels with a height label (not unknown) and
    ``accuracy`` the fraction of those labelled pixels within ``tol`` m of the truth (NaN if
    none is labelled); ``accuracy * coverage`` is :func:`head_top_accuracy`.

    Examples
    --------
    Four head-top pixels at 1.70 m: one unknown, two within 5 cm, one 10 cm off.

    >>> gt = np.full((1, 4), 1.70, np.float32)
    >>> est = np.array([[np.nan, 1.72, 1.66, 1.80]], np.float32)
    >>> head = np.ones((1, 4), bool)
    >>> acc, cov = head_top_estimates(est, (gt, head, ~head))
    >>> round(acc, 3), cov
    (0.667, 0.75)
    """
    gt, head, _ = masks
    e = np.asarray(heights)[head]
    lab = np.isfinite(e)
    cov = float(np.mean(lab)) if e.size else float("nan")
    if not lab.any():
        return float("nan"), cov
    return float(np.mean(np.abs(e[lab] - gt[head][lab]) <= tol)), cov


def ground_unknown(heights, masks) -> float:
    """Fraction of the visible ground pixels labelled unknown (NaN)."""
    return float(np.mean(~np.isfinite(np.asarray(heights)[masks[2]])))

