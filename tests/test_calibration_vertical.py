"""The vertical from vertical segments alone around a first guess (crowdheads.calibration
.vanishing.refine_vertical), as used with the ground plane's vertical when no view has a
Manhattan frame of its own."""

import numpy as np
from scipy.spatial.transform import Rotation

from crowdheads.calibration.synthetic import synthetic_rig, synthetic_segments
from crowdheads.calibration.vanishing import refine_vertical


def _angle(a, b):
    return float(np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))))


def test_refine_vertical_from_a_guess_two_degrees_off():
    cams, ref = synthetic_rig()
    views = []
    for k, c in enumerate(["center", "left", "right"]):
        segs = synthetic_segments(cams[c], n_per_direction=25, noise_px=0.4, n_outliers=80, seed=20 + k)
        views.append((segs, cams[c].K, cams[c].R @ cams[ref].R.T))
    true = cams[ref].R @ np.array([0.0, 0.0, 1.0])
    guess = Rotation.from_rotvec(np.radians(2.0) * np.array([1.0, 0.3, 0.0]) / np.hypot(1, 0.3)).apply(true)
    up, info = refine_vertical(views, guess, threshold_px=1.0, gate_px=25.0)
    assert _angle(guess, true) > 1.9
    assert _angle(up, true) < 0.15 and up @ true > 0
    assert sum(info["n_segments"]) >= 50            # the vertical edges of the three views
    sd = np.degrees(np.sqrt(np.trace(info["up_cov"]) / 2))
    assert 0.001 < sd < 0.2


def test_no_vertical_segment_leaves_the_guess():
    cams, ref = synthetic_rig()
    rng = np.random.default_rng(0)
    segs = np.column_stack([rng.uniform(0, 900, 40), rng.uniform(0, 500, 40)])
    segs = np.hstack([segs, segs + [60.0, 0.0]])    # horizontal clutter only
    true = cams[ref].R @ np.array([0.0, 0.0, 1.0])
    up, info = refine_vertical([(segs, cams[ref].K, np.eye(3))], true, gate_px=3.0)
    assert _angle(up, true) < 1e-6 and sum(info["n_segments"]) == 0
