"""``crowdheads calibrate scene.toml [--known cameras.json] [-o calibration.json]``.

Writes ``calibration.json`` (:mod:`crowdheads.rig`).  Two methods:

* ``--known cameras.json``: the geometry is given (the format of the synthetic
  ``gt/cameras.json``, :func:`crowdheads.rig.load_cameras_json`); ``v, l, alpha, F, H0``
  are derived from the cameras (:func:`calibrate_known`);
* without ``--known``: inference from the videos (paper section 2,
  :func:`crowdheads.calibration.calibrate_from_video`).

The output defaults to the scene's ``calibration`` field, else ``calibration.json`` next
to the scene file.

A calibration from video carries its quality figures (``diagnostics.quality``,
:mod:`crowdheads.calibration.quality`); when one is beyond its documented limit the command
exits 2 with one message naming the weakest link and what to try, and writes nothing unless
``--force`` is given.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from ..errors import UserError

__all__ = ["add_parser", "run", "calibrate_known", "calibrate_from_video", "K_TOLERANCE"]

K_TOLERANCE = 0.01  # relative difference of K (to fx) above which a warning is printed


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "calibrate", help="write calibration.json (from known cameras, or inferred from video)",
        description="Write the rig geometry file calibration.json for a scene.  With --known, "
                    "from known cameras (cameras.json); without it, inferred from the videos "
                    "(paper section 2).")
    p.add_argument("scene", help="scene file (.toml)")
    p.add_argument("--known", metavar="CAMERAS_JSON",
                   help="known cameras (format of the synthetic gt/cameras.json)")
    p.add_argument("-o", "--output", metavar="CALIBRATION_JSON",
                   help="output file (default: the scene's calibration field, else "
                        "calibration.json next to the scene file)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the output file even if it is not a crowdheads calibration "
                        "(without it, only a calibration.json is replaced)")
    p.add_argument("--force", action="store_true",
                   help="write a calibration from video even when its quality figures are beyond "
                        "their limits (diagnostics.quality; without it the command exits 2 and "
                        "writes nothing)")
    p.set_defaults(func=run)


def _k_difference(K_file: np.ndarray, K_scene: np.ndarray) -> float:
    """Largest difference of fx, skew, cx, fy, cy relative to the scene's focal length."""
    d = np.abs(np.asarray(K_file)[:2] - np.asarray(K_scene)[:2])
    return float(d.max() / max(K_scene[0, 0], K_scene[1, 1]))


def calibrate_known(scene, cameras_file) -> tuple:
    """Rig from known cameras.

    Parameters
    ----------
    scene : crowdheads.config.Scene
        Loaded with ``check_frames=True`` so that the image sizes can be compared.
    cameras_file : path
        A ``cameras.json``; it must contain every camera id of the scene (extra cameras
        are ignored with a warning).  Its ``K`` is used (the frames are undistorted with the
        scene's K, so both should agree: a difference above ``K_TOLERANCE`` of the focal
        length gives a warning).

    Returns
    -------
    rig : crowdheads.rig.Rig
        ``source="known"``, reference = the scene's, cameras in scene order; diagnostics
        ``{"method": "known", "cameras_file", "scene_file", "baselines": {id: {"cameras_m",
        "laser_m"}}, "warnings"}``.
    warnings : list of str

    Raises
    ------
    UserError
        Missing camera ids or image sizes that differ from the frames.
    crowdheads.rig.RigFileError
        A malformed ``cameras.json``.
    """
    from ..camera import Camera
    from ..rig import load_cameras_json, rig_from_cameras

    cameras_file = Path(cameras_file)
    cams, ref_file = load_cameras_json(cameras_file)
    missing = [c.id for c in scene.cameras if c.id not in cams]
    if missing:
        raise UserError(f"{cameras_file}: no camera {', '.join(map(repr, missing))} (the scene "
                        f"{scene.path} has cameras {', '.join(scene.camera_ids)}; the file has "
                        f"{', '.join(cams)})")
    warnings = []
    extra = [cid for cid in cams if cid not in scene.camera_ids]
    if extra:
        warnings.append(f"{cameras_file}: cameras {', '.join(extra)} are not in the scene; ignored")
    if ref_file is not None and ref_file != scene.reference:
        warnings.append(f"{cameras_file}: names reference {ref_file!r}; the scene's reference "
                        f"{scene.reference!r} is used")
    chosen = {}
    for c in scene.cameras:
        cam = cams[c.id]
        if c.size is not None:
            if cam.width and cam.height and (cam.width, cam.height) != tuple(c.size):
                raise UserError(f"{cameras_file}: cameras.{c.id} is {cam.width}x{cam.height} but "
                                f"the frames of camera {c.id!r} in {scene.path} are "
                                f"{c.size[0]}x{c.size[1]}")
            if not (cam.width and cam.height):
                cam = Camera(cam.K, cam.R, cam.t, c.size[0], c.size[1], c.id)
        dk = _k_difference(cam.K, c.K)
        if dk > K_TOLERANCE:
            warnings.append(f"camera {c.id!r}: K of {cameras_file.name} differs from the scene's "
                            f"intrinsics by {100 * dk:.1f}% of the focal length (fx {cam.K[0, 0]:g} "
                            f"vs {c.fx:g}, cx {cam.K[0, 2]:g} vs {c.cx:g}); {cameras_file.name}'s K "
                            f"is used")
        chosen[c.id] = cam
    ref_c = chosen[scene.reference].center
    baselines = {}
    for c in scene.neighbours:
        baselines[c.id] = {"cameras_m": float(np.linalg.norm(chosen[c.id].center - ref_c)),
                           "laser_m": c.baseline}
    diag = {"method": "known", "cameras_file": str(cameras_file), "scene_file": str(scene.path),
            "baselines": baselines, "warnings": list(warnings)}
    rig = rig_from_cameras(chosen, reference=scene.reference, source="known", diagnostics=diag)
    for cid, g in rig.cameras.items():
        z = float(g.camera.center[2])
        if not (z > 0 and np.all(np.isfinite(g.v)) and np.all(np.isfinite(g.l))
                and np.isfinite(g.alpha) and g.alpha > 0):
            raise UserError(f"{cameras_file}: camera {cid!r} is not above the ground plane z = 0 "
                            f"(camera centre height {z:g} m, alpha {g.alpha:g}); check R and t "
                            f"(world to camera, metres, world z up)")
    return rig, warnings


def calibrate_from_video(scene, **options) -> tuple:
    """Infer the rig from the videos (paper section 2, :mod:`crowdheads.calibration`).

    ``options`` are fields of :class:`crowdheads.calibration.CalibrationOptions` (and
    ``progress``); returns ``(rig, warnings)`` like :func:`calibrate_known`.
    """
    from ..calibration import calibrate_from_video as _from_video

    rig = _from_video(scene, **options)
    return rig, list(rig.diagnostics.get("warnings", []))


def _from_video_with_progress(scene, enabled: bool = True) -> tuple:
    """:func:`calibrate_from_video` with a tqdm bar on stderr (one bar, the current step in its label)."""
    from tqdm import tqdm

    with tqdm(total=100, desc="calibrate", unit="%", file=sys.stderr, disable=not enabled,
              bar_format="{desc} {percentage:3.0f}%|{bar}| {elapsed}<{remaining}") as bar:
        # share of the total time per step (measured: matching is ~80 % of a 60-frame run)
        weights = {"matches": 55, "vanishing": 2, "ground_views": 4, "pose": 3, "guided": 25,
                   "bundle": 6, "ground": 2, "alpha": 2, "world": 1}
        order = list(weights)

        def progress(step: str, fraction: float) -> None:
            i = order.index(step) if step in order else len(order) - 1
            done = sum(weights[k] for k in order[:i]) + weights[order[i]] * max(0.0, min(1.0, fraction))
            bar.set_description(f"calibrate [{step}]", refresh=False)
            bar.n = max(bar.n, min(99.0, done))
            bar.refresh()

        rig, warnings = calibrate_from_video(scene, progress=progress)
        bar.n = 100
        bar.refresh()
    return rig, warnings


def _summary(rig, scene, out) -> str:
    lines = [f"wrote {out} (source {rig.source!r}, reference {rig.reference!r}, "
             f"{len(rig.cameras)} cameras)"]
    base = rig.diagnostics.get("baselines", {})
    for j in rig.neighbours:
        b = base.get(j, {})
        cm, lm = b.get("cameras_m"), b.get("laser_m")
        diff = f"  ({100 * (cm - lm) / lm:+.2f}%)" if cm is not None and lm else ""
        lines.append(f"  {rig.reference} -> {j}: baseline from cameras {cm:.4f} m, "
                     f"laser (scene) {lm:g} m{diff}")
    for cid, g in rig.cameras.items():
        lines.append(f"  {cid}: camera height {g.camera.center[2]:.3f} m, alpha {g.alpha:.6g}")
    return "\n".join(lines)


def check_replaceable(out: Path, overwrite: bool = False) -> None:
    """Refuse to replace ``out`` unless it is missing or a crowdheads calibration (or
    ``overwrite``): a default output taken from the scene's ``calibration`` field may name a
    ``cameras.json`` or any other file.

    Raises
    ------
    UserError
        ``out`` holds something else; the message says how to go on.
    """
    import json

    from ..rig import FORMAT

    if overwrite or not out.is_file():
        return
    try:
        fmt = json.loads(out.read_text(encoding="utf-8")).get("format")
    except (OSError, ValueError, AttributeError):
        fmt = None
    if fmt != FORMAT:
        what = f"a {fmt!r} file" if isinstance(fmt, str) else "not a crowdheads calibration"
        raise UserError(f"{out}: exists and is {what}; not replaced: give -o another path, or "
                        f"--overwrite to replace it")


def run(args) -> int:
    from ..config import load_scene
    from ..rig import save_rig

    scene = load_scene(args.scene)
    if args.output == "":
        raise UserError("-o '': expected a file name")
    out = Path(args.output) if args.output else (scene.calibration or
                                                 scene.directory / "calibration.json")
    check_replaceable(out, getattr(args, "overwrite", False))
    if args.known:
        rig, warnings = calibrate_known(scene, args.known)
    else:
        rig, warnings = _from_video_with_progress(scene, enabled=not getattr(args, "no_progress", False))
    for w in warnings:
        print(f"warning: {w}", file=sys.stderr)
    if not args.known:
        from ..calibration.quality import check

        q = rig.diagnostics.get("quality", {})
        if not getattr(args, "force", False):
            check(rig)
        elif not q.get("ok", True):
            print(f"warning: quality figures beyond their limits, written because of --force: "
                  f"{q['weakest']['message']}", file=sys.stderr)
    save_rig(rig, out)
    print(_summary(rig, scene, out))
    return 0
