"""``crowdheads detect scene.toml -o OUT``: height maps, heads and tracklets for a range of frames.

Writes ``OUT/detections.csv`` (frame, x, y, height, support, score, u, v, track_id),
``OUT/tracklets.csv`` (track_id, frame, x, y, height), ``OUT/run.json`` and, on request,
height maps and MOTChallenge / WILDTRACK-style exports; see :mod:`crowdheads.pipeline`.
Interrupted runs resume: run the same command again.
"""

from __future__ import annotations

import argparse
import dataclasses

from ..errors import UserError
from .heightmap import add_contrast_options

__all__ = ["add_parser", "run", "add_parameter_arguments", "add_max_gap_argument", "parameters_from_args",
           "command_record"]


def add_max_gap_argument(p) -> None:
    """``--max-gap N`` (``detect`` and ``sweep``)."""
    p.add_argument("--max-gap", type=int, metavar="N",
                   help="a tracklet may miss N processed frames and still be extended "
                        "(default: the scene's [tracking] max_gap, 3; 0 = the paper: a tracklet "
                        "not extended ends; above 1 a kept tracklet needs more than theta_l + "
                        "N - 1 detections)")


def add_parameter_arguments(p, tracking: bool = True, lam: bool = True) -> None:
    """Height-map, detector and tracking overrides shared by ``detect`` and ``sweep``."""
    g = p.add_argument_group("height map (override the scene's [heightmap])")
    if lam:
        g.add_argument("--lam", type=float, help="regularisation weight lambda of Eq. (2)")
    g.add_argument("--K", type=float, help="truncation of the height-gradient term, Eq. (6)")
    g.add_argument("--K-du", type=float, dest="K_du", help="data cost of the unknown label")
    g.add_argument("--K-vu", type=float, dest="K_vu", help="pairwise cost unknown <-> height, Eq. (7)")
    g.add_argument("--bp-iterations", type=int, help="loopy BP iterations (max)")
    g.add_argument("--ground-margin", type=float, metavar="M",
                   help="ground evidence: unknown costs min(K_du, ground cost + M); "
                        "a negative M turns it off")
    g.add_argument("--h-guard", type=float, metavar="M",
                   help="guard band: also label the heights h_max + dh .. h_max + M, and drop "
                        "clusters made of them (0 turns it off)")
    g.add_argument("--h-body", type=float, metavar="M",
                   help="body band: also label the heights h_min - M .. h_min - dh (bodies; never "
                        "detected as heads; 0 turns it off)")
    g.add_argument("--fine-weight", type=float, metavar="W",
                   help="two-scale data term: cost = (1 - W) DAISY + W finer DAISY (half radius, "
                        "one ring); default 0.5, 0 is the paper's single descriptor")
    g.add_argument("--occlusion-margin", type=float, metavar="T",
                   help="a height costs min(mean, min + T) over the neighbours (a head hidden in "
                        "one neighbour; default 0.1); a negative T: the mean, the paper's")
    g.add_argument("--support-gamma", dest="support_gamma", type=float, metavar="G",
                   help="adaptive support weights: each DAISY histogram weighs exp(-colour "
                        "difference to the centre / G) (default 3); 0: the plain mean, the paper's")
    add_contrast_options(g)
    g = p.add_argument_group("detector")
    g.add_argument("--peak-radius", type=float, metavar="M",
                   help="a head is the highest point within this ground distance (default 0.25 m)")
    g.add_argument("--min-support", type=int, metavar="N",
                   help="drop clusters of fewer height-map pixels (default 1)")
    g.add_argument("--min-head-px", type=float, metavar="PX",
                   help="drop detections where a 0.2 m head would be narrower than PX pixels of a "
                        "960-px-wide image, scaled with the width (default 5; 0 keeps all)")
    g.add_argument("--max-ground-seen", type=float, metavar="F",
                   help="body check: drop detections whose body segment (0-1.2 m above the head's "
                        "ground point) shows the ground on more than this fraction of its samples "
                        "(default 0.1; 1 turns it off)")
    g.add_argument("--ground-G", dest="ground_G", type=float, metavar="G",
                   help="body check: a ground evidence below G means the ground is seen there "
                        "(DAISY distance; default 0.25)")
    g.add_argument("--body-evidence", choices=("split", "min", "mean"),
                   help="body check: the ground is seen where the reference and at least one "
                        "neighbour see it ('min'), where the neighbours' mean says so ('mean'), "
                        "or 'min' above 0.4 m and 'mean' below (between the legs; 'split', "
                        "default)")
    g.add_argument("--references", choices=("reference", "all"),
                   help="'all' (default): one height map per camera as the reference, detections "
                        "merged on the ground; 'reference': the paper's one height map, on the "
                        "reference view (3x faster, lower recall)")
    g.add_argument("--fuse-radius", type=float, metavar="M",
                   help="merge radius of --references all (default 0.3 m)")
    g.add_argument("--free-space", choices=("any", "all", "off"),
                   help="with --references all: drop a detection that another camera sees through "
                        "(its height map shows only lower surfaces or unknown there) and none "
                        "confirms ('any', the default), only if every other camera sees through it "
                        "('all'), or never ('off')")
    g.add_argument("--free-space-window", type=float, metavar="PX",
                   help="free-space check: half-size of the window read in the other cameras' "
                        "height maps, pixels of a 960-px-wide image, scaled with the width "
                        "(default 3: a 7x7 window)")
    g.add_argument("--free-space-tol", type=float, metavar="M",
                   help="free-space check: a height within M of the detection's confirms it "
                        "(default 0.1 m)")
    g.add_argument("--dense-density", type=float, metavar="RHO",
                   help="density switch: a frame with at least RHO detections per m^2 of the "
                        "evaluation region is detected again with --dense-ground-G and "
                        "--dense-free-space-window (default 0.1; 0: off; dense synthetic scenes "
                        "have about 0.3, sparse ones 0.02)")
    g.add_argument("--dense-ground-G", type=float, metavar="G", dest="dense_ground_G",
                   help="body-check threshold of a dense frame (default 0.35)")
    g.add_argument("--dense-free-space-window", type=float, metavar="PX",
                   help="free-space window of a dense frame (default 4 px)")
    if tracking:
        g = p.add_argument_group("tracklets (override the scene's [tracking])")
        g.add_argument("--theta-d", type=float, help="max distance to the predicted position, m")
        g.add_argument("--theta-h", type=float, help="max difference to the mean height, m")
        g.add_argument("--theta-l", type=int,
                       help="drop tracklets of length <= theta_l, or <= theta_l + max_gap - 1 when "
                            "max_gap > 1 (the default 3) (0 keeps every detection, --min-refs is then "
                            "off too)")
        g.add_argument("--min-refs", type=int, metavar="N",
                       help="with --references all and --theta-l > 0: keep a tracklet only if one of "
                            "its detections was seen by N references (default 2; 1 keeps all)")
        add_max_gap_argument(g)
        g.add_argument("--predict-window", type=int, metavar="N",
                       help="the predicted tracklet position is the least-squares line through its "
                            "last N detections (default: the scene's [tracking] predict_window, 5; "
                            "2 = the line through the last two)")
        g.add_argument("--fill-gaps", action=argparse.BooleanOptionalAction, default=None,
                       help="with --max-gap > 0: write an interpolated detection (support 0) in the "
                            "frames a kept tracklet missed (default: the scene's [tracking] fill_gaps)")


#: ``(argparse dest, DetectParams field)`` of the detector options of :func:`add_parameter_arguments`
_DETECT_OPTIONS = (("peak_radius", "radius"), ("min_support", "min_support"),
                   ("min_head_px", "min_head_px"), ("max_ground_seen", "max_ground_seen"),
                   ("ground_G", "ground_G"), ("body_evidence", "body_evidence"),
                   ("references", "references"), ("fuse_radius", "fuse_radius"),
                   ("free_space", "free_space"), ("free_space_window", "free_space_window"),
                   ("free_space_tol", "free_space_tol"), ("dense_density", "dense_density"),
                   ("dense_ground_G", "dense_ground_G"),
                   ("dense_free_space_window", "dense_free_space_window"))


def parameters_from_args(args, scene):
    """``(heightmap, detect, tracking)`` parameters: the scene's with the command-line overrides."""
    from ..detect import DetectParams

    hm = {k: getattr(args, k) for k in ("lam", "K", "K_du", "K_vu", "bp_iterations", "ground_margin",
                                        "h_guard", "h_body", "fine_weight", "occlusion_margin",
                                        "support_gamma", "contrast_sigma", "K_min")
          if getattr(args, k, None) is not None}
    heightmap = dataclasses.replace(scene.heightmap, **hm)
    # command-line option (argparse dest) -> DetectParams field
    det = {field: getattr(args, dest) for dest, field in _DETECT_OPTIONS
           if getattr(args, dest, None) is not None}
    try:
        detect = DetectParams(**det)
    except ValueError as e:
        raise UserError(f"detector: {e}") from None
    tr = {k: getattr(args, k) for k in ("theta_d", "theta_h", "theta_l", "min_refs", "max_gap",
                                        "fill_gaps", "predict_window")
          if getattr(args, k, None) is not None}
    tracking = dataclasses.replace(scene.tracking, **tr)
    return heightmap, detect, tracking


def command_record(args) -> dict:
    """The command for ``run.json``: the subcommand and its parsed arguments."""
    opts = {k: v for k, v in vars(args).items() if k not in ("func", "command") and not callable(v)}
    return {"command": f"crowdheads {args.command}", "arguments": opts}


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "detect", help="detect heads and tracklets on a range of frames (batch mode)",
        description="Compute the height map of every frame, the head detections and the tracklets; "
                    "write OUT/detections.csv, OUT/tracklets.csv and OUT/run.json.  Per-frame "
                    "results are written as they finish: running the same command again after an "
                    "interruption skips finished frames.")
    p.add_argument("scene", help="scene file (.toml)")
    p.add_argument("-o", "--out", required=True, metavar="OUT", help="output folder")
    p.add_argument("--frames", metavar="A:B[:S]", help="frame range (default: the scene's [frames])")
    p.add_argument("--calibration", metavar="JSON",
                   help="calibration.json (or a cameras.json of known cameras); default: the scene's")
    p.add_argument("--save-heightmaps", action="store_true",
                   help="also write OUT/heightmaps/NNNNNN.npy (float32 metres, NaN = unknown)")
    p.add_argument("--export", default="", metavar="FORMATS",
                   help="comma-separated extra exports: mot (OUT/tracklets_mot.txt), wildtrack "
                        "(OUT/wildtrack/<frame>.json)")
    par = p.add_argument_group("parallel (Dask, pip install 'crowdheads[dask]')")
    par.add_argument("--workers", type=int, metavar="N", help="start a local Dask cluster of N workers")
    par.add_argument("--scheduler", metavar="ADDRESS",
                     help="use a running Dask scheduler, e.g. tcp://host:8786 (workers must see the "
                          "frames and the calibration at the same paths).  Any address is "
                          "accepted and Dask runs the code a scheduler sends: connect only to a "
                          "scheduler you trust, on a network you trust")
    p.add_argument("--overwrite", action="store_true",
                   help="discard per-frame results in OUT computed with other settings")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_parameter_arguments(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..config import load_scene
    from ..detect.tracklets import length_threshold
    from ..pipeline import run_detect

    if args.workers is not None and args.scheduler:
        raise UserError("give either --workers or --scheduler, not both")
    if args.workers is not None and args.workers < 1:
        raise UserError(f"--workers {args.workers}: expected an integer >= 1 (the number of Dask "
                        f"workers; leave it out to run in this process)")
    if args.out == "":
        raise UserError("-o '': expected an output folder name")
    scene = load_scene(args.scene)
    heightmap, detect, tracking = parameters_from_args(args, scene)
    exports = [e.strip() for e in args.export.split(",") if e.strip()]
    s = run_detect(scene, args.out, frames=args.frames, calibration=args.calibration,
                   heightmap=heightmap, detect=detect, tracking=tracking,
                   save_heightmaps=args.save_heightmaps, workers=args.workers,
                   scheduler=args.scheduler, exports=exports, overwrite=args.overwrite,
                   progress=not args.no_progress, command=command_record(args))
    fps = f", {s.fps:.2f} frames/s" if s.computed else ""
    print(f"{len(s.frames)} frames ({s.computed} computed, {s.skipped} already done{fps}): "
          f"{s.n_detections} detections, {s.n_kept} kept in {s.n_tracklets} tracklets "
          f"(theta_l = {tracking.theta_l}, max_gap = {tracking.max_gap}: tracklets of more than "
          f"{length_threshold(tracking.theta_l, tracking.max_gap)} detections)")
    for o in s.outputs:
        print(f"  wrote {o}")
    return 0
