"""Randomized scenes: a whole rig, world, crowd and photometry drawn from one seed.

``crowdheads synth --preset random --seed S`` renders scenes the method was never tuned on.
Every value below is drawn independently per seed (:data:`RANGES` is the single source of the
ranges; ``gt/world.json`` records every drawn value):

================  ===========================================================================
rig               3-5 cameras; heights 3-15 m; pitch 10-60 deg below the horizon; roll up to
                  5 deg; focal length 0.5-1.5 x the image width; cameras around the observed
                  area at azimuths 10-80 deg apart, each aimed within 3 m of its centre; a rig
                  is kept when every baseline to the reference is 3-25 m and the ground seen
                  by all cameras is 60-600 m2; about 40 % of the cameras have barrel
                  distortion k1 in -0.3..0 (bounded so the lens stays monotonic over the
                  image), written in the scene file as a user's intrinsics would be
world             0-3 facades (back and sides of the area, turned up to 15 deg, 4-25 m high,
                  stone, plaster, cladding, brick or glass); ground paving, tiles (periodic),
                  asphalt, concrete (barely textured) or grass; 0-12 static objects (poles,
                  trees, benches, bins, planters)
people            walkers at 0.03-0.5 per m2 over the area, 0-30 % of them standing, 0-4
                  groups of 2-5 walking together, 0-3 standing clusters (radius 1-3.5 m) at
                  0.5-4 per m2; heights 1.45-2.00 m (hat included), build 0.8-1.3, 15 % hats,
                  40 % bags (backpack, shoulder bag or a carried object)
photometry        sun 15-80 deg high from any azimuth, 30 % overcast (soft, weak shadows);
                  per camera gain 0.7-1.3, gamma 0.8-1.25, white balance 0.85-1.15 per
                  channel, noise sigma 0.5-5 grey levels, half of them blurred (sigma 0.3-1.2
                  px); half of the scenes JPEG (quality 50-95 per camera)
motion            5-25 frames per second
================  ===========================================================================

Camera ids are ``cam1 .. camN`` in azimuth order; the reference is the middle one.

Examples
--------
>>> scene = make_random_scene(1000, (320, 180), n_frames=2)
>>> 3 <= len(scene.cameras) <= 5 and scene.reference in scene.cameras
True
>>> 60.0 <= scene.record["overlap_area_m2"] <= 600.0
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from ..camera import Camera, intrinsics, look_at
from . import textures as tx
from .render import undistort_pixels
from .world import (N_PCOLS, P_A, P_B, P_COS, P_NOISE, P_PART, P_PERSON, P_R, P_ROW0, P_ROW1, P_SIN,
                    P_TEXEL, P_TYPE, PRIM_CAPSULE, PRIM_ELLIPSOID, World, _poisson, _simulate, in_region)

__all__ = ["PROTOCOL", "RANGES", "RandomScene", "draw_rig", "make_random_scene", "footprint", "common_polygon",
           "TUNING_SEEDS", "VALIDATION_SEEDS"]

#: the validation protocol, as every benchmark's help states it
PROTOCOL = ("Protocol: randomized scenes of seeds 0-99 (crowdheads synth --preset random --seed S) are the "
            "tuning set; seeds 1000 and up are the validation set and are never used to choose a default, a "
            "threshold or a design. Tune on tuning seeds, report on validation seeds.")
#: seeds whose scenes may be used to choose a default, a threshold or a design
TUNING_SEEDS = range(0, 100)
#: seeds never used for a choice: only to report (1000 and up)
VALIDATION_SEEDS = range(1000, 1020)

RANGES = {
    "n_cameras": (3, 5), "camera_height_m": (3.0, 15.0), "pitch_deg": (10.0, 60.0), "roll_deg": (-5.0, 5.0),
    "focal_x_width": (0.5, 1.5), "azimuth_step_deg": (10.0, 80.0), "aim_jitter_m": 3.0,
    "baseline_m": (3.0, 25.0), "overlap_area_m2": (60.0, 600.0), "distorted_fraction": 0.4, "k1": (-0.3, 0.0),
    "n_facades": (0, 3), "facade_height_m": (4.0, 25.0), "facade_turn_deg": 15.0, "n_static": (0, 12),
    "walker_density": (0.03, 0.5), "standing_fraction": (0.0, 0.3), "n_groups": (0, 4), "group_size": (2, 5),
    "n_clusters": (0, 3), "cluster_radius_m": (1.0, 3.5), "cluster_density": (0.5, 4.0),
    "person_height_m": (1.45, 2.0), "build": (0.8, 1.3), "hat_fraction": 0.15, "bag_fraction": 0.4,
    "sun_elevation_deg": (15.0, 80.0), "overcast_fraction": 0.3, "gain": (0.7, 1.3), "gamma": (0.8, 1.25),
    "balance": (0.85, 1.15), "noise_sigma": (0.5, 5.0), "blur_sigma_px": (0.3, 1.2), "jpeg_quality": (50, 95),
    "fps": (5.0, 25.0),
}

_FAR = 60.0  # metres: a footprint is cut at this horizontal distance from its camera
_MAX_PEOPLE = 400


@dataclass(frozen=True, eq=False)
class RandomScene:
    """Everything drawn for one seed.

    Attributes
    ----------
    cameras : dict of str -> Camera
        Pinhole part of each camera (world frame metres, z up, ground z = 0).
    reference : str
    distortion : dict of str -> (5,) float64 or None
        ``k1 k2 p1 p2 k3`` of the cameras that have lens distortion.
    response : dict of str -> dict
        Photometric response per camera (``gain, gamma, balance, noise, blur``).
    jpeg : dict of str -> int or None
        JPEG quality of each camera's frames, None for PNG.
    fps : float
    world : World
    record : dict
        The drawn values, JSON-ready (written to ``gt/world.json``).
    """

    cameras: dict
    reference: str
    distortion: dict
    response: dict
    jpeg: dict
    fps: float
    world: World
    record: dict


# --------------------------------------------------------------------------- geometry

def footprint(cam: Camera, distortion=None, far: float = _FAR, n_side: int = 24) -> np.ndarray:
    """Convex polygon ``(k, 2)`` of the ground (z = 0) a camera sees, cut at ``far`` metres.

    The image border (through the lens when ``distortion`` is given) is cast onto the ground;
    a border ray that meets the ground beyond ``far`` (or never) is cut at that horizontal
    distance.
    """
    W, H = cam.width, cam.height
    t = np.linspace(0.0, 1.0, n_side, endpoint=False)
    border = np.concatenate([np.column_stack([t * W, np.zeros_like(t)]), np.column_stack([np.full_like(t, W), t * H]),
                             np.column_stack([W - t * W, np.full_like(t, H)]), np.column_stack([np.zeros_like(t), H - t * H])])
    border = border - 0.5
    if distortion is not None:
        border = undistort_pixels(border, cam.K, distortion)
    d = cam.rays(border)
    C = cam.center
    horiz = np.linalg.norm(d[:, :2], axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(d[:, 2] < -1e-9, -C[2] / d[:, 2], np.inf)
    s = np.minimum(s, far / np.maximum(horiz, 1e-9))
    P = C[:2] + s[:, None] * d[:, :2]
    hull = cv2.convexHull(P.astype(np.float32))
    return hull[:, 0, :].astype(np.float64)


def common_polygon(polys) -> np.ndarray:
    """Intersection ``(k, 2)`` of convex polygons (empty ``(0, 2)`` if they do not overlap)."""
    cur = np.asarray(polys[0], np.float32)
    for p in polys[1:]:
        area, inter = cv2.intersectConvexConvex(cur, np.asarray(p, np.float32))
        if inter is None or area <= 0:
            return np.zeros((0, 2))
        cur = inter[:, 0, :]
    return cur.astype(np.float64)


def _ccw(poly: np.ndarray) -> np.ndarray:
    x, y = poly[:, 0], poly[:, 1]
    a = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    return poly if a > 0 else poly[::-1].copy()


def _max_k1(cam: Camera) -> float:
    """Largest |k1| for which ``r (1 + k1 r^2)`` stays monotonic (with margin) to the corners."""
    K = cam.K
    corners = np.array([[-0.5, -0.5], [cam.width - 0.5, -0.5], [-0.5, cam.height - 0.5],
                        [cam.width - 0.5, cam.height - 0.5]])
    xn = (corners - K[[0, 1], [2, 2]]) / K[[0, 1], [0, 1]]
    r_d = float(np.max(np.linalg.norm(xn, axis=1)))
    # the distorted radius peaks at r = 1 / sqrt(3 |k1|) with value 2 / (3 sqrt(3 |k1|)); keep
    # the corner at 80 % of that peak
    return (0.8 * 2.0 / 3.0) ** 2 / (3.0 * r_d * r_d)


def draw_rig(seed: int, size=(960, 540), max_tries: int = 5000):
    """Draw a rig for ``seed`` (see the module table).

    Returns
    -------
    cameras : dict of str -> Camera
    reference : str
    distortion : dict of str -> (5,) float64 or None
    common : (k, 2) float64
        Ground polygon seen by every camera (counter-clockwise).
    record : dict
        Drawn values (tries, per camera height, pitch, roll, focal, azimuth, k1).
    """
    W, H = int(size[0]), int(size[1])
    rng = np.random.default_rng([int(seed), 1101])
    R = RANGES
    for attempt in range(1, max_tries + 1):
        n = int(rng.integers(R["n_cameras"][0], R["n_cameras"][1] + 1))
        steps = rng.uniform(*R["azimuth_step_deg"], n - 1)
        az = np.concatenate([[0.0], np.cumsum(steps)])
        az = az - az[n // 2] - 90.0  # the middle camera on the -y side, looking towards +y
        cams, dist, info = {}, {}, {}
        for i in range(n):
            cid = f"cam{i + 1}"
            h = rng.uniform(*R["camera_height_m"])
            pitch = rng.uniform(*R["pitch_deg"])
            roll = rng.uniform(*R["roll_deg"])
            fw = rng.uniform(*R["focal_x_width"])
            aim = np.append(rng.uniform(-R["aim_jitter_m"], R["aim_jitter_m"], 2), 0.0)
            d = h / math.tan(math.radians(pitch))
            a = math.radians(az[i])
            eye = aim + np.array([d * math.cos(a), d * math.sin(a), h])
            f = fw * W
            K = intrinsics(f, f * (1.0 + rng.uniform(-0.003, 0.003)), (W - 1) / 2.0 + rng.uniform(-0.02, 0.02) * W,
                           (H - 1) / 2.0 + rng.uniform(-0.02, 0.02) * H)
            cam = look_at(K, eye, aim, width=W, height=H, id=cid)
            c, s_ = math.cos(math.radians(roll)), math.sin(math.radians(roll))
            Rm = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]]) @ cam.R
            cams[cid] = Camera(K=K, R=Rm, t=-Rm @ eye, width=W, height=H, id=cid)
            k1 = 0.0
            if rng.random() < R["distorted_fraction"]:
                k1 = max(rng.uniform(*R["k1"]), -_max_k1(cams[cid]))
            dist[cid] = np.array([k1, 0.0, 0.0, 0.0, 0.0]) if k1 < 0 else None
            info[cid] = {"height_m": float(h), "pitch_deg": float(pitch), "roll_deg": float(roll),
                         "focal_x_width": float(fw), "azimuth_deg": float(az[i]), "aim": aim[:2].tolist(), "k1": float(k1)}
        ref = f"cam{n // 2 + 1}"
        c0 = cams[ref].center
        bl = {cid: float(np.linalg.norm(c.center - c0)) for cid, c in cams.items() if cid != ref}
        if not all(R["baseline_m"][0] <= b <= R["baseline_m"][1] for b in bl.values()):
            continue
        common = common_polygon([footprint(c, dist[cid]) for cid, c in cams.items()])
        if len(common) < 3:
            continue
        area = float(cv2.contourArea(common.astype(np.float32)))
        if not R["overlap_area_m2"][0] <= area <= R["overlap_area_m2"][1]:
            continue
        # no camera stands inside the area seen by all
        if any(in_region(c.center[None, :2], _ccw(common), -1.0)[0] for c in cams.values()):
            continue
        return cams, ref, dist, _ccw(common), {"tries": attempt, "cameras": info, "overlap_area_m2": area}
    raise RuntimeError(f"seed {seed}: no rig within the ranges after {max_tries} tries")


# --------------------------------------------------------------------------- the world

def _facades(rng, cams, ref, region):
    """0-3 facades behind and beside the area: (n, 8) walls, names, styles, records."""
    c = region.mean(axis=0)
    view = c - cams[ref].center[:2]
    phi = math.atan2(view[1], view[0])
    n = int(rng.integers(RANGES["n_facades"][0], RANGES["n_facades"][1] + 1))
    sides = [str(v) for v in rng.permutation(["back", "left", "right"])][:n]
    walls, names, styles, recs = [], [], [], []
    for side in sides:
        a = phi + {"back": 0.0, "left": math.pi / 2, "right": -math.pi / 2}[side]
        a += math.radians(rng.uniform(-RANGES["facade_turn_deg"], RANGES["facade_turn_deg"]))
        out_dir = np.array([math.cos(a), math.sin(a)])  # from the area towards the wall
        normal = -out_dir  # inward
        along = np.array([-normal[1], normal[0]])
        reach = float(np.max((region - c) @ out_dir))
        gap = rng.uniform(0.5, 6.0)
        mid = c + out_dir * (reach + gap) + along * rng.uniform(-3.0, 3.0)
        ext = float(np.ptp((region - c) @ along))
        L = ext + rng.uniform(4.0, 30.0)
        Hw = rng.uniform(*RANGES["facade_height_m"])
        origin = mid - along * L / 2
        ok = all(float((cam.center[:2] - origin) @ normal) > 0.5 for cam in cams.values())
        style = int(rng.integers(0, 5))
        if not ok:
            continue
        walls.append([origin[0], origin[1], along[0], along[1], normal[0], normal[1], L, Hw])
        names.append(side)
        styles.append(style)
        recs.append({"name": side, "style": ["stone", "plaster", "cladding", "brick", "glass"][style],
                     "length": float(L), "height": float(Hw)})
    return np.array(walls, float).reshape(-1, 8), tuple(names), styles, recs


def _inward(walls, xy, margin):
    ok = np.ones(len(xy), bool)
    for w in walls:
        ok &= (xy - w[0:2]) @ w[4:6] > margin
    return ok


_STATIC_KINDS = ("pole", "tree", "bench", "bin", "planter")
_STATIC_RADIUS = {"pole": 0.12, "tree": 0.25, "bench": 0.9, "bin": 0.3, "planter": 0.65}


def _static_prims(kind, x, y, heading, rng, j):
    """Rows of the primitive table of one static object (layout of ``body_primitives``)."""
    rows = []
    c, s = math.cos(heading), math.sin(heading)

    def row(typ, r0, r1, a, b, r=0.0, noise=0.1, texel=0.02):
        v = np.zeros(N_PCOLS)
        v[P_TYPE], v[P_PERSON], v[P_ROW0], v[P_ROW1] = typ, j, r0, r1
        v[P_A:P_A + 3], v[P_B:P_B + 3], v[P_R] = a, b, r
        v[P_COS], v[P_SIN], v[P_NOISE], v[P_TEXEL], v[P_PART] = c, s, noise, texel, len(rows)
        rows.append(v)

    def at(lx, ly, z):
        return (x + lx * c - ly * s, y + lx * s + ly * c, z)

    if kind == "pole":
        h = rng.uniform(3.0, 7.0)
        r = rng.uniform(0.05, 0.1)
        row(PRIM_CAPSULE, 0.0, 80.0, (x, y, r), (x, y, h), r)
        row(PRIM_ELLIPSOID, 0.0, 80.0, at(0.25, 0, h), (0.35, 0.15, 0.08))
        info = {"height": h}
    elif kind == "tree":
        h = rng.uniform(2.3, 3.5)
        r = rng.uniform(0.1, 0.2)
        cr = rng.uniform(1.2, 2.5)
        row(PRIM_CAPSULE, 0.0, 79.0, (x, y, r), (x, y, h + cr * 0.5), r)
        row(PRIM_ELLIPSOID, 81.0, 160.0, (x, y, h + cr), (cr, cr * rng.uniform(0.8, 1.0), cr * rng.uniform(0.8, 1.2)),
            noise=0.3, texel=0.03)
        info = {"height": h + 2 * cr}
    elif kind == "bench":
        L = rng.uniform(1.2, 2.0)
        row(PRIM_CAPSULE, 0.0, 160.0, at(0, -L / 2, 0.45), at(0, L / 2, 0.45), 0.09)
        row(PRIM_CAPSULE, 0.0, 160.0, at(-0.2, -L / 2, 0.8), at(-0.2, L / 2, 0.8), 0.06)
        for e in (-0.4 * L, 0.4 * L):
            row(PRIM_CAPSULE, 0.0, 160.0, at(0, e, 0.04), at(0, e, 0.42), 0.04)
        info = {"length": L}
    elif kind == "bin":
        r = rng.uniform(0.2, 0.3)
        row(PRIM_CAPSULE, 0.0, 160.0, (x, y, r), (x, y, rng.uniform(0.7, 1.0) - r), r)
        info = {"radius": r}
    else:  # planter: a low dome
        r = rng.uniform(0.45, 0.65)
        row(PRIM_ELLIPSOID, 0.0, 160.0, (x, y, 0.1), (r, r, rng.uniform(0.45, 0.8)))
        info = {"radius": r}
    return np.array(rows), info


def _material(rng, kind):
    if kind == "tree":
        return tx.material_texture(rng, (0.25, 0.17, 0.1), 0.15, top=np.array((0.12, 0.25, 0.08)) * rng.uniform(0.7, 1.3))
    colour = {"pole": (0.3, 0.31, 0.33), "bench": (0.4, 0.27, 0.15), "bin": (0.15, 0.25, 0.18),
              "planter": (0.5, 0.48, 0.44)}[kind]
    return tx.material_texture(rng, np.asarray(colour) * rng.uniform(0.7, 1.3, 3), 0.12)


def _place_people(rng, region, obstacles, area):
    """Ground positions, kinds and groups of the free people (walkers, groups, standing)."""
    R = RANGES
    lo, hi = region.min(0), region.max(0)

    def sampler(margin=0.3):
        def f():
            for _ in range(2000):
                p = rng.uniform(lo, hi)
                if in_region(p[None], region, margin)[0] and all(np.hypot(*(p - o[:2])) > o[2] + 0.35 for o in obstacles):
                    return p
            return region.mean(0).copy()
        return f

    pos, kind, group, heading = [], [], [], []
    rec = {"clusters": [], "groups": []}
    # standing clusters first (densest), dart throwing at 0.42 m inside a disc
    for _ in range(int(rng.integers(R["n_clusters"][0], R["n_clusters"][1] + 1))):
        centre = sampler(1.0)()
        rad = rng.uniform(*R["cluster_radius_m"])
        dens = rng.uniform(*R["cluster_density"])
        want = int(round(dens * math.pi * rad * rad))
        face = rng.uniform(-math.pi, math.pi)
        pts = []
        for _t in range(40 * max(want, 1)):
            if len(pts) >= want or len(pos) + len(pts) >= _MAX_PEOPLE:
                break
            q = centre + rad * math.sqrt(rng.random()) * np.array([math.cos(a := rng.uniform(0, 2 * math.pi)), math.sin(a)])
            if not in_region(q[None], region, 0.2)[0] or any(np.hypot(*(q - o[:2])) < o[2] + 0.35 for o in obstacles):
                continue
            allp = pts + pos
            if allp and np.min(np.sum((np.asarray(allp) - q) ** 2, axis=1)) < 0.42 ** 2:
                continue
            pts.append(q)
        pos += pts
        kind += [1] * len(pts)
        group += [-1] * len(pts)
        heading += list(face + rng.uniform(-0.6, 0.6, len(pts)))
        rec["clusters"].append({"centre": centre.tolist(), "radius": float(rad), "density_drawn": float(dens),
                                "people": len(pts), "density": float(len(pts) / (math.pi * rad * rad))})
    # walking groups: a formation around a centre
    for g in range(int(rng.integers(R["n_groups"][0], R["n_groups"][1] + 1))):
        m = int(rng.integers(R["group_size"][0], R["group_size"][1] + 1))
        centre = sampler(1.5)()
        offs = [np.array([0.0, 0.0])]
        for _t in range(200):
            if len(offs) >= m:
                break
            q = rng.uniform(-1.0, 1.0, 2)
            if min(np.hypot(*(q - o)) for o in offs) > 0.65:
                offs.append(q)
        members = 0
        for o in offs:
            q = centre + o
            if pos and np.min(np.sum((np.asarray(pos) - q) ** 2, axis=1)) < 0.6 ** 2:
                continue
            pos.append(q)
            kind.append(0)
            group.append(g)
            heading.append(0.0)
            members += 1
        rec["groups"].append({"centre": centre.tolist(), "size": members})
    # single walkers and standing people, 0.9 m apart
    dens = math.exp(rng.uniform(math.log(R["walker_density"][0]), math.log(R["walker_density"][1])))
    n_single = int(np.clip(round(dens * area), 2, max(_MAX_PEOPLE - len(pos), 2)))
    f_stand = rng.uniform(*R["standing_fraction"])
    placed = np.asarray(pos).reshape(-1, 2)
    n_ok = 0
    for i in range(n_single):
        try:
            q = _poisson(rng, 1, sampler(0.3), 0.9, placed, max_tries=300)[0]
        except RuntimeError:
            break
        placed = np.vstack([placed, q])
        pos.append(q)
        st = rng.random() < f_stand
        kind.append(1 if st else 0)
        group.append(-1)
        heading.append(rng.uniform(-math.pi, math.pi))
        n_ok += 1
    rec.update({"walker_density_drawn": float(dens), "standing_fraction": float(f_stand), "singles": n_ok})
    return (np.asarray(pos, float).reshape(-1, 2), np.asarray(kind, np.int8), np.asarray(group, np.int64),
            np.asarray(heading, float), rec)


def make_random_scene(seed: int, size=(960, 540), n_frames: int = 30) -> RandomScene:
    """Draw the rig, world, people and photometry of ``seed`` and simulate ``n_frames`` frames.

    The motion of frame ``k`` does not depend on ``n_frames``; the same seed and size give
    the same scene.
    """
    seed = int(seed)
    cams, ref, dist, common, rig_rec = draw_rig(seed, size)
    rng = np.random.default_rng([seed, 1201])
    R = RANGES
    area = rig_rec["overlap_area_m2"]
    # people walk a little beyond the area every camera sees
    c = common.mean(0)
    region = _ccw(c + (common - c) * rng.uniform(1.0, 1.2))
    walls, wall_names, styles, wall_rec = _facades(rng, cams, ref, region)
    if len(walls):
        keep = _inward(walls, region, 0.3)
        if keep.sum() >= 3 and keep.mean() > 0.7:
            region = _ccw(cv2.convexHull(region[keep].astype(np.float32))[:, 0, :].astype(float))
    # static objects around and inside the area
    n_static = int(rng.integers(R["n_static"][0], R["n_static"][1] + 1))
    lo, hi = region.min(0) - 4.0, region.max(0) + 4.0
    statics, static_rec, obstacles = [], [], []
    cam_feet = np.array([cm.center[:2] for cm in cams.values()])
    for _ in range(20 * n_static):
        if len(statics) >= n_static:
            break
        p = rng.uniform(lo, hi)
        if np.min(np.linalg.norm(cam_feet - p, axis=1)) < 2.0 or (len(walls) and not _inward(walls, p[None], 1.0)[0]):
            continue
        if any(np.hypot(*(p - o[:2])) < o[2] + 1.5 for o in obstacles):
            continue
        kind = str(rng.choice(_STATIC_KINDS))
        rows, info = _static_prims(kind, p[0], p[1], rng.uniform(-math.pi, math.pi), rng, len(statics))
        statics.append((kind, rows))
        obstacles.append((p[0], p[1], _STATIC_RADIUS[kind]))
        static_rec.append({"kind": kind, "x": float(p[0]), "y": float(p[1]), **{k: float(v) for k, v in info.items()}})
    obstacles = np.array(obstacles, float).reshape(-1, 3)

    # ---- people
    prng = np.random.default_rng([seed, 1301])
    pos, kind, group, heading0, people_rec = _place_people(prng, region, obstacles, area)
    n_free = len(pos)
    S = n_free
    slot_height = prng.uniform(*R["person_height_m"], S)
    slot_bulk = prng.uniform(*R["build"], S)
    slot_hat = np.where(prng.random(S) < R["hat_fraction"], prng.uniform(0.03, 0.09, S), 0.0)
    bag_draw = prng.random(S)
    slot_bag = np.where(bag_draw < R["bag_fraction"], 1 + (bag_draw / R["bag_fraction"] * 3).astype(np.int8), 0)
    slot_bag = np.minimum(slot_bag, 3).astype(np.int8)
    speed = np.where(kind == 0, prng.uniform(0.6, 1.6, S), 0.0)
    for g in np.unique(group[group >= 0]):
        speed[group == g] = prng.uniform(0.6, 1.2)
    phase0 = prng.uniform(0, 2 * np.pi, S)
    offsets = np.zeros((S, 2))
    for g in np.unique(group[group >= 0]):
        m = group == g
        offsets[m] = pos[m] - pos[m].mean(0)
    fps = float(rng.uniform(*R["fps"]))
    yl = np.tile([region[:, 1].min() - 1.0, region[:, 1].max() + 1.0], (S, 1))
    dyn = np.random.default_rng([seed, 1401])
    traj_xy, traj_h, traj_ph, traj_v = _simulate(dyn, pos.reshape(-1, 2), heading0, phase0, speed, kind, yl,
                                                 slot_height, n_frames + 1, fps, region=region,
                                                 obstacles=obstacles, group=group, group_offset=offsets)
    trng = np.random.default_rng([seed, 1501])
    tex = []
    for i in range(S):
        t, _traits = tx.person_texture(trng, slot_height[i])
        tex.append(t)
    srng = np.random.default_rng([seed, 1601])
    tex += [_material(srng, k) for k, _rows in statics]
    person_tex = tx.pack_textures(tex if tex else [np.zeros((4, 4, 3), np.uint8)], min_size=4)

    # ---- surfaces and light
    grng = np.random.default_rng([seed, 1701])
    ground_style = str(grng.choice(tx.GROUND_STYLES))
    ground = tx.pack_textures([tx.ground_texture_style(grng, ground_style, 2048, 0.02)])
    wimgs = []
    for w, st in zip(walls, styles):
        doors = []
        for _ in range(int(grng.integers(0, 3))):
            d0 = grng.uniform(0.5, max(w[6] - 2.5, 0.6))
            doors.append((d0, d0 + grng.uniform(1.0, 2.0), grng.uniform(2.2, 2.8)))
        wimgs.append(tx.facade_texture(grng, w[6], w[7], 0.025, st, doors))
    wall_tex = tx.pack_textures(wimgs) if wimgs else None
    lrng = np.random.default_rng([seed, 1801])
    el = math.radians(lrng.uniform(*R["sun_elevation_deg"]))
    azs = lrng.uniform(0, 2 * math.pi)
    sun = np.array([math.cos(el) * math.cos(azs), math.cos(el) * math.sin(azs), math.sin(el)])
    overcast = bool(lrng.random() < R["overcast_fraction"])
    if overcast:
        light = {"ambient": lrng.uniform(0.55, 0.75), "diffuse": lrng.uniform(0.1, 0.3),
                 "shadow_blur": lrng.uniform(4.0, 10.0), "shadow_strength": lrng.uniform(0.3, 0.6)}
    else:
        light = {"ambient": lrng.uniform(0.3, 0.5), "diffuse": lrng.uniform(0.55, 0.95),
                 "shadow_blur": lrng.uniform(0.6, 2.0), "shadow_strength": lrng.uniform(0.7, 0.9)}
    ext = (float(region[:, 0].min() - 6), float(region[:, 1].min() - 6), float(region[:, 0].max() + 6),
           float(region[:, 1].max() + 6))
    sets = [ground] + ([wall_tex] if wall_tex is not None else []) + [person_tex]
    n_wall_tex = wall_tex.count if wall_tex is not None else 0
    if statics:
        sp = np.vstack([rows for _k, rows in statics])
        counts = np.array([len(rows) for _k, rows in statics])
        sstart = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    else:
        sp, sstart = None, None
    slot_kind = kind.copy()
    world = World(
        preset="random", seed=seed, fps=fps, n_frames=int(n_frames), walls=np.ascontiguousarray(walls),
        wall_names=wall_names, textures=tx.concat_textures(sets), tex_wall0=1, tex_person0=1 + n_wall_tex,
        wall_texel=0.025, ground_texel=0.02, ground_origin=grng.uniform(-30.0, -10.0, 2),
        noise3=tx.noise_volume(np.random.default_rng([seed, 1901]), 32),
        slot_height=slot_height, slot_bulk=slot_bulk, slot_kind=slot_kind, slot_short_sleeve=prng.random(S) < 0.35,
        speed=speed, traj_xy=traj_xy, traj_heading=traj_h, traj_phase=traj_ph, traj_speed=traj_v,
        band_x0=np.zeros(0), band_y=np.zeros(0), band_phase0=np.zeros(0), band=None, transit_zone=None,
        walk_region=region, sun=sun, ambient=float(light["ambient"]), diffuse=float(light["diffuse"]),
        shadow_extent=ext, shadow_blur=float(light["shadow_blur"]), shadow_strength=float(light["shadow_strength"]),
        slot_hat=slot_hat, slot_bag=slot_bag, static_prims=sp, static_start=sstart, static_slot0=S,
    )
    # ---- photometry per camera
    crng = np.random.default_rng([seed, 2001])
    jpeg_scene = bool(crng.random() < 0.5)
    response, jpeg = {}, {}
    for cid in cams:
        blur = float(crng.uniform(*R["blur_sigma_px"])) if crng.random() < 0.5 else 0.0
        response[cid] = {"gain": float(crng.uniform(*R["gain"])), "gamma": float(crng.uniform(*R["gamma"])),
                         "balance": crng.uniform(*R["balance"], 3), "noise": float(crng.uniform(*R["noise_sigma"])),
                         "blur": blur}
        jpeg[cid] = int(crng.integers(R["jpeg_quality"][0], R["jpeg_quality"][1] + 1)) if jpeg_scene else None
    record = {
        "rig": rig_rec, "overlap_area_m2": area, "common_polygon": common.tolist(), "walk_region": region.tolist(),
        "walk_area_m2": float(cv2.contourArea(region.astype(np.float32))),
        "facades": wall_rec, "ground_style": ground_style, "static_objects": static_rec,
        "people": {**people_rec, "n_free": int(S), "n_standing": int((kind == 1).sum()),
                   "n_hats": int((slot_hat > 0).sum()), "n_bags": int((slot_bag > 0).sum()),
                   "height_range": [float(slot_height.min()), float(slot_height.max())] if S else None},
        "light": {"sun": sun.tolist(), "sun_elevation_deg": math.degrees(el), "overcast": overcast,
                  **{k: float(v) for k, v in light.items()}},
        "fps": fps, "jpeg": jpeg,
        "distortion": {cid: (None if d is None else d.tolist()) for cid, d in dist.items()},
    }
    return RandomScene(cameras=cams, reference=ref, distortion=dist, response=response, jpeg=jpeg, fps=fps,
                       world=world, record=record)

