"""Benchmark of the dense height map (paper section 3): time per stage and peak memory.

Usage::

    NUMBA_CACHE_DIR=/tmp/numba_cache python benchmarks/bench_heightmap.py [--sizes 960x540,1920x1080]
        [--iterations 30] [--preset dense] [--guard 0] [--body 0] [--fine-weight W]
        [--occlusion-margin T] [--support-gamma G]
        [--workdir /tmp/crowdheads_bench_heightmap]

For each size a synthetic scene (one frame, ``crowdheads.synth``) is rendered once into the
work folder; then a *fresh subprocess* per size loads the frame and, with the true cameras,
the default parameters (``crowdheads.config.HeightmapParams``) and 25 heights + unknown:

* runs one whole frame as ``crowdheads detect`` does (``HeightMapper.solve``: DAISY of the
  three views, the cost volume of Eq. (3), the ground evidence, BP with its stopping rule),
  twice: the time per stage is that of the second ("a next frame" of a run; the first
  frame of a process also pays for mapping its memory, shown in brackets);
* then times BP alone on that frame's costs for ``--iterations`` iterations (stopping rule
  off), once updating every pixel ("full") and once with the active-set schedule of
  :mod:`crowdheads.heightmap.bp` (the default, ``active_tol = 1e-3``), and checks whether
  both give the same labels.

BP speed is given in milliseconds per megapixel x label x iteration.  The peak resident
memory of the subprocess (``resource.getrusage(RUSAGE_SELF).ru_maxrss``; tracemalloc does
not see numba's allocations) and its resident size before the frame are reported.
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


#: data-term and pairwise options of the benchmark (``--fine-weight``, ``--occlusion-margin``,
#: ``--support-gamma``, ``--contrast-sigma``); None = the library default
DATA_TERM = ("fine_weight", "occlusion_margin", "support_gamma", "contrast_sigma")


def _child(scene: str, iterations: int, guard: float, body: float, data_term=None) -> dict:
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
    tiny = rig_from_cameras({c: cm.Camera(k.K, k.R, k.t, 96, 64, c) for c, k in cams.items()},
                            ref or "center")
    HeightMapper(tiny).solve(0, small, iterations=2)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0

    from crowdheads.config import HeightmapParams
    from crowdheads.heightmap.ground import unknown_shift

    # the defaults, except the guard and body bands (--guard, --body) and the data-term options
    over = {k: v for k, v in (data_term or {}).items() if v is not None}
    params = HeightmapParams(h_guard=guard, h_body=body, **over)
    hm = HeightMapper(rig, params, cache_frames=1)
    tf = time.perf_counter()
    first = hm.solve(0, imgs)           # the first frame of a run (memory not yet mapped)
    first_s = time.perf_counter() - tf
    del first
    hm.clear()
    t0, c0 = time.perf_counter(), time.process_time()
    res = hm.solve(1, imgs)             # a next frame: descriptors, cost, ground, BP (stopping rule)
    t1, c1 = time.perf_counter(), time.process_time()
    tm = res.timings
    frame_it = res.iterations
    D = hm.cost_volume(1).copy()
    D[..., :-1] += unknown_shift(hm.ground_cost(1), params.K_du, params.ground_margin)[..., None]
    edges = hm.edges(1, imgs)      # with the per-edge K when the contrast option is on
    H, W, L1 = D.shape
    del res
    hm.clear()  # the cached cost volume (D above is the shifted copy BP gets)
    bp = {}
    for name, active in (("full", False), ("active", True)):
        tb, cb = time.perf_counter(), time.process_time()
        lab, E, conv, msg = bp_solve(D, edges, params.lam, params.K, params.K_vu, params.K_du,
                                     iterations, change_tol=-1, energy_tol=-1, active_set=active)
        te, ce = time.perf_counter(), time.process_time()
        bp[name] = {"s": te - tb, "cpu_s": ce - cb, "it": len(E),
                    "ms_it": 1e3 * (te - tb) / len(E),
                    "ms_mpx": 1e3 * (te - tb) / len(E) / (H * W / 1e6 * L1), "labels": lab, "E": E}
        del msg     # (4, H, W, L + 1) float32: do not hold two runs' messages at once
    same = float(np.mean(bp["full"]["labels"] == bp["active"]["labels"]))
    return {"size": f"{W}x{H}", "labels": L1, "fine_weight": params.fine_weight,
            "occlusion_margin": params.occlusion_margin, "support_gamma": params.support_gamma,
            "contrast_sigma": params.contrast_sigma, "descriptors_s": tm["descriptors"], "cost_s": tm["cost"],
            "ground_s": tm.get("ground", 0.0), "frame_bp_s": tm["bp"], "frame_bp_it": frame_it,
            "frame_s": t1 - t0, "frame_cpu_s": c1 - c0, "first_frame_s": first_s,
            "bp_full_ms_it": bp["full"]["ms_it"], "bp_full_ms_mpx": bp["full"]["ms_mpx"],
            "bp_active_ms_it": bp["active"]["ms_it"], "bp_active_ms_mpx": bp["active"]["ms_mpx"],
            "bp_iterations": bp["full"]["it"], "bp_full_cpu_s": bp["full"]["cpu_s"],
            "bp_active_cpu_s": bp["active"]["cpu_s"], "active_equals_full": same,
            "rss_start_mb": rss0,
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
            "cost_volume_mb": D.nbytes / 2**20, "messages_mb": 4 * D.nbytes / 2**20,
            "energy_first_last": [float(bp["full"]["E"][0]), float(bp["full"]["E"][-1])]}


def main(argv=None) -> int:
    from crowdheads.synth.randomize import PROTOCOL

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], epilog=PROTOCOL)
    ap.add_argument("--sizes", default="960x540,1920x1080")
    ap.add_argument("--iterations", type=int, default=30)
    ap.add_argument("--preset", default="dense")
    ap.add_argument("--workdir", default="/tmp/crowdheads_bench_heightmap")
    ap.add_argument("--guard", type=float, default=0.0,
                    help="guard band h_guard, m (default 0: the paper's 25 heights + unknown; "
                         "0.2 = the library default)")
    ap.add_argument("--body", type=float, default=0.0,
                    help="body band h_body, m (default 0: the paper's 25 heights + unknown; "
                         "0.7 = the library default; --guard 0.2 --body 0.7: 61 heights + unknown)")
    ap.add_argument("--fine-weight", type=float, default=None,
                    help="two-scale data term weight (default: the library default, 0.5; 0 = "
                         "the paper's single descriptor)")
    ap.add_argument("--occlusion-margin", type=float, default=None,
                    help="occlusion margin (default: the library default, 0.1; negative = the "
                         "paper's mean over the neighbours)")
    ap.add_argument("--support-gamma", type=float, default=None,
                    help="adaptive support weights (default: the library default, 3; 0 = the "
                         "paper's plain mean over the histograms)")
    ap.add_argument("--contrast-sigma", type=float, default=None,
                    help="contrast-sensitive truncation (default: the library default, off; 6 = "
                         "the height-map setting of docs/method.md, with K_vu as the library default)")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(_child(args.child, args.iterations, args.guard, args.body,
                                {k: getattr(args, k) for k in DATA_TERM})))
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
                              str(args.iterations), "--guard", str(args.guard), "--body", str(args.body)]
                             + [a for k in DATA_TERM if getattr(args, k) is not None
                                for a in ("--" + k.replace("_", "-"), str(getattr(args, k)))],
                             capture_output=True, text=True,
                             env=dict(os.environ))
        if out.returncode != 0:
            print(out.stderr, file=sys.stderr)
            return 1
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
    hdr = ("size", "labels", "fine w", "occ", "gamma", "contrast", "desc 3 views s", "cost vol s",
           "ground s", "BP s (stop rule, it)", "frame s (first frame s)", "BP full ms/it",
           "full ms/(Mpx*lab*it)", "BP active-set ms/it", "active ms/(Mpx*lab*it)", "peak RSS MB")
    print(" | ".join(hdr))
    print(" | ".join("-" * len(x) for x in hdr))
    for r in rows:
        print(" | ".join([r["size"], str(r["labels"]), f"{r['fine_weight']:g}",
                          "off" if r["occlusion_margin"] is None else f"{r['occlusion_margin']:g}",
                          "off" if r["support_gamma"] is None else f"{r['support_gamma']:g}",
                          "off" if r["contrast_sigma"] is None else f"{r['contrast_sigma']:g}",
                          f"{r['descriptors_s']:.2f}", f"{r['cost_s']:.2f}",
                          f"{r['ground_s']:.2f}", f"{r['frame_bp_s']:.2f} ({r['frame_bp_it']})",
                          f"{r['frame_s']:.2f} ({r['first_frame_s']:.2f})", f"{r['bp_full_ms_it']:.1f}",
                          f"{r['bp_full_ms_mpx']:.2f}",
                          f"{r['bp_active_ms_it']:.1f}", f"{r['bp_active_ms_mpx']:.2f}",
                          f"{r['peak_rss_mb']:.0f}"]))
    print()
    for r in rows:
        print(f"{r['size']}: BP over {r['bp_iterations']} iterations (stopping rule off), CPU s full "
              f"{r['bp_full_cpu_s']:.2f} / active {r['bp_active_cpu_s']:.2f} (wall x 2 = both cores busy); "
              f"active-set labels equal to full-update labels on {100 * r['active_equals_full']:.3f} % "
              f"of the pixels; cost volume "
              f"{r['cost_volume_mb']:.0f} MB, messages {r['messages_mb']:.0f} MB; RSS before the frame "
              f"{r['rss_start_mb']:.0f} MB; whole-frame CPU {r['frame_cpu_s']:.2f} s; energy "
              f"{r['energy_first_last'][0]:.0f} -> {r['energy_first_last'][1]:.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
