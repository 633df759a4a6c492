"""The tracklet stage on a recorded detection stream of 60 frames.

``tests/data/stream_dense8`` holds what ``crowdheads detect`` computes before the tracklets
on the held-out dense scene seed 8 (60 frames at 960x540, calibration from the videos,
every reference, the crowd-density switch): the per-frame detection tables (the
``frames/NNNNNN.csv`` of a detect run), the annotations on the ground inside the evaluation
region, and the region.  Written by ``python benchmarks/bench_detect_params.py SC --frames
0:60 --dump DIR --save-stream tests/data/stream_dense8`` (positions rounded to 0.1 mm).  It
lets the suite check the tracklet rules on a sequence as long as the quality target's (60
frames; the rendered-scene tests of ``tests/test_quality.py`` have 6 frames, too few for the
length rule of ``max_gap = 3``) in a second.  Seed 8 is held out: it was rendered after the
rule had been chosen.

Measured on the stored stream: the defaults (``theta_l 1``, ``max_gap 3``: tracklets of more
than 3 detections) 0.9002 / 0.8668 (0.8997 / 0.8670 before the rounding); ``max_gap 1`` (the
paper's length rule) 0.8786 / 0.8695; ``max_gap 3`` with the paper's length rule
(``length > theta_l``) 0.8106 / 0.9021.
"""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from crowdheads.config import TrackingParams
from crowdheads.detect import track
from crowdheads.detect.tracklets import link_tracklets, select_tracklets
from crowdheads.evaluate import evaluate

DATA = Path(__file__).parent / "data" / "stream_dense8"
#: the defaults, measured 0.9002 / 0.8668 (the 85 % / 85 % target with a margin of 1 point)
DEFAULT_MIN = (0.89, 0.86)
#: the length rule of max_gap 3 against max_gap 1: precision +2.1 points, recall -0.2
PRECISION_GAIN = 0.01
RECALL_LOSS = 0.01


@pytest.fixture(scope="module")
def stream():
    det = pd.read_csv(DATA / "detections.csv.gz")
    ann = pd.read_csv(DATA / "annotations.csv.gz")
    meta = json.loads((DATA / "region.json").read_text())
    return det, ann, np.asarray(meta["region"]), meta["frames"]


def _score(kept, stream):
    _, ann, region, frames = stream
    return evaluate(kept, ann, radius=0.5, region=region, frames=frames).overall


def test_stream_is_the_recorded_one(stream):
    det, ann, region, frames = stream
    assert frames == list(range(60)) and sorted(det["frame"].unique()) == frames
    assert {"x", "y", "height", "support", "score", "u", "v", "n_refs"} <= set(det.columns)
    assert len(det) > 15000 and ann.groupby("frame").size().min() > 200 and len(region) >= 3


def test_defaults_meet_the_target(stream):
    det, _, _, frames = stream
    kept, _ = track(det, TrackingParams(), frames=frames)
    o = _score(kept, stream)
    print(f"defaults: {o['precision']:.4f} / {o['recall']:.4f}")
    assert o["precision"] >= DEFAULT_MIN[0] and o["recall"] >= DEFAULT_MIN[1]


def test_length_rule_with_gaps_raises_precision(stream):
    det, _, _, frames = stream
    new = _score(track(det, TrackingParams(), frames=frames)[0], stream)
    old = _score(track(det, TrackingParams(max_gap=1), frames=frames)[0], stream)
    print(f"max_gap 1: {old['precision']:.4f} / {old['recall']:.4f}")
    assert new["precision"] - old["precision"] >= PRECISION_GAIN
    assert old["recall"] - new["recall"] <= RECALL_LOSS
    assert new["f1"] > old["f1"]
    # bridging 3 frames with the paper's length rule (> theta_l) admits the phantoms
    d = det.sort_values("frame", kind="stable").reset_index(drop=True)
    ids = link_tracklets(d, 0.2, 0.15, frames, max_gap=3, predict_window=5)
    # max_gap=0 in the filter on purpose: the paper's length rule on tracklets bridged over 3
    paper = _score(select_tracklets(d, ids, 1, 2, fill=True, frames=frames, max_gap=0), stream)
    print(f"max_gap 3, length > 1: {paper['precision']:.4f} / {paper['recall']:.4f}")
    assert paper["precision"] < old["precision"] < new["precision"]
    assert paper["recall"] > new["recall"]
