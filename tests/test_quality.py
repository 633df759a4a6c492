"""End-to-end detection quality on a rendered scene (issue 5, "Quality").

The issue's target, on rendered scenes of at least 60 frames with the default parameters,
is precision >= 85 % and recall >= 85 % (dense preset, and sparse at the best ``lam``).
Held out (60 frames, 960x540, calibration from the videos, commands in the README and the
issue note), the defaults -- every camera as the reference, fused (since session 11,
``DetectParams.references = "all"``, :mod:`crowdheads.detect.fuse` with the free-space check
of :mod:`crowdheads.detect.freespace`), ``theta_l = 1``, ``min_refs = 2``, the tracklet
prediction fitted to the last 5 detections (``predict_window = 5``, session 12) and the
crowd-density switch (``dense_density = 0.1``, session 15, :mod:`crowdheads.detect.frame`) --
give dense seed 3 0.882 / 0.878, dense seed 5 0.871 / 0.877, dense seed 6 0.902 / 0.854 and dense
seed 7 0.854 / 0.844 (recall 0.6 points short); the paper's single reference 0.878 / 0.793 on
seed 3.  Since session 16 (``max_gap = 3`` with the length rule of
:func:`crowdheads.detect.tracklets.length_threshold`): 0.900 / 0.879, 0.900 / 0.877, 0.915 /
0.851, 0.875 / 0.851, and seed 8 (rendered afterwards) 0.900 / 0.867.

These tests run on dense seed 1, frames 0:6, with the true cameras (6 frames keep the suite
short) and ``max_gap = 1`` (:data:`MAX_GAP`: the default 3 and its length rule want longer
sequences; ``tests/test_tracking_stream.py`` checks them on a recorded 60-frame stream), and
assert what is measured here minus a margin, to catch regressions -- NOT the issue's 85 % /
85 % on 60 frames.  Measured (session 15): the defaults 0.903 / 0.828; one
reference 0.909 / 0.712.  They also check the paper's trends on a sweep of the paper's
method (one reference): a higher ``theta_l`` gives a higher precision (and a lower recall),
and a higher ``lam`` a higher precision.  Measured (session 15), precision / recall at
``theta_l`` = 0, 1, 2: lam 0.2 .704/.829 .851/.706 .940/.613; lam 0.45 .785/.800 .909/.712
.952/.633; lam 0.8 .903/.545 .952/.504 .984/.457.

The defaults were tuned on dense seeds 0 and 1 and sparse seed 3 (the README and the issue
notes say which parameter on which frames); dense seeds 3, 5 and 6 and sparse seed 4 were used
for nothing else (seeds 3 and 5 decided that every reference is the default; seed 7 was
rendered after the session-12 change).  The pipeline reads only the frames and the true cameras
(``gt/cameras.json``, the documented "known cameras" calibration); only the evaluation reads
``gt/heads.csv``.
"""

import numpy as np
import pytest

N_FRAMES = 6
#: the gap bridging of these tests: ``max_gap = 1`` (sessions 1-15) instead of the default 3,
#: whose length rule needs 4 detections per tracklet and so cuts most people of a 6-frame clip
#: (one reference at lam 0.45, theta_l 1: recall 0.712 -> 0.580, session 16); the default is
#: checked on 60 frames in ``tests/test_tracking_stream.py``
MAX_GAP = 1
LAMS = (0.2, 0.45, 0.8)
#: every camera as the reference vs the reference alone, on these 6 frames, both with the
#: density switch: measured precision 0.909 -> 0.903, recall 0.712 -> 0.828 (+0.116; session
#: 15; without the switch, session 12: 0.869 -> 0.893, 0.743 -> 0.837)
RECALL_GAIN = 0.05
#: the defaults (every reference, the density switch) on these 6 frames: measured 0.903 / 0.828
#: (session 15; 0.893 / 0.837 without the switch, session 12)
DEFAULT_MIN = (0.86, 0.80)
#: one reference (the paper's method), lam 0.45, theta_l 1, the density switch: measured
#: 0.909 / 0.712 (session 15; 0.869 / 0.743 without it, session 12)
ONE_REF_MIN = (0.87, 0.68)
FUSED_MIN_PRECISION = 0.78
#: the free-space check of every-reference detections, off -> on (these 6 frames, the density
#: switch off, session 12): measured precision 0.789 -> 0.893 (+0.104), recall 0.847 -> 0.837
#: (-0.010)
FREE_SPACE_PRECISION_GAIN = 0.05
FREE_SPACE_RECALL_LOSS = 0.05
THETA_LS = (0, 1, 2)
#: the density switch on these 6 frames (session 15): detections per m^2 of the region
#: measured 0.263-0.275; off -> on precision 0.893 -> 0.903 (+0.010), recall 0.837 -> 0.828
#: (-0.009)
DENSITY_MIN = 0.15
SWITCH_PRECISION_GAIN = 0.005
SWITCH_RECALL_LOSS = 0.02
#: the body check, mean everywhere at 30 % (sessions 1-9) -> split at 0.4 m, 10 % (session 10),
#: one reference, these 6 frames: measured precision 0.809 -> 0.869, recall 0.751 -> 0.743
#: (session 12)
BODY_PRECISION_GAIN = 0.03
BODY_RECALL_LOSS = 0.03


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    from crowdheads.config import load_scene
    from crowdheads.detect import DetectParams
    from crowdheads.pipeline import run_sweep
    from crowdheads.synth import render_scene

    d = tmp_path_factory.mktemp("quality_dense1")
    render_scene("dense", N_FRAMES, seed=1, size=(960, 540), out=d, progress=False)
    # 6 frames are too few for the length rule of max_gap 3 (a kept tracklet needs 4
    # detections): these tests keep the gap bridging of sessions 1-15 (module docstring)
    toml = (d / "scene.toml").read_text()
    assert "max_gap = 3\n" in toml
    (d / "scene.toml").write_text(toml.replace("max_gap = 3\n", f"max_gap = {MAX_GAP}\n"))
    scene = load_scene(d / "scene.toml")
    # the paper's method (one reference): its trends; the default (every reference) below
    res = run_sweep(scene, d / "sweep", LAMS, THETA_LS, calibration=d / "gt" / "cameras.json",
                    annotations=d / "gt" / "heads.csv", progress=False, plot=False,
                    detect=DetectParams(references="reference"))
    return scene, res.table.set_index(["lam", "theta_l"])


def test_one_reference_quality(sweep):
    """The paper's method (``references = "reference"``) at the default ``lam``, ``theta_l``."""
    scene, t = sweep
    row = t.loc[(scene.heightmap.lam, scene.tracking.theta_l)]
    print(t[["precision", "recall", "f1"]].round(3).to_string())
    assert row["precision"] >= ONE_REF_MIN[0]
    assert row["recall"] >= ONE_REF_MIN[1]


def test_higher_theta_l_gives_higher_precision(sweep):
    _, t = sweep
    for lam in LAMS:
        p = [t.loc[(lam, tl), "precision"] for tl in THETA_LS]
        r = [t.loc[(lam, tl), "recall"] for tl in THETA_LS]
        assert np.all(np.diff(p) > 0), (lam, p)
        assert np.all(np.diff(r) <= 0), (lam, r)


def test_higher_lam_gives_higher_precision(sweep):
    """Lam 0.2 -> 0.8, one reference (the paper's method): precision up, recall down.  With
    every reference (the default) the theta_l trend holds too, but at lam 0.8 BP smooths so
    many heads away that precision falls again (session 11, these frames, theta_l 2: lam 0.2
    0.860, 0.45 0.946, 0.8 0.828), so the paper's lam trend is checked on its own method."""
    _, t = sweep
    for tl in THETA_LS:
        p = [t.loc[(lam, tl), "precision"] for lam in LAMS]
        r = [t.loc[(lam, tl), "recall"] for lam in LAMS]
        assert p[-1] > p[0], (tl, p)
        assert r[-1] < r[0], (tl, r)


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
    frames = [proc.frame_maps(i, read_rig_frame(scene, i)) for i in range(N_FRAMES)]
    ann = prepare_annotations(load_annotations(d / "gt" / "heads.csv"), rig, scene.heightmap.h_mid)
    region, _ = evaluation_region(scene.path, rig, scene.heightmap.h_max)
    return scene, rig, frames, proc, ann, region


def _fused_detections(every_reference, **detect):
    """Every frame's detections as ``crowdheads detect`` makes them from these height maps
    (``FrameProcessor.detect_maps``: :func:`crowdheads.detect.frame_detections`, the density
    switch in the evaluation region)."""
    import pandas as pd

    from crowdheads.detect import DetectParams

    scene, rig, frames, proc, ann, region = every_reference
    params = DetectParams(references="all", **detect)
    return pd.concat([proc.detect_maps(i, maps, ev, params) for i, (maps, ev) in enumerate(frames)],
                     ignore_index=True)


def _fused_scores(every_reference, **detect):
    from crowdheads.detect import track
    from crowdheads.evaluate import evaluate

    scene, rig, frames, proc, ann, region = every_reference
    kept, _ = track(_fused_detections(every_reference, **detect), scene.tracking, frames=range(N_FRAMES))
    return evaluate(kept, ann, radius=0.5, region=region, frames=list(range(N_FRAMES))).overall


def test_default_parameters_quality(every_reference):
    """The defaults (every camera as the reference, fused, ``theta_l = 1``, ``min_refs = 2``)
    on these 6 frames: at least :data:`DEFAULT_MIN` (measured minus a margin; the issue's
    85 % / 85 % is for 60 frames, measured held out in the README)."""
    from crowdheads.detect import DetectParams

    assert DetectParams().references == "all"
    fused = _fused_scores(every_reference)
    print(f"defaults: P {fused['precision']:.3f} R {fused['recall']:.3f}")
    assert fused["precision"] >= DEFAULT_MIN[0]
    assert fused["recall"] >= DEFAULT_MIN[1]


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
    off = _fused_scores(every_reference, free_space="off", dense_density=0.0)
    on = _fused_scores(every_reference, dense_density=0.0)
    print(f"free space off: P {off['precision']:.3f} R {off['recall']:.3f}; "
          f"any: P {on['precision']:.3f} R {on['recall']:.3f}")
    assert on["precision"] >= off["precision"] + FREE_SPACE_PRECISION_GAIN
    assert on["recall"] >= off["recall"] - FREE_SPACE_RECALL_LOSS


def _reference_scores(every_reference, **detect):
    """The main reference's own height maps (no fusion), detected with ``detect``."""
    import pandas as pd

    from crowdheads.detect import DetectParams, detect_heads, track
    from crowdheads.evaluate import evaluate

    scene, rig, frames, proc, ann, region = every_reference
    params = DetectParams(**detect)
    hp = scene.heightmap
    det = pd.concat([detect_heads(m[0], rig.ref, params, frame=i, ground_evidence=ev[0], h_max=hp.h_max,
                                  h_min=hp.h_min) for i, (m, ev) in enumerate(frames)],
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


def test_density_switch_on_a_dense_crowd(every_reference):
    """The crowd-density switch (``DetectParams.dense_density``, :mod:`crowdheads.detect.frame`)
    calls every frame of this dense scene dense (measured detections per m^2 of the region
    above :data:`DENSITY_MIN`, against 0.015-0.021 on the sparse scenes) and, detected again
    with the dense body check and free-space window, precision rises by at least
    :data:`SWITCH_PRECISION_GAIN` at a recall cost of at most :data:`SWITCH_RECALL_LOSS`."""
    from crowdheads.detect import crowd_density

    scene, rig, frames, proc, ann, region = every_reference
    first = _fused_detections(every_reference, dense_density=0.0)
    rho = [crowd_density(first[first["frame"] == i], region) for i in range(N_FRAMES)]
    print("detections per m^2:", " ".join(f"{r:.3f}" for r in rho))
    assert min(rho) >= DENSITY_MIN
    off = _fused_scores(every_reference, dense_density=0.0)
    on = _fused_scores(every_reference)
    print(f"switch off: P {off['precision']:.3f} R {off['recall']:.3f}; "
          f"on: P {on['precision']:.3f} R {on['recall']:.3f}")
    assert on["precision"] >= off["precision"] + SWITCH_PRECISION_GAIN
    assert on["recall"] >= off["recall"] - SWITCH_RECALL_LOSS
