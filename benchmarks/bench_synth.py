"""Benchmark of the synthetic renderer (crowdheads.synth).

Prints a table: preset, image size, people, world build time, ms per view (3 views per
frame, wall clock, and process CPU time), ms for the per-frame shared geometry (bodies +
shadow raster), ms per frame (all three views), ms to encode / write a frame's files, and peak
memory (tracemalloc peak of Python / numpy allocations during rendering, and the process's max
RSS).

Usage::

    NUMBA_CACHE_DIR=/tmp/numba_cache python benchmarks/bench_synth.py [--frames 5] [--sizes 480x270,960x540]

The first frame of each configuration is a warm-up (numba compilation, caches) and is not
timed.  Timings are wall-clock on this machine (2 cores, shared with other work: run it
twice if the numbers look noisy).
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

from crowdheads.synth import CAMERA_IDS, frame_geometry, make_rig, make_world, people_state, render_view
from crowdheads.synth.write import _write_frame, parse_size


def bench(preset: str, size: tuple[int, int], frames: int, seed: int = 0) -> dict:
    cams, ref = make_rig(size, seed)
    t0 = time.perf_counter()
    world = make_world(preset, seed, n_frames=frames + 1)
    t_world = time.perf_counter() - t0
    # warm-up (compilation)
    st = people_state(world, 0)
    geo = frame_geometry(world, st)
    for k, cid in enumerate(CAMERA_IDS):
        render_view(world, st, cams[cid], 0, k, geo)
    t_geo, t_view, t_write, c_view = [], [], [], []
    tracemalloc.start()
    tmp = Path(tempfile.mkdtemp(prefix="bench_synth_"))
    n_people = []
    for f in range(1, frames + 1):
        st = people_state(world, f)
        n_people.append(len(st))
        t0 = time.perf_counter()
        geo = frame_geometry(world, st)
        t_geo.append(time.perf_counter() - t0)
        res = {}
        for k, cid in enumerate(CAMERA_IDS):
            t0, c0 = time.perf_counter(), time.process_time()
            res[cid] = render_view(world, st, cams[cid], f, k, geo)
            t_view.append(time.perf_counter() - t0)
            c_view.append(time.process_time() - c0)
        t0 = time.perf_counter()
        _write_frame(tmp, f, res, ref)
        t_write.append(time.perf_counter() - t0)
    _cur, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()

    def ms(a):
        return 1000.0 * float(np.median(a))

    return {
        "preset": preset, "size": f"{size[0]}x{size[1]}", "people": int(np.mean(n_people)),
        "world_s": t_world, "view_ms": ms(t_view), "view_cpu_ms": ms(c_view), "geo_ms": ms(t_geo),
        "frame_ms": ms(t_geo) + 3 * ms(t_view), "write_ms": ms(t_write),
        "peak_mb": peak / 2**20, "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    }


def main(argv=None) -> int:
    from crowdheads.synth.randomize import PROTOCOL

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], epilog=PROTOCOL)
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--sizes", default="480x270,960x540")
    ap.add_argument("--presets", default="sparse,dense")
    args = ap.parse_args(argv)
    rows = []
    for preset in args.presets.split(","):
        for s in args.sizes.split(","):
            rows.append(bench(preset, parse_size(s), args.frames))
    hdr = (f"{'preset':<7} {'size':>9} {'people':>6} {'world s':>8} {'ms/view':>8} {'cpu ms/view':>11} "
           f"{'geo ms':>7} "
           f"{'ms/frame':>9} {'write ms':>9} {'peak MB':>8} {'maxRSS MB':>10}")
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        print(f"{r['preset']:<7} {r['size']:>9} {r['people']:>6} {r['world_s']:>8.2f} {r['view_ms']:>8.1f} "
              f"{r['view_cpu_ms']:>11.1f} "
              f"{r['geo_ms']:>7.1f} {r['frame_ms']:>9.1f} {r['write_ms']:>9.1f} {r['peak_mb']:>8.1f} "
              f"{r['maxrss_mb']:>10.0f}")
    print("ms/frame = geo + 3 views (rendering only, wall clock); cpu ms/view = process CPU time of one view "
          "(both threads; about 2 x the wall time on 2 idle cores); write = PNG encoding + .npy files of one "
          "frame (overlapped with rendering by render_scene).")
    print(f"load average at the end: {os.getloadavg()[0]:.2f} "
          "(2 cores; above 2 means other work shared them)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
