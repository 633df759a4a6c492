r"""Detection quality over a grid of height-map parameters, re-using the cost volumes.

For each scene (a folder written by ``crowdheads synth``, with ``calibration.json`` from
``crowdheads calibrate --known gt/cameras.json``) the descriptors, cost volumes and ground
evidence of frames ``0 .. N-1`` are computed once (``HeightMapper`` caches them); then, for
every setting ``lam,K_vu,ground_margin,K_du[,K]``, BP re-runs on the cached costs, the detector
(with the body check and the guard-band check, as ``crowdheads detect`` runs it) and the
tracklets follow, and the detections are scored against ``gt/heads.csv`` in the default
evaluation region (radius 0.5 m).  ``gt/`` is read only for the scoring.

Usage::

    NUMBA_CACHE_DIR=.numba_cache python benchmarks/bench_params.py --scene S0 --scene D0 \
        --frames 6 --setting 0.6,0.5,0.3,0.7 --setting 0.6,0.5,0.2,0.7 [--theta-l 1,2]

Prints one row per scene x setting x theta_l: precision, recall, F1 and the seconds of BP +
detection for the setting; the ``ground_margin`` default (0.2) and the two-scale data term
were chosen with it (``docs/method.md``).  ``--fine-weight W`` and ``--occlusion-margin T`` set the
two-scale data term and the occlusion margin of every setting (default: the scene's, i.e. the
library defaults 0.5 and 0.1 for a scene file without them; ``--fine-weight 0
--occlusion-margin -1`` is the paper's data term; the default data term's tuning run:
``--fine-weight 0.5 --setting 0.45,0.5,0.2,0.7``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import pandas as pd


def run_scene(d: Path, frames: int, settings, theta_ls, fine_weight=None,
              occlusion_margin=None) -> list[dict]:
    import dataclasses

    import cv2

    from crowdheads.config import load_scene
    from crowdheads.detect import DetectParams, detect_heads, track
    from crowdheads.evaluate import evaluate, evaluation_region, load_annotations
    from crowdheads.heightmap import HeightMapper
    from crowdheads.pipeline import prepare_annotations, resolve_rig

    scene = load_scene(d / "scene.toml")
    rig, _ = resolve_rig(scene, d / "calibration.json")
    ann = prepare_annotations(load_annotations(d / "gt" / "heads.csv"), rig, scene.heightmap.h_mid)
    region, _ = evaluation_region(scene.path, rig, scene.heightmap.h_max)
    over = {}
    if fine_weight is not None:
        over["fine_weight"] = fine_weight
    if occlusion_margin is not None:
        over["occlusion_margin"] = occlusion_margin      # negative: off (stored as None)
    params = dataclasses.replace(scene.heightmap, **over)
    fine_weight, occlusion_margin = params.fine_weight, params.occlusion_margin
    hm = HeightMapper(rig, params, cache_frames=frames)
    idx = list(range(frames))
    for f in idx:
        imgs = {c: cv2.cvtColor(cv2.imread(str(d / "frames" / c / f"{f:06d}.png")), cv2.COLOR_BGR2RGB)
                for c in rig.cameras}
        hm.cost_volume(f, imgs)
    hm_K = scene.heightmap.K
    rows = []
    for lam, kvu, gm, kdu, K in settings:
        t0 = time.perf_counter()
        det = []
        for f in idx:
            r = hm.solve(f, lam=lam, K_vu=kvu, ground_margin=gm, K_du=kdu, K=K)
            det.append(detect_heads(r.heights, rig.ref, DetectParams(), frame=f,
                                    ground_evidence=hm.ground_cost(f, reduce="both"),
                                    h_max=scene.heightmap.h_max, h_min=scene.heightmap.h_min))
        det = pd.concat(det, ignore_index=True)
        dt = time.perf_counter() - t0
        for tl in theta_ls:
            kept, _ = track(det, scene.tracking, frames=idx, theta_l=tl)
            o = evaluate(kept, ann, radius=0.5, region=region, frames=idx).overall
            rows.append({"scene": d.name, "lam": lam, "K": hm_K if K is None else K, "K_vu": kvu,
                         "ground_margin": gm, "K_du": kdu, "fine_weight": fine_weight,
                         "occlusion_margin": occlusion_margin, "theta_l": tl,
                         "precision": o["precision"], "recall": o["recall"], "f1": o["f1"],
                         "seconds": dt})
    return rows


def main(argv=None) -> int:
    from crowdheads.synth.randomize import PROTOCOL

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], epilog=PROTOCOL)
    ap.add_argument("--scene", action="append", required=True, help="a synth folder (repeatable)")
    ap.add_argument("--frames", type=int, default=6, help="frames 0..N-1 (default 6)")
    ap.add_argument("--setting", action="append", required=True, metavar="LAM,K_VU,GM,K_DU[,K]",
                    help="one setting (repeatable); GM < 0 turns the ground evidence off; "
                         "K defaults to the scene's")
    ap.add_argument("--theta-l", default="1", help="comma-separated theta_l values (default 1)")
    ap.add_argument("--fine-weight", type=float, default=None,
                    help="two-scale data term weight for every setting (default: the scene's)")
    ap.add_argument("--occlusion-margin", type=float, default=None,
                    help="occlusion margin for every setting (default: the scene's; negative: off)")
    a = ap.parse_args(argv)
    settings = []
    for s in a.setting:
        try:
            vals = [float(v) for v in s.split(",")]
            if len(vals) not in (4, 5):
                raise ValueError
        except ValueError:
            ap.error(f"--setting {s!r}: expected four or five numbers LAM,K_VU,GM,K_DU[,K]")
        lam, kvu, gm, kdu = vals[:4]
        settings.append((lam, kvu, None if gm < 0 else gm, kdu, vals[4] if len(vals) == 5 else None))
    tls = [int(v) for v in a.theta_l.split(",") if v]
    rows = []
    for d in a.scene:
        rows += run_scene(Path(d), a.frames, settings, tls, a.fine_weight, a.occlusion_margin)
    pd.set_option("display.width", 160)
    print(pd.DataFrame(rows).to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
