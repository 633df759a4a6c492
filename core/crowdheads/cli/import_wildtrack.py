"""``crowdheads import-wildtrack DATASET -o scene.toml``: a scene from a WILDTRACK-layout dataset.

Writes the scene file, ``calibration.json`` (the dataset's known cameras) and
``annotations.csv`` next to it, without copying the frames, and prints the import summary
(camera pairing, units, grid, what was done to the world frame).  See
:mod:`crowdheads.datasets.wildtrack`.
"""

from __future__ import annotations

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "import-wildtrack", help="import a WILDTRACK-layout dataset as a scene (known calibration)",
        description="Write a scene file, a calibration.json from the dataset's cameras and an "
                    "annotations CSV (ground positions of the feet, metres) from a dataset in the "
                    "WILDTRACK layout (Image_subsets/, calibrations/, annotations_positions/). "
                    "Frames are read in place.")
    p.add_argument("dataset", help="dataset folder (holds Image_subsets and calibrations)")
    p.add_argument("-o", "--output", required=True, help="scene file to write (.toml); "
                   "calibration.json and annotations.csv are written next to it")
    p.add_argument("--cameras", help="image folder names to use, comma-separated, in scene order "
                   "(default: all)")
    p.add_argument("--reference", help="reference camera (default: the middle one of --cameras)")
    p.add_argument("--unit", choices=("cm", "m"), default=None,
                   help="unit of tvec in the extrinsics files (default cm, WILDTRACK's)")
    p.add_argument("--grid", metavar="ORIGIN_X,ORIGIN_Y,CELL,WIDTH", default=None,
                   help="positionID grid, metres and cells (default -3.0,-9.0,0.025,480, "
                   "WILDTRACK's; write --grid=0,0,0.025,1000 for a negative first number)")
    p.add_argument("--annotation-offset", type=int, default=0,
                   help="image number = annotation file number + this (default 0)")
    p.add_argument("--calibration-names", metavar="NAMES",
                   help="calibration names: FOLDER=NAME,... or a list paired with --cameras "
                   "(default: sorted names paired with sorted image folders)")
    p.add_argument("--intrinsics", metavar="FOLDER",
                   help="intrinsics folder under calibrations/ (default: intrinsic_zero, "
                   "intrinsic or intrinsic_original, the first that exists)")
    p.add_argument("--name", help="scene name (default: the dataset folder name)")
    p.add_argument("--no-box-check", action="store_true",
                   help="import even when the annotated positions project far from the boxes "
                   "(only warn)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..datasets.wildtrack import import_wildtrack

    res = import_wildtrack(args.dataset, args.output, cameras=args.cameras,
                           reference=args.reference, unit=args.unit, grid=args.grid,
                           annotation_offset=args.annotation_offset,
                           calibration_names=args.calibration_names,
                           intrinsics=args.intrinsics, name=args.name,
                           check_boxes=not args.no_box_check)
    print(res.summary)
    return 0
