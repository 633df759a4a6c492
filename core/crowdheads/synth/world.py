"""The 3D world of a synthetic scene: ground, facades, people and how they move.

World frame: metres, z up, ground ``z = 0``; the observed area is centred on the origin
and the cameras (:mod:`crowdheads.synth.rigs`) stand on the ``-y`` side looking towards
``+y``.  A U of three facades closes the plaza: the back wall (``y = 12``) and two side
walls (``x = -12`` and ``x = 12``), each perpendicular to the back wall.

People walk at 0.8-1.5 m/s (``FPS = 10`` frames per second, so 8-15 cm per frame):

* **walkers** follow random way points inside the area seen by the three cameras, turning
  at most about 60 degrees per second, with a short-range repulsion and a hard core of
  0.55 m between body axes, so they never interpenetrate;
* **standing** people stay in place and turn their body slowly (about 15 % of the
  ``sparse`` preset);
* ``dense`` only: a **transit band** 4 m wide crossing the plaza from a door in one side
  wall to a door in the other, at about 2.4 people per m2, moving together in one
  direction (so nobody collides); a person leaving through a door re-enters from the
  other one with a new ``person_id`` (the band is periodic behind the walls, never in
  view).  :attr:`World.transit_zone` is a 4 m x 6 m rectangle in the middle of it.

The body of a person is nine quadrics (:func:`body_primitives`): an ellipsoid head whose
top is the ground-truth head point, a neck, ellipsoids for the torso, shoulders and pelvis,
and four capsules (legs and arms) that swing with the walking phase.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from . import textures as tx

__all__ = ["FPS", "PRESETS", "World", "PeopleState", "make_world", "people_state",
           "body_primitives", "WALK_REGION", "SUN", "in_region"]

FPS = 10.0
SUN = np.array([-0.35, -0.4, 0.85]) / np.linalg.norm([-0.35, -0.4, 0.85])  # towards the sun

# convex polygon (counter-clockwise) where walkers and standing people are placed: inside the
# area seen by all three cameras of :func:`crowdheads.synth.rigs.make_rig`
WALK_REGION = np.array([(-3.5, -8.5), (3.5, -8.5), (8.2, -4.0), (8.2, 5.0), (7.0, 10.5), (-7.0, 10.5), (-8.2, 5.0), (-8.2, -4.0)])

PRESETS = {
    "sparse": {"walkers": 13, "standing": 2, "band": None},
    "dense": {"walkers": 28, "standing": 6,
              "band": {"y0": 1.0, "width": 4.0, "density": 2.4, "half_period": 12.6}},
}

WALLS_SPEC = [
    # name, origin (x, y), direction along the wall, inward normal, length, height, style
    ("back", (-14.0, 12.0), (1.0, 0.0), (0.0, -1.0), 28.0, 8.5, 0),
    ("left", (-12.0, -6.0), (0.0, 1.0), (1.0, 0.0), 18.0, 8.0, 1),
    ("right", (12.0, 12.0), (0.0, -1.0), (-1.0, 0.0), 18.0, 9.0, 2),
]

# body primitive table columns (see body_primitives)
P_TYPE, P_PERSON, P_ROW0, P_ROW1 = 0, 1, 2, 3
P_A, P_B, P_R, P_COS, P_SIN, P_NOISE, P_TEXEL, P_SKIN, P_PART = 4, 7, 10, 11, 12, 13, 14, 15, 16
N_PCOLS = 17
PRIM_ELLIPSOID, PRIM_CAPSULE = 0, 1


@dataclass(frozen=True, eq=False)
class World:
    """Everything static of a scene plus the precomputed motion of its people.

    Attributes
    ----------
    preset, seed : str, int
    fps : float
        Frames per second of the motion.
    n_frames : int
        Number of frames simulated; :func:`people_state` accepts ``0 <= frame < n_frames``.
    walls : (n_walls, 8) float64
        ``ox, oy, ux, uy, nx, ny, length, height``: origin on the ground, unit direction along
        the wall, unit inward normal (horizontal), size in metres.
    wall_names : tuple of str
    textures : TextureSet
        All surface textures: the ground (index 0: ``ground_texel`` metres per texel, texel
        (0, 0) at ``ground_origin``), one per wall from ``tex_wall0`` (``wall_texel`` metres
        per texel, ``(s, z)`` from the wall origin), one table per person slot from
        ``tex_person0`` (see :mod:`crowdheads.synth.textures`).
    tex_wall0, tex_person0 : int
    noise3 : (n, n, n) float32
        Periodic solid noise used for fine surface detail of people.
    slot_height, slot_bulk : (S,) float64
        Standing height (metres, head top above ground) and width factor of each slot.
    slot_kind : (S,) int8
        0 walker, 1 standing, 2 transit band.
    slot_short_sleeve : (S,) bool
    speed : (S,) float64
        Preferred walking speed, m/s (0 for standing people).
    traj_xy : (n_frames + 1, n_free, 2) float64
        Positions of the walkers and standing people (slots ``0 .. n_free - 1``); one frame
        past the horizon so that the velocity of the last frame is defined.
    traj_heading, traj_phase, traj_speed : (n_frames + 1, n_free) float64
    band_x0, band_y, band_phase0 : (n_band,) float64
        Band people (slots ``n_free ..``): position at frame 0 and gait phase.
    band : dict or None
        ``y0, y1, half_period, speed, direction``.
    transit_zone : (4,) float64 or None
        ``x0, x1, y0, y1`` of a 4 m x 6 m rectangle inside the band.
    walk_region : (k, 2) float64
        Polygon where walkers and standing people stay.
    sun : (3,) float64
        Unit vector towards the sun.
    ambient, diffuse : float
        Sky and sun light strength (the shading is ``albedo * (ambient + diffuse * cos)``).
    shadow_extent : (4,) float
        ``xmin, ymin, xmax, ymax`` (metres) of the people's shadow raster.
    shadow_blur, shadow_strength : float
        Penumbra (Gaussian sigma, raster cells) and darkness (0..1) of the people's shadows.
    slot_hat : (S,) float64 or None
        Thickness (metres) of a hat on the head, 0 for none; the slot height includes it.
    slot_bag : (S,) int8 or None
        0 none, 1 backpack, 2 shoulder bag, 3 object carried in the right hand.
    static_prims, static_start : (Q, 17) float64, (m + 1,) int64, or None
        Static objects (poles, trees, benches, bins, planters) as quadrics in the layout of
        :func:`body_primitives`, object ``j`` in rows ``static_start[j]:static_start[j + 1]``;
        their column ``person`` is ``j``. They are no person: no ground-truth id or height.
    static_slot0 : int
        Texture slot (after ``tex_person0``) of the first static object.
    """

    preset: str
    seed: int
    fps: float
    n_frames: int
    walls: np.ndarray
    wall_names: tuple
    textures: tx.TextureSet
    tex_wall0: int
    tex_person0: int
    wall_texel: float
    ground_texel: float
    ground_origin: np.ndarray
    noise3: np.ndarray
    slot_height: np.ndarray
    slot_bulk: np.ndarray
    slot_kind: np.ndarray
    slot_short_sleeve: np.ndarray
    speed: np.ndarray
    traj_xy: np.ndarray
    traj_heading: np.ndarray
    traj_phase: np.ndarray
    traj_speed: np.ndarray
    band_x0: np.ndarray
    band_y: np.ndarray
    band_phase0: np.ndarray
    band: dict | None
    transit_zone: np.ndarray | None
    walk_region: np.ndarray
    sun: np.ndarray
    ambient: float = 0.42
    diffuse: float = 0.72
    shadow_extent: tuple = (-13.0, -11.0, 13.0, 13.5)
    shadow_blur: float = 1.0
    shadow_strength: float = 0.85
    slot_hat: np.ndarray | None = None
    slot_bag: np.ndarray | None = None
    static_prims: np.ndarray | None = None
    static_start: np.ndarray | None = None
    static_slot0: int = 0

    @property
    def n_slots(self) -> int:
        return int(self.slot_height.shape[0])

    @property
    def n_free(self) -> int:
        return int(self.traj_xy.shape[1])


@dataclass(frozen=True, eq=False)
class PeopleState:
    """The people present at one frame (all arrays have one entry per person).

    Attributes
    ----------
    frame : int
    person_id : (n,) int64
        Ground-truth identity (a band person re-entering the plaza gets a new one).
    slot : (n,) int64
        Body and texture slot in the :class:`World`.
    x, y : (n,) float64
        Ground position of the body axis (between the feet), metres.
    heading : (n,) float64
        Direction the body faces, radians from +x.
    height : (n,) float64
        Standing height (head top above ground when upright), metres.
    top : (n,) float64
        Head top height at this frame (``height`` minus the gait bob, <= 1.5 cm).
    vx, vy : (n,) float64
        Velocity, m/s.
    phase : (n,) float64
        Gait phase, radians.
    standing : (n,) bool
    """

    frame: int
    person_id: np.ndarray
    slot: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    height: np.ndarray
    top: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    phase: np.ndarray
    standing: np.ndarray

    def __len__(self) -> int:
        return int(self.person_id.shape[0])

    @property
    def head_points(self) -> np.ndarray:
        """Head tops ``(n, 3)`` world metres."""
        return np.column_stack([self.x, self.y, self.top])


# --------------------------------------------------------------------------- geometry helpers

def _edges(poly: np.ndarray):
    a = poly
    b = np.roll(poly, -1, axis=0)
    e = b - a
    n = np.column_stack([-e[:, 1], e[:, 0]])  # inward for counter-clockwise
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return a, n


def in_region(xy: np.ndarray, poly: np.ndarray = WALK_REGION, margin: float = 0.0) -> np.ndarray:
    """Whether points ``(N, 2)`` lie inside the convex counter-clockwise polygon (by ``margin``)."""
    xy = np.atleast_2d(xy)
    a, n = _edges(poly)
    s = np.einsum("pkj,kj->pk", xy[:, None, :] - a[None], n)
    return np.all(s >= margin, axis=1)


def _clamp_region(xy: np.ndarray, poly: np.ndarray, ylim: np.ndarray, margin: float = 0.0) -> np.ndarray:
    """Push points back inside the polygon and their allowed y-interval (per point)."""
    a, n = _edges(poly)
    out = xy.copy()
    for _ in range(2):
        s = np.einsum("pkj,kj->pk", out[:, None, :] - a[None], n) - margin
        s = np.minimum(s, 0.0)
        out -= (s[:, :, None] * n[None]).sum(axis=1)
    out[:, 1] = np.clip(out[:, 1], ylim[:, 0], ylim[:, 1])
    return out


def _sample_region(rng, poly, ylo, yhi, margin=0.3):
    lo, hi = poly.min(0), poly.max(0)
    for _ in range(10000):
        p = rng.uniform(lo, hi)
        if ylo <= p[1] <= yhi and in_region(p[None], poly, margin)[0]:
            return p
    raise RuntimeError("cannot sample the walk region")


def _poisson(rng, n, sampler, dmin, others=np.zeros((0, 2)), max_tries=20000):
    pts = []
    allp = list(others)
    for _ in range(max_tries):
        if len(pts) == n:
            break
        p = sampler()
        if allp and np.min(np.sum((np.asarray(allp) - p) ** 2, axis=1)) < dmin * dmin:
            continue
        pts.append(p)
        allp.append(p)
    if len(pts) < n:
        raise RuntimeError(f"could only place {len(pts)} of {n} people")
    return np.array(pts)


def _band_positions(rng, n, half_period, y0, y1, dmin):
    """Dart throwing in the band, periodic in x with period 2 * half_period."""
    P = 2 * half_period
    cell = dmin / math.sqrt(2)
    gx = int(math.ceil(P / cell))
    gy = int(math.ceil((y1 - y0) / cell)) + 1
    grid = -np.ones((gy, gx), np.int64)
    pts = np.zeros((n, 2))
    k = 0
    tries = 0
    while k < n:
        tries += 1
        if tries > 400000:
            raise RuntimeError(f"could only place {k} of {n} band people")
        x = rng.uniform(-half_period, half_period)
        y = rng.uniform(y0 + 0.22, y1 - 0.22)
        cx = int((x + half_period) / cell) % gx
        cy = int((y - y0) / cell)
        ok = True
        for dy in range(-2, 3):
            yy = cy + dy
            if yy < 0 or yy >= gy:
                continue
            for dx in range(-2, 3):
                j = grid[yy, (cx + dx) % gx]
                if j >= 0:
                    ddx = abs(pts[j, 0] - x)
                    ddx = min(ddx, P - ddx)
                    if ddx * ddx + (pts[j, 1] - y) ** 2 < dmin * dmin:
                        ok = False
                        break
            if not ok:
                break
        if ok and grid[cy, cx] < 0:
            grid[cy, cx] = k
            pts[k] = (x, y)
            k += 1
    return pts


# --------------------------------------------------------------------------- the world

@functools.lru_cache(maxsize=4)
def _static_textures(seed: int):
    rng = np.random.default_rng([int(seed), 21])
    ground = tx.ground_texture(rng, 2048, 0.02)
    return tx.pack_textures([ground])


def _wall_textures(seed: int, band):
    rng = np.random.default_rng([int(seed), 22])
    imgs = []
    for name, (ox, oy), (ux, uy), _n, L, H, style in WALLS_SPEC:
        doors = []
        if name == "back":
            doors.append((rng.uniform(8.0, 11.0), 0.0, 0.0))
            doors[-1] = (doors[-1][0], doors[-1][0] + 1.8, 2.6)
        if band is not None and name in ("left", "right"):
            # the door through which the band passes: s along the wall of y in [y0, y1]
            ya, yb = band["y0"] - 0.4, band["y0"] + band["width"] + 0.4
            s_a, s_b = (ya - oy) / uy, (yb - oy) / uy
            doors.append((min(s_a, s_b), max(s_a, s_b), 2.7))
        imgs.append(tx.facade_texture(rng, L, H, 0.025, style, doors))
    return tx.pack_textures(imgs)


def make_world(preset: str, seed: int = 0, n_frames: int = 300, fps: float = FPS) -> World:
    """Build the world of a preset and simulate its people for ``n_frames`` frames.

    Parameters
    ----------
    preset : {"sparse", "dense"}
    seed : int
        Same seed -> identical world; the motion of frame ``k`` does not depend on
        ``n_frames`` (the simulation is causal).
    n_frames : int
        Frames to simulate (>= 1).
    fps : float
        Frame rate of the motion.
    """
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; expected one of {sorted(PRESETS)}")
    if int(n_frames) < 1:
        raise ValueError(f"n_frames must be >= 1, got {n_frames}")
    n_frames = int(n_frames)
    cfg = PRESETS[preset]
    rng = np.random.default_rng([int(seed), 31, 0 if preset == "sparse" else 1])
    band_cfg = cfg["band"]
    n_w, n_s = cfg["walkers"], cfg["standing"]
    n_free = n_w + n_s

    # ---- free people: positions, regions
    if band_cfg is None:
        yl = np.array([[WALK_REGION[:, 1].min(), WALK_REGION[:, 1].max()]] * n_free)
    else:
        b0, b1 = band_cfg["y0"], band_cfg["y0"] + band_cfg["width"]
        # about 70 % in front of the band (towards the cameras), the rest behind it
        front = rng.random(n_free) < 0.7
        yl = np.where(front[:, None], [[WALK_REGION[:, 1].min(), b0 - 0.6]], [[b1 + 0.6, WALK_REGION[:, 1].max()]])
    pos = np.zeros((n_free, 2))
    placed = np.zeros((0, 2))
    for i in range(n_free):
        p = _poisson(rng, 1, lambda: _sample_region(rng, WALK_REGION, yl[i, 0], yl[i, 1]), 0.9, placed)[0]
        pos[i] = p
        placed = np.vstack([placed, p])
    kind = np.zeros(n_free, np.int8)
    kind[n_w:] = 1
    speed = np.where(kind == 0, rng.uniform(0.8, 1.5, n_free), 0.0)
    heading0 = rng.uniform(-np.pi, np.pi, n_free)
    phase0 = rng.uniform(0, 2 * np.pi, n_free)

    # ---- band
    if band_cfg is not None:
        hp = band_cfg["half_period"]
        n_band = int(round(band_cfg["density"] * band_cfg["width"] * 2 * hp))
        bp = _band_positions(rng, n_band, hp, b0, b1, 0.45)
        order = np.lexsort((bp[:, 1], bp[:, 0]))
        bp = bp[order]
        b_speed = rng.uniform(0.95, 1.2)
        b_dir = 1.0 if rng.random() < 0.5 else -1.0
        band = {"y0": b0, "y1": b1, "half_period": hp, "speed": float(b_speed), "direction": b_dir,
                "density": band_cfg["density"]}
        zc = rng.uniform(-2.0, 2.0)
        transit = np.array([zc - 3.0, zc + 3.0, b0, b1])
        band_phase0 = rng.uniform(0, 2 * np.pi, n_band)
    else:
        n_band = 0
        bp = np.zeros((0, 2))
        band, transit, band_phase0 = None, None, np.zeros(0)

    S = n_free + n_band
    slot_height = rng.uniform(1.50, 1.95, S)
    slot_bulk = rng.uniform(0.9, 1.15, S)
    slot_kind = np.concatenate([kind, np.full(n_band, 2, np.int8)])
    trng = np.random.default_rng([int(seed), 41, 0 if preset == "sparse" else 1])
    tex, short = [], np.zeros(S, bool)
    for i in range(S):
        t, traits = tx.person_texture(trng, slot_height[i])
        tex.append(t)
        short[i] = traits["short_sleeve"]
    person_tex = tx.pack_textures(tex, min_size=4)
    speed_all = np.concatenate([speed, np.full(n_band, band["speed"] if band else 0.0)])

    # ---- simulate the free people
    dyn = np.random.default_rng([int(seed), 51, 0 if preset == "sparse" else 1])
    traj_xy, traj_h, traj_ph, traj_v = _simulate(dyn, pos, heading0, phase0, speed, kind, yl,
                                                 slot_height[:n_free], n_frames + 1, fps)

    noise3 = tx.noise_volume(np.random.default_rng([int(seed), 61]), 32)
    ground_tex = _static_textures(int(seed))
    wall_tex = _wall_textures(seed, band_cfg)
    walls = np.array([[ox, oy, ux, uy, nx, ny, L, H] for _nm, (ox, oy), (ux, uy), (nx, ny), L, H, _s in WALLS_SPEC])
    return World(
        preset=preset, seed=int(seed), fps=float(fps), n_frames=n_frames,
        walls=walls, wall_names=tuple(w[0] for w in WALLS_SPEC),
        textures=tx.concat_textures([ground_tex, wall_tex, person_tex]),
        tex_wall0=1, tex_person0=1 + wall_tex.count, wall_texel=0.025, ground_texel=0.02,
        ground_origin=np.array([-20.48, -20.48]), noise3=noise3,
        slot_height=slot_height, slot_bulk=slot_bulk, slot_kind=slot_kind, slot_short_sleeve=short,
        speed=speed_all, traj_xy=traj_xy, traj_heading=traj_h, traj_phase=traj_ph, traj_speed=traj_v,
        band_x0=bp[:, 0].copy(), band_y=bp[:, 1].copy(), band_phase0=band_phase0, band=band,
        transit_zone=transit, walk_region=WALK_REGION.copy(), sun=SUN.copy(),
    )


def _push_out(xy: np.ndarray, obstacles: np.ndarray, clearance: float = 0.3) -> np.ndarray:
    """Move points ``(n, 2)`` out of the discs ``(m, 3)`` (x, y, radius) plus ``clearance``."""
    out = xy.copy()
    for ox, oy, r in obstacles:
        d = out - (ox, oy)
        dist = np.linalg.norm(d, axis=1)
        inside = dist < r + clearance
        if inside.any():
            dd = np.where(dist[inside, None] > 1e-9, d[inside] / np.maximum(dist[inside, None], 1e-9), (1.0, 0.0))
            out[inside] = (ox, oy) + dd * (r + clearance)
    return out


def _stride(height):
    """Length of a full gait cycle (two steps), metres."""
    return 1.45 * height / 1.75


def _simulate(rng, pos, heading, phase, speed, kind, ylim, height, n_frames, fps, region=WALK_REGION,
              obstacles=None, group=None, group_offset=None):
    """Causal simulation of walkers (way points, slow turns, repulsion, hard core).

    ``region`` is the convex polygon walkers stay in; ``obstacles`` ``(m, 3)`` are static discs
    ``x, y, radius`` that walkers keep 0.3 m away from; ``group`` ``(n,)`` (-1 for none) makes
    walkers of one group share a way point (each at its ``group_offset`` ``(n, 2)`` from it)
    and not repel each other.
    """
    n = pos.shape[0]
    dt = 1.0 / fps
    xy = np.zeros((n_frames, n, 2))
    hh = np.zeros((n_frames, n))
    ph = np.zeros((n_frames, n))
    vv = np.zeros((n_frames, n))
    p = pos.copy()
    h = heading.copy()
    phi = phase.copy()
    walker = kind == 0
    wp = p.copy()
    grouped = group is not None and bool(np.any(group >= 0))
    for i in np.nonzero(walker)[0]:
        if grouped and group[i] >= 0:
            continue
        wp[i] = _sample_region(rng, region, ylim[i, 0], ylim[i, 1], 0.5)
    if grouped:
        gids = np.unique(group[group >= 0])
        gwp = {g: _sample_region(rng, region, ylim[group == g, 0].max(), ylim[group == g, 1].min(), 1.5) for g in gids}
        same = (group[:, None] == group[None, :]) & (group[:, None] >= 0)
        for i in np.nonzero(walker & (group >= 0))[0]:
            wp[i] = gwp[group[i]] + group_offset[i]
    stand_T = rng.uniform(6.0, 12.0, n)
    stand_a = rng.uniform(0.2, 0.6, n)
    stand_ph = rng.uniform(0, 2 * np.pi, n)
    h_stand0 = h.copy()
    # walkers start heading towards their way point
    d = wp - p
    h[walker] = np.arctan2(d[walker, 1], d[walker, 0])
    omega = math.radians(60.0)
    dmin = 0.55
    v_now = np.zeros(n)
    for k in range(n_frames):
        t = k * dt
        h_out = h.copy()
        st = ~walker
        h_out[st] = h_stand0[st] + stand_a[st] * np.sin(2 * np.pi * t / stand_T[st] + stand_ph[st])
        xy[k], hh[k], ph[k], vv[k] = p, h_out, phi, v_now
        # ---- step k -> k + 1
        d = wp - p
        dist = np.linalg.norm(d, axis=1)
        for i in np.nonzero(walker & (dist < 0.7))[0]:
            if grouped and group[i] >= 0:
                continue
            for _ in range(50):
                q = _sample_region(rng, region, ylim[i, 0], ylim[i, 1], 0.5)
                if np.linalg.norm(q - p[i]) > 3.0:
                    break
            wp[i] = q
        if grouped:
            for g in gids:
                m = walker & (group == g)
                if np.linalg.norm(p[m].mean(axis=0) - gwp[g]) < 1.0:
                    for _ in range(50):
                        q = _sample_region(rng, region, ylim[m, 0].max(), ylim[m, 1].min(), 1.5)
                        if np.linalg.norm(q - p[m].mean(axis=0)) > 3.0:
                            break
                    gwp[g] = q
                wp[m] = gwp[g] + group_offset[m]
        d = wp - p
        want = np.arctan2(d[:, 1], d[:, 0])
        dh = (want - h + np.pi) % (2 * np.pi) - np.pi
        h = np.where(walker, h + np.clip(dh, -omega * dt, omega * dt), h)
        v = np.column_stack([np.cos(h), np.sin(h)]) * speed[:, None]
        # repulsion between people within 1.1 m
        diff = p[:, None, :] - p[None, :, :]
        r = np.linalg.norm(diff, axis=2) + np.eye(n) * 1e3
        w = np.clip(1.1 - r, 0, None) / r
        if grouped:
            w = np.where(same, 0.0, w)
        push = 1.2 * (w[:, :, None] * diff).sum(axis=1)
        v = np.where(walker[:, None], v + push, 0.0)
        sp = np.linalg.norm(v, axis=1)
        lim = 1.25 * np.maximum(speed, 1e-9)
        v *= np.where(sp > lim, lim / np.maximum(sp, 1e-12), 1.0)[:, None]
        p_new = p + v * dt
        # hard core (walkers give way; standing people do not move), then the region: a
        # walker pushed against the border slides along it
        for _ in range(6):
            diff = p_new[:, None, :] - p_new[None, :, :]
            r = np.linalg.norm(diff, axis=2) + np.eye(n) * 1e3
            over = np.clip(dmin + 0.01 - r, 0, None)
            if not over.any():
                break
            share = np.where(walker[None, :], 0.5, 1.0) * walker[:, None]
            corr = ((over * share / r)[:, :, None] * diff).sum(axis=1)
            p_new = p_new + corr
            if obstacles is not None and len(obstacles):
                p_new[walker] = _push_out(p_new[walker], obstacles)
            p_new[walker] = _clamp_region(p_new[walker], region, ylim[walker], 0.0)
        p_new[walker] = _clamp_region(p_new[walker], region, ylim[walker], 0.0)
        step = np.linalg.norm(p_new - p, axis=1)
        phi = phi + 2 * np.pi * step / _stride(height)
        v_now = step * fps
        p = p_new
    return xy, hh, ph, vv


def people_state(world: World, frame: int) -> PeopleState:
    """The people of ``world`` at ``frame`` (``0 <= frame < world.n_frames``)."""
    frame = int(frame)
    if not 0 <= frame < world.n_frames:
        raise ValueError(f"frame {frame} outside the simulated range 0..{world.n_frames - 1}")
    nf = world.n_free
    t = frame / world.fps
    kind = world.slot_kind[:nf]
    x, y = world.traj_xy[frame, :, 0], world.traj_xy[frame, :, 1]
    head = world.traj_heading[frame]
    phase = world.traj_phase[frame]
    # velocity of the step to the next frame (simulated one frame past the horizon)
    v = (world.traj_xy[frame + 1] - world.traj_xy[frame]) * world.fps
    ids = np.arange(nf)
    slots = np.arange(nf)
    standing = kind == 1
    if world.band is not None:
        b = world.band
        hp, P = b["half_period"], 2 * b["half_period"]
        xb = world.band_x0 + b["direction"] * b["speed"] * t
        lap = np.floor((xb + hp) / P).astype(np.int64)
        xb = xb - lap * P
        nb = xb.shape[0]
        bslot = nf + np.arange(nb)
        x = np.concatenate([x, xb])
        y = np.concatenate([y, world.band_y])
        head = np.concatenate([head, np.full(nb, 0.0 if b["direction"] > 0 else np.pi)])
        phase = np.concatenate([phase, world.band_phase0 + 2 * np.pi * b["speed"] * t / _stride(world.slot_height[bslot])])
        v = np.vstack([v, np.column_stack([np.full(nb, b["direction"] * b["speed"]), np.zeros(nb)])])
        ids = np.concatenate([ids, bslot + np.abs(lap) * world.n_slots])
        slots = np.concatenate([slots, bslot])
        standing = np.concatenate([standing, np.zeros(nb, bool)])
    height = world.slot_height[slots]
    bob = np.where(standing, 0.0, 0.015 * 0.5 * (1 - np.cos(2 * phase)))
    return PeopleState(frame=frame, person_id=ids.astype(np.int64), slot=slots.astype(np.int64),
                       x=np.asarray(x, float), y=np.asarray(y, float), heading=np.asarray(head, float),
                       height=height, top=height - bob, vx=v[:, 0].copy(), vy=v[:, 1].copy(),
                       phase=np.asarray(phase, float), standing=standing)


# --------------------------------------------------------------------------- bodies

def body_primitives(world: World, state: PeopleState) -> tuple[np.ndarray, np.ndarray]:
    """The quadrics of every person of ``state``.

    Returns
    -------
    prims : (P, 17) float64
        One row per primitive: ``type`` (0 ellipsoid, 1 capsule), ``person`` (row in
        ``state``), ``row0, row1`` (texture rows at the bottom / top of the part), ``a`` (3:
        ellipsoid centre or capsule bottom end), ``b`` (3: ellipsoid semi-axes forward,
        lateral, up, or capsule top end), ``r`` (capsule radius), ``cos, sin`` of the
        heading, noise amplitude, texel size (m), skin fraction (capsule part from the
        bottom drawn with the skin rows), part id.
    start : (n + 1,) int64
        Primitives of person ``i`` are rows ``start[i]:start[i + 1]``.
    """
    n = len(state)
    extras = world.slot_hat is not None
    per = 11 if extras else 9
    prims = np.zeros((n * per, N_PCOLS))
    if n == 0:
        return prims, np.zeros(1, np.int64)
    Hh = state.height
    s = Hh / 1.75
    bulk = world.slot_bulk[state.slot]
    bob = state.height - state.top
    c, sn = np.cos(state.heading), np.sin(state.heading)
    walk = ~state.standing
    spd = np.hypot(state.vx, state.vy)
    amp = np.where(walk, np.clip(0.42 * spd / 1.3, 0.0, 0.45), 0.0)
    sw = amp * np.sin(state.phase)
    short = world.slot_short_sleeve[state.slot]

    def world_pt(lx, ly, lz):
        return np.column_stack([state.x + lx * c - ly * sn, state.y + lx * sn + ly * c, lz])

    def put(k, typ, row0, row1, a, b, r, noise, texel, skin=0.0):
        rows = np.arange(n) * per + k
        prims[rows, P_TYPE] = typ
        prims[rows, P_PERSON] = np.arange(n)
        prims[rows, P_ROW0] = row0
        prims[rows, P_ROW1] = row1
        prims[rows, P_A:P_A + 3] = a
        prims[rows, P_B:P_B + 3] = b
        prims[rows, P_R] = r
        prims[rows, P_COS] = c
        prims[rows, P_SIN] = sn
        prims[rows, P_NOISE] = noise
        prims[rows, P_TEXEL] = texel
        prims[rows, P_SKIN] = skin
        prims[rows, P_PART] = k

    z0 = np.zeros(n)
    hat = world.slot_hat[state.slot] if extras else z0
    # head: ellipsoid whose top is exactly the head point (or sits under the hat, whose top is)
    az = 0.115 * s
    head_top = state.top - 0.7 * hat
    put(0, PRIM_ELLIPSOID, 128.0, 160.0, world_pt(z0, z0, head_top - az),
        np.column_stack([0.1 * s, 0.083 * s, az]), 0.0, 0.16, 0.008)
    # neck
    put(1, PRIM_CAPSULE, 64.0, 72.0, world_pt(z0, z0, head_top - 2 * az - 0.07 * s),
        world_pt(z0, z0, head_top - az), 0.05 * s, 0.04, 0.01)
    # torso and pelvis
    put(2, PRIM_ELLIPSOID, 72.0, 128.0, world_pt(z0, z0, 0.67 * Hh - bob),
        np.column_stack([0.12 * s * bulk, 0.19 * s * bulk, 0.165 * Hh]), 0.0, 0.12, 0.011)
    put(3, PRIM_ELLIPSOID, 50.0, 64.0, world_pt(z0, z0, 0.53 * Hh - bob),
        np.column_stack([0.11 * s * bulk, 0.16 * s * bulk, 0.065 * Hh]), 0.0, 0.12, 0.012)
    # shoulders: a flat wide ellipsoid on top of the torso
    put(8, PRIM_ELLIPSOID, 112.0, 128.0, world_pt(z0, z0, 0.79 * Hh - bob),
        np.column_stack([0.105 * s * bulk, 0.2 * s * bulk, 0.05 * Hh]), 0.0, 0.12, 0.011)
    # legs: from the foot (ground contact) to the hip
    r_leg = 0.065 * s * bulk
    hip_z = 0.5 * Hh - bob
    for k, side, a_leg in ((4, 1.0, sw), (5, -1.0, -sw)):
        ly = side * 0.085 * s * bulk
        foot = world_pt((hip_z - r_leg) * np.tan(a_leg), ly, r_leg)
        hip = world_pt(z0, ly, hip_z)
        put(k, PRIM_CAPSULE, 0.0, 56.0, foot, hip, r_leg, 0.12, 0.014)
    # arms: from the hand to the shoulder, swinging against the leg of the same side
    r_arm = 0.042 * s
    sh_z = 0.81 * Hh - bob
    L_arm = 0.37 * Hh
    for k, side, b_arm in ((6, 1.0, -0.6 * sw), (7, -1.0, 0.6 * sw)):
        ly = side * (0.19 * s * bulk + 0.035 * s)
        hand = world_pt(L_arm * np.sin(b_arm), ly + side * 0.03, sh_z - L_arm * np.cos(b_arm))
        shoulder = world_pt(z0, ly, sh_z)
        skin = np.where(short, 0.55, 0.12)
        put(k, PRIM_CAPSULE, 72.0, 128.0, hand, shoulder, r_arm, 0.12, 0.011, skin)
    if extras:
        # a primitive a person does not have is a tiny ellipsoid inside the torso (never seen)
        hidden = world_pt(z0, z0, 0.67 * Hh - bob)
        tiny = np.full((n, 3), 1e-3)
        has = hat > 0
        put(9, PRIM_ELLIPSOID, 150.0, 160.0, np.where(has[:, None], world_pt(z0, z0, state.top - hat), hidden),
            np.where(has[:, None], np.column_stack([0.112 * s, 0.096 * s, np.maximum(hat, 1e-3)]), tiny),
            0.0, 0.1, 0.008)
        bag = world.slot_bag[state.slot]
        back = world_pt(-(0.12 * s * bulk + 0.08), z0, 0.66 * Hh - bob)
        side = world_pt(0.02 + z0, -(0.21 * s * bulk + 0.07), 0.52 * Hh - bob)
        hand_r = prims[np.arange(n) * per + 6, P_A:P_A + 3]
        held = hand_r - np.column_stack([z0, z0, 0.16 + z0])
        centre = np.where((bag == 1)[:, None], back, np.where((bag == 2)[:, None], side,
                                                              np.where((bag == 3)[:, None], held, hidden)))
        axes = np.where((bag == 1)[:, None], np.column_stack([0.09 * bulk, 0.15 * bulk, 0.2 + z0]),
                        np.where((bag == 2)[:, None], np.column_stack([0.06 + z0, 0.04 + z0, 0.13 + z0]),
                                 np.where((bag == 3)[:, None], np.column_stack([0.13 + z0, 0.05 + z0, 0.17 + z0]),
                                          tiny)))
        put(10, PRIM_ELLIPSOID, 0.5, 3.5, centre, axes, 0.0, 0.1, 0.012)
    start = np.arange(n + 1, dtype=np.int64) * per
    return prims, start
