"""Where the errors of a detection run on a rendered scene come from (diagnostic tables).

Usage::

    python benchmarks/bench_errors.py OUT [--annotations SCENE/gt/heads.csv] [--radius 0.5]
        [--window 3]

``OUT`` is a ``crowdheads detect`` output folder (its ``run.json`` names the scene and the
calibration).  The annotations default to the scene's ``gt/heads.csv`` and are placed on the
ground from their reference-image ``u, v`` with the run's calibration, exactly as
``crowdheads evaluate ... --from-image`` does (the evaluation region and radius too), so the
overall row equals that command's.  Then it prints:

1. the false positives by their distance to the nearest annotation of the frame
   (``< radius``: a second detection of a head already matched, ``radius .. 2 radius``: a near
   miss, farther: a phantom), with the median support and score of each class and of the true
   positives, and how many are interpolated rows (``support == 0``, ``fill_gaps``);
2. the misses by the number of views that see the head and whether the reference is one of them
   (``n_views``, ``views`` of a synthetic scene's ``gt/heads.csv``) and, when the run saved its
   height maps (``--save-heightmaps``), whether the reference height map has at least 3 pixels
   within 5 cm of the head's height in a window around the annotation (``--window`` px either
   side, scaled from a 960-pixel-wide image): a miss *with* such pixels may be lost by the
   detector or the tracklet filter, one without is lost by the height map.  In a dense crowd
   the window also catches other people at a similar height: the rows of heads the reference
   does *not* see give that chance rate (dense seed 3: 32 %, against 42 % for the misses seen
   by all three views);
3. precision and recall if the kept detections with a score below ``t`` were dropped
   (an upper bound on what a score threshold alone can trade).

This reads ground truth, so it is a diagnostic for rendered scenes, never part of the pipeline.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd


def _setup(out: Path, annotations, radius):
    from crowdheads.cli.evaluate import annotations_from_image
    from crowdheads.config import load_scene
    from crowdheads.evaluate import evaluation_region, load_annotations, load_detections
    from crowdheads.pipeline import load_calibration, prepare_annotations, processed_frames

    meta = json.loads((out / "run.json").read_text())
    scene = load_scene(meta["scene"], check_frames=False)
    rig = load_calibration(meta["calibration"], scene.reference)
    region, _ = evaluation_region(meta["scene"], rig, scene.heightmap.h_max)
    ann_path = Path(annotations) if annotations else Path(meta["scene"]).parent / "gt" / "heads.csv"
    ann, _ = annotations_from_image(load_annotations(ann_path), rig, str(ann_path))
    ann = prepare_annotations(ann, rig, scene.heightmap.h_mid)
    det = load_detections(out / "detections.csv")
    done = processed_frames(meta)
    frames = sorted(int(f) for f in np.unique(ann["frame"]) if done is None or int(f) in set(done))
    return scene, rig, region, ann, det, frames


def main(argv=None) -> int:
    from scipy.spatial import cKDTree

    from crowdheads.evaluate import evaluate

    from crowdheads.synth.randomize import PROTOCOL

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0], epilog=PROTOCOL)
    ap.add_argument("out", help="a crowdheads detect output folder")
    ap.add_argument("--annotations", help="default: the scene's gt/heads.csv")
    ap.add_argument("--radius", type=float, default=0.5)
    ap.add_argument("--window", type=float, default=3.0)
    a = ap.parse_args(argv)
    out = Path(a.out)
    scene, rig, region, ann, det, frames = _setup(out, a.annotations, a.radius)
    ev = evaluate(det, ann, radius=a.radius, region=region, frames=frames)
    o = ev.overall
    print(f"{out}: {len(frames)} frames, precision {o['precision']:.3f} recall {o['recall']:.3f} "
          f"F1 {o['f1']:.3f} (tp {o['tp']}, fp {o['fp']}, fn {o['fn']})\n")
    m = ev.matches
    dm = m[m.kind == "det"]
    status = pd.Series(dm.status.to_numpy(), index=dm["index"].to_numpy())
    det = det.assign(status=status.reindex(det.index).to_numpy())

    # 1. false positives by distance to the nearest annotation
    fp = det[det.status == "FP"]
    dist = np.full(len(fp), np.inf)
    for f, idx in fp.groupby("frame").groups.items():
        g = ann[ann.frame == f]
        if len(g):
            d, _ = cKDTree(g[["x", "y"]].to_numpy()).query(det.loc[idx, ["x", "y"]].to_numpy())
            dist[fp.index.get_indexer(idx)] = d
    r = a.radius
    classes = [("TP (for comparison)", det[det.status == "TP"]),
               (f"FP < {r:g} m (second detection of a matched head)", fp[dist < r]),
               (f"FP {r:g}-{2 * r:g} m (near miss)", fp[(dist >= r) & (dist < 2 * r)]),
               (f"FP >= {2 * r:g} m (phantom)", fp[dist >= 2 * r])]
    print("detections | n | support median | score median | interpolated (support 0)")
    print("---------- | - | -------------- | ------------ | ------------------------")
    for name, t in classes:
        real = t[t.support > 0]
        print(f"{name} | {len(t)} | {real.support.median():.0f} | {real.score.median():.3f} | "
              f"{int((t.support == 0).sum())}")

    # 2. misses by views, and whether the reference height map had the head
    gm = m[(m.kind == "gt") & (m.status.isin(["TP", "FN"]))]
    g = ann.loc[gm["index"].to_numpy()].assign(status=gm.status.to_numpy())
    hm_dir = out / "heightmaps"
    win = max(1, int(round(a.window * (rig.ref.camera.width or 960) / 960)))
    have = np.full(len(g), np.nan)
    if hm_dir.is_dir() and "z" in g.columns:   # the head's height is needed
        for f, idx in g.groupby("frame").groups.items():
            p = hm_dir / f"{int(f):06d}.npy"
            if not p.exists():
                continue
            H = np.load(p)
            rows = g.loc[idx]
            for k, (u, v, z) in zip(g.index.get_indexer(idx), rows[["u", "v", "z"]].to_numpy()):
                ui, vi = int(round(u)), int(round(v))
                w = H[max(vi - win, 0):vi + win + 1, max(ui - win, 0):ui + win + 1]
                have[k] = np.count_nonzero(np.isfinite(w) & (np.abs(w - z) <= 0.05)) >= 3
    nv = g["n_views"] if "n_views" in g.columns else pd.Series(-1, index=g.index)
    if "views" in g.columns:
        in_ref = g["views"].fillna("").astype(str).str.split(";").apply(lambda v: scene.reference in v)
    else:
        in_ref = pd.Series(True, index=g.index)
    groups = [(k, r) for k in sorted(nv.unique(), reverse=True) for r in (True, False)
              if ((nv == k) & (in_ref == r)).any()]
    print("\nannotations by views | n | recall | misses | misses with the head in the height map")
    print("-------------------- | - | ------ | ------ | ---------------------------------------")
    for k, r in groups:
        s = ((nv == k) & (in_ref == r)).to_numpy()
        miss = s & (g.status == "FN").to_numpy()
        h = have[miss]
        hs = (f"{int(np.nansum(h))} of {int(np.isfinite(h).sum())}" if np.isfinite(h).any()
              else "(no height maps saved)")
        name = f"{k if k >= 0 else '?'} views, " + ("the reference among them" if r else "not the reference")
        print(f"{name} | {int(s.sum())} | {1 - miss.sum() / max(s.sum(), 1):.3f} | "
              f"{int(miss.sum())} | {hs}")

    # 3. a score threshold on the kept detections
    print("\nscore >= t kept | precision | recall | F1")
    print("--------------- | --------- | ------ | --")
    for t in (0.0, 0.3, 0.35, 0.4, 0.45):
        d = det[(det.score >= t) | (det.support == 0)]
        q = evaluate(d, ann, radius=a.radius, region=region, frames=frames).overall
        print(f"{t:g} | {q['precision']:.3f} | {q['recall']:.3f} | {q['f1']:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
