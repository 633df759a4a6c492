"""``crowdheads sweep scene.toml --lam 0.08,0.15,0.2 --theta-l 0,1,2,3``: tables like the paper's 1-2.

For every frame the descriptors and the cost volume are computed once and BP is re-run for
each ``lam``; tracklets are linked once per ``lam`` and re-filtered for each ``theta_l``.
Writes ``OUT/sweep.csv``, ``OUT/sweep.md`` and ``OUT/sweep_pr.png`` (needs matplotlib,
imported only here; ``--no-plot`` skips it).  See :func:`crowdheads.pipeline.run_sweep`.
"""

from __future__ import annotations

from ..errors import UserError

__all__ = ["add_parser", "run", "parse_list"]


def parse_list(text: str, kind, name: str) -> list:
    try:
        vals = [kind(v) for v in str(text).split(",") if v.strip()]
    except ValueError:
        raise UserError(f"{name}: expected comma-separated {kind.__name__} values, got {text!r}") from None
    if not vals:
        raise UserError(f"{name}: expected at least one value")
    return vals


def add_parser(subparsers) -> None:
    from .detect import add_max_gap_argument, add_parameter_arguments

    p = subparsers.add_parser(
        "sweep", help="precision / recall over a grid of lam and theta_l, with a plot",
        description="Evaluate detections for every combination of lam and theta_l, re-using the "
                    "cached descriptors and cost volumes; writes sweep.csv, sweep.md, sweep_pr.png.")
    p.add_argument("scene", help="scene file (.toml)")
    p.add_argument("--lam", default=None, metavar="L1,L2,...",
                   help="values of lambda (default: the scene's)")
    p.add_argument("--theta-l", default="0,1,2,3", metavar="T1,T2,...",
                   help="values of theta_l (default 0,1,2,3)")
    p.add_argument("-o", "--out", default=None, metavar="OUT",
                   help="output folder (default: sweep/ next to the scene file)")
    p.add_argument("--frames", metavar="A:B[:S]", help="frame range (default: the scene's)")
    p.add_argument("--calibration", metavar="JSON", help="default: the scene's")
    p.add_argument("--annotations", metavar="CSV", help="default: the scene's")
    p.add_argument("--radius", type=float, help="matching radius, m (default 0.5)")
    p.add_argument("--theta-d", type=float, help="max distance to the predicted position, m")
    p.add_argument("--theta-h", type=float, help="max difference to the mean height, m")
    p.add_argument("--min-refs", type=int, metavar="N",
                   help="with --references all (the default) and theta_l > 0: keep a tracklet only "
                        "if one of its detections was seen by N references (default 2; 1 keeps all)")
    add_max_gap_argument(p)
    p.add_argument("--no-plot", action="store_true", help="do not write sweep_pr.png")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_parameter_arguments(p, tracking=False, lam=False)
    p.set_defaults(func=run)


def run(args) -> int:
    import dataclasses

    from ..config import load_scene
    from ..pipeline import run_sweep
    from .detect import parameters_from_args

    scene = load_scene(args.scene)
    lams = parse_list(args.lam, float, "--lam") if args.lam is not None else [scene.heightmap.lam]
    tls = parse_list(args.theta_l, int, "--theta-l")
    args.lam, args.theta_l = None, None  # the lists are not overrides
    heightmap, detect, tracking = parameters_from_args(args, scene)
    scene = dataclasses.replace(scene, heightmap=heightmap)
    out = args.out if args.out is not None else (scene.directory / "sweep")
    res = run_sweep(scene, out, lams, tls, frames=args.frames, calibration=args.calibration,
                    annotations=args.annotations, radius=args.radius, detect=detect, tracking=tracking,
                    progress=not args.no_progress, plot=not args.no_plot)
    print(f"region: {res.region_source}")
    t = res.table.copy()
    for c in ("precision", "recall", "f1", "moda", "modp"):
        t[c] = (100 * t[c]).map(lambda v: f"{v:.2f}%")
    print(t.to_string(index=False))
    for o in res.outputs:
        print(f"wrote {o}")
    return 0
