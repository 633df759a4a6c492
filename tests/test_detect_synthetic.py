"""The detector and the tracklets on the TRUE height maps of a rendered scene.

This tests the detection stage alone (the pipeline feeds it the estimated map): the true
reference-view height map ``gt/height/NNNNNN.npy`` of a rendered dense scene goes through
:func:`detect_heads` and :func:`track`, and the result is compared to ``gt/heads.csv``
inside the region seen by all cameras, matching within 0.3 m on the ground.

Thresholds: recall >= 95 % of the heads seen by all three views, precision >= 90 % against
all annotated heads (a head seen by the reference view only is a true head too); with
``theta_l = 1`` precision >= 95 %; people walk 8-15 cm per frame and each is followed by
one tracklet.
"""

import numpy as np
import pandas as pd
import pytest

from crowdheads.detect import detect_heads, track
from crowdheads.evaluate import evaluate, visible_region
from crowdheads.pipeline import load_calibration

N_FRAMES = 3


@pytest.fixture(scope="module")
def rendered(rendered_scene):
    out = rendered_scene("dense", N_FRAMES, 1, (480, 270))
    rig = load_calibration(out / "gt" / "cameras.json")
    gt = pd.read_csv(out / "gt" / "heads.csv")
    det = pd.concat([detect_heads(np.load(out / "gt" / "height" / f"{i:06d}.npy"), rig.ref, frame=i)
                     for i in range(N_FRAMES)], ignore_index=True)
    return rig, gt, det


def test_heads_found_on_true_height_maps(rendered):
    rig, gt, det = rendered
    region = visible_region(rig)
    ev_all = evaluate(det, gt, radius=0.3, region=region)
    ev_3 = evaluate(det, gt[gt.n_views == 3], radius=0.3, region=region)
    assert ev_3.overall["n_gt"] > 100 * N_FRAMES  # a dense crowd in the region
    assert ev_3.overall["recall"] >= 0.95
    assert ev_all.overall["precision"] >= 0.90
    assert ev_all.overall["ignored_gt"] > 0  # people outside the common area are not counted
    # positions: the head points' centroid is within a few cm of the head
    assert ev_all.overall["modp"] > 0.7  # mean distance < 0.09 m


def test_tracklets_follow_people_and_theta_l_raises_precision(rendered):
    rig, gt, det = rendered
    region = visible_region(rig)
    prec = []
    for tl in (0, 1, 2):  # 3 frames: the paper's length rule (max_gap 3 wants 4 detections)
        kept, _ = track(det, theta_l=tl, frames=range(N_FRAMES), max_gap=1)
        prec.append(evaluate(kept, gt, radius=0.3, region=region).overall["precision"])
    assert prec[0] <= prec[1] <= prec[2] and prec[1] >= 0.95
    kept, _ = track(det, theta_l=0, frames=range(N_FRAMES))
    ev = evaluate(kept, gt, radius=0.3, region=region)
    m = ev.matches
    tp = m[(m.kind == "det") & (m.status == "TP")]
    pid = gt.loc[tp["partner"].to_numpy(), "person_id"].to_numpy()
    tracks = kept.loc[tp["index"].to_numpy(), "track_id"].to_numpy()
    per_person = pd.DataFrame({"pid": pid, "track": tracks}).groupby("pid")["track"].nunique()
    assert (per_person == 1).mean() >= 0.95
