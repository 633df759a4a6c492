"""``crowdheads heightmap scene.toml --frame N [--calibration calibration.json] -o out.npy``.

Computes the dense pedestrian height map of one rig frame (paper section 3) and writes

* ``out.npy``: (H, W) float32 heights in metres on the reference pixel grid, NaN = unknown;
* ``out.png``: a preview, the heights through a colour map (OpenCV's JET over the whole label
  range: ``h_min - h_body`` blue, the body band in the cold colours, heads from cyan to
  orange, ``h_max + h_guard`` red) blended over the reference image, unknown pixels showing
  the image.

The calibration defaults to the scene's ``calibration`` field.  ``--lam``, ``--K``,
``--K-du``, ``--K-vu``, ``--iterations``, ``--ground-margin``, ``--h-guard`` and ``--h-body``
override the scene's ``[heightmap]`` values.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

from ..errors import UserError

__all__ = ["add_parser", "run", "preview"]


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "heightmap", help="dense pedestrian height map of one frame (paper section 3)",
        description="Compute the height map of one rig frame (DAISY data cost, height-gradient "
                    "MRF, loopy BP) and write it as .npy (float32 metres, NaN = unknown) with a "
                    ".png preview next to it.")
    p.add_argument("scene", help="scene file (.toml)")
    p.add_argument("--frame", type=int, required=True, metavar="N", help="frame index")
    p.add_argument("--calibration", metavar="CALIBRATION_JSON",
                   help="rig geometry (default: the scene's calibration field)")
    p.add_argument("-o", "--output", required=True, metavar="OUT_NPY", help="output .npy file")
    p.add_argument("--lam", type=float, help="regularisation weight lambda of Eq. (2)")
    p.add_argument("--K", type=float, help="truncation K of Eq. (6), labels")
    p.add_argument("--K-du", dest="K_du", type=float, help="data cost of the unknown label")
    p.add_argument("--K-vu", dest="K_vu", type=float, help="pairwise cost unknown <-> known (default K)")
    p.add_argument("--iterations", type=int, help="maximum loopy-BP iterations")
    p.add_argument("--ground-margin", dest="ground_margin", type=float, metavar="M",
                   help="ground evidence: unknown costs min(K_du, ground cost + M); "
                        "a negative M turns it off")
    p.add_argument("--solver", choices=("bp", "icm", "trws"), default="bp",
                   help="loopy BP (the paper's, default), the ICM baseline (from winner-take-all) "
                        "or TRW-S (sequential, one core: to compare energies)")
    p.add_argument("--h-guard", dest="h_guard", type=float, metavar="M",
                   help="guard band: also label the heights h_max + dh .. h_max + M (0 turns it off)")
    p.add_argument("--h-body", dest="h_body", type=float, metavar="M",
                   help="body band: also label the heights h_min - M .. h_min - dh (0 turns it off)")
    p.add_argument("--fine-weight", dest="fine_weight", type=float, metavar="W",
                   help="two-scale data term: cost = (1 - W) DAISY + W finer DAISY (default "
                        "0.5; 0: the paper's single descriptor)")
    p.add_argument("--occlusion-margin", dest="occlusion_margin", type=float, metavar="T",
                   help="a height costs min(mean, min + T) over the neighbours (default 0.1; "
                        "negative: the mean, the paper's)")
    p.add_argument("--support-gamma", dest="support_gamma", type=float, metavar="G",
                   help="adaptive support weights: each DAISY histogram weighs exp(-colour "
                        "difference to the centre / G) (default 3); 0: the plain mean, the paper's")
    add_contrast_options(p)
    p.set_defaults(func=run)


def add_contrast_options(p) -> None:
    """``--contrast-sigma`` and ``--K-min`` (the contrast-sensitive truncation), for
    ``crowdheads heightmap`` and ``crowdheads detect``."""
    p.add_argument("--contrast-sigma", dest="contrast_sigma", type=float, metavar="S",
                   help="contrast-sensitive truncation: an edge truncates at max(K_min, "
                        "K exp(-Lab colour difference / S)); default 0: K on every edge, the "
                        "paper's (6 with --K-vu 0.8: more complete height maps, more false heads)")
    p.add_argument("--K-min", dest="K_min", type=float, metavar="K",
                   help="floor of the contrast-sensitive truncation, labels (default 0.5)")


def preview(reference: np.ndarray, heights: np.ndarray, h_min: float, h_max: float,
            alpha: float = 0.6) -> np.ndarray:
    """(H, W, 3) uint8 BGR preview: JET colour map of the heights over the reference image.

    Parameters
    ----------
    reference : (H, W, 3) uint8 RGB
    heights : (H, W) float32, NaN = unknown (shown as the image only)
    h_min, h_max : float
        Colour-map range, metres.
    alpha : float
        Opacity of the colour map on known pixels.
    """
    import cv2

    base = cv2.cvtColor(np.ascontiguousarray(reference[..., :3]), cv2.COLOR_RGB2BGR)
    known = np.isfinite(heights)
    t = np.clip((np.nan_to_num(heights, nan=h_min) - h_min) / max(h_max - h_min, 1e-9), 0, 1)
    cmap = cv2.applyColorMap((t * 255).astype(np.uint8), cv2.COLORMAP_JET)
    out = base.copy()
    out[known] = (alpha * cmap[known] + (1 - alpha) * base[known]).astype(np.uint8)
    return out


def run(args) -> int:
    import cv2

    from ..config import load_scene
    from ..frames import read_rig_frame
    from ..heightmap import HeightMapper
    from ..io import atomic_save_npy, atomic_write_bytes
    from ..rig import load_rig

    scene = load_scene(args.scene)
    cal = Path(args.calibration) if args.calibration else scene.calibration
    if cal is None:
        raise UserError(f"{scene.path}: no calibration: give --calibration calibration.json or set "
                        f"the scene's calibration field; to make one from known cameras run "
                        f"`crowdheads calibrate {args.scene} --known gt/cameras.json -o calibration.json`")
    if not Path(cal).exists():
        raise UserError(f"{cal}: calibration file not found; run `crowdheads calibrate {args.scene} "
                        f"--known gt/cameras.json -o {cal}` (or without --known to infer it from "
                        f"the videos)")
    rig = load_rig(cal)
    if rig.reference != scene.reference:
        raise UserError(f"{cal}: reference camera {rig.reference!r} differs from the scene's "
                        f"{scene.reference!r} ({scene.path})")
    missing = [c for c in scene.camera_ids if c not in rig.cameras]
    if missing:
        raise UserError(f"{cal}: no geometry for camera(s) {', '.join(missing)} of {scene.path}; "
                        f"recalibrate")
    n = scene.n_frames
    if args.frame < 0 or (n is not None and args.frame >= n):
        raise UserError(f"--frame {args.frame}: expected 0 <= N < {n} (frames of {scene.path})")
    over = {k: getattr(args, k) for k in ("lam", "K", "K_du", "K_vu", "iterations", "ground_margin",
                                          "h_guard", "h_body", "fine_weight", "occlusion_margin",
                                          "support_gamma", "contrast_sigma", "K_min")
            if getattr(args, k) is not None}
    if "iterations" in over:
        over["bp_iterations"] = over.pop("iterations")
    try:
        params = dataclasses.replace(scene.heightmap, **over)
    except ValueError as e:
        field = str(getattr(e, "field", "") or str(e).split(":")[0]).split(".")[-1]
        option = "--iterations" if field == "bp_iterations" else f"--{field.replace('_', '-')}"
        raise UserError(f"{option}: {e}") from None
    out = Path(args.output)
    if out.suffix != ".npy":
        raise UserError(f"-o {out}: expected a .npy file name")
    images = read_rig_frame(scene, args.frame)
    ref_img = images[scene.reference]
    cam = rig.ref.camera
    if cam.width and cam.height and (cam.width, cam.height) != (ref_img.shape[1], ref_img.shape[0]):
        raise UserError(f"{cal}: reference camera is {cam.width}x{cam.height} but frame "
                        f"{args.frame} of {scene.reference!r} is {ref_img.shape[1]}x{ref_img.shape[0]}")
    t0 = time.perf_counter()
    res = HeightMapper(rig, params, cache_frames=1).solve(args.frame, images, solver=args.solver)
    dt = time.perf_counter() - t0
    atomic_save_npy(out, res.heights.astype(np.float32))
    png = out.with_suffix(".png")
    ok, buf = cv2.imencode(".png", preview(ref_img, res.heights, params.h_floor,
                                           float(params.heights[-1])))
    if not ok:  # pragma: no cover
        raise UserError(f"{png}: could not encode the preview")
    try:
        atomic_write_bytes(png, buf.tobytes())
    except OSError:     # a full disk: no height map without its preview
        out.unlink(missing_ok=True)
        raise
    known = np.isfinite(res.heights)
    t = res.timings
    print(f"wrote {out} and {png}: {res.heights.shape[1]}x{res.heights.shape[0]}, "
          f"{100 * known.mean():.1f}% of pixels with a height "
          f"({np.nanmin(res.heights) if known.any() else float('nan'):.3f}.."
          f"{np.nanmax(res.heights) if known.any() else float('nan'):.3f} m)")
    name = {"bp": "BP", "icm": "ICM", "trws": "TRW-S"}[args.solver]
    print(f"  {res.iterations} {name} iterations ({'converged' if res.converged else 'max reached'}), "
          f"energy {res.energies[0]:.1f} -> {res.energy:.1f}; descriptors {t['descriptors']:.2f} s, "
          f"cost volume {t['cost']:.2f} s, {name} {t['bp']:.2f} s, total {dt:.2f} s", file=sys.stderr)
    return 0
