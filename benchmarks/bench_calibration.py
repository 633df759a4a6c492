"""Calibration from video (paper section 2): accuracy against ground truth and time per step.

Usage::

    python benchmarks/bench_calibration.py SCENE_DIR [SCENE_DIR ...] [--max-frames 30]
    python benchmarks/bench_calibration.py --render sparse --frames 60 [--seed 0] [--size 960x540]

``SCENE_DIR`` holds ``scene.toml`` and ``gt/cameras.json`` (a rendered scene, ``crowdheads
synth``).  With ``--render`` the scene is rendered first into ``--work`` (kept, reused when it
exists).  Prints, per scene, the calibration errors (rotation, translation direction,
baseline, vertical vanishing point, horizon, alpha, transfer error of H^h at h = 0, 1.4, 1.7,
2.0), the diagnostics, the time of each step and the peak memory.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time
from pathlib import Path

os.environ.setdefault("NUMBA_CACHE_DIR", "/tmp/numba_cache")


def _scene_dir(args) -> list[Path]:
    if not args.render:
        return [Path(d) for d in args.scenes]
    from crowdheads.synth import render_scene
    from crowdheads.synth.write import parse_size

    out = []
    for preset in args.render:
        d = Path(args.work) / f"{preset}-{args.frames}f-seed{args.seed}-{args.size}"
        if not (d / "gt" / "cameras.json").exists():
            t0 = time.perf_counter()
            render_scene(preset, args.frames, seed=args.seed, size=parse_size(args.size), out=d,
                         progress=False)
            print(f"rendered {d} in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
        out.append(d)
    return out


def main(argv=None) -> int:
    from crowdheads.synth.randomize import PROTOCOL

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog=PROTOCOL)
    p.add_argument("scenes", nargs="*", help="rendered scene folders (scene.toml + gt/cameras.json)")
    p.add_argument("--render", nargs="+", choices=["sparse", "dense"], help="render these presets first")
    p.add_argument("--frames", type=int, default=60)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--size", default="960x540")
    p.add_argument("--work", default="/tmp/crowdheads-bench-calibration")
    p.add_argument("--max-frames", type=int, default=None, help="frames matched (default: the calibration's)")
    p.add_argument("--ground-view-size", type=int, default=None,
                   help="bird's-eye view size (default: the calibration's)")
    p.add_argument("--json", help="also write all numbers to this JSON file")
    args = p.parse_args(argv)
    if not args.scenes and not args.render:
        p.error("give scene folders or --render")

    from crowdheads.calibration import CalibrationOptions, calibrate_from_video
    from crowdheads.calibration.accuracy import format_errors, rig_errors
    from crowdheads.config import load_scene
    from crowdheads.rig import load_cameras_json

    report = {}
    for d in _scene_dir(args):
        scene = load_scene(d / "scene.toml")
        kw = {k: v for k, v in (("max_frames", args.max_frames), ("ground_view_size", args.ground_view_size))
              if v is not None}
        opt = CalibrationOptions(**kw)
        t0 = time.perf_counter()
        rig = calibrate_from_video(scene, options=opt)
        wall = time.perf_counter() - t0
        cams, _ = load_cameras_json(d / "gt" / "cameras.json")
        err = rig_errors(rig, cams)
        dg = rig.diagnostics
        print(f"\n=== {d}  ({len(dg['frames_used'])} of {scene.n_frames} frames matched, "
              f"{wall:.1f} s wall) ===")
        print(format_errors(err, dg["time_s"]))
        print("\ndiagnostics:")
        for j in rig.neighbours:
            g = dg["ground"][j]
            a = dg["alpha"][j]
            print(f"  ref-{j}: matches {dg['matches'][j]}, F inliers {dg['inliers'][j]}, ground cluster "
                  f"{g['cluster_size']} (H0 inliers {g['h0_inliers']}, rms {g['h0_rms_px']:.3f} px), "
                  f"alpha votes "
                  f"{a['votes']} (LMedS residual {a['lmeds_residual_px']:.3f} px), H0 vs metric ground "
                  f"{dg['h0_vs_metric_ground_px'][j]:.3f} px")
        b = dg["bundle"]
        print(f"  triple matches {dg['triple_matches']}; BA rms {b['rms_before_px']:.3f} -> "
              f"{b['rms_after_px']:.3f} px "
              f"({b['points']} points, {b['observations']} observations)")
        print(f"  vertical fused over views: {dg['vanishing'].get('fused')}")
        for c in rig.cameras:
            v = dg["vanishing"][c]
            seg = v.get("segments", {})
            res = v.get("residual_px", {})
            print(f"  {c}: segments {seg}, residual px "
                  f"{ {k: round(x, 3) if x is not None else None for k, x in res.items()} }, "
                  f"up vs reference {v.get('up_vs_reference_deg', 0.0):.3f} deg")
        print(f"  alpha from metric cameras {dg['alpha']['from_metric_cameras']}")
        print(f"  peak memory (max RSS) {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB")
        report[str(d)] = {"errors": err, "time_s": dg["time_s"], "wall_s": wall}
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
