"""End-to-end detection quality on a rendered scene.

The project's target, on rendered scenes of at least 60 frames with the default parameters,
is precision >= 85 % and recall >= 85 % (dense preset, and sparse at the best ``lam``); the
held-out figures on 60 frames (calibration from the videos) and the commands that print them
are in the README.  The defaults: every camera as the reference, fused
(``DetectParams.references = "all"``, :mod:`crowdheads.detect.fuse` with the free-space check
of :mod:`crowdheads.detect.freespace`), ``theta_l = 1``, ``min_refs = 2``, the tracklet
prediction fitted to the last 5 detections (``predict_window = 5``), the crowd-density switch
(``dense_density = 0.1``, :mod:`crowdheads.detect.frame`) and ``max_gap = 3`` with the length
rule of :func:`crowdheads.detect.tracklets.length_threshold`.

These tests run on dense seed 1, frames 0:6, at 960x540 (the size the parameters are tuned
at: at 640x360 the one-reference recall falls from 0.71 to 0.22), with the true cameras
(6 frames keep the suite short) and ``max_gap = 1`` (:data:`MAX_GAP`: the default 3 and its
length rule want longer sequences; ``tests/test_tracking_stream.py`` checks them on a
recorded 60-frame stream).  They assert what is measured here minus a margin, to catch
regressions -- NOT the 85 % / 85 % target on 60 frames.  Measured: the defaults 0.903 /
0.828; one reference 0.909 / 0.712.  They also check the paper's trends on a sweep of the
paper's method (one reference): a higher ``theta_l`` gives a higher precision (and a lower
recall), and a higher ``lam`` a higher precision.  Measured precision / recall at
``theta_l`` = 0, 1, 2: lam 0.2 .704/.831 .852/.707 .943/.618; lam 0.45 .785/.800 .909/.712
.952/.633; lam 0.8 .903/.545 .952/.504 .984/.457.

The height maps are computed once for the module (:func:`maps`): every reference's at the
scene's ``lam``, and the main reference's at the other ``lam`` of the sweep on its cached
cost volume; the scores are those ``crowdheads sweep`` and ``crowdheads detect`` give on
these frames (same detections, tracklets and evaluation).

The detector defaults were tuned on dense seeds 0 and 1 and sparse seed 3; dense seeds 3 and
5 chose every reference as the default and were used for nothing else; dense seeds 6, 7 and 8
and sparse seed 4 are held out.  The pipeline reads only the frames and the true
cameras (``gt/cameras.json``, the documented "known cameras" calibration); only the
evaluation reads ``gt/heads.csv``.
"""

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

N_FRAMES = 6
#: the gap bridging of these tests: ``max_gap = 1`` (the paper's length rule) instead of the
#: default 3, whose length rule needs 4 detections per tracklet and so cuts most people of a
#: 6-frame clip (one reference at lam 0.45, theta_l 1: recall 0.712 -> 0.580); the default is
#: checked on 60 frames in ``tests/test_tracking_stream.py``
MAX_GAP = 1
LAMS = (0.2, 0.45, 0.8)
#: every camera as the reference vs the reference alone, on these 6 frames, both with the
#: density switch: measured precision 0.909 -> 0.903, recall 0.712 -> 0.828 (+0.116)
RECALL_GAIN = 0.05
#: the defaults (every reference, the density switch) on these 6 frames: measured 0.903 / 0.828
#: (0.893 / 0.837 without the switch)
DEFAULT_MIN = (0.86, 0.80)
#: one reference (the paper's method), lam 0.45, theta_l 1, the density switch: measured
#: 0.909 / 0.712
ONE_REF_MIN = (0.87, 0.68)
FUSED_MIN_PRECISION = 0.78
#: the free-space check of every-reference detections, off -> on (these 6 frames, the density
#: switch off): measured precision 0.789 -> 0.893 (+0.104), recall 0.847 -> 0.837
#: (-0.010)
FREE_SPACE_PRECISION_GAIN = 0.05
FREE_SPACE_RECALL_LOSS = 0.05
THETA_LS = (0, 1, 2)
#: the density switch on these 6 frames: detections per m^2 of the region
#: measured 0.263-0.275; off -> on precision 0.893 -> 0.903 (+0.010), recall 0.837 -> 0.828
#: (-0.009)
DENSITY_MIN = 0.15
SWITCH_PRECISION_GAIN = 0.005
SWITCH_RECALL_LOSS = 0.02
#: the body check, the neighbours' mean ground evidence everywhere at 30 % -> the best
#: neighbour's above the legs (0.4 m) at 10 % (the default), one reference, these 6 frames:
#: measured precision 0.809 -> 0.869, recall 0.751 -> 0.743
BODY_PRECISION_GAIN = 0.03
BODY_RECALL_LOSS = 0.03


@pytest.fixture(scope="module")
def maps(dense_960):
    """Per frame: every camera's height map and ground evidence with the scene's parameters
    (``references = "all"``), and the main reference's height map at each ``lam`` of
    :data:`LAMS` (BP re-run on its cached cost volume, as ``crowdheads sweep`` does), with
    what the scores need.  Computed once for the module."""
    from crowdheads.config import load_scene
    from crowdheads.detect import DetectParams
    from crowdheads.evaluate import evaluation_region, load_annotations
    from crowdheads.frames import read_rig_frame
    from crowdheads.pipeline import FrameProcessor, FrameSpec, load_calibration, prepare_annotations

    scene = load_scene(dense_960 / "scene.toml")
    assert scene.n_frames >= N_FRAMES
    cal = dense_960 / "gt" / "cameras.json"
    rig = load_calibration(cal, scene.reference)
    hp = scene.heightmap
    assert hp.lam in LAMS
    proc = FrameProcessor(FrameSpec(str(scene.path), str(cal), hp, DetectParams(references="all")),
                          scene=scene, rig=rig)
    frames, by_lam = [], {lam: [] for lam in LAMS}
    for i in range(N_FRAMES):
        images = read_rig_frame(scene, i)
        m, ev = proc.frame_maps(i, images)
        frames.append((m, ev))
        for lam in LAMS:
            by_lam[lam].append(m[0] if lam == hp.lam else
                               proc.heights(i, images, dataclasses.replace(hp, lam=lam)))
    ann = prepare_annotations(load_annotations(dense_960 / "gt" / "heads.csv"), rig, hp.h_mid)
    region, _ = evaluation_region(scene.path, rig, hp.h_max)
    # 6 frames are too few for the length rule of the default max_gap 3 (module docstring)
    assert scene.tracking.max_gap == 3
    tracking = dataclasses.replace(scene.tracking, max_gap=MAX_GAP)
    return SimpleNamespace(scene=scene, rig=rig, cal=cal, proc=proc, frames=frames, by_lam=by_lam,
                           ann=ann, region=region, tracking=tracking)


def _score(kept, m):
    from crowdheads.evaluate import evaluate

    return evaluate(kept, m.ann, radius=0.5, region=m.region, frames=list(range(N_FRAMES))).overall


@pytest.fixture(scope="module")
def sweep(maps):
    """The paper's method (one reference) over :data:`LAMS` x :data:`THETA_LS`: precision /
    recall per setting, as ``crowdheads sweep`` computes them (one-reference detections of
    :meth:`~crowdheads.pipeline.FrameProcessor.detect_maps` per frame and ``lam``, tracklets
    linked once per ``lam`` and filtered per ``theta_l``)."""
    import pandas as pd

    from crowdheads.detect import DetectParams, track
    from crowdheads.pipeline import FrameProcessor, FrameSpec

    m = maps
    one = FrameProcessor(FrameSpec(str(m.scene.path), str(m.cal), m.scene.heightmap,
                                   DetectParams(references="reference")), scene=m.scene, rig=m.rig)
    assert one.references == [m.rig.reference]
    rows = []
    for lam in LAMS:
        det = pd.concat([one.detect_maps(i, [h], [m.frames[i][1][0]]) for i, h in enumerate(m.by_lam[lam])],
                        ignore_index=True)
        for tl in THETA_LS:
            kept, _ = track(det, m.tracking, frames=range(N_FRAMES), theta_l=tl)
            o = _score(kept, m)
            rows.append({"lam": lam, "theta_l": tl, **{k: o[k] for k in ("precision", "recall", "f1")}})
    return m.scene, pd.DataFrame(rows).set_index(["lam", "theta_l"])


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
    many heads away that precision falls again (these frames, theta_l 2: lam 0.2 0.860, 0.45
    0.946, 0.8 0.828), so the paper's lam trend is checked on its own method."""
    _, t = sweep
    for tl in THETA_LS:
        p = [t.loc[(lam, tl), "precision"] for lam in LAMS]
        r = [t.loc[(lam, tl), "recall"] for lam in LAMS]
        assert p[-1] > p[0], (tl, p)
        assert r[-1] < r[0], (tl, r)


@pytest.fixture(scope="module")
def fused(maps):
    """``fused(**detect)``: the tracked scores of every reference's detections fused, as
    ``crowdheads detect`` makes them from these height maps
    (:meth:`~crowdheads.pipeline.FrameProcessor.detect_maps`:
    :func:`crowdheads.detect.frame_detections`, the density switch in the evaluation region),
    with ``detect`` overriding :class:`~crowdheads.detect.DetectParams`; ``fused.detections``
    gives the detections before the tracklets.  Each setting is computed once."""
    import pandas as pd

    from crowdheads.detect import DetectParams, track

    m = maps
    dets, scores = {}, {}

    def detections(**detect):
        key = tuple(sorted(detect.items()))
        if key not in dets:
            params = DetectParams(references="all", **detect)
            dets[key] = pd.concat([m.proc.detect_maps(i, hs, ev, params) for i, (hs, ev) in enumerate(m.frames)],
                                  ignore_index=True)
        return dets[key]

    def score(**detect):
        key = tuple(sorted(detect.items()))
        if key not in scores:
            kept, _ = track(detections(**detect), m.tracking, frames=range(N_FRAMES))
            scores[key] = _score(kept, m)
        return scores[key]

    score.detections = detections
    return score


def test_default_parameters_quality(fused):
    """The defaults (every camera as the reference, fused, ``theta_l = 1``, ``min_refs = 2``)
    on these 6 frames: at least :data:`DEFAULT_MIN` (measured minus a margin; the 85 % / 85 %
    target is for 60 frames, measured held out in the README)."""
    from crowdheads.detect import DetectParams

    assert DetectParams().references == "all"
    f = fused()
    print(f"defaults: P {f['precision']:.3f} R {f['recall']:.3f}")
    assert f["precision"] >= DEFAULT_MIN[0]
    assert f["recall"] >= DEFAULT_MIN[1]


def test_every_camera_as_reference_raises_recall(sweep, fused):
    """``references = "all"`` (:mod:`crowdheads.detect.fuse`): one height map per camera as the
    reference, checked against the other views (:mod:`crowdheads.detect.freespace`) and fused,
    tracklets seen by >= 2 references, against the main reference alone, on the same frames:
    see :data:`RECALL_GAIN` (held-out numbers on 60 frames are in the README)."""
    scene, t = sweep
    f = fused()
    single = t.loc[(scene.heightmap.lam, scene.tracking.theta_l)]
    print(f"reference: P {single['precision']:.3f} R {single['recall']:.3f}; "
          f"all: P {f['precision']:.3f} R {f['recall']:.3f}")
    assert f["recall"] >= single["recall"] + RECALL_GAIN
    assert f["precision"] >= FUSED_MIN_PRECISION


def test_free_space_check_raises_precision(fused):
    """The free-space check drops the per-reference detections that the other cameras see
    through: on the same height maps, precision rises by :data:`FREE_SPACE_PRECISION_GAIN`
    or more and recall falls by at most :data:`FREE_SPACE_RECALL_LOSS`."""
    off = fused(free_space="off", dense_density=0.0)
    on = fused(dense_density=0.0)
    print(f"free space off: P {off['precision']:.3f} R {off['recall']:.3f}; "
          f"any: P {on['precision']:.3f} R {on['recall']:.3f}")
    assert on["precision"] >= off["precision"] + FREE_SPACE_PRECISION_GAIN
    assert on["recall"] >= off["recall"] - FREE_SPACE_RECALL_LOSS


def _reference_scores(m, **detect):
    """The main reference's own height maps (no fusion), detected with ``detect``."""
    import pandas as pd

    from crowdheads.detect import DetectParams, detect_heads, track

    params = DetectParams(**detect)
    hp = m.scene.heightmap
    det = pd.concat([detect_heads(hs[0], m.rig.ref, params, frame=i, ground_evidence=ev[0], h_max=hp.h_max,
                                  h_min=hp.h_min) for i, (hs, ev) in enumerate(m.frames)],
                    ignore_index=True)
    kept, _ = track(det, m.tracking, frames=range(N_FRAMES))
    return _score(kept, m)


def test_split_body_check_raises_precision(maps):
    """The body check reading the best neighbour's ground evidence above the legs
    (``body_evidence = "split"``, 10 %, the default) against the mean of the neighbours
    everywhere at 30 %, on the same reference height maps: precision up by
    :data:`BODY_PRECISION_GAIN` or more, recall down by at most :data:`BODY_RECALL_LOSS`."""
    old = _reference_scores(maps, body_evidence="mean", max_ground_seen=0.3)
    new = _reference_scores(maps)
    print(f"body check mean 30 %: P {old['precision']:.3f} R {old['recall']:.3f}; "
          f"split 10 %: P {new['precision']:.3f} R {new['recall']:.3f}")
    assert new["precision"] >= old["precision"] + BODY_PRECISION_GAIN
    assert new["recall"] >= old["recall"] - BODY_RECALL_LOSS


def test_density_switch_on_a_dense_crowd(maps, fused):
    """The crowd-density switch (``DetectParams.dense_density``, :mod:`crowdheads.detect.frame`)
    calls every frame of this dense scene dense (measured detections per m^2 of the region
    above :data:`DENSITY_MIN`, against 0.015-0.021 on the sparse scenes) and, detected again
    with the dense body check and free-space window, precision rises by at least
    :data:`SWITCH_PRECISION_GAIN` at a recall cost of at most :data:`SWITCH_RECALL_LOSS`."""
    from crowdheads.detect import crowd_density

    first = fused.detections(dense_density=0.0)
    rho = [crowd_density(first[first["frame"] == i], maps.region) for i in range(N_FRAMES)]
    print("detections per m^2:", " ".join(f"{r:.3f}" for r in rho))
    assert min(rho) >= DENSITY_MIN
    off = fused(dense_density=0.0)
    on = fused()
    print(f"switch off: P {off['precision']:.3f} R {off['recall']:.3f}; "
          f"on: P {on['precision']:.3f} R {on['recall']:.3f}")
    assert on["precision"] >= off["precision"] + SWITCH_PRECISION_GAIN
    assert on["recall"] >= off["recall"] - SWITCH_RECALL_LOSS
