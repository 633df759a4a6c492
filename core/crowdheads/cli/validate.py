"""``crowdheads validate scene.toml``: check a scene file and print a summary.

Exit code 0 and a summary (cameras, frames, parameters, calibration / annotations files)
when the scene is valid; otherwise the error naming the file and the field, exit code 2.
When the scene names a calibration file that exists, it is loaded and checked against the
scene too (same camera ids and reference, same image sizes).
"""

from __future__ import annotations

import os


__all__ = ["add_parser", "run", "summarize"]


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "validate", help="check a scene file and print a summary",
        description="Check a scene file (fields, intrinsics, frames of every camera) and print "
                    "a summary; exit code 2 with a message naming the field on any mistake.")
    p.add_argument("scene", help="scene file (.toml)")
    p.add_argument("--no-frames", action="store_true",
                   help="check the file only; do not open the frames")
    p.set_defaults(func=run)


def _rel(path, base) -> str:
    try:
        r = os.path.relpath(str(path), str(base))
    except ValueError:  # another drive
        return str(path)
    return str(path) if r.startswith(".." + os.sep + "..") else r


def summarize(scene, rig_status: str | None = None) -> str:
    """Human-readable multi-line summary of a :class:`~crowdheads.config.Scene`."""
    base = scene.directory
    lines = [f"scene {scene.name!r}  ({scene.path})",
             f"reference camera: {scene.reference}",
             f"cameras ({len(scene.cameras)}):"]
    rows = [("id", "frames", "count", "size", "fx", "fy", "cx", "cy", "distortion", "baseline")]
    for c in scene.cameras:
        kind = "glob" if c.is_glob else ("folder" if os.path.isdir(c.frames) else "file")
        rows.append((
            c.id + (" *" if c.id == scene.reference else ""),
            f"{_rel(c.frames, base)} ({kind})",
            "?" if c.n_frames is None else str(c.n_frames),
            "?" if c.size is None else f"{c.size[0]}x{c.size[1]}",
            f"{c.fx:.6g}", f"{c.fy:.6g}", f"{c.cx:.6g}", f"{c.cy:.6g}",
            "none" if c.distortion is None else " ".join(f"{d:.4g}" for d in c.distortion),
            "reference" if c.baseline is None else f"{c.baseline:g} m",
        ))
    widths = [max(len(r[k]) for r in rows) for k in range(len(rows[0]))]
    for r in rows:
        lines.append("  " + "  ".join(s.ljust(w) for s, w in zip(r, widths)).rstrip())
    lines.append("  (* = reference)")
    fr = scene.frames
    if scene.n_frames is not None:
        idx = scene.frame_indices()
        used = f"{len(idx)} of {scene.n_frames} frames used ({idx[0]} .. {idx[-1]}, step {fr.step})"
    else:
        used = "frames not checked"
    lines.append(f"frames: start={fr.start} stop={'end' if fr.stop is None else fr.stop} "
                 f"step={fr.step}: {used}")
    hm = scene.heightmap
    kvu = f"{hm.K_vu_effective:g}" + (" (= K)" if hm.K_vu is None else "")
    lines.append(f"heightmap: h_min={hm.h_min:g} h_max={hm.h_max:g} dh={hm.dh:g} "
                 f"({hm.n_body} body + {hm.n_labels} height labels + {hm.n_guard} guard + unknown) "
                 f"lam={hm.lam:g} K={hm.K:g} "
                 f"K_du={hm.K_du:g} K_vu={kvu} head_length={hm.head_length:g} "
                 f"bp_iterations={hm.bp_iterations}")
    tr = scene.tracking
    from ..detect.tracklets import length_threshold

    lines.append(f"tracking: theta_d={tr.theta_d:g} theta_h={tr.theta_h:g} theta_l={tr.theta_l} "
                 f"max_gap={tr.max_gap} (a kept tracklet has more than "
                 f"{length_threshold(tr.theta_l, tr.max_gap)} detections)")
    if scene.calibration is None:
        lines.append("calibration: none named (crowdheads calibrate writes one)")
    else:
        lines.append(f"calibration: {_rel(scene.calibration, base)} ({rig_status})")
    if scene.annotations is None:
        lines.append("annotations: none")
    else:
        st = "present" if scene.annotations.is_file() else "WARNING: file does not exist"
        lines.append(f"annotations: {_rel(scene.annotations, base)} ({st})")
    return "\n".join(lines)


def run(args) -> int:
    from ..config import load_scene
    from ..rig import check_rig_matches_scene, load_rig

    scene = load_scene(args.scene, check_frames=not args.no_frames)
    status = None
    if scene.calibration is not None:
        if scene.calibration.is_file():
            rig = load_rig(scene.calibration)
            check_rig_matches_scene(rig, scene, scene.calibration)
            status = f"present, source {rig.source!r}, matches the scene"
        else:
            status = "not there yet: crowdheads calibrate writes it"
    from ..evaluate import load_evaluation_settings

    ev = load_evaluation_settings(scene.path)  # [evaluation] is validated there
    print(summarize(scene, status))
    if ev.region is not None or ev.radius is not None:
        region = "default (ground seen by all cameras)" if ev.region is None else \
            f"polygon of {len(ev.region)} points"
        radius = "default" if ev.radius is None else f"{ev.radius:g} m"
        print(f"evaluation: region {region}, radius {radius}")
    print(f"{args.scene}: ok")
    return 0
