"""Solvers of Eq. (2) on one rendered frame: energy, time and height-map accuracy.

Usage::

    NUMBA_CACHE_DIR=.numba_cache python benchmarks/bench_solvers.py [--preset dense]
        [--seed 1] [--size 960x540] [--iterations 30] [--lam 0.6] [--workdir DIR]

Renders one frame (``crowdheads.synth``, once per work folder), builds the cost volume with the
true cameras and the default parameters, then runs loopy BP (the paper's), TRW-S and ICM on
the same costs and prints, per solver: iterations, seconds, the energy of Eq. (2), the
head-top pixels within 5 cm of the truth and the visible ground labelled unknown
(:mod:`crowdheads.synth.truth`, the masks of ``tests/test_heightmap_accuracy.py``).

A second table is the *oracle* check of the energy itself: for every person whose head-top
pixels BP gets mostly wrong (<= 20 % within 5 cm), the true heights (rounded to labels) are
written into BP's labelling on those pixels (and, second column, on the whole visible person),
and the change of the energy is reported, split into its data and pairwise parts.  A positive
change means the model prefers BP's answer to the truth: no optimiser can recover those heads.
Measured on dense seed 1 with the paper's data term and ``lam 0.6`` (``docs/benchmarks.md``):
TRW-S 279403 vs BP 279931 with 47.1 % vs 59.4 % head tops within 5 cm; oracle change positive
for all 53 missed persons (median +60 on the head tops: data -0.9, pairwise +62).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def main(argv=None) -> int:
    from crowdheads.synth.randomize import PROTOCOL

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], epilog=PROTOCOL)
    ap.add_argument("--preset", default="dense", choices=("dense", "sparse"))
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--size", default="960x540", help="WxH (default 960x540)")
    ap.add_argument("--iterations", type=int, default=30)
    ap.add_argument("--lam", type=float, default=None, help="default: the scene default")
    ap.add_argument("--workdir", default="/tmp/crowdheads_bench_solvers")
    a = ap.parse_args(argv)

    import cv2
    import numpy as np
    import pandas as pd

    from crowdheads.config import HeightmapParams
    from crowdheads.heightmap import HeightMapper
    from crowdheads.heightmap.bp import energy
    from crowdheads.heightmap.ground import unknown_shift
    from crowdheads.rig import load_cameras_json, rig_from_cameras
    from crowdheads.synth import render_scene
    from crowdheads.synth.truth import ground_unknown, head_top_accuracy, truth_masks

    w, h = (int(v) for v in a.size.lower().split("x"))
    out = Path(a.workdir) / f"{a.preset}_s{a.seed}_{w}x{h}"
    if not (out / "gt" / "heads.csv").exists():
        render_scene(a.preset, 1, seed=a.seed, size=(w, h), out=out, progress=False)
    cams, ref = load_cameras_json(out / "gt" / "cameras.json")
    ref = ref or "center"
    imgs = {c: cv2.cvtColor(cv2.imread(str(out / "frames" / c / "000000.png")), cv2.COLOR_BGR2RGB)
            for c in cams}
    masks = truth_masks(out, 0, cams, ref)
    params = HeightmapParams() if a.lam is None else HeightmapParams(lam=a.lam)
    hm = HeightMapper(rig_from_cameras(cams, ref), params)
    hm.cost_volume(0, imgs)
    rows, results = [], {}
    for solver in ("bp", "trws", "icm"):
        t0 = time.perf_counter()
        r = hm.solve(0, imgs, solver=solver, iterations=a.iterations)
        dt = time.perf_counter() - t0
        results[solver] = r
        rows.append({"solver": solver, "iterations": r.iterations, "seconds": dt,
                     "energy": r.energy, "head tops within 5 cm": head_top_accuracy(r.heights, masks),
                     "ground unknown": ground_unknown(r.heights, masks)})
    pd.set_option("display.width", 160)
    print(f"{a.preset} seed {a.seed}, {w}x{h}, lam {params.lam}, {hm.n_labels} labels + unknown")
    print(pd.DataFrame(rows).to_string(index=False, float_format=lambda v: f"{v:.3f}"))

    # oracle: the energy of the truth on the heads BP misses
    D = hm.cost_volume(0).copy()
    D[..., :-1] += unknown_shift(hm.ground_cost(0), params.K_du, params.ground_margin)[..., None]
    pw = hm.pairwise(D.shape[:2])
    args = (params.lam, params.K, params.K_vu_effective, params.K_du)
    L = hm.n_labels
    lab = results["bp"].labels.astype(np.int32)
    gt, head, _ = masks
    gtl = np.clip(np.round((np.nan_to_num(gt) - hm.heights[0]) / hm.dh), 0, L - 1).astype(np.int32)

    def data(l):
        return float(np.where(l == L, params.K_du, np.take_along_axis(
            D, np.clip(l, 0, L)[..., None].astype(np.int64), 2)[..., 0]).sum(dtype=np.float64))

    E0, d0 = energy(D, lab, pw.edges, *args), data(lab)
    pid = np.load(out / "gt" / "person_id" / "000000.npy")
    ok = np.abs(results["bp"].heights - gt) <= 0.05
    orows = []
    for i in np.unique(pid[head]):
        m = head & (pid == i)
        if ok[m].mean() > 0.2:
            continue
        t = lab.copy()
        t[m] = gtl[m]
        e, d = energy(D, t, pw.edges, *args), data(t)
        whole = (pid == i) & np.isfinite(gt)
        t2 = lab.copy()
        t2[whole] = gtl[whole]
        orows.append({"pixels": int(m.sum()), "dE head tops": e - E0, "data": d - d0,
                      "pairwise": (e - d) - (E0 - d0),
                      "dE whole person": energy(D, t2, pw.edges, *args) - E0})
    o = pd.DataFrame(orows)
    print(f"\noracle: {len(o)} persons with <= 20 % of their head tops right in BP; true heights "
          f"raise the energy for {int((o['dE head tops'] > 0).sum())} (head tops) and "
          f"{int((o['dE whole person'] > 0).sum())} (whole person)")
    if len(o):
        print(o.describe(percentiles=[0.1, 0.5, 0.9]).loc[["10%", "50%", "90%"]].to_string(
            float_format=lambda v: f"{v:.2f}"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
