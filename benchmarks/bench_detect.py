"""Benchmark of the detection stages and of ``crowdheads detect`` throughput.

Stages (always): ground projection + local maxima + clusters (:func:`detect_heads`) on
height maps of a dense crowd rendered as head spheres and shoulder discs (960x540 and
1920x1080), tracklet linking and evaluation of 500 frames x N detections.

Pipeline (``--scene scene.toml``): frames per second of the whole per-frame work
(frames -> height map -> detections, then tracklets), serial and with a 2-worker Dask
LocalCluster (worker processes), on the given scene (e.g. rendered with
``crowdheads synth --preset dense --size 960x540``).

Prints a table: stage, size, time per call (median of repeats), peak memory (tracemalloc,
Python allocations incl. numpy).

    NUMBA_CACHE_DIR=/tmp/numba_cache python benchmarks/bench_detect.py [--scene S --frames 0:20]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pandas as pd

from crowdheads.camera import intrinsics, look_at
from crowdheads.detect import DetectParams, detect_heads, fuse_references, link_tracklets
from crowdheads.detect.tracklets import fill_gaps
from crowdheads.evaluate import evaluate
from crowdheads.rig import rig_from_cameras


def rig_for(w, h):
    f = 0.85 * w
    K = intrinsics(f, f, (w - 1) / 2, (h - 1) / 2)
    cams = {"left": look_at(K, (-9, -15, 6.5), (0, 3, 0), width=w, height=h),
            "center": look_at(K, (0, -17, 6.5), (0, 3, 0), width=w, height=h),
            "right": look_at(K, (9, -15, 6.5), (0, 3, 0), width=w, height=h)}
    return rig_from_cameras(cams, "center")


def crowd(n, seed=0):
    rng = np.random.default_rng(seed)
    pts = []
    while len(pts) < n:
        p = rng.uniform([-7, -3], [7, 10])
        if all(np.hypot(*(p - q)) > 0.45 for q in pts):
            pts.append(p)
    return np.column_stack([np.array(pts), rng.uniform(1.55, 1.95, n)])


def render(cam, people, r=0.11):
    H, W = cam.height, cam.width
    yy, xx = np.mgrid[0:H, 0:W]
    d = cam.rays(np.column_stack([xx.ravel(), yy.ravel()]).astype(float))
    C = cam.center
    best = np.full(len(d), np.inf)
    hz = np.full(len(d), np.nan, np.float32)
    for X, Y, Hh in people:
        oc = C - np.array([X, Y, Hh - r])
        b = d @ oc
        disc = b * b - (oc @ oc - r * r)
        t = -b - np.sqrt(np.where(disc > 0, disc, 0))
        hit = (disc > 0) & (t > 0) & (t < best)
        best[hit], hz[hit] = t[hit], (C[2] + t * d[:, 2])[hit]
        zs = Hh - 0.25
        t = (zs - C[2]) / d[:, 2]
        P = C + t[:, None] * d
        hit = (t > 0) & (t < best) & (np.hypot(P[:, 0] - X, P[:, 1] - Y) < 0.22)
        best[hit], hz[hit] = t[hit], zs
    return hz.reshape(H, W)


def timed(fn, repeat=5):
    fn()  # warm-up (numba compilation)
    ts = []
    tracemalloc.start()
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return float(np.median(ts)), peak / 2**20


def stages(rows, n_people=150):
    people = crowd(n_people)
    for w, h in ((960, 540), (1920, 1080)):
        rig = rig_for(w, h)
        hm = render(rig.ref.camera, people)
        n = int(np.isfinite(hm).sum())
        t, m = timed(lambda: detect_heads(hm, rig.ref))
        k = len(detect_heads(hm, rig.ref))
        rows.append(("detect_heads", f"{w}x{h}, {n} labelled px, {k} heads", t, m))
        # every camera as the reference: the free-space check (3 height maps) + the fusion
        refs = [rig.reference] + rig.neighbours
        maps = [render(rig.cameras[c].camera, people) for c in refs]
        tables = [detect_heads(hmc, rig.with_reference(c).ref) for hmc, c in zip(maps, refs)]
        cams = [rig.cameras[c].camera for c in refs]
        for rule in ("off", "any"):
            p = DetectParams(references="all", free_space=rule)
            t, m = timed(lambda: fuse_references(tables, maps, cams, rig.ref, p))
            rows.append((f"fuse_references {rule}", f"{w}x{h}, 3 x ~{k} heads", t, m))
    rng = np.random.default_rng(1)
    F = 500
    det = pd.concat([pd.DataFrame({"frame": f,
                                   "x": people[:, 0] + 0.02 * f + 0.02 * rng.standard_normal(n_people),
                                   "y": people[:, 1] + 0.02 * rng.standard_normal(n_people),
                                   "height": people[:, 2]}) for f in range(F)], ignore_index=True)
    t, m = timed(lambda: link_tracklets(det, max_gap=0), repeat=3)
    rows.append(("link_tracklets", f"{F} frames x {n_people}, max_gap 0", t, m))
    holed = det[(det.index.to_numpy() % 7) != 3]   # one detection in seven missed
    t, m = timed(lambda: link_tracklets(holed, max_gap=1, frames=range(F)), repeat=3)
    rows.append(("link_tracklets", f"{F} frames x {n_people}, 1/7 missed, max_gap 1", t, m))
    t, m = timed(lambda: link_tracklets(holed, max_gap=1, frames=range(F), predict_window=5), repeat=3)
    rows.append(("link_tracklets", f"{F} frames x {n_people}, 1/7 missed, max_gap 1, predict_window 5",
                 t, m))
    ids = link_tracklets(holed, max_gap=1, frames=range(F))
    kept = holed.assign(track_id=ids, support=10)
    t, m = timed(lambda: fill_gaps(kept, range(F)), repeat=3)
    rows.append(("fill_gaps", f"{len(kept)} detections -> {len(fill_gaps(kept, range(F)))}", t, m))
    gt = det.assign(x=det.x + 0.05)
    t, m = timed(lambda: evaluate(det, gt, radius=0.5), repeat=3)
    rows.append(("evaluate", f"{F} frames x {n_people}", t, m))


def pipeline(rows, scene, frames):
    from crowdheads.pipeline import run_detect

    for label, kw in (("detect serial", {}), ("detect 2 Dask workers", {"workers": 2})):
        out = Path(tempfile.mkdtemp(prefix="bench_detect_"))
        try:
            t0 = time.perf_counter()
            s = run_detect(scene, out, frames=frames, progress=False, **kw)
            t = time.perf_counter() - t0
            rows.append((label, f"{len(s.frames)} frames: {len(s.frames) / t:.3f} frames/s", t, float("nan")))
        finally:
            shutil.rmtree(out, ignore_errors=True)


def main():
    from crowdheads.synth.randomize import PROTOCOL

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], epilog=PROTOCOL)
    ap.add_argument("--scene", help="scene file for the pipeline throughput")
    ap.add_argument("--frames", default="0:10")
    ap.add_argument("--skip-stages", action="store_true")
    a = ap.parse_args()
    rows = []
    if not a.skip_stages:
        stages(rows)
    if a.scene:
        pipeline(rows, a.scene, a.frames)
    w = max(len(r[1]) for r in rows)
    print(f"{'stage':<24} {'case':<{w}} {'time (s)':>10} {'peak MiB':>9}")
    for name, case, t, m in rows:
        print(f"{name:<24} {case:<{w}} {t:>10.4f} {m:>9.1f}")


if __name__ == "__main__":
    main()
