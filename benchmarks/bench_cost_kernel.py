"""Benchmark of the cost-volume kernel (Eq. 3) with and without numba's SLP vectoriser.

Usage::

    python benchmarks/bench_cost_kernel.py [--size 960x540] [--repeat 5] [--guard 0] [--body 0]
        [--workdir /tmp/crowdheads_bench_cost]

A dense synthetic frame is rendered once.  For each setting of ``CROWDHEADS_NUMBA_SLP``
(``0`` and ``1``) the script runs two *fresh subprocesses* on one new, empty numba cache: the
first compiles the kernels (cold), the second loads them from the cache (warm).  Each computes
the cost volume of the frame ``--repeat`` times (``HeightMapper.cost_volume``, the true cameras,
the library's default data term) and reports the best and the median wall time of the repeats
after the first, plus an MD5 of the cost volume and the ground evidence
(:mod:`crowdheads.heightmap.ground`): the cold and the warm process of a setting must print
the same hash (a kernel that computes differently once compiled and once loaded from the
cache breaks the serial / Dask identity; see ``crowdheads.heightmap._jit``).
Timings are wall-clock on a shared machine; run it when the machine is quiet.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path


def _child(scene: str, repeat: int, guard: float, body: float) -> dict:
    import hashlib
    import time

    import cv2
    import numpy as np

    from crowdheads.config import HeightmapParams
    from crowdheads.heightmap import HeightMapper
    from crowdheads.rig import load_cameras_json, rig_from_cameras

    scene = Path(scene)
    cams, ref = load_cameras_json(scene / "gt" / "cameras.json")
    rig = rig_from_cameras(cams, ref or "center")
    imgs = {c: cv2.cvtColor(cv2.imread(str(scene / "frames" / c / "000000.png")), cv2.COLOR_BGR2RGB)
            for c in cams}
    params = HeightmapParams(h_guard=guard, h_body=body)
    times, D = [], None
    t0 = time.perf_counter()
    for _ in range(repeat):
        hm = HeightMapper(rig, params)
        tm = {}
        D = hm.cost_volume(0, imgs, timings=tm)
        times.append(tm["cost"])
    G = hm.ground_cost(0)
    h = hashlib.md5(np.ascontiguousarray(D).tobytes())
    h.update(np.ascontiguousarray(G).tobytes())
    return {"first": times[0], "best": min(times[1:] or times),
            "median": float(np.median(times[1:] or times)), "total": time.perf_counter() - t0,
            "md5": h.hexdigest()[:12],
            "labels": int(D.shape[2])}


def main(argv=None) -> int:
    from crowdheads.synth.randomize import PROTOCOL

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0], epilog=PROTOCOL)
    ap.add_argument("--size", default="960x540")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--guard", type=float, default=0.0, help="h_guard, m (0: the paper's 25 heights)")
    ap.add_argument("--body", type=float, default=0.0, help="h_body, m (0: the paper's 25 heights)")
    ap.add_argument("--workdir", default=os.path.join(tempfile.gettempdir(), "crowdheads_bench_cost"))
    ap.add_argument("--child", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        print(json.dumps(_child(a.child, a.repeat, a.guard, a.body)))
        return 0
    w, h = (int(s) for s in a.size.lower().split("x"))
    work = Path(a.workdir)
    scene = work / f"dense_{w}x{h}"
    if not (scene / "gt" / "cameras.json").exists():
        from crowdheads.synth import render_scene
        render_scene("dense", 1, seed=1, size=(w, h), out=scene, progress=False)
    rows = []
    for slp in ("0", "1"):
        cache = Path(tempfile.mkdtemp(prefix=f"nb_slp{slp}_", dir=work))
        env = dict(os.environ, CROWDHEADS_NUMBA_SLP=slp, NUMBA_CACHE_DIR=str(cache))
        for kind in ("cold", "warm"):
            out = subprocess.run([sys.executable, __file__, "--child", str(scene), "--repeat",
                                  str(a.repeat), "--guard", str(a.guard), "--body", str(a.body)],
                                 env=env, check=True, capture_output=True, text=True).stdout
            r = json.loads(out.strip().splitlines()[-1])
            rows.append((slp, kind, r))
    print(f"cost volume of one dense frame, {w}x{h}, {rows[0][2]['labels'] - 1} heights + unknown, "
          f"{a.repeat} repeats per process")
    print("SLP | cache | first call s | best s | median s | cost volume + ground evidence md5")
    print("--- | ----- | ------------ | ------ | -------- | ----------------------------------")
    for slp, kind, r in rows:
        print(f"{slp} | {kind} | {r['first']:.2f} | {r['best']:.2f} | {r['median']:.2f} | {r['md5']}")
    same = all(rows[i][2]["md5"] == rows[i + 1][2]["md5"] for i in (0, 2))
    print("compiled and cached kernels agree: " + ("yes" if same else "NO"))
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
