"""End-to-end detection quality on a held-out rendered scene (issue 5, "Quality").

The issue's target, on rendered scenes of at least 60 frames with the default parameters,
is precision >= 85 % and recall >= 85 % (dense preset, and sparse at the best ``lam``).
Measured with the default parameters, 960x540 (commands in the issue note; session 6
defaults ``lam = 0.45, fine_weight = 0.5, occlusion_margin = 0.1``, before them ``lam = 0.6``,
one descriptor and the mean over the neighbours):

* held-out sparse seed 3, 60 frames, theta_l = 1: precision 0.906, recall 0.946 (target met;
  0.918 / 0.937 without the occlusion margin, 0.924 / 0.936 with the session-5 defaults,
  0.755 / 0.888 before the body band of session 3, ``HeightmapParams.h_body``);
* held-out dense seed 3, 60 frames, theta_l = 1: precision 0.836, recall 0.737 (NOT at the
  target; 0.832 / 0.730 without the occlusion margin, 0.858 / 0.656 with the session-5
  defaults, 0.709 / 0.640 before the body band).  The dense recall is lost before the
  tracklets (0.715 per frame): heads seen by all three views are found in 78 % of the frames,
  heads hidden in one view in 30 %; most missed heads are labelled, at a wrong height;
* dense seed 1, frames 0:6 (this test, true cameras), theta_l = 1: precision 0.830, recall
  0.695 (0.837 / 0.692 without the occlusion margin, session-5 defaults 0.849 / 0.589,
  0.744 / 0.559 before the body band).
* every camera as the reference (``crowdheads detect --references all``, an extension,
  :mod:`crowdheads.detect.fuse`; 3x the time): held-out dense seed 3, 60 frames, precision
  0.766, recall 0.827 (session-5 defaults 0.820 / 0.745); dense seed 1 frames 0:6 (the last
  test here) 0.777 / 0.806 (0.774 / 0.791 without the occlusion margin, session-5 defaults
  0.836 / 0.671).

So this test asserts what is measured minus a margin (precision >= 0.78, recall >= 0.63 on
frames 0:6), to catch regressions, NOT the issue's 85 % / 85 %.  It also checks the paper's
trends on the sweep: a higher theta_l gives a higher precision (and a lower recall), and a
higher lam a higher precision (lam 0.2 -> 0.8; at lam 1.2 BP smooths most heads away and
the few detections left are less precise: 0.61 at theta_l = 0, session 3).  Measured here
(session 6 defaults), precision / recall at theta_l = 0, 1, 2: lam 0.2 .602/.813 .791/.695
.911/.580; lam 0.45 .680/.777 .830/.695 .924/.611; lam 0.8 .844/.508 .926/.454 .950/.399.

The detector defaults were tuned on dense seed 0, except the body check's two thresholds,
which were read off seed 1's first 3 frames (and checked on seed 0), ground_margin 0.2,
chosen on seeds 0, 1 and 2, h_body 0.7, chosen on seed 0, lam 0.45 with fine_weight 0.5,
chosen on seeds 0 and 1 (``benchmarks/bench_params.py``, session 5), and occlusion_margin 0.1,
chosen on seeds 0 and 1 (session 6); seed 3 (the 60-frame
numbers above) was used for nothing else.  The pipeline reads
only the frames and the true cameras (``gt/cameras.json``, the documented "known cameras"
calibration); only the evaluation reads ``gt/heads.csv``.
"""

import numpy as np
import pytest

N_FRAMES = 6
LAMS = (0.2, 0.45, 0.8)
#: every camera as the reference vs the reference alone, on these 6 frames: measured
#: precision 0.830 -> 0.777, recall 0.695 -> 0.806 (+0.111; session-5 defaults 0.849 -> 0.836,
#: 0.589 -> 0.671)
RECALL_GAIN = 0.05
FUSED_MIN_PRECISION = 0.72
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
    print(t[["precision", "recall", "f1"]].round(3).to_string())
    # issue target 0.85 / 0.85 on 60 frames; measured 0.830 / 0.695 on these 6 frames
    assert row["precision"] >= 0.78
    assert row["recall"] >= 0.63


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


def test_every_camera_as_reference_raises_recall(sweep, tmp_path):
    """``references = "all"`` (:mod:`crowdheads.detect.fuse`): one height map per camera as the
    reference, fused, tracklets seen by >= 2 references.  Measured here (dense seed 1, frames
    0:6, defaults): precision 0.830 -> 0.777, recall 0.695 -> 0.806; held-out seed 3 numbers in
    the issue note and the README."""
    from crowdheads.detect import DetectParams
    from crowdheads.pipeline import run_sweep

    scene, t = sweep
    d = scene.path.parent
    lam, tl = scene.heightmap.lam, scene.tracking.theta_l
    res = run_sweep(scene, tmp_path / "all", (lam,), (tl,), calibration=d / "gt" / "cameras.json",
                    annotations=d / "gt" / "heads.csv", detect=DetectParams(references="all"),
                    progress=False, plot=False)
    fused = res.table.iloc[0]
    single = t.loc[(lam, tl)]
    print(f"reference: P {single['precision']:.3f} R {single['recall']:.3f}; "
          f"all: P {fused['precision']:.3f} R {fused['recall']:.3f}")
    assert fused["recall"] >= single["recall"] + RECALL_GAIN
    assert fused["precision"] >= FUSED_MIN_PRECISION
