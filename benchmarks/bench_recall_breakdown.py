r"""Who is missed: recall of the detections broken down by what the annotations say of each head.

Usage::

    NUMBA_CACHE_DIR=.numba_cache python benchmarks/bench_recall_breakdown.py SC --frames 0:60 \
        --dump DIR [--variant '{"theta_l": 0}']

``SC`` and ``--dump`` as for ``benchmarks/bench_detect_params.py`` (the dumped height maps and
ground evidence of every reference are made there if missing, with the code of ``crowdheads
detect``).  The detections of the defaults, or of one ``--variant`` (a JSON object of
``DetectParams`` / ``TrackingParams`` fields), are replayed, tracked and matched to
``gt/heads.csv`` as ``crowdheads evaluate --from-image`` does (default evaluation region, 0.5 m);
then the recall of the annotated heads inside the region is printed by

* head height ``z`` of the annotation (m),
* the number of cameras that see the head (``n_views`` of ``gt/heads.csv``),
* the ground distance to the evaluation region's border (m),
* the ground distance to the nearest other annotated head of the frame (m),

and the people missed in at least half of the frames with their head heights.  Only the
scoring reads ``gt/``.  It gives the *Who is missed* figures of ``docs/method.md`` (dense
seed 7: recall 0.43-0.75 for heads under 1.65 m, 0.90-0.99 above).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_detect_params import _processor, dump_frames, replay_frame, split_variant  # noqa: E402


def border_distance(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Ground distance (N,) from points (N, 2) to the nearest edge of a polygon (P, 2), metres."""
    P = np.vstack([polygon, polygon[:1]]).astype(np.float64)
    d = np.full(len(points), np.inf)
    for a, b in zip(P[:-1], P[1:]):
        v = b - a
        t = np.clip(((points - a) @ v) / max(float(v @ v), 1e-12), 0.0, 1.0)
        d = np.minimum(d, np.hypot(*(points - (a + t[:, None] * v)).T))
    return d


def _table(missed: pd.Series, key: pd.Series, bins=None) -> pd.DataFrame:
    group = pd.cut(key, bins) if bins is not None else key
    t = missed.groupby(group, observed=True).agg(["size", "mean"])
    return pd.DataFrame({"heads": t["size"], "recall": (1.0 - t["mean"]).round(3)})


def main(argv=None) -> int:
    from crowdheads.synth.randomize import PROTOCOL

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], epilog=PROTOCOL)
    ap.add_argument("scene", type=Path, help="a crowdheads synth folder")
    ap.add_argument("--calibration", type=Path, default=None, help="default SC/calibration.json")
    ap.add_argument("--frames", default="0:20", help="A:B (default 0:20)")
    ap.add_argument("--dump", type=Path, required=True, help="folder of the per-frame arrays")
    ap.add_argument("--variant", default="{}", help="JSON object of parameter overrides")
    a = ap.parse_args(argv)

    from scipy.spatial import cKDTree

    from crowdheads.cli.evaluate import annotations_from_image
    from crowdheads.config import FrameRange, load_scene
    from crowdheads.detect import track
    from crowdheads.evaluate import evaluate, evaluation_region, load_annotations
    from crowdheads.pipeline import prepare_annotations, resolve_rig

    scene = load_scene(a.scene / "scene.toml")
    rig, cal_path = resolve_rig(scene, a.calibration or a.scene / "calibration.json")
    fr = FrameRange.parse(a.frames)
    idx = list(range(fr.start, fr.stop, fr.step))
    det_p, trk_p = split_variant(json.loads(a.variant), scene.tracking)
    dump_frames(scene, rig, cal_path, idx, a.dump)
    proc = _processor(scene, rig, cal_path, det_p)
    det = pd.concat([replay_frame(proc, i, dict(np.load(a.dump / f"{i:06d}.npz"))) for i in idx],
                    ignore_index=True)
    kept, _ = track(det, trk_p, frames=idx)
    gt_path = a.scene / "gt" / "heads.csv"
    ann, _ = annotations_from_image(load_annotations(gt_path), rig, gt_path)
    region, _ = evaluation_region(scene.path, rig, scene.heightmap.h_max)
    ann = prepare_annotations(ann, rig, scene.heightmap.h_mid, "ground",
                              need_ground=True).reset_index(drop=True)
    ev = evaluate(kept, ann, radius=0.5, region=region, frames=idx)
    m = ev.matches
    g = m[(m.kind == "gt") & m.status.isin(["TP", "FN"])].reset_index(drop=True)
    heads = ann.iloc[g["index"].to_numpy()].reset_index(drop=True)
    missed = pd.Series((g["status"] == "FN").to_numpy())
    xy = heads[["x", "y"]].to_numpy(np.float64)
    nearest = np.full(len(heads), np.inf)
    for f in np.unique(heads["frame"]):
        rows = np.flatnonzero(heads["frame"].to_numpy() == f)
        allf = ann[ann["frame"] == f][["x", "y"]].to_numpy(np.float64)
        if len(allf) > 1:
            nearest[rows] = cKDTree(allf).query(xy[rows], k=2)[0][:, 1]
    o = ev.overall
    print(f"{a.scene} frames {a.frames}, variant {a.variant}: precision {o['precision']:.4f}, "
          f"recall {o['recall']:.4f} ({int(o['tp'])} of {int(o['tp'] + o['fn'])} heads)")
    pd.set_option("display.width", 160)
    print("\nby head height z (m):")
    print(_table(missed, heads["z"], [0, 1.5, 1.55, 1.6, 1.65, 1.7, 1.8, 1.9, 2.0, 3.0]).to_string())
    if "n_views" in heads:
        print("\nby cameras that see the head (n_views):")
        print(_table(missed, heads["n_views"]).to_string())
    print("\nby distance to the region border (m):")
    print(_table(missed, pd.Series(border_distance(xy, np.asarray(region))),
                 [0, 0.5, 1, 2, 4, 1000]).to_string())
    print("\nby distance to the nearest other head (m):")
    print(_table(missed, pd.Series(nearest), [0, 0.4, 0.5, 0.6, 0.8, 1.0, 1000]).to_string())
    if "person_id" in heads:
        per = missed.groupby(heads["person_id"]).sum()
        often = per[per >= len(idx) / 2].index
        z = heads.groupby("person_id")["z"].median()
        print(f"\npeople missed in at least half of the {len(idx)} frames: {len(often)}; their head "
              f"heights (m): {sorted(z.loc[often].round(2).tolist())}; all people: median "
              f"{z.median():.2f}, 10th percentile {z.quantile(0.1):.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
