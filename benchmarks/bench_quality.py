"""End-to-end detection quality on rendered preset scenes with ground truth.

For each scene (rendered here, or given with ``--scene DIR`` = a folder written by
``crowdheads synth``): the true cameras (``calibrate --known gt/cameras.json``), ``detect``
with the default parameters (serial; frames per second reported), ``evaluate`` against
``gt/heads.csv`` in the default evaluation region (radius 0.5 m on the ground), and a small
``lam x theta_l`` sweep (:func:`crowdheads.pipeline.run_sweep`, which re-uses the cost
volumes).  The pipeline never reads ``gt/`` except the cameras given to ``calibrate --known``
and the annotations given to ``evaluate``.  Randomized scenes (the validation protocol):
``benchmarks/bench_random.py``.

Usage::

    NUMBA_CACHE_DIR=/tmp/numba_cache python benchmarks/bench_quality.py \\
        --preset dense --seed 1 --frames 20 --out /tmp/bench_quality [--lam 0.3,0.6,1.2] \\
        [--theta-l 0,1,2,3] [--sweep-frames 8] [--scene DIR ...]

Prints one table per scene: precision, recall, F1, MODA, MODP at the defaults (theta_l of
the scene file, 1) and the sweep.  The scene folders must not hold results of other
settings (``bench_detect*`` is refused by the resume check: delete them first).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd


def sh(*args):
    subprocess.run([sys.executable, "-m", "crowdheads", *map(str, args)], check=True,
                   stdout=subprocess.DEVNULL)


def prepare(d: Path, preset: str, seed: int, frames: int, size: str) -> Path:
    if not (d / "scene.toml").exists():
        sh("synth", "--preset", preset, "--seed", seed, "--frames", frames, "--size", size,
           "--out", d, "--no-progress")
    if not (d / "calibration.json").exists():
        sh("calibrate", d / "scene.toml", "--known", d / "gt" / "cameras.json", "-o", d / "calibration.json")
    return d


def bench_scene(d: Path, lams, theta_ls, sweep_frames: int | None, workers: int | None = None,
                detect_frames: str | None = None, references: str = "reference") -> dict:
    from crowdheads.config import load_scene
    from crowdheads.detect import DetectParams
    from crowdheads.evaluate import evaluate, evaluation_region, load_annotations, load_detections
    from crowdheads.pipeline import prepare_annotations, resolve_rig, run_detect, run_sweep

    scene = load_scene(d / "scene.toml")
    cal = d / "calibration.json"
    out = d / (("bench_detect" if not workers else f"bench_detect_w{workers}")
               + ("" if references == "reference" else f"_{references}"))
    det = DetectParams(references=references)
    t0 = time.perf_counter()
    s = run_detect(scene, out, frames=detect_frames, calibration=cal, progress=False, workers=workers,
                   detect=det)
    dt = time.perf_counter() - t0
    n = len(s.frames)
    # frames per second of the frames computed in this run (a resumed run skips finished ones)
    fps = s.computed / dt if s.computed else float("nan")
    rig, _ = resolve_rig(scene, cal)
    ann = prepare_annotations(load_annotations(d / "gt" / "heads.csv"), rig, scene.heightmap.h_mid)
    region, _ = evaluation_region(scene.path, rig, scene.heightmap.h_max)
    ev = evaluate(load_detections(out / "detections.csv"), ann, radius=0.5, region=region, frames=s.frames)
    row = {"scene": d.name, "frames": n, "lam": scene.heightmap.lam, "theta_l": scene.tracking.theta_l,
           **{k: ev.overall[k] for k in ("precision", "recall", "f1", "moda", "modp")},
           "references": references, "detect_fps": fps, "workers": workers or 1}
    sweep = None
    if lams and theta_ls:
        fr = f"0:{sweep_frames}" if sweep_frames else None
        res = run_sweep(scene, d / ("bench_sweep" + ("" if references == "reference" else f"_{references}")),
                        lams, theta_ls, frames=fr, calibration=cal, detect=det,
                        annotations=d / "gt" / "heads.csv", progress=False, plot=False)
        sweep = res.table
    return {"default": row, "sweep": sweep}


def main(argv=None) -> int:
    from crowdheads.synth.randomize import PROTOCOL

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], epilog=PROTOCOL)
    ap.add_argument("--out", default="/tmp/bench_quality")
    ap.add_argument("--preset", default="dense,sparse", help="comma-separated presets to render")
    ap.add_argument("--seed", type=int, default=1, help="seed of the rendered scenes (tune on 0, test on 1)")
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--size", default="960x540")
    ap.add_argument("--scene", action="append", default=[], help="an existing synth folder (repeatable)")
    ap.add_argument("--lam", default="0.3,0.6,1.2")
    ap.add_argument("--theta-l", default="0,1,2,3")
    ap.add_argument("--sweep-frames", type=int, default=8, help="frames 0:N for the sweep (0: all)")
    ap.add_argument("--detect-frames", default=None, help="frame range A:B for detect (default: all)")
    ap.add_argument("--workers", type=int, default=0, help="also time detect with N Dask workers")
    ap.add_argument("--references", default="all",
                    help="comma-separated: all (the default of crowdheads detect: every camera as "
                         "the reference, fused; crowdheads.detect.fuse) and/or reference (the "
                         "paper's single height map)")
    a = ap.parse_args(argv)
    dirs = [Path(s) for s in a.scene]
    if not dirs:
        for p in a.preset.split(","):
            dirs.append(prepare(Path(a.out) / f"{p}_seed{a.seed}", p, a.seed, a.frames, a.size))
    lams = [float(x) for x in a.lam.split(",") if x]
    tls = [int(x) for x in a.theta_l.split(",") if x]
    rows, sweeps = [], []
    for d in dirs:
        for refs in [x for x in a.references.split(",") if x]:
            r = bench_scene(d, lams, tls, a.sweep_frames or None, detect_frames=a.detect_frames,
                            references=refs)
            rows.append(r["default"])
            if a.workers:
                rows.append(bench_scene(d, [], [], None, workers=a.workers, detect_frames=a.detect_frames,
                                        references=refs)["default"])
            if r["sweep"] is not None:
                sweeps.append(r["sweep"].assign(scene=d.name, references=refs))
    pd.set_option("display.width", 160)
    print("\n== defaults (serial unless workers > 1; detect fps includes height maps) ==")
    print(pd.DataFrame(rows).to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    if sweeps:
        print(f"\n== lam x theta_l sweep (frames 0:{a.sweep_frames}) ==")
        t = pd.concat(sweeps, ignore_index=True)
        cols = ["scene", "references", "lam", "theta_l", "precision", "recall", "f1", "moda", "modp"]
        print(t[[c for c in cols if c in t.columns]].to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
