"""``crowdheads evaluate detections.csv annotations.csv``: precision, recall, MODA, MODP.

Prints the overall table (``--per-frame`` adds a row per frame) and writes it as CSV (per-
frame rows and the overall row ``frame = all``), by default next to the detections as
``evaluation.csv``.  The evaluation region is the scene's ``[evaluation] region`` or the
ground seen by every camera of the calibration (from ``--scene`` / ``--calibration``, or the
``run.json`` next to the detections); annotations outside it are ignored and counted.
"""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import UserError

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "evaluate", help="score detections against annotations (precision, recall, MODA, MODP)",
        description="One-to-one (Hungarian) matching of detections to annotations within a radius, "
                    "per frame; precision, recall, F1, MODA, MODP per frame and overall.")
    p.add_argument("detections", help="detections CSV (crowdheads detect's detections.csv)")
    p.add_argument("annotations", help="annotations CSV (frame and x, y and/or u, v); a synthetic "
                                       "scene's gt/heads.csv works")
    p.add_argument("--radius", type=float, help="matching radius: metres on the ground (default 0.5, or "
                                                "the scene's [evaluation] radius), pixels with --space image")
    p.add_argument("--space", choices=("ground", "image"), default="ground",
                   help="match ground positions x, y (default) or reference-image positions u, v")
    p.add_argument("--scene", help="scene file: its [evaluation] region / radius and calibration")
    p.add_argument("--calibration", metavar="JSON", help="calibration for the default region")
    p.add_argument("--frames", metavar="A:B[:S]",
                   help="frames to evaluate (default: the annotated frames that were processed)")
    p.add_argument("--from-image", action="store_true",
                   help="place the annotations on the ground from their reference-image position "
                        "u, v (at their height z, else the middle of [h_min, h_max]) with the "
                        "calibration, ignoring their x, y: for a calibration inferred from the "
                        "videos, whose world frame is its own")
    p.add_argument("--no-region", action="store_true", help="count every annotation")
    p.add_argument("--per-frame", action="store_true", help="print a row per frame too")
    p.add_argument("-o", "--output", metavar="CSV", help="report CSV (default: evaluation.csv next to "
                                                          "the detections)")
    p.set_defaults(func=run)


def _run_json(det_path: Path) -> dict | None:
    p = det_path.parent / "run.json"
    if not p.is_file():
        return None
    try:
        d = json.loads(p.read_text())
    except ValueError:
        return None
    return d if isinstance(d, dict) and d.get("format") == "crowdheads-run" else None


def annotations_from_image(ann, rig, source) -> tuple:
    """Annotations re-placed from their reference-image ``u, v``: ``x, y`` dropped (refilled later).

    Rows whose ``u, v`` is missing or outside the reference image are dropped (an annotator
    clicking on the reference view could not have made them); returns ``(annotations, note)``.
    """
    import numpy as np

    if rig is None:
        raise UserError("--from-image needs the calibration (--calibration or --scene)")
    if not {"u", "v"} <= set(ann.columns):
        raise UserError(f"{source}: --from-image needs the columns u, v (reference-image pixels)")
    cam = rig.ref.camera
    u, v = ann["u"].to_numpy(float), ann["v"].to_numpy(float)
    ok = np.isfinite(u) & np.isfinite(v)
    if cam.width and cam.height:
        ok &= (u >= -0.5) & (u <= cam.width - 0.5) & (v >= -0.5) & (v <= cam.height - 0.5)
    dropped = int((~ok).sum())
    ann = ann.loc[ok].drop(columns=[c for c in ("x", "y") if c in ann.columns]).reset_index(drop=True)
    note = (f"annotations placed on the ground from u, v with {rig.source!r} calibration; "
            f"{dropped} rows outside the reference image dropped")
    return ann, note


def run(args) -> int:
    import numpy as np

    from ..evaluate import evaluate, evaluation_region, format_report, load_annotations, load_detections
    from ..io import atomic_write_csv
    from ..pipeline import load_calibration, prepare_annotations, processed_frames

    det_path = Path(args.detections)
    det = load_detections(det_path)
    ann = load_annotations(args.annotations)
    meta = _run_json(det_path)
    scene_path = args.scene or (meta or {}).get("scene")
    if scene_path and not Path(scene_path).is_file():
        if args.scene:
            raise UserError(f"{scene_path}: scene file not found")
        scene_path = None
    scene = None
    if scene_path:
        from ..config import load_scene

        scene = load_scene(scene_path, check_frames=False)
    cal = args.calibration or (scene.calibration if scene is not None and scene.calibration
                               and Path(scene.calibration).is_file() else None) or \
        ((meta or {}).get("calibration") if (meta or {}).get("calibration") and
         Path(meta["calibration"]).is_file() else None)
    rig = load_calibration(cal, scene.reference if scene else None) if cal else None
    h_max = scene.heightmap.h_max if scene is not None else 2.0
    h_mid = scene.heightmap.h_mid if scene is not None else 1.7

    if args.no_region:
        region, source = None, "none (--no-region)"
    else:
        region, source = evaluation_region(scene_path, rig, h_max)
    radius = args.radius
    if radius is None and scene_path:
        from ..evaluate import load_evaluation_settings

        radius = load_evaluation_settings(scene_path).radius
    if radius is None:
        if args.space == "image":
            raise UserError("--space image needs --radius in pixels")
        radius = 0.5
    note_img = ""
    if args.from_image:
        ann, note_img = annotations_from_image(ann, rig, args.annotations)
    ann = prepare_annotations(ann, rig, h_mid, args.space, need_ground=region is not None)

    frames, note = None, ""
    annotated = np.unique(ann["frame"].to_numpy())
    if args.frames:
        from ..config import FrameRange

        fr = FrameRange.parse(args.frames)
        last = max(annotated.max(initial=0), det["frame"].max() if len(det) else 0)
        stop = fr.stop if fr.stop is not None else int(last) + 1
        frames = list(range(fr.start, stop, fr.step))
    elif meta is not None and processed_frames(meta) is not None:
        processed = set(processed_frames(meta))
        frames = sorted(int(a) for a in annotated if int(a) in processed)
        skipped = len(annotated) - len(frames)
        if skipped:
            note = f"{skipped} annotated frames were not processed by this run and are not evaluated"
    ev = evaluate(det, ann, radius=radius, region=region, space=args.space, frames=frames)
    unit = "m" if args.space == "ground" else "px"
    print(f"detections:  {det_path} ({len(det)} rows)")
    print(f"annotations: {args.annotations} ({len(ann)} rows)")
    print(f"matching:    one-to-one within {radius:g} {unit} ({args.space}); frames evaluated: "
          f"{len(ev.per_frame)}")
    print(f"region:      {source}")
    o = ev.overall
    print(f"ignored:     {o['ignored_gt']} annotations and {o['ignored_det']} detections outside the region")
    for n in (note_img, note):
        if n:
            print(f"note:        {n}")
    print()
    print(format_report(ev, per_frame=args.per_frame))
    out = Path(args.output) if args.output else det_path.parent / "evaluation.csv"
    atomic_write_csv(out, ev.table())
    print(f"\nwrote {out}")
    return 0
