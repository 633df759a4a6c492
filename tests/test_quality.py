"""End-to-end detection quality on a held-out rendered scene (issue 5, "Quality").

The issue's target, on rendered scenes of at least 60 frames with the default parameters,
is precision >= 85 % and recall >= 85 % (dense preset, and sparse at the best ``lam``).
Measured with the default parameters, 960x540, calibration from the videos (commands in the
issue note and the README; session 7 defaults: session 6's height map, ``lam = 0.45,
fine_weight = 0.5, occlusion_margin = 0.1``, and the tracklet gap bridging ``max_gap = 1``):

* held-out sparse seed 3, 60 frames, theta_l = 1: see the README (session 6, before the gap
  bridging: precision 0.906, recall 0.946, target met);
* held-out dense seed 3, 60 frames, theta_l = 1: precision 0.807, recall 0.783 (NOT at the
  target; 0.837 / 0.740 with ``max_gap = 0``, the paper's linking; session-5 defaults 0.858 /
  0.656).  Of the annotated heads 86 % are seen by all three views, 12 % by two, 2 % by one;
  a single reference cannot find the heads it does not see;
* dense seed 1, frames 0:6 (this test, true cameras), theta_l = 1: precision 0.810, recall
  0.715 (session 6, ``max_gap = 0``: 0.830 / 0.695).
* every camera as the reference (``crowdheads detect --references all``, an extension,
  :mod:`crowdheads.detect.fuse` with the free-space check of
  :mod:`crowdheads.detect.freespace`; 3x the time): held-out dense seed 3, 60 frames,
  precision 0.818, recall 0.834 (free-space check off, ``max_gap = 0``: 0.773 / 0.837); dense
  seed 1 frames 0:6 (the last tests here) 0.826 / 0.804 (check off 0.736 / 0.828).

So this test asserts what is measured minus a margin (precision >= 0.78, recall >= 0.66 on
frames 0:6), to catch regressions, NOT the issue's 85 % / 85 %.  It also checks the paper's
trends on the sweep: a higher theta_l gives a higher precision (and a lower recall), and a
higher lam a higher precision (lam 0.2 -> 0.8; at lam 1.2 BP smooths most heads away and
the few detections left are less precise: 0.61 at theta_l = 0, session 3).  Measured here
(session 6 defaults, max_gap 0), precision / recall at theta_l = 0, 1, 2: lam 0.2 .602/.813 .791/.695
.911/.580; lam 0.45 .680/.777 .830/.695 .924/.611; lam 0.8 .844/.508 .926/.454 .950/.399.

The detector defaults were tuned on dense seed 0, except the body check's two thresholds,
which were read off seed 1's first 3 frames (and checked on seed 0), ground_margin 0.2,
chosen on seeds 0, 1 and 2, h_body 0.7, chosen on seed 0, lam 0.45 with fine_weight 0.5,
chosen on seeds 0 and 1 (``benchmarks/bench_params.py``, session 5), and occlusion_margin 0.1,
chosen on seeds 0 and 1 (session 6), max_gap 1 and the free-space check (``any``, 3 px,
0.1 m), chosen on seeds 0 and 1 (session 7, 20 frames each, calibration from the videos);
seed 3 (the 60-frame numbers above) was used for nothing else, except that session 7 first
looked at the gap bridging on its one-reference detections.  The pipeline reads
only the frames and the true cameras (``gt/cameras.json``, the documented "known cameras"
calibration); only the evaluation reads ``gt/heads.csv``.
"""

import numpy as np
import pytest

N_FRAMES = 6
LAMS = (0.2, 0.45, 0.8)
#: every camera as the reference vs the reference alone, on these 6 frames: measured
#: precision 0.810 -> 0.826, recall 0.715 -> 0.804 (+0.089; session 7, with the free-space
#: check and max_gap 1; session 6 0.830 -> 0.777, 0.695 -> 0.806)
RECALL_GAIN = 0.05
FUSED_MIN_PRECISION = 0.78
#: the free-space check of every-reference detections, off -> on (these 6 frames, session 7):
#: measured precision 0.736 -> 0.826 (+0.090), recall 0.828 -> 0.804 (-0.024)
FREE_SPACE_PRECISION_GAIN = 0.05
FREE_SPACE_RECALL_LOSS = 0.05
THETA_LS = (0, 1, 2)
#: the body check, mean everywhere at 30 % (sessions 1-9) -> split at 0.4 m, 10 % (session 10),
#: one reference, these 6 frames: measured precision 0.809 -> 0.869, recall 0.748 -> 0.739
BODY_PRECISION_GAIN = 0.03
BODY_RECALL_LOSS = 0.03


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
    # issue target 0.85 / 0.85 on 60 frames; measured 0.810 / 0.715 on these 6 frames
    assert row["precision"] >= 0.78
    assert row["recall"] >= 0.66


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


@pytest.fixture(scope="module")
def every_reference(sweep):
    """Per frame: every camera's height map and detections (``references = "all"``), computed
    once for the tests below, and what they need to evaluate the fused detections."""
    from crowdheads.detect import DetectParams
    from crowdheads.evaluate import evaluation_region, load_annotations
    from crowdheads.frames import read_rig_frame
    from crowdheads.pipeline import FrameProcessor, FrameSpec, load_calibration, prepare_annotations

    scene, _ = sweep
    d = scene.path.parent
    cal = d / "gt" / "cameras.json"
    rig = load_calibration(cal, scene.reference)
    proc = FrameProcessor(FrameSpec(str(scene.path), str(cal), scene.heightmap, DetectParams(references="all")),
                          scene=scene, rig=rig)
    frames = []
    for i in range(N_FRAMES):
        images = read_rig_frame(scene, i)
        maps, tables = [], []
        for ref in proc.references:
            r = None if ref == rig.reference else ref
            maps.append(proc.heights(i, images, ref=r))
            tables.append(proc.detections(i, maps[-1], images, ref=r))
        frames.append((tables, maps, proc.ground_evidence(i, images)))
    cams = [rig.cameras[c].camera for c in proc.references]
    ann = prepare_annotations(load_annotations(d / "gt" / "heads.csv"), rig, scene.heightmap.h_mid)
    region, _ = evaluation_region(scene.path, rig, scene.heightmap.h_max)
    return scene, rig, frames, cams, ann, region


def _fused_scores(every_reference, **detect):
    import pandas as pd

    from crowdheads.detect import DetectParams, fuse_references, track
    from crowdheads.evaluate import evaluate

    scene, rig, frames, cams, ann, region = every_reference
    params = DetectParams(references="all", **detect)
    det = pd.concat([fuse_references(t, m, cams, rig.ref, params) for t, m, _ in frames], ignore_index=True)
    kept, _ = track(det, scene.tracking, frames=range(N_FRAMES))
    return evaluate(kept, ann, radius=0.5, region=region, frames=list(range(N_FRAMES))).overall


def test_every_camera_as_reference_raises_recall(sweep, every_reference):
    """``references = "all"`` (:mod:`crowdheads.detect.fuse`): one height map per camera as the
    reference, checked against the other views (:mod:`crowdheads.detect.freespace`) and fused,
    tracklets seen by >= 2 references.  Measured here (dense seed 1, frames 0:6, defaults):
    see :data:`RECALL_GAIN`; held-out seed 3 numbers in the issue note and the README."""
    scene, t = sweep
    fused = _fused_scores(every_reference)
    single = t.loc[(scene.heightmap.lam, scene.tracking.theta_l)]
    print(f"reference: P {single['precision']:.3f} R {single['recall']:.3f}; "
          f"all: P {fused['precision']:.3f} R {fused['recall']:.3f}")
    assert fused["recall"] >= single["recall"] + RECALL_GAIN
    assert fused["precision"] >= FUSED_MIN_PRECISION


def test_free_space_check_raises_precision(every_reference):
    """The free-space check drops the per-reference detections that the other cameras see
    through: on the same height maps, precision rises by :data:`FREE_SPACE_PRECISION_GAIN`
    or more and recall falls by at most :data:`FREE_SPACE_RECALL_LOSS`."""
    off = _fused_scores(every_reference, free_space="off")
    on = _fused_scores(every_reference)
    print(f"free space off: P {off['precision']:.3f} R {off['recall']:.3f}; "
          f"any: P {on['precision']:.3f} R {on['recall']:.3f}")
    assert on["precision"] >= off["precision"] + FREE_SPACE_PRECISION_GAIN
    assert on["recall"] >= off["recall"] - FREE_SPACE_RECALL_LOSS


def _reference_scores(every_reference, **detect):
    """The main reference's own height maps (no fusion), detected with ``detect``."""
    import pandas as pd

    from crowdheads.detect import DetectParams, detect_heads, track
    from crowdheads.evaluate import evaluate

    scene, rig, frames, cams, ann, region = every_reference
    params = DetectParams(**detect)
    hp = scene.heightmap
    det = pd.concat([detect_heads(m[0], rig.ref, params, frame=i, ground_evidence=G, h_max=hp.h_max,
                                  h_min=hp.h_min) for i, (_, m, G) in enumerate(frames)],
                    ignore_index=True)
    kept, _ = track(det, scene.tracking, frames=range(N_FRAMES))
    return evaluate(kept, ann, radius=0.5, region=region, frames=list(range(N_FRAMES))).overall


def test_split_body_check_raises_precision(every_reference):
    """The body check reading the best neighbour's ground evidence above the legs
    (``body_evidence = "split"``, 10 %) against the mean everywhere (sessions 1-9, 30 %), on the
    same reference height maps: precision up by :data:`BODY_PRECISION_GAIN` or more, recall
    down by at most :data:`BODY_RECALL_LOSS`."""
    old = _reference_scores(every_reference, body_evidence="mean", max_ground_seen=0.3)
    new = _reference_scores(every_reference)
    print(f"body check mean 30 %: P {old['precision']:.3f} R {old['recall']:.3f}; "
          f"split 10 %: P {new['precision']:.3f} R {new['recall']:.3f}")
    assert new["precision"] >= old["precision"] + BODY_PRECISION_GAIN
    assert new["recall"] >= old["recall"] - BODY_RECALL_LOSS
