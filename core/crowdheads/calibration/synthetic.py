"""Synthetic point and segment data for the calibration steps (tests and benchmarks).

Built from :mod:`crowdheads.camera` only: three ``look_at`` cameras over a square of
ground, people (points between 0 and 1.9 m above the ground), two perpendicular building
facades, and the line segments of those facades (vertical edges, horizontal edges in the two
facade directions).  Nothing here is read by a calibration step: it produces the *inputs*
(noisy pixels, segments) and the truth to compare with.

Examples
--------
>>> cams, ref = synthetic_rig()
>>> sorted(cams), ref
(['center', 'left', 'right'], 'center')
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import camera as cm

__all__ = ["synthetic_rig", "SyntheticPoints", "synthetic_points", "synthetic_segments",
           "FACADES"]

# facades: (origin (3,), horizontal unit direction (3,), width m, height m)
FACADES = (
    (np.array([-22.0, 26.0, 0.0]), np.array([1.0, 0.0, 0.0]), 40.0, 14.0),   # wall y = 26
    (np.array([18.0, 26.0, 0.0]), np.array([0.0, -1.0, 0.0]), 22.0, 12.0),   # wall x = 18
)


def synthetic_rig(size=(960, 540), f: float = 900.0) -> tuple[dict, str]:
    """Three cameras ``left, center, right`` (reference ``center``) about 10 m apart, 6-8 m up.

    Returns
    -------
    cameras : dict of str -> Camera
    reference : str
    """
    w, h = size
    K = cm.intrinsics(f, f, (w - 1) / 2.0, (h - 1) / 2.0)
    cams = {
        "left": cm.look_at(K, eye=(-9.0, -16.5, 6.4), target=(1.0, 6.0, 0.0), width=w, height=h, id="left"),
        "center": cm.look_at(K, eye=(0.0, -19.0, 7.5), target=(0.0, 5.0, 0.0), width=w, height=h,
                             id="center"),
        "right": cm.look_at(K, eye=(9.5, -17.0, 6.8), target=(-1.0, 6.0, 0.0), width=w, height=h, id="right"),
    }
    return cams, "center"


@dataclass(frozen=True, eq=False)
class SyntheticPoints:
    """Synthetic matches.

    Attributes
    ----------
    X : (N, 3) array
        World points (NaN rows for outliers).
    kind : (N,) array of str
        ``"ground"``, ``"person"``, ``"facade"`` or ``"outlier"``.
    x : dict of str -> (N, 2) array
        Noisy pixels per camera (outliers: random pixels).
    """

    X: np.ndarray
    kind: np.ndarray
    x: dict


def _visible(cams, X):
    ok = np.ones(len(X), bool)
    for c in cams.values():
        p = c.project(X)
        ok &= ((c.depth(X) > 0.5) & (p[:, 0] >= 0) & (p[:, 0] <= c.width - 1)
               & (p[:, 1] >= 0) & (p[:, 1] <= c.height - 1))
    return ok


def synthetic_points(cams: dict, n_ground=400, n_person=600, n_facade=300, n_outliers=100,
                     noise_px=0.3, seed=0, area=((-10.0, 10.0), (-4.0, 18.0))) -> SyntheticPoints:
    """Random world points seen by every camera, projected with Gaussian noise, plus outliers.

    People: random positions on the ground, points at a uniform height in [0.1, 1.9] m within
    0.25 m of the person's axis.  Facades: points on :data:`FACADES`.
    """
    rng = np.random.default_rng(seed)
    (x0, x1), (y0, y1) = area

    def draw(n, maker):
        out = np.zeros((0, 3))
        while len(out) < n:
            X = maker(4 * n + 10)
            out = np.vstack([out, X[_visible(cams, X)]])
        return out[:n]

    def ground(m):
        return np.column_stack([rng.uniform(x0, x1, m), rng.uniform(y0, y1, m), np.zeros(m)])

    def person(m):
        g = ground(m)
        g[:, :2] += rng.normal(0, 0.15, (m, 2))
        g[:, 2] = rng.uniform(0.1, 1.9, m)
        return g

    def facade(m):
        k = rng.integers(0, len(FACADES), m)
        X = np.zeros((m, 3))
        for f, (o, d, wdt, hgt) in enumerate(FACADES):
            s = k == f
            X[s] = (o + rng.uniform(0, wdt, s.sum())[:, None] * d
                    + rng.uniform(0.2, hgt, s.sum())[:, None] * np.array([0, 0, 1.0]))
        return X

    parts = [draw(n_ground, ground), draw(n_person, person), draw(n_facade, facade)]
    kinds = ["ground"] * n_ground + ["person"] * n_person + ["facade"] * n_facade
    X = np.vstack(parts + [np.full((n_outliers, 3), np.nan)])
    kinds = np.array(kinds + ["outlier"] * n_outliers)
    x = {}
    for cid, c in cams.items():
        p = np.empty((len(X), 2))
        good = kinds != "outlier"
        p[good] = c.project(X[good]) + rng.normal(0, noise_px, (good.sum(), 2))
        p[~good] = np.column_stack([rng.uniform(0, c.width - 1, n_outliers),
                                    rng.uniform(0, c.height - 1, n_outliers)])
        x[cid] = p
    return SyntheticPoints(X, kinds, x)


def synthetic_segments(cam: cm.Camera, n_per_direction=40, noise_px=0.3, n_outliers=60,
                       seed=0, min_length=30.0) -> np.ndarray:
    """Image segments (N, 4) ``[x1, y1, x2, y2]`` of facade edges (3 Manhattan directions) + clutter.

    Vertical edges and horizontal edges along both facade directions are drawn on
    :data:`FACADES`, projected, clipped to the image, and their end points perturbed by
    ``noise_px``; ``n_outliers`` random segments are added.
    """
    rng = np.random.default_rng(seed)
    segs = []
    for kind in range(3):
        got = 0
        tries = 0
        while got < n_per_direction and tries < 50 * n_per_direction:
            tries += 1
            o, d, wdt, hgt = FACADES[rng.integers(0, len(FACADES))]
            if kind == 0:          # vertical edge
                a = o + rng.uniform(0, wdt) * d
                z0, z1 = np.sort(rng.uniform(0.2, hgt, 2))
                A, B = a + [0, 0, z0], a + [0, 0, z1]
            else:                  # horizontal edge along one of the two facade directions
                o, d, wdt, hgt = FACADES[kind - 1]
                s0, s1 = np.sort(rng.uniform(0, wdt, 2))
                z = rng.uniform(0.2, hgt)
                A, B = o + s0 * d + [0, 0, z], o + s1 * d + [0, 0, z]
            P = np.vstack([A, B])
            if np.any(cam.depth(P) < 0.5):
                continue
            p = cam.project(P)
            if np.any(p < 0) or np.any(p[:, 0] > cam.width - 1) or np.any(p[:, 1] > cam.height - 1):
                continue
            if np.linalg.norm(p[1] - p[0]) < min_length:
                continue
            segs.append((p + rng.normal(0, noise_px, (2, 2))).ravel())
            got += 1
    for _ in range(n_outliers):
        c = rng.uniform([0, 0], [cam.width - 1, cam.height - 1])
        ang = rng.uniform(0, np.pi)
        L = rng.uniform(min_length, 3 * min_length)
        d = 0.5 * L * np.array([np.cos(ang), np.sin(ang)])
        segs.append(np.concatenate([c - d, c + d]))
    segs = np.array(segs, dtype=np.float64).reshape(-1, 4)
    return segs[rng.permutation(len(segs))]
