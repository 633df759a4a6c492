"""``crowdheads synth``: render a synthetic three-view crowd scene with ground truth.

Example::

    crowdheads synth --preset dense --frames 50 --seed 0 --size 960x540 --out demo_dense
"""

from __future__ import annotations

import argparse

from ..synth.world import FPS, PRESETS
from ..synth.write import parse_size, render_scene


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "synth",
        help="render a synthetic three-camera crowd scene with ground truth",
        description=("Render a synthetic scene into DIR: DIR/scene.toml (the scene file a user writes), "
                     "DIR/frames/<camera>/NNNNNN.png (or .jpg), and the ground truth apart in DIR/gt/. "
                     f"The presets have cameras 'left', 'center' = reference, 'right' and {FPS:g} frames "
                     "per second; 'random' "
                     "draws the whole scene from the seed (3-5 cameras, facades, ground, people, photometry, "
                     "5-25 fps; every drawn value in DIR/gt/world.json). Seeds 0-99 are the tuning set, 1000 "
                     "and up the validation set: never choose a default, threshold or design on a validation "
                     "seed."),
    )
    p.add_argument("--preset", choices=sorted(PRESETS) + ["random"], default="sparse",
                   help="sparse: about 15 people; dense: 80+ people with a transit band of >= 2 people/m2; "
                        "random: rig, world, crowd and photometry drawn from --seed (default: sparse)")
    p.add_argument("--frames", type=int, default=50, metavar="N", help="number of frames (default 50)")
    p.add_argument("--seed", type=int, default=0, metavar="S",
                   help="random seed; same seed, same files (default 0)")
    p.add_argument("--size", default="960x540", metavar="WxH",
                   help="image size WIDTHxHEIGHT (default 960x540)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (new or empty)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace a scene previously written into DIR by synth")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    size = parse_size(args.size)
    s = render_scene(args.preset, args.frames, args.seed, size, args.out,
                     progress=not args.no_progress, overwrite=args.overwrite)
    W, H = s["size"]
    ppf = s["people_per_frame"]
    print(f"wrote synthetic scene '{s['preset']}' (seed {s['seed']}) to {s['out']}")
    print(f"  scene file : {s['scene']}")
    for cid, d in s["frames_dirs"].items():
        ext = s["frame_ext"][cid]
        ref = "  (reference)" if cid == s["reference"] else ""
        print(f"  frames     : {d}/000000{ext} .. {s['frames'] - 1:06d}{ext}  ({s['frames']} x {W}x{H}){ref}")
    print(f"  ground truth: {s['gt']}/ (cameras.json, heads.csv, people.csv, world.json, "
          f"height/ and person_id/ for '{s['reference']}')")
    print(f"  people per frame: {ppf['min']}..{ppf['max']} (mean {ppf['mean']:.1f}); "
          f"head rows {s['heads_rows']}, seen by all {len(s['cameras'])} cameras {s['heads_seen_by_all']}")
    bl = ", ".join(f"{c} {b:.3f} m" for c, b in s["baselines_scene_toml"].items())
    print(f"  baselines in scene.toml: {bl}; ground seen by all cameras: {s['overlap_area_m2']:.0f} m2")
    print(f"  time: {s['seconds']:.1f} s ({s['seconds_per_frame']:.2f} s/frame, rendering "
          f"{s['render_seconds'] / s['frames']:.2f} s/frame)")
    return 0
