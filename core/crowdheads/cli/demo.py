"""``crowdheads demo``: the whole pipeline on a synthetic scene, start to finish, with no data.

Runs, one after the other, exactly the commands a user would type (they are printed as
they run), so the demo is also a tour of the command line:

1. ``crowdheads synth``      render a three-camera scene with ground truth;
2. ``crowdheads validate``   check the scene file the renderer wrote;
3. ``crowdheads calibrate``   infer ``calibration.json`` from the videos alone (paper section 2;
   ``--known gt/cameras.json`` would use the true cameras instead);
4. ``crowdheads detect``     height maps, heads and tracklets for every frame;
5. ``crowdheads evaluate --from-image``   precision / recall against ``gt/heads.csv``, whose
   heads are placed on the ground from their reference-image position (the inferred
   calibration has a world frame of its own, as it would on real videos).
"""

from __future__ import annotations

import shlex
import sys
import time
from pathlib import Path

from ..errors import UserError

__all__ = ["add_parser", "run", "demo_commands"]


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "demo", help="render a synthetic scene and run the whole pipeline on it (no data needed)",
        description="Render a synthetic scene and run synth -> validate -> calibrate (from the videos) -> "
                    "detect -> evaluate on it, printing each command as it runs.")
    p.add_argument("--out", default="crowdheads-demo", help="folder for the scene and the results "
                                                          "(default: ./crowdheads-demo)")
    p.add_argument("--preset", choices=("sparse", "dense"), default="dense",
                   help="dense (default: 276 people, the regime the method is for) or sparse")
    p.add_argument("--frames", type=int, default=12,
                   help="number of frames (default 12; at least 4, a kept tracklet has 4 detections)")
    p.add_argument("--size", default="960x540", help="WIDTHxHEIGHT (default 960x540)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--overwrite", action="store_true", help="replace an existing demo folder")
    p.set_defaults(func=run)


def demo_commands(out: Path, preset: str, frames: int, size: str, seed: int,
                  overwrite: bool) -> list[list[str]]:
    """The command lines the demo runs, in order (argument lists without ``crowdheads``)."""
    scene = str(out / "scene.toml")
    synth = ["synth", "--preset", preset, "--frames", str(frames), "--seed", str(seed),
             "--size", size, "--out", str(out)]
    if overwrite:
        synth.append("--overwrite")
    return [
        synth,
        ["validate", scene],
        ["calibrate", scene, "-o", str(out / "calibration.json")],
        ["detect", scene, "--calibration", str(out / "calibration.json"),
         "-o", str(out / "results"), "--overwrite"],
        ["evaluate", str(out / "results" / "detections.csv"), str(out / "gt" / "heads.csv"),
         "--scene", scene, "--calibration", str(out / "calibration.json"), "--from-image"],
    ]


def run(args) -> int:
    from . import main

    out = Path(args.out)
    from ..config import TrackingParams
    from ..detect.tracklets import length_threshold

    tp = TrackingParams()
    need = length_threshold(tp.theta_l, tp.max_gap) + 1
    if args.frames < need:
        raise UserError(f"--frames {args.frames}: the demo needs at least {need} frames (a kept "
                        f"tracklet has more than {need - 1} detections with theta_l = {tp.theta_l}, "
                        f"max_gap = {tp.max_gap})")
    t0 = time.perf_counter()
    for cmd in demo_commands(out, args.preset, args.frames, args.size, args.seed, args.overwrite):
        print(f"\n$ crowdheads {shlex.join(cmd)}", flush=True)
        rc = main(cmd)
        if rc:
            print(f"crowdheads demo: step '{cmd[0]}' failed (exit code {rc})", file=sys.stderr)
            return rc
    print(f"\ndemo finished in {time.perf_counter() - t0:.0f} s; everything is in {out}/ "
          f"(results/detections.csv, results/tracklets.csv, evaluation.csv)")
    return 0
