"""Write a synthetic scene folder: frames, the user's scene file, and the ground truth apart.

Layout of ``DIR``::

    scene.toml                    the scene file, exactly as a user writes one (no ground truth)
    frames/<camera id>/NNNNNN.png 8-bit RGB frames, NNNNNN = zero-padded frame index
    gt/cameras.json               true cameras (crowdheads.rig.save_cameras_json format)
    gt/heads.csv                  frame, person_id, x, y, z (head top, metres), u, v (head top
                                  in the reference image, pixels; what an annotator clicks),
                                  n_views, views
    gt/people.csv                 frame, person_id, x, y (body axis on the ground), height,
                                  heading, vx, vy, standing, transit
    gt/height/NNNNNN.npy          reference view: float32 height (m) of the person surface seen
                                  at each pixel centre, NaN where no person
    gt/person_id/NNNNNN.npy       reference view: int32 person id, -1 where no person
    gt/world.json                 preset, seed, fps, walls, transit zone, camera responses, ...

``views`` in ``heads.csv`` lists (``;``-joined) the cameras in which the head top is inside
the image and not occluded (the ray to it first meets that person's head, within 2 cm);
it is empty when no camera sees it.  The laser baselines of ``scene.toml`` are the true
camera distances plus a seeded error of 0.5-1.5 cm (either sign).
"""

from __future__ import annotations

import json
import dataclasses
import re
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from ..errors import UserError
from ..io import atomic_save_npy, atomic_write_bytes, atomic_write_csv, atomic_write_json, atomic_write_text
from ..rig import save_cameras_json
from .render import camera_response, frame_geometry, render_view
from .rigs import CAMERA_IDS, baselines, make_rig, pitch_deg
from .world import PRESETS, World, make_world, people_state

__all__ = ["render_scene", "scene_toml", "sample_config_text", "overlap_area", "parse_size",
           "measured_baselines", "GENERATOR"]

GENERATOR = "crowdheads synth"

def _toml_value(v) -> str:
    """A TOML literal of a parameter value (``true`` / ``false`` for booleans)."""
    return str(v).lower() if isinstance(v, bool) else repr(v)


def _parameter_tables() -> str:
    """``[heightmap]`` and ``[tracking]`` with the library's defaults (one source of truth)."""
    from ..config import HeightmapParams, TrackingParams

    hm, tr = HeightmapParams(), TrackingParams()
    lines = ["[heightmap]                     # crowdheads defaults"]
    lines += [f"{f.name} = {getattr(hm, f.name)!r}" for f in dataclasses.fields(hm)
              if getattr(hm, f.name) is not None]
    lines += ["", "[tracking]                      # paper defaults (theta_*), crowdheads' gap bridging"]
    # min_refs (every-reference detection, the default) is left to its
    # default 2, as in the scene files written before it existed
    lines += [f"{f.name} = {_toml_value(getattr(tr, f.name))}" for f in dataclasses.fields(tr)
              if f.name != "min_refs"]
    return "\n".join(lines) + "\n"



def parse_size(text: str) -> tuple[int, int]:
    """``"960x540"`` -> ``(960, 540)``; raises UserError with the expected form."""
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", str(text))
    if not m:
        raise UserError(f"--size: expected WIDTHxHEIGHT such as 960x540, got {text!r}")
    w, h = int(m.group(1)), int(m.group(2))
    if not (32 <= w <= 8192 and 32 <= h <= 8192):
        raise UserError(f"--size: width and height must be within 32..8192 pixels, got {w}x{h}")
    return w, h


def measured_baselines(cameras: dict, reference: str, seed: int) -> dict:
    """True baselines plus a seeded 'laser' error of 0.5-1.5 cm of random sign, metres."""
    rng = np.random.default_rng([int(seed), 13])
    out = {}
    for cid, b in baselines(cameras, reference).items():
        err = rng.uniform(0.005, 0.015) * (1 if rng.random() < 0.5 else -1)
        out[cid] = b + err
    return out


def scene_toml(cameras: dict, reference: str, measured: dict, name: str, comment: str = "",
               frames_prefix: str = "", distortion: dict | None = None) -> str:
    """The scene file text (format of ``sample_configs/real_rig_template.toml``).

    ``frames_prefix`` is put before ``frames/<camera id>`` (a folder relative to the file);
    cameras are written in the order of ``cameras``, with ``distortion = [k1, k2, p1, p2, k3]``
    for those ``distortion`` gives.
    """
    lines = ["# crowdheads scene file (format version 1), written by `crowdheads synth`."]
    for c in comment.splitlines():
        lines.append(f"# {c}" if c else "#")
    lines += ["", "[scene]", "version = 1", f'name = "{name}"', f'reference = "{reference}"', "",
              "[frames]", "start = 0", "step = 1", ""]
    for cid in (CAMERA_IDS if set(cameras) == set(CAMERA_IDS) else list(cameras)):
        cam = cameras[cid]
        K = cam.K
        lines += ["[[camera]]", f'id = "{cid}"', f'frames = "{frames_prefix}frames/{cid}"',
                  f"fx = {K[0, 0]:.4f}", f"fy = {K[1, 1]:.4f}", f"cx = {K[0, 2]:.4f}", f"cy = {K[1, 2]:.4f}"]
        d = (distortion or {}).get(cid)
        if d is not None:
            lines.append("distortion = [" + ", ".join(f"{float(v):.6f}" for v in d) + "]   # k1 k2 p1 p2 k3 (OpenCV)")
        if cid != reference:
            lines.append(f"baseline = {measured[cid]:.4f}              # laser-measured distance to the reference, metres")
        lines.append("")
    return "\n".join(lines) + "\n" + _parameter_tables()


PRESET_DOC = {
    "sparse": """\
Preset 'sparse': 13 walkers + 2 standing people (15 in all) in the plaza.""",
    "dense": """\
Preset 'dense': 28 walkers + 6 standing people, plus a transit band 4 m wide (y = 1..5 m)
crossing the plaza between doors in the two side walls at 2.4 people/m2, all moving
together in one direction at 0.95-1.2 m/s (242 people; about 276 in all).  A 4 m x 6 m
transit zone inside the band (gt/world.json: transit_zone) holds >= 2 people/m2.""",
}

_COMMON_DOC = """\
Common to both presets (crowdheads.synth):
  world      metres, z up, ground z = 0; plaza centred on the origin, closed by three
             facades with windows: back wall y = 12 (x -14..14, 8.5 m high), side walls
             x = -12 and x = 12 (y -6..12, 8 and 9 m high), perpendicular to it.
  people     heights uniform 1.50-1.95 m; walkers 0.8-1.5 m/s towards random way points
             (turns <= 60 deg/s, >= 0.55 m apart); standing people turn slowly.
  motion     10 frames per second (8-15 cm per frame for a walker).
  rig        cameras 'left', 'center' (reference), 'right' on an arc ~18 m from the area
             centre, 5.6-6.8 m high, pitched 18-23 deg down, neighbours turned ~30 deg:
             baselines ~9-10 m; 340-390 m2 of ground seen by all three; fx ~ 0.85 * width.
  cameras    per camera gain 0.8-1.2, gamma 0.85-1.15, colour balance 0.9-1.1 per channel,
             sensor noise sigma 2 grey levels; views rendered independently (ray casting).
  baselines  true distance + a seeded 'laser' error of 0.5-1.5 cm."""


def sample_config_text(preset: str, seed: int = 0, size=(960, 540), frames: int = 50) -> str:
    """Text of ``sample_configs/synthetic_<preset>.toml``: the scene file of a rendered scene
    (frames under ``synthetic_<preset>/``) with the preset documented in its header."""
    cameras, ref = make_rig(size, seed)
    measured = measured_baselines(cameras, ref, seed)
    folder = f"synthetic_{preset}"
    W, H = size
    comment = (f"The scene file of the synthetic scene made by (run from sample_configs/):\n"
               f"    crowdheads synth --preset {preset} --frames {frames} --seed {seed} --size {W}x{H} --out {folder}\n"
               f"that command writes the frames and the ground truth (gt/) into {folder}/, and an identical\n"
               f"scene file {folder}/scene.toml whose frame paths are relative to that folder instead.\n"
               f"The intrinsics and baselines below are exactly those of seed {seed} at {W}x{H}.\n\n"
               + PRESET_DOC[preset] + "\n\n" + _COMMON_DOC)
    return scene_toml(cameras, ref, measured, f"synthetic-{preset}-seed{seed}", comment, frames_prefix=f"{folder}/")


def overlap_area(cameras: dict, world: World, step: float = 0.1) -> float:
    """Ground area (m2) inside the plaza seen by every camera (ignoring people)."""
    xs = np.arange(-12.0 + step / 2, 12.0, step)
    ys = np.arange(-20.0 + step / 2, 12.0, step)
    X, Y = np.meshgrid(xs, ys)
    P = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    ok = np.ones(len(P), bool)
    for cam in cameras.values():
        uv = cam.project(P)
        ok &= ((cam.depth(P) > 0) & (uv[:, 0] >= -0.5) & (uv[:, 0] <= cam.width - 0.5)
               & (uv[:, 1] >= -0.5) & (uv[:, 1] <= cam.height - 0.5))
    return float(ok.sum() * step * step)


def _encode_png(rgb: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(rgb[:, :, ::-1]), [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:  # pragma: no cover
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()


def _prepare_out(out: Path, overwrite: bool) -> None:
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: exists and is not a folder")
    if out.exists() and any(out.iterdir()):
        info = out / "gt" / "world.json"
        ours = False
        if info.is_file():
            try:
                ours = json.loads(info.read_text()).get("generator") == GENERATOR
            except (OSError, ValueError):
                ours = False
        if not overwrite:
            raise UserError(f"--out {out}: folder is not empty; choose a new folder"
                            + (" or pass --overwrite to replace this synthetic scene" if ours else ""))
        if not ours:
            raise UserError(f"--out {out}: folder is not empty and was not written by `crowdheads synth` "
                            "(no gt/world.json); refusing to overwrite it")
        # remove only what a previous run wrote, so no stale frame survives
        for pat in ["frames/*/[0-9][0-9][0-9][0-9][0-9][0-9].png", "frames/*/[0-9][0-9][0-9][0-9][0-9][0-9].jpg",
                    "gt/height/[0-9]*.npy", "gt/person_id/[0-9]*.npy"]:
            for f in out.glob(pat):
                f.unlink()
    out.mkdir(parents=True, exist_ok=True)


def render_scene(preset: str, frames: int, seed: int = 0, size=(960, 540), out="synthetic",
                 progress: bool = True, overwrite: bool = False) -> dict:
    """Render a three-view synthetic scene with ground truth into ``out``.

    Parameters
    ----------
    preset : {"sparse", "dense"}
    frames : int
        Number of frames (>= 1), at ``FPS`` = 10 frames per second.
    seed : int
        Same seed -> identical files (byte for byte).
    size : (int, int)
        Image ``(width, height)``.
    out : path
        Output folder (created; must be empty, or a previous synthetic scene with ``overwrite``).
    progress : bool
        Show a tqdm progress bar on stderr.
    overwrite : bool
        Replace a scene previously written by this function.

    Returns
    -------
    dict
        Summary: paths, counts, people per frame, timings (see the keys).
    """
    if preset not in PRESETS and preset != "random":
        raise UserError(f"--preset: expected one of {', '.join(sorted(PRESETS) + ['random'])}, got {preset!r}")
    try:
        frames = int(frames)
    except (TypeError, ValueError):
        raise UserError(f"--frames: expected a positive integer, got {frames!r}") from None
    if frames < 1:
        raise UserError(f"--frames: expected a positive integer, got {frames}")
    W, H = (parse_size(size) if isinstance(size, str) else (int(size[0]), int(size[1])))
    if not (32 <= W <= 8192 and 32 <= H <= 8192):
        raise UserError(f"--size: width and height must be within 32..8192 pixels, got {W}x{H}")
    out = Path(out)
    _prepare_out(out, overwrite)
    t_start = time.perf_counter()

    if preset == "random":
        from .randomize import make_random_scene

        drawn = make_random_scene(seed, (W, H), n_frames=frames)
        cameras, ref, world = drawn.cameras, drawn.reference, drawn.world
        cam_ids = list(cameras)
        distortion, responses, jpeg = drawn.distortion, drawn.response, drawn.jpeg
        area = drawn.record["overlap_area_m2"]
    else:
        cameras, ref = make_rig((W, H), seed)
        world = make_world(preset, seed, n_frames=frames)
        cam_ids = list(CAMERA_IDS)
        distortion, jpeg = {}, {}
        responses = {cid: camera_response(seed, k) for k, cid in enumerate(CAMERA_IDS)}
        area = overlap_area(cameras, world)
    measured = measured_baselines(cameras, ref, seed)
    name = f"synthetic-{preset}-seed{seed}"
    comment = (f"preset {preset}, seed {seed}, {W}x{H}, {frames} frames at {world.fps:g} fps.\n"
               "Ground truth is in gt/ beside this file; the pipeline never reads it.")
    atomic_write_text(out / "scene.toml", scene_toml(cameras, ref, measured, name, comment, distortion=distortion))
    save_cameras_json(cameras, out / "gt" / "cameras.json", reference=ref)
    info = {
        "generator": GENERATOR, "preset": preset, "seed": int(seed), "frames": frames, "fps": world.fps,
        "size": [W, H], "reference": ref, "camera_ids": cam_ids,
        "baselines_true": baselines(cameras, ref), "baselines_scene_toml": measured,
        "pitch_deg": {cid: pitch_deg(c) for cid, c in cameras.items()},
        "camera_height_m": {cid: float(c.center[2]) for cid, c in cameras.items()},
        "camera_response": {cid: {"gain": r["gain"], "gamma": r["gamma"], "balance": list(map(float, r["balance"])),
                                  "noise_sigma": r["noise"], "blur_sigma": float(r.get("blur", 0.0)),
                                  "jpeg_quality": jpeg.get(cid)} for cid, r in responses.items()},
        "overlap_area_m2": area,
        "walls": [{"name": n, "origin": w[0:2].tolist(), "direction": w[2:4].tolist(), "normal": w[4:6].tolist(),
                   "length": float(w[6]), "height": float(w[7])} for n, w in zip(world.wall_names, world.walls)],
        "walk_region": world.walk_region.tolist(),
        "band": world.band,
        "transit_zone": None if world.transit_zone is None else world.transit_zone.tolist(),
        "sun": world.sun.tolist(),
        "n_slots": world.n_slots,
    }
    if preset == "random":
        info["drawn"] = drawn.record
    atomic_write_json(out / "gt" / "world.json", info)

    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover
        tqdm = None
    it = range(frames)
    bar = tqdm(it, desc=f"synth {preset}", unit="frame", file=sys.stderr, disable=not progress) if tqdm else it
    heads, people = [], []
    n_people = []
    render_s = 0.0
    pending = []
    with ThreadPoolExecutor(max_workers=1) as pool:
        for k in bar:
            t0 = time.perf_counter()
            state = people_state(world, k)
            geo = frame_geometry(world, state)
            vis = {}
            results = {}
            for ci, cid in enumerate(cam_ids):
                r = render_view(world, state, cameras[cid], k, ci, geo, response=responses[cid],
                                distortion=distortion.get(cid))
                vis[cid] = r["head_visible"]
                results[cid] = r
            render_s += time.perf_counter() - t0
            # writing overlaps the next frame's rendering (cv2 and file I/O release the GIL)
            while len(pending) > 2:
                pending.pop(0).result()
            pending.append(pool.submit(_write_frame, out, k, results, ref, jpeg))
            n_people.append(len(state))
            views = [";".join(c for c in cam_ids if vis[c][i]) for i in range(len(state))]
            nv = [sum(int(vis[c][i]) for c in cam_ids) for i in range(len(state))]
            uv = cameras[ref].project(np.column_stack([state.x, state.y, state.top]))
            heads.append(pd.DataFrame({"frame": k, "person_id": state.person_id, "x": state.x, "y": state.y,
                                       "z": state.top, "u": uv[:, 0], "v": uv[:, 1], "n_views": nv,
                                       "views": views}))
            people.append(pd.DataFrame({"frame": k, "person_id": state.person_id, "x": state.x, "y": state.y,
                                        "height": state.height, "heading": state.heading, "vx": state.vx,
                                        "vy": state.vy, "standing": state.standing,
                                        "transit": world.slot_kind[state.slot] == 2}))
        for p in pending:
            p.result()
    hd = pd.concat(heads, ignore_index=True).round({"x": 5, "y": 5, "z": 5, "u": 3, "v": 3})
    pp = pd.concat(people, ignore_index=True).round({"x": 5, "y": 5, "height": 5, "heading": 5, "vx": 5, "vy": 5})
    atomic_write_csv(out / "gt" / "heads.csv", hd)
    atomic_write_csv(out / "gt" / "people.csv", pp)
    total = time.perf_counter() - t_start
    return {
        "out": str(out), "scene": str(out / "scene.toml"), "preset": preset, "seed": int(seed), "frames": frames,
        "size": (W, H), "fps": world.fps, "cameras": cam_ids, "reference": ref,
        "frames_dirs": {c: str(out / "frames" / c) for c in cam_ids},
        "frame_ext": {c: (".jpg" if jpeg.get(c) else ".png") for c in cam_ids},
        "gt": str(out / "gt"),
        "people_per_frame": {"min": int(min(n_people)), "mean": float(np.mean(n_people)), "max": int(max(n_people))},
        "heads_rows": int(len(hd)), "heads_seen_by_all": int((hd["n_views"] == len(cam_ids)).sum()),
        "overlap_area_m2": area, "baselines_true": info["baselines_true"], "baselines_scene_toml": measured,
        "render_seconds": render_s, "seconds": total, "seconds_per_frame": total / frames,
    }


def _write_frame(out: Path, k: int, results: dict, ref: str, jpeg: dict | None = None) -> None:
    for cid, r in results.items():
        q = (jpeg or {}).get(cid)
        if q:
            ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(r["image"][:, :, ::-1]), [cv2.IMWRITE_JPEG_QUALITY, int(q)])
            atomic_write_bytes(out / "frames" / cid / f"{k:06d}.jpg", buf.tobytes())
        else:
            atomic_write_bytes(out / "frames" / cid / f"{k:06d}.png", _encode_png(r["image"]))
    atomic_save_npy(out / "gt" / "height" / f"{k:06d}.npy", results[ref]["height"].astype(np.float32))
    atomic_save_npy(out / "gt" / "person_id" / f"{k:06d}.npy", results[ref]["person_id"].astype(np.int32))
