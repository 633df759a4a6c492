"""End-to-end detection quality on rendered scenes with ground truth (issue 5, "Quality").

For each scene (rendered here, or given with ``--scene DIR`` = a folder written by
``crowdheads synth``): the true cameras (``calibrate --known gt/cameras.json``), ``detect``
with the default parameters (serial; frames per second reported), ``evaluate`` against
``gt/heads.csv`` in the default evaluation region (radius 0.5 m on the ground), and a small
``lam x theta_l`` sweep (:func:`crowdheads.pipeline.run_sweep`, which re-uses the cost
volumes).  The pipeline never reads ``gt/`` except the cameras given to ``calibrate --known``
and the annotations given to ``evaluate``.

Usage::

    NUMBA_CACHE_DIR=/tmp/numba_cache python benchmarks/bench_quality.py \\
        --preset dense --seed 1 --frames 20 --out /tmp/bench_quality [--lam 0.3,0.6,1.2] \\
        [--theta-l 0,1,2,3] [--sweep-frames 8] [--scene DIR ...]

Prints one table per scene: precision, recall, F1, MODA, MODP at the defaults (theta_l of
the scene file, 1) and the sweep; the issue's targets are >= 85 % precision and recall on
60-frame scenes.

Measured 2026-12-14 (session 6 defaults: ``lam = 0.45``, ``fine_weight = 0.5``,
``occlusion_margin = 0.1``; the scene files' ``lam = 0.6`` line changed to 0.45) on the
2-core machine, 960x540, true cameras, seed 2, 322 s in all::

    --scene d60 --scene s60 --detect-frames 0:12 --workers 2 --sweep-frames 6 --lam 0.2,0.45,0.8
    scene frames   lam theta_l precision recall   f1  moda  modp detect_fps workers
      d60     12  0.45    1      0.828   0.689 0.752 0.546 0.831   0.211      1
      d60     12  0.45    1      0.828   0.689 0.752 0.546 0.831   0.215      2
      s60     12  0.45    1      0.907   0.867 0.886 0.778 0.907   0.221      1
      s60     12  0.45    1      0.907   0.867 0.886 0.778 0.907   0.225      2
    sweep (frames 0:6, precision / recall):
    d60 lam 0.2:  theta_l 0 .617/.784  1 .813/.661  2 .928/.563  3 .986/.476
        lam 0.45: theta_l 0 .682/.781  1 .855/.676  2 .947/.565  3 .979/.496
        lam 0.8:  theta_l 0 .829/.532  1 .901/.468  2 .956/.409  3 .956/.356
    s60 lam 0.2:  theta_l 0 .487/.856  1 .624/.756  2 .765/.689  3 .937/.656
        lam 0.45: theta_l 0 .792/.844  1 .870/.744  2 .918/.744  3 1.00/.678
        lam 0.8:  theta_l 0 .667/.578  1 .758/.556  2 .806/.556  3 .887/.522

Measured 2026-12-13 (session 3: body band, ``HeightmapParams.h_body = 0.7``, 62 labels) on
the 2-core machine, 960x540, true cameras, seed 2 (the same 60-frame scenes as below)::

    --scene d60 --scene s60 --detect-frames 0:12 --workers 2 --sweep-frames 6 --lam 0.2,0.6,0.8
    scene frames lam theta_l precision recall   f1   moda  modp detect_fps workers
      d60     12 0.6    1     0.852    0.612  0.712 0.506 0.832   0.234      1
      d60     12 0.6    1     0.852    0.612  0.712 0.506 0.832   0.249      2
      s60     12 0.6    1     0.921    0.839  0.878 0.767 0.888   0.288      1
      s60     12 0.6    1     0.921    0.839  0.878 0.767 0.888   0.281      2
    sweep (frames 0:6, precision / recall):
    d60 lam 0.2: theta_l 0 .659/.736  1 .834/.630  2 .935/.540  3 .963/.429
        lam 0.6: theta_l 0 .750/.689  1 .885/.597  2 .947/.522  3 .979/.430
        lam 0.8: theta_l 0 .787/.555  1 .882/.490  2 .936/.411  3 .977/.358
    s60 lam 0.2: theta_l 0 .474/.800  1 .529/.700  2 .663/.656  3 .838/.633
        lam 0.6: theta_l 0 .833/.833  1 .910/.789  2 .921/.778  3 .918/.744
        lam 0.8: theta_l 0 .616/.589  1 .703/.578  2 .769/.556  3 1.00/.522

Held-out seed 3, all 60 frames (``crowdheads detect`` + ``evaluate``, defaults, theta_l = 1):
dense 0.858 / 0.656 at 0.242 fps, sparse 0.924 / 0.936 at 0.303 fps (session 2: 0.709 /
0.640 and 0.755 / 0.888 at about 0.34 fps).  The scene folders must not hold results of
other settings (``bench_detect*`` is refused by the resume check: delete them first).

Session 2 (body check, guard band) on the quiet 2-core machine,
960x540, true cameras, held-out seed 2 (60-frame scenes rendered with
``crowdheads synth --preset dense|sparse --frames 60 --seed 2``)::

    --scene d60 --scene s60 --detect-frames 0:12 --workers 2 --sweep-frames 6 --lam 0.3,0.6,0.9
    scene frames lam theta_l precision recall   f1   moda  modp detect_fps workers
      d60     12 0.6    1     0.702    0.604  0.649 0.347 0.779   0.341      1
      d60     12 0.6    1     0.702    0.604  0.649 0.347 0.779   0.339      2
      s60     12 0.6    1     0.683    0.756  0.718 0.406 0.896   0.411      1
      s60     12 0.6    1     0.683    0.756  0.718 0.406 0.896   0.400      2
    sweep (frames 0:6, precision / recall):
    d60 lam 0.3: theta_l 0 .470/.724  1 .585/.568  2 .671/.428  3 .713/.283
        lam 0.6: theta_l 0 .596/.695  1 .724/.586  2 .816/.481  3 .864/.391
        lam 0.9: theta_l 0 .712/.433  1 .825/.382  2 .929/.324  3 .976/.273
    s60 lam 0.3: theta_l 0 .258/.733  1 .345/.667  2 .509/.644  3 .653/.544
        lam 0.6: theta_l 0 .580/.767  1 .700/.700  2 .806/.644  3 .917/.611
        lam 0.9: theta_l 0 .444/.400  1 .507/.389  2 .614/.389  3 .692/.300

Two Dask workers on two cores are no faster than the serial run, whose numba kernels already
use both cores.  All 60 frames (``crowdheads detect`` + ``evaluate``, theta_l = 1): dense
0.691 / 0.613, sparse 0.622 / 0.808.

Session 1 (before the body check and the guard band), held-out seed 1, frames 0:8: dense
0.494 / 0.675, sparse 0.037 / 0.892.  The same detector on the TRUE height maps: 0.996 /
0.966 (dense seed 1), 1.00 / 1.00 (sparse seed 1): the losses are in the estimated height maps.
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
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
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
