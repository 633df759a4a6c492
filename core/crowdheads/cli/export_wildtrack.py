"""``crowdheads export-wildtrack SCENE -o DATASET``: write a (synthetic) scene in the WILDTRACK layout.

Frames are copied (``--symlink`` links them), cameras written as intrinsic/extrinsic XML,
the heads as ``annotations_positions/<frame>.json`` on a ``positionID`` grid covering the
scene; prints the ``import-wildtrack`` command that reads it back.  See
:mod:`crowdheads.datasets.export_wildtrack`.
"""

from __future__ import annotations

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "export-wildtrack", help="write a scene (e.g. a rendered synthetic one) in the WILDTRACK layout",
        description="Write a scene's frames, cameras and heads as a WILDTRACK-layout dataset "
                    "(Image_subsets/, calibrations/, annotations_positions/), so synthetic scenes "
                    "can be shared with tools that read WILDTRACK.")
    p.add_argument("scene", help="scene file, or a rendered scene folder (scene.toml, gt/)")
    p.add_argument("-o", "--output", required=True, help="dataset folder to write")
    p.add_argument("--unit", choices=("cm", "m"), default="cm",
                   help="unit of the written tvec (default cm, WILDTRACK's)")
    p.add_argument("--grid", metavar="ORIGIN_X,ORIGIN_Y,CELL,WIDTH", default=None,
                   help="positionID grid (default: 0.025 m cells covering the heads, whole-metre "
                   "origin); write --grid=-3,-9,0.025,480 for a negative first number")
    p.add_argument("--extrinsic-format", choices=("bare", "matrix"), default="bare",
                   help="rvec/tvec as bare numbers (WILDTRACK) or opencv-matrix nodes")
    p.add_argument("--symlink", action="store_true",
                   help="link the frames instead of copying them (not portable)")
    p.add_argument("--box-width", type=float, default=0.5,
                   help="width of the annotation boxes, metres (default 0.5)")
    p.add_argument("--cameras-json", help="cameras file (default: SCENE_DIR/gt/cameras.json, "
                   "else the scene's calibration)")
    p.add_argument("--heads", help="heads table (default: SCENE_DIR/gt/heads.csv, else the "
                   "scene's annotations)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..datasets.export_wildtrack import export_wildtrack

    res = export_wildtrack(args.scene, args.output, unit=args.unit, grid=args.grid,
                           extrinsic_format=args.extrinsic_format, symlink=args.symlink,
                           box_width=args.box_width, cameras_json=args.cameras_json,
                           heads=args.heads)
    print(f"wrote {res.root} (WILDTRACK layout): {len(res.cameras)} cameras "
          f"({', '.join(res.cameras)}; viewNum in this order), {res.n_frames} frames "
          f"({'linked' if args.symlink else 'copied'}), {res.n_people} annotated people, "
          f"grid {res.grid}, tvec in {res.unit}"
          + (f"; {res.n_outside} heads outside the grid left out" if res.n_outside else ""))
    print(f"read it back with:\n  {res.import_command}")
    return 0
