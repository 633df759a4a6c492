"""Benchmark of the dense height map (paper section 3): time per stage and peak memory.

Usage::

    NUMBA_CACHE_DIR=/tmp/numba_cache python benchmarks/bench_heightmap.py [--sizes 960x540,1920x1080]
        [--iterations 30] [--preset dense] [--workdir /tmp/crowdheads_bench_heightmap]

For each size a synthetic scene (one frame, ``crowdheads.synth``) is rendered once into the
work folder; then a *fresh subprocess* per size loads the frame and runs, with the true
cameras and 25 heights + unknown: DAISY descriptors of the three views, the cost volume of
Eq. (3) and loopy BP (``--iterations`` iterations, the stopping rule disabled so every
size runs the same number).  The peak resident memory of that subprocess
(``resource.getrusage(RUSAGE_SELF).ru_maxrss``; tracemalloc does not see numba's
allocations) and its resident size before the frame (Python, numpy, numba, kernels) are
reported.  BP speed is also given in milliseconds per megapixel x label x iteration.
Timings are wall-clock on a shared machine: run it when the machine is quiet; the process
CPU time of each stage (all threads, ``time.process_time``) is printed too: wall close to
CPU / threads means the cores were free, wall close to CPU means only one was.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path


def _child(scene: str, iterations: int) -> dict:
    import resource

    import cv2
    import numpy as np

    from crowdheads.heightmap import HeightMapper
    from crowdheads.heightmap.bp import bp_solve
    from crowdheads.rig import load_cameras_json, rig_from_cameras

    scene = Path(scene)
    cams, ref = load_cameras_json(scene / "gt" / "cameras.json")
    rig = rig_from_cameras(cams, ref or "center")
    imgs = {c: cv2.cvtColor(cv2.imread(str(scene / "frames" / c / "000000.png")), cv2.COLOR_BGR2RGB)
            for c in cams}
    # warm-up on a tiny crop: loads (or compiles) the numba kernels
    small = {c: np.ascontiguousarray(im[:64, :96]) for c, im in imgs.items()}
    from crowdheads import camera as cm
    tiny = rig_from_cameras({c: cm.Camera(k.K, k.R, k.t, 96, 64, c) for c, k in cams.items()}, ref or "center")
    HeightMapper(tiny).solve(0, small, iterations=2)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0

    hm = HeightMapper(rig, cache_frames=1)
    t0, c0 = time.perf_counter(), time.process_time()
    descs = hm.descriptors(0, imgs)
    t1, c1 = time.perf_counter(), time.process_time()
    from crowdheads.heightmap.cost import cost_volume
    D = cost_volume(descs[rig.reference], [descs[j] for j in hm.neighbours], hm.homographies, rig.ref,
                    [rig.cameras[j] for j in hm.neighbours], hm.heights, 0.35, hm.sampling)
    t2, c2 = time.perf_counter(), time.process_time()
    desc_mb = sum(d.nbytes for d in descs.values()) / 2**20
    del descs
    pw = hm.pairwise(D.shape[:2])
    t3, c3 = time.perf_counter(), time.process_time()
    lab, E, conv, msg = bp_solve(D, pw.edges, 0.15, 5.0, 5.0, 0.35, iterations, change_tol=-1,
                                 energy_tol=-1)
    t4, c4 = time.perf_counter(), time.process_time()
    H, W, L1 = D.shape
    return {"size": f"{W}x{H}", "labels": L1, "descriptors_s": t1 - t0, "cost_s": t2 - t1,
            "pairwise_s": t3 - t2, "bp_s": t4 - t3, "bp_iterations": len(E),
            "bp_ms_per_it": 1e3 * (t4 - t3) / len(E),
            "bp_ms_per_mpx_label_it": 1e3 * (t4 - t3) / len(E) / (H * W / 1e6 * L1),
            "total_s": t4 - t0, "descriptors_cpu_s": c1 - c0, "cost_cpu_s": c2 - c1, "bp_cpu_s": c4 - c3,
            "total_cpu_s": c4 - c0, "rss_start_mb": rss0,
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
            "descriptors_mb": desc_mb, "cost_volume_mb": D.nbytes / 2**20, "messages_mb": msg.nbytes / 2**20,
            "energy_first_last": [float(E[0]), float(E[-1])]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="960x540,1920x1080")
    ap.add_argument("--iterations", type=int, default=30)
    ap.add_argument("--preset", default="dense")
    ap.add_argument("--workdir", default="/tmp/crowdheads_bench_heightmap")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(_child(args.child, args.iterations)))
        return 0
    from crowdheads.synth import render_scene

    rows = []
    for s in args.sizes.split(","):
        w, h = (int(v) for v in s.lower().split("x"))
        scene = Path(args.workdir) / f"{args.preset}_{w}x{h}"
        if not (scene / "gt" / "cameras.json").exists():
            print(f"rendering {scene} ...", file=sys.stderr)
            render_scene(args.preset, 1, seed=0, size=(w, h), out=scene, progress=False, overwrite=True)
        out = subprocess.run([sys.executable, __file__, "--child", str(scene), "--iterations",
                              str(args.iterations)], capture_output=True, text=True,
                             env=dict(os.environ))
        if out.returncode != 0:
            print(out.stderr, file=sys.stderr)
            return 1
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
    hdr = ("size", "desc 3 views s", "cost vol s", "BP s", "BP it", "BP ms/it", "ms/(Mpx*lab*it)",
           "total s", "CPU s desc/cost/BP/total", "RSS start MB", "peak RSS MB")
    print(" | ".join(hdr))
    print(" | ".join("-" * len(x) for x in hdr))
    for r in rows:
        print(" | ".join([r["size"], f"{r['descriptors_s']:.2f}", f"{r['cost_s']:.2f}", f"{r['bp_s']:.2f}",
                          str(r["bp_iterations"]), f"{r['bp_ms_per_it']:.1f}",
                          f"{r['bp_ms_per_mpx_label_it']:.2f}", f"{r['total_s']:.2f}",
                          f"{r['descriptors_cpu_s']:.2f}/{r['cost_cpu_s']:.2f}/{r['bp_cpu_s']:.2f}/{r['total_cpu_s']:.2f}",
                          f"{r['rss_start_mb']:.0f}", f"{r['peak_rss_mb']:.0f}"]))
    print()
    for r in rows:
        print(f"{r['size']}: descriptors {r['descriptors_mb']:.0f} MB, cost volume {r['cost_volume_mb']:.0f} MB, "
              f"messages {r['messages_mb']:.0f} MB, {r['labels']} labels; energy "
              f"{r['energy_first_last'][0]:.0f} -> {r['energy_first_last'][1]:.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
