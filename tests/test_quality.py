"""End-to-end detection quality on a held-out rendered scene (issue 5, "Quality").

The issue's target, on rendered scenes of at least 60 frames with the default parameters,
is precision >= 85 % and recall >= 85 % (dense preset, and sparse at the best ``lam``).
The pipeline does NOT reach it yet: the height maps estimated from the images label
phantom blobs on the ground, on facades and on bodies, and each one that survives the
body check (:mod:`crowdheads.detect.body`) becomes a false detection (the detector on the
TRUE height maps of the same scene gets about 99 % / 97 %).  Measured with the default
parameters, 960x540, true cameras (commands in the issue note):

* held-out dense seed 3, 60 frames, theta_l = 1: precision 0.709, recall 0.640
  (sparse seed 3: 0.755 / 0.888);
* dense seed 1, frames 0:6 (this test), theta_l = 1: precision 0.744, recall 0.559
  (0.508 / 0.673 before the body check and the guard band, 0.646 / 0.659 with the body check
  alone: the guard band trades dense recall for precision at about the same F1, and lifts
  the sparse scene's F1 from 0.71 to 0.83; 0.719 / 0.564 with ground_margin 0.3).

So this test asserts what is measured minus a margin (precision >= 0.64, recall >= 0.50 on
frames 0:6), to catch regressions, NOT the issue's 85 % / 85 %.  It also checks the paper's
trends on the sweep: a higher theta_l gives a higher precision (and a lower recall), and a
higher lam a higher precision.

The detector defaults were tuned on dense seed 0, except the body check's two thresholds,
which were read off seed 1's first 3 frames (and checked on seed 0), and ground_margin 0.2,
chosen on seeds 0, 1 and 2; seed 3 (the 60-frame numbers above) was used for nothing else.  The pipeline reads only the frames and the true cameras (``gt/cameras.json``, the
documented "known cameras" calibration); only the evaluation reads ``gt/heads.csv``.
"""

import numpy as np
import pytest

N_FRAMES = 6
LAMS = (0.3, 0.6, 1.2)
THETA_LS = (0, 1, 2)


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    from crowdheads.config import load_scene
    from crowdheads.pipeline import run_sweep
    from crowdheads.synth import render_scene

    d = tmp_path_factory.mktemp("quality_dense1")
    render_scene("dense", N_FRAMES, seed=1, size=(960, 540), out=d, progress=False)
    scene = load_scene(d / "scene.toml")
    res = run_sweep(scene, d / "sweep", LAMS, THETA_LS, calibration=d / "gt" / "cameras.json",
                    annotations=d / "gt" / "heads.csv", progress=False, plot=False)
    return scene, res.table.set_index(["lam", "theta_l"])


def test_default_parameters_quality(sweep):
    scene, t = sweep
    row = t.loc[(scene.heightmap.lam, scene.tracking.theta_l)]
    # issue target 0.85 / 0.85 on 60 frames; measured 0.744 / 0.559 on these 6 frames
    assert row["precision"] >= 0.64
    assert row["recall"] >= 0.50


def test_higher_theta_l_gives_higher_precision(sweep):
    _, t = sweep
    for lam in LAMS:
        p = [t.loc[(lam, tl), "precision"] for tl in THETA_LS]
        r = [t.loc[(lam, tl), "recall"] for tl in THETA_LS]
        assert np.all(np.diff(p) > 0), (lam, p)
        assert np.all(np.diff(r) <= 0), (lam, r)


def test_higher_lam_gives_higher_precision(sweep):
    _, t = sweep
    for tl in THETA_LS:
        p = [t.loc[(lam, tl), "precision"] for lam in LAMS]
        assert p[-1] > p[0], (tl, p)
