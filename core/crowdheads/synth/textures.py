"""Procedural textures of the synthetic scene, fixed to the surfaces in 3D.

Every texture is an albedo image (uint8 RGB, values / 255 are linear reflectances) in
*metric* surface coordinates, so that a surface looks alike from every camera:

* the ground: ``(x, y)`` world metres -> irregular paving stones (a jittered-grid Voronoi
  pattern with per-stone tint, dark joints, grain and stains); nothing periodic;
* a facade: ``(s, z)`` metres along the wall and up -> stone blocks or plaster, a plinth,
  cornices, rows of framed windows with mullions and sills, doors, pilasters, grime;
* a person: rows = garment part (trousers, skin strip, shirt, head), columns = arc length
  around the part -> clothes with stripes, checks, spots or noise at several scales, a
  face and hair.

Textures are stored as mip pyramids packed in one flat array (:class:`TextureSet`) so the
renderer can filter them (trilinear) at the footprint of a pixel: the images are
anti-aliased without shooting many rays per pixel.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit

__all__ = ["TextureSet", "pack_textures", "concat_textures", "value_noise", "fbm", "ground_texture",
           "ground_texture_style", "GROUND_STYLES", "material_texture",
           "facade_texture", "person_texture", "noise_volume", "PERSON_ROWS", "PERSON_COLS",
           "PERSON_TEXEL", "ROWS"]

# person texture layout: rows [0, 64) trousers (bottom -> top), [64, 72) skin (hands, neck),
# [72, 128) shirt (bottom -> top), [128, 160) head (chin -> crown); columns wrap around.
PERSON_ROWS = 160
PERSON_COLS = 96
PERSON_TEXEL = 0.011  # metres per column (arc length); the table wraps every 1.056 m
ROWS = {"trousers": (0.0, 64.0), "skin": (64.0, 72.0), "shirt": (72.0, 128.0), "head": (128.0, 160.0)}


@dataclass(frozen=True, eq=False)
class TextureSet:
    """Mip-mapped RGB textures packed in one flat array.

    Attributes
    ----------
    data : (N,) uint32
        All levels of all textures, row-major, one texel per word (``r | g << 8 | b << 16``).
    meta : (n_textures, n_levels, 3) int64
        ``offset, width, height`` of each level (width 0 past the last level).
    n_levels : (n_textures,) int64
    """

    data: np.ndarray
    meta: np.ndarray
    n_levels: np.ndarray

    @property
    def count(self) -> int:
        return int(self.meta.shape[0])


def pack_textures(images: list, min_size: int = 8) -> TextureSet:
    """Build the mip pyramid of each ``(h, w, 3)`` uint8 image and pack them all."""
    levels_all = []
    for img in images:
        img = np.ascontiguousarray(img, dtype=np.uint8)
        levels = [img]
        while min(levels[-1].shape[:2]) >= 2 * min_size:
            h, w = levels[-1].shape[:2]
            levels.append(cv2.resize(levels[-1], (max(1, w // 2), max(1, h // 2)),
                                     interpolation=cv2.INTER_AREA))
        levels_all.append(levels)
    nl = max(len(l) for l in levels_all)
    meta = np.zeros((len(images), nl, 3), np.int64)
    chunks, off = [], 0
    for i, levels in enumerate(levels_all):
        for k, lev in enumerate(levels):
            h, w = lev.shape[:2]
            meta[i, k] = (off, w, h)
            word = (lev[..., 0].astype(np.uint32) | (lev[..., 1].astype(np.uint32) << 8)
                    | (lev[..., 2].astype(np.uint32) << 16))
            chunks.append(word.reshape(-1))
            off += h * w
    data = np.concatenate(chunks) if chunks else np.zeros(0, np.uint32)
    return TextureSet(data, meta, np.array([len(l) for l in levels_all], np.int64))


def concat_textures(sets: list) -> TextureSet:
    """One :class:`TextureSet` with the textures of ``sets`` in order (indices shift by count)."""
    nl = max(t.meta.shape[1] for t in sets)
    metas, datas, off = [], [], 0
    for t in sets:
        m = np.zeros((t.meta.shape[0], nl, 3), np.int64)
        m[:, : t.meta.shape[1]] = t.meta
        m[:, :, 0] += off
        metas.append(m)
        datas.append(t.data)
        off += t.data.shape[0]
    return TextureSet(np.concatenate(datas), np.concatenate(metas), np.concatenate([t.n_levels for t in sets]))


# --------------------------------------------------------------------------- noise

def value_noise(rng: np.random.Generator, h: int, w: int, cell: float) -> np.ndarray:
    """Smooth non-periodic noise (h, w) float32, zero mean, unit-ish std, feature size ``cell`` px."""
    cell = max(float(cell), 1.0)
    gh, gw = int(np.ceil(h / cell)) + 3, int(np.ceil(w / cell)) + 3
    g = rng.standard_normal((gh, gw)).astype(np.float32)
    big = cv2.resize(g, (int(round(gw * cell)), int(round(gh * cell))), interpolation=cv2.INTER_CUBIC)
    o = int(cell)
    out = big[o:o + h, o:o + w]
    if out.shape != (h, w):  # tiny sizes
        out = cv2.resize(big, (w, h), interpolation=cv2.INTER_LINEAR)
    return np.ascontiguousarray(out)


def fbm(rng: np.random.Generator, h: int, w: int, cells, gains) -> np.ndarray:
    """Sum of :func:`value_noise` octaves with the given feature sizes (px) and gains."""
    out = np.zeros((h, w), np.float32)
    for c, g in zip(cells, gains):
        out += np.float32(g) * value_noise(rng, h, w, c)
    return out


def noise_volume(rng: np.random.Generator, n: int = 32) -> np.ndarray:
    """Periodic smooth 3D noise ``(n, n, n)`` float32 with zero mean and unit std."""
    from scipy.ndimage import gaussian_filter

    v = gaussian_filter(rng.standard_normal((n, n, n)), 1.0, mode="wrap")
    v = (v - v.mean()) / (v.std() + 1e-12)
    return np.ascontiguousarray(v, dtype=np.float32)


@njit(cache=True)
def _voronoi(h, w, cell, jitter, warp_x, warp_y):
    """Jittered-grid Voronoi: nearest-site id (h, w) int64 and joint distance (px)."""
    gw = jitter.shape[1]
    ids = np.empty((h, w), np.int64)
    edge = np.empty((h, w), np.float32)
    for i in range(h):
        for j in range(w):
            px = (j + 0.5 + warp_x[i, j]) / cell
            py = (i + 0.5 + warp_y[i, j]) / cell
            cx = int(np.floor(px))
            cy = int(np.floor(py))
            d1 = 1e9
            d2 = 1e9
            best = 0
            for dy in range(-1, 2):
                for dx in range(-1, 2):
                    gx = cx + dx
                    gy = cy + dy
                    if gx < 0 or gy < 0 or gx >= gw or gy >= jitter.shape[0]:
                        continue
                    sx = gx + jitter[gy, gx, 0]
                    sy = gy + jitter[gy, gx, 1]
                    d = (px - sx) ** 2 + (py - sy) ** 2
                    if d < d1:
                        d2 = d1
                        d1 = d
                        best = gy * gw + gx
                    elif d < d2:
                        d2 = d
            ids[i, j] = best
            edge[i, j] = 0.5 * (np.sqrt(d2) - np.sqrt(d1)) * cell
    return ids, edge


def _to_u8(img: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(img * 255.0), 0, 255).astype(np.uint8)


# --------------------------------------------------------------------------- ground

def ground_texture(rng: np.random.Generator, n: int = 2048, texel: float = 0.02) -> np.ndarray:
    """Albedo of the ground, ``(n, n, 3)`` uint8, ``texel`` metres per texel.

    Irregular paving stones (about 0.25-0.6 m, size varying over the square), each with its
    own tint, dark joints, stone grain at 2-8 cm, dirt stains at 1-10 m and gravel speckle.
    """
    # stone size varies slowly across the plaza
    cell = 0.38 / texel
    warp_x = fbm(rng, n, n, (cell * 0.7, cell * 3), (cell * 0.12, cell * 0.25))
    warp_y = fbm(rng, n, n, (cell * 0.7, cell * 3), (cell * 0.12, cell * 0.25))
    gn = int(np.ceil(n / cell)) + 4
    jitter = rng.uniform(0.1, 0.9, (gn, gn, 2))
    ids, edge = _voronoi(n, n, cell, jitter, warp_x, warp_y)
    n_sites = gn * gn
    # per-stone tint: grey-beige family with occasional darker/reddish stones
    lum = rng.uniform(0.55, 1.0, n_sites) * np.where(rng.random(n_sites) < 0.12, 0.7, 1.0)
    hue = rng.normal(0, 1, (n_sites, 3)) * np.array([0.035, 0.03, 0.045]) + np.array([1.0, 0.97, 0.9])
    reddish = rng.random(n_sites) < 0.08
    hue[reddish] *= np.array([1.12, 0.93, 0.82])
    tint = (lum[:, None] * hue * np.array([0.50, 0.47, 0.42])).astype(np.float32)
    # grain inside stones (2-8 cm), stains (1-10 m), speckle (one texel), worn / sandy patches
    grain = fbm(rng, n, n, (1.5, 3.0, 6.0), (0.10, 0.08, 0.06))
    stain = fbm(rng, n, n, (60.0, 200.0, 500.0), (0.07, 0.09, 0.10))
    speck = rng.standard_normal((n, n), dtype=np.float32)
    patch = value_noise(rng, n, n, 90.0)
    return _compose_ground(ids, edge, tint, grain, stain, speck, patch)


@njit(cache=True)
def _sstep(e0, e1, x):
    t = min(max((x - e0) / (e1 - e0), 0.0), 1.0)
    return t * t * (3.0 - 2.0 * t)


@njit(cache=True)
def _compose_ground(ids, edge, tint, grain, stain, speck, patch):
    h, w = ids.shape
    out = np.empty((h, w, 3), np.uint8)
    for i in range(h):
        for j in range(w):
            shade = 1.0 + grain[i, j] + stain[i, j] + 0.05 * speck[i, j]
            joint = 1.0 - 0.62 * (1.0 - _sstep(0.25, 1.1, edge[i, j]))
            p = patch[i, j]
            m = shade * joint * (1.0 - 0.18 * _sstep(1.2, 2.0, p)) * (1.0 + 0.15 * _sstep(1.3, 2.1, -p))
            k = ids[i, j]
            for c in range(3):
                v = tint[k, c] * m * 255.0
                out[i, j, c] = min(max(int(v + 0.5), 0), 255)
    return out


# --------------------------------------------------------------------------- facades

def _rect(img, s0, s1, z0, z1, texel, colour=None, mul=None):
    """Fill / multiply the rectangle [s0, s1] x [z0, z1] (metres) with anti-aliased edges."""
    h, w = img.shape[:2]
    j0, j1 = max(int(np.floor(s0 / texel)) - 1, 0), min(int(np.ceil(s1 / texel)) + 1, w)
    i0, i1 = max(int(np.floor(z0 / texel)) - 1, 0), min(int(np.ceil(z1 / texel)) + 1, h)
    if j1 <= j0 or i1 <= i0:
        return
    sj = (np.arange(j0, j1) + 0.5) * texel
    zi = (np.arange(i0, i1) + 0.5) * texel
    cov_s = np.clip((np.minimum(sj + texel / 2, s1) - np.maximum(sj - texel / 2, s0)) / texel, 0, 1)
    cov_z = np.clip((np.minimum(zi + texel / 2, z1) - np.maximum(zi - texel / 2, z0)) / texel, 0, 1)
    a = (cov_z[:, None] * cov_s[None, :])[..., None].astype(np.float32)
    sub = img[i0:i1, j0:j1]
    if colour is not None:
        c = np.asarray(colour, np.float32)
        if c.ndim == 1:
            c = c[None, None, :]
        sub[:] = sub * (1 - a) + c * a
    if mul is not None:
        m = np.asarray(mul, np.float32)
        if m.ndim < 3:
            m = m[..., None] if m.ndim == 2 else m[None, None, None]
        sub[:] = sub * (1 - a) + sub * m * a


def facade_texture(rng: np.random.Generator, length: float, height: float, texel: float = 0.025,
                   style: int = 0, doors=()) -> np.ndarray:
    """Albedo of a facade, ``(rows, cols, 3)`` uint8: row ``i`` is height ``(i + 0.5) texel``.

    Parameters
    ----------
    length, height : float
        Wall size, metres.
    style : int
        0 stone blocks, 1 plaster, 2 cladding panels, 3 brick (repetitive), 4 glass curtain
        wall (no windows).
    doors : sequence of (s0, s1, z1)
        Openings (metres along the wall, from the ground to ``z1``) drawn as dark doorways.
    """
    if style == 4:
        return _glass_facade(rng, length, height, texel, doors)
    w, h = int(np.ceil(length / texel)), int(np.ceil(height / texel))
    base_col = {0: (0.62, 0.56, 0.47), 1: (0.72, 0.66, 0.58), 2: (0.55, 0.58, 0.6),
                3: (0.52, 0.27, 0.2)}[style if style == 3 else style % 3]
    base_col = np.array(base_col, np.float32) * rng.uniform(0.9, 1.08, 3).astype(np.float32)
    img = np.ones((h, w, 3), np.float32) * base_col
    noise = fbm(rng, h, w, (1.5, 4, 12, 60), (0.05, 0.06, 0.05, 0.06))
    img *= (1 + noise)[..., None]
    if style == 3:  # brick in stretcher bond: small, strictly repetitive units
        bw, bh, mj = 0.215, 0.065, 0.01
        rows = int(height / (bh + mj)) + 1
        tint = rng.uniform(0.85, 1.15, (rows, int(length / (bw + mj)) + 2)).astype(np.float32)
        ii = np.arange(h)[:, None]
        jj = np.arange(w)[None, :]
        zz = (ii + 0.5) * texel
        ss = (jj + 0.5) * texel
        course = (zz // (bh + mj)).astype(np.int64)
        s_off = ss + np.where(course % 2 == 1, (bw + mj) / 2, 0.0)
        col = (s_off // (bw + mj)).astype(np.int64)
        mortar = ((zz % (bh + mj)) < mj) | ((s_off % (bw + mj)) < mj)
        t = tint[np.minimum(course, rows - 1), np.minimum(col, tint.shape[1] - 1)]
        img *= np.where(mortar, 1.45, t)[..., None]
    elif style % 3 == 0:  # stone blocks in courses, random lengths
        course = 0.36
        z = 0.0
        while z < height:
            s = -rng.uniform(0, 0.8)
            while s < length:
                L = rng.uniform(0.45, 0.95)
                _rect(img, s + 0.008, s + L - 0.008, z + 0.008, z + course - 0.008, texel,
                      mul=np.float32(rng.uniform(0.86, 1.12)))
                _rect(img, s, s + 0.012, z, z + course, texel, mul=np.float32(0.72))
                s += L
            _rect(img, 0, length, z, z + 0.012, texel, mul=np.float32(0.72))
            z += course
    elif style % 3 == 2:  # cladding panels
        pw, ph = rng.uniform(1.1, 1.5), rng.uniform(0.7, 0.9)
        for i in range(int(height / ph) + 1):
            for j in range(int(length / pw) + 1):
                _rect(img, j * pw, (j + 1) * pw, i * ph, (i + 1) * ph, texel,
                      mul=np.float32(rng.uniform(0.9, 1.1)))
                _rect(img, j * pw - 0.01, j * pw + 0.01, i * ph, (i + 1) * ph, texel, mul=np.float32(0.55))
            _rect(img, 0, length, i * ph - 0.01, i * ph + 0.01, texel, mul=np.float32(0.55))
    else:  # plaster with stains
        img *= (1 + fbm(rng, h, w, (30, 120), (0.05, 0.07)))[..., None]

    # plinth
    plinth_h = rng.uniform(0.35, 0.6)
    _rect(img, 0, length, 0, plinth_h, texel, colour=base_col * 0.55)
    _rect(img, 0, length, plinth_h - 0.03, plinth_h, texel, colour=base_col * 0.35)
    # floors, cornices, windows
    floor_h = rng.uniform(3.3, 3.8)
    spacing = rng.uniform(2.5, 3.3)
    win_w = rng.uniform(1.0, 1.4)
    n_win = int((length - 1.0) // spacing)
    margin = (length - n_win * spacing) / 2
    frame_col = np.array((0.85, 0.84, 0.8), np.float32) * rng.uniform(0.8, 1.0)
    nz = int(height // floor_h) + 1
    for f in range(nz):
        z0 = f * floor_h
        if f > 0:
            # cornice band with a dark shadow line under it: straight horizontal edges
            _rect(img, 0, length, z0 - 0.06, z0 + 0.14, texel, colour=base_col * 1.25)
            _rect(img, 0, length, z0 - 0.1, z0 - 0.06, texel, colour=base_col * 0.45)
        wz0 = z0 + (0.9 if f > 0 else 0.75)
        wz1 = z0 + (2.5 if f > 0 else 2.85)
        for k in range(n_win):
            s0 = margin + k * spacing + (spacing - win_w) / 2
            s1 = s0 + win_w
            if any(not (s1 < d0 - 0.3 or s0 > d1 + 0.3) and wz0 < dz for d0, d1, dz in doors):
                continue
            if wz1 > height - 0.2:
                continue
            # frame, glass, mullions, sill
            _rect(img, s0 - 0.09, s1 + 0.09, wz0 - 0.09, wz1 + 0.09, texel, colour=frame_col)
            glass = np.array((0.09, 0.11, 0.14), np.float32) * rng.uniform(0.7, 1.5)
            gh = max(int(np.ceil((wz1 - wz0) / texel)), 1)
            grad = np.linspace(0.8, 1.5, gh, dtype=np.float32)[:, None, None]  # sky reflection
            _rect(img, s0, s1, wz0, wz1, texel, colour=glass)
            i0, i1 = int(wz0 / texel), int(wz0 / texel) + gh
            j0, j1 = int(s0 / texel), int(np.ceil(s1 / texel))
            sub = img[i0:min(i1, h), j0:min(j1, w)]
            sub *= grad[: sub.shape[0]]
            kind = rng.random()
            if kind < 0.3:  # blinds: horizontal slats
                zb = wz1 - rng.uniform(0.3, 1.2) * (wz1 - wz0)
                zz = zb
                slat = np.array((0.7, 0.68, 0.6), np.float32) * rng.uniform(0.6, 1.1)
                while zz < wz1:
                    _rect(img, s0, s1, zz, min(zz + 0.035, wz1), texel, colour=slat)
                    zz += 0.06
            elif kind < 0.55:  # curtain
                side = rng.random() < 0.5
                cw = rng.uniform(0.25, 0.5) * win_w
                ccol = rng.uniform(0.2, 0.8, 3).astype(np.float32)
                if side:
                    _rect(img, s0, s0 + cw, wz0, wz1, texel, colour=ccol)
                else:
                    _rect(img, s1 - cw, s1, wz0, wz1, texel, colour=ccol)
            _rect(img, (s0 + s1) / 2 - 0.025, (s0 + s1) / 2 + 0.025, wz0, wz1, texel, colour=frame_col)
            zt = wz0 + 0.68 * (wz1 - wz0)
            _rect(img, s0, s1, zt - 0.025, zt + 0.025, texel, colour=frame_col)
            _rect(img, s0 - 0.16, s1 + 0.16, wz0 - 0.16, wz0 - 0.06, texel, colour=base_col * 1.3)
            # grime streaks under the sill
            zg0 = wz0 - 0.16 - 0.8
            if zg0 > 0:
                i0, i1 = int(zg0 / texel), int((wz0 - 0.16) / texel)
                j0, j1 = max(int((s0 - 0.12) / texel), 0), min(int((s1 + 0.12) / texel), w)
                if i1 > i0 and j1 > j0:
                    streak = np.clip(value_noise(rng, 1, j1 - j0, 3.0), 0, None)
                    fade = np.linspace(0.0, 1.0, i1 - i0, dtype=np.float32)[:, None] ** 1.5
                    img[i0:i1, j0:j1] *= (1 - 0.12 * streak * fade)[..., None]
    # pilasters (vertical lines) between groups of windows
    group = int(rng.integers(2, 4))
    for k in range(0, n_win + 1, group):
        s = margin + k * spacing
        _rect(img, s - 0.16, s + 0.16, plinth_h, height, texel, colour=base_col * 1.15)
        _rect(img, s + 0.16, s + 0.2, plinth_h, height, texel, colour=base_col * 0.6)
    # downpipe
    sp = rng.uniform(0.3, 0.7) * length
    _rect(img, sp, sp + 0.09, 0, height, texel, colour=np.array((0.25, 0.25, 0.27), np.float32))
    # doors: dark openings with a frame
    for d0, d1, dz in doors:
        _rect(img, d0 - 0.15, d1 + 0.15, 0, dz + 0.15, texel, colour=frame_col * 0.7)
        inner = np.array((0.06, 0.05, 0.05), np.float32)
        _rect(img, d0, d1, 0, dz, texel, colour=inner)
        di0, di1 = 0, int(dz / texel)
        dj0, dj1 = int(d0 / texel), int(np.ceil(d1 / texel))
        sub = img[di0:di1, dj0:min(dj1, w)]
        sub *= (1 + 0.5 * np.abs(fbm(rng, sub.shape[0], sub.shape[1], (8, 30), (0.5, 0.5))))[..., None]
    # posters on the ground floor
    for _ in range(int(rng.integers(1, 4))):
        ps = rng.uniform(0.5, length - 1.5)
        pw, ph = rng.uniform(0.6, 1.2), rng.uniform(0.8, 1.4)
        if any(not (ps + pw < d0 - 0.2 or ps > d1 + 0.2) for d0, d1, _dz in doors):
            continue
        pz = rng.uniform(0.9, 1.3)
        c1 = rng.uniform(0.1, 0.95, 3).astype(np.float32)
        _rect(img, ps, ps + pw, pz, pz + ph, texel, colour=c1)
        for _k in range(6):
            a, b = rng.uniform(ps, ps + pw, 2)
            e, g = rng.uniform(pz, pz + ph, 2)
            _rect(img, min(a, b), max(a, b), min(e, g), max(e, g), texel,
                  colour=rng.uniform(0.05, 1.0, 3).astype(np.float32))
    return _to_u8(img)


def _glass_facade(rng, length, height, texel, doors):
    """A curtain wall: dark reflective panes in a regular grid of light mullions."""
    w, h = int(np.ceil(length / texel)), int(np.ceil(height / texel))
    tint = np.array((0.1, 0.13, 0.16), np.float32) * rng.uniform(0.7, 1.4, 3).astype(np.float32)
    img = np.ones((h, w, 3), np.float32) * tint
    # the sky and the buildings opposite, reflected: smooth large-scale variation
    img *= (1 + fbm(rng, h, w, (40, 160), (0.25, 0.3)))[..., None]
    pw, ph = rng.uniform(1.2, 2.0), rng.uniform(1.2, 1.8)
    mull = np.array((0.55, 0.56, 0.58), np.float32) * rng.uniform(0.7, 1.2)
    for i in range(int(height / ph) + 1):
        _rect(img, 0, length, i * ph - 0.04, i * ph + 0.04, texel, colour=mull)
    for j in range(int(length / pw) + 1):
        _rect(img, j * pw - 0.03, j * pw + 0.03, 0, height, texel, colour=mull)
    for d0, d1, dz in doors:
        _rect(img, d0, d1, 0, dz, texel, colour=np.array((0.05, 0.05, 0.05), np.float32))
    return _to_u8(img)


GROUND_STYLES = ("paving", "tiles", "asphalt", "concrete", "grass")


def ground_texture_style(rng: np.random.Generator, style: str, n: int = 2048, texel: float = 0.02) -> np.ndarray:
    """Albedo of the ground in one of :data:`GROUND_STYLES`, ``(n, n, 3)`` uint8.

    ``paving`` is :func:`ground_texture` (irregular stones, strongly textured); ``tiles`` a
    strictly periodic grid of square tiles (0.3-0.6 m, some in a checker of two tints);
    ``asphalt`` fine dark grain with faint stains; ``concrete`` slabs 1.5-3 m with faint joints
    and almost no texture; ``grass`` green blades and patches.
    """
    if style == "paving":
        return ground_texture(rng, n, texel)
    jj, ii = np.meshgrid(np.arange(n), np.arange(n))
    if style == "tiles":
        cell = rng.uniform(0.3, 0.6) / texel
        a = np.array((0.6, 0.58, 0.55), np.float32) * rng.uniform(0.6, 1.2, 3).astype(np.float32)
        b = a * np.float32(rng.uniform(0.55, 0.85)) if rng.random() < 0.5 else a
        ci, cj = (ii // cell).astype(np.int64), (jj // cell).astype(np.int64)
        img = np.where(((ci + cj) % 2 == 0)[..., None], a, b).astype(np.float32)
        joint = (np.minimum(ii % cell, cell - ii % cell) < 0.6) | (np.minimum(jj % cell, cell - jj % cell) < 0.6)
        img = img * np.where(joint, 0.55, 1.0)[..., None]
        img *= (1 + fbm(rng, n, n, (2.0, 60.0), (0.03, 0.05)))[..., None]
    elif style == "asphalt":
        base = np.array((0.16, 0.16, 0.17), np.float32) * rng.uniform(0.8, 1.3)
        img = np.ones((n, n, 3), np.float32) * base
        img *= (1 + 0.12 * rng.standard_normal((n, n)).astype(np.float32)
                + fbm(rng, n, n, (1.5, 100.0, 400.0), (0.08, 0.06, 0.08)))[..., None]
    elif style == "concrete":
        base = np.array((0.55, 0.54, 0.5), np.float32) * rng.uniform(0.85, 1.15)
        img = np.ones((n, n, 3), np.float32) * base
        img *= (1 + 0.01 * rng.standard_normal((n, n)).astype(np.float32)
                + fbm(rng, n, n, (80.0, 300.0), (0.015, 0.025)))[..., None]
        slab = rng.uniform(1.5, 3.0) / texel
        joint = (ii % slab < 0.7) | (jj % slab < 0.7)
        img *= np.where(joint, 0.8, 1.0)[..., None]
    elif style == "grass":
        base = np.array((0.18, 0.3, 0.1), np.float32) * rng.uniform(0.8, 1.2, 3).astype(np.float32)
        img = np.ones((n, n, 3), np.float32) * base
        blades = fbm(rng, n, n, (1.0, 2.0), (0.25, 0.2))
        patches = fbm(rng, n, n, (60.0, 250.0), (0.15, 0.2))
        img *= (1 + blades + patches)[..., None]
        img[..., 0] *= 1 + 0.4 * np.clip(-patches, 0, None)
    else:
        raise ValueError(f"unknown ground style {style!r}; expected one of {GROUND_STYLES}")
    return _to_u8(np.clip(img, 0, 1))


def material_texture(rng: np.random.Generator, colour, grain: float = 0.1, top=None) -> np.ndarray:
    """Texture table ``(PERSON_ROWS, PERSON_COLS, 3)`` uint8 of a static object's material.

    ``colour`` (3,) linear albedo with ``grain`` (relative) noise; ``top``, an optional
    second colour, fills rows 80.. (a tree's crown above its trunk).
    """
    R, C = PERSON_ROWS, PERSON_COLS
    img = np.ones((R, C, 3), np.float32) * np.asarray(colour, np.float32)
    if top is not None:
        img[80:] = np.asarray(top, np.float32)
        img[80:] *= (1 + fbm(rng, R - 80, C, (0.8, 2.0), (0.35, 0.25)))[..., None]
    img *= (1 + fbm(rng, R, C, (1.5, 5.0), (grain, grain)))[..., None]
    return _to_u8(np.clip(img, 0, 1))


# --------------------------------------------------------------------------- people

_CLOTH = np.array([
    (0.10, 0.12, 0.25), (0.15, 0.2, 0.35), (0.05, 0.05, 0.06), (0.35, 0.33, 0.3),
    (0.55, 0.5, 0.38), (0.6, 0.1, 0.1), (0.1, 0.35, 0.15), (0.75, 0.72, 0.65),
    (0.45, 0.25, 0.1), (0.2, 0.45, 0.65), (0.7, 0.55, 0.1), (0.4, 0.1, 0.35),
    (0.85, 0.85, 0.85), (0.25, 0.25, 0.28), (0.65, 0.35, 0.25), (0.15, 0.3, 0.3),
], np.float32)
_SKIN = np.array([(0.85, 0.66, 0.53), (0.75, 0.55, 0.42), (0.6, 0.42, 0.3), (0.45, 0.3, 0.2),
                  (0.3, 0.2, 0.14), (0.9, 0.72, 0.6)], np.float32)
_HAIR = np.array([(0.05, 0.04, 0.035), (0.15, 0.1, 0.06), (0.3, 0.2, 0.1), (0.6, 0.5, 0.3),
                  (0.45, 0.43, 0.42), (0.2, 0.12, 0.08)], np.float32)


def _colour(rng) -> np.ndarray:
    c = _CLOTH[rng.integers(len(_CLOTH))] * rng.uniform(0.75, 1.25, 3).astype(np.float32)
    return np.clip(c, 0.02, 0.95)


def _garment(rng, rows: int, cols: int, row_m: float) -> np.ndarray:
    """One garment (rows, cols, 3) float32 with a random pattern at a few cm scale."""
    c1, c2 = _colour(rng), _colour(rng)
    kind = int(rng.integers(0, 6))
    jj, ii = np.meshgrid(np.arange(cols), np.arange(rows))
    s = jj * PERSON_TEXEL  # metres around
    z = ii * row_m  # metres up
    if kind == 0:  # mottled noise
        m = fbm(rng, rows, cols, (1.5, 3.5, 8), (0.5, 0.4, 0.3)) > 0
        m = m.astype(np.float32)
    elif kind == 1:  # horizontal stripes
        p = rng.uniform(0.03, 0.12)
        m = ((z / p + rng.uniform()) % 1.0 < rng.uniform(0.3, 0.6)).astype(np.float32)
    elif kind == 2:  # vertical stripes
        p = rng.uniform(0.025, 0.08)
        m = ((s / p) % 1.0 < 0.5).astype(np.float32)
    elif kind == 3:  # checks
        p1, p2 = rng.uniform(0.04, 0.12, 2)
        m = (((s / p1) % 1.0 < 0.5) ^ ((z / p2) % 1.0 < 0.5)).astype(np.float32)
    elif kind == 4:  # spots
        m = np.zeros((rows, cols), np.float32)
        for _ in range(int(rng.integers(15, 40))):
            ci, cj = rng.uniform(0, rows), rng.uniform(0, cols)
            ri, rj = rng.uniform(1.5, 4.5), rng.uniform(1.5, 5)
            m = np.maximum(m, ((ii - ci) / ri) ** 2 + ((np.minimum(np.abs(jj - cj), cols - np.abs(jj - cj))) / rj) ** 2 < 1)
    else:  # plain with a print on the front and folds
        m = np.zeros((rows, cols), np.float32)
        w = int(cols * rng.uniform(0.1, 0.25))
        for _ in range(8):
            a0 = int(rng.integers(-w, w))
            a1 = a0 + int(rng.integers(2, 8))
            b0 = int(rng.integers(rows // 4, 3 * rows // 4))
            b1 = b0 + int(rng.integers(2, 8))
            m[b0:b1, np.arange(a0, a1) % cols] = 1
    m = cv2.GaussianBlur(m, (0, 0), 0.6)
    img = c1[None, None] * (1 - m[..., None]) + c2[None, None] * m[..., None]
    folds = fbm(rng, rows, cols, (1.5, 4.0, 10.0), (0.12, 0.12, 0.1))
    return img * (1 + folds)[..., None]


def person_texture(rng: np.random.Generator, height: float) -> tuple[np.ndarray, dict]:
    """Texture table ``(PERSON_ROWS, PERSON_COLS, 3)`` uint8 of one person, and its traits.

    Columns are arc length around the body part (``PERSON_TEXEL`` metres each, wrapping);
    rows follow :data:`ROWS`.  Column 0 (and the last) faces forward.
    """
    R, C = PERSON_ROWS, PERSON_COLS
    img = np.zeros((R, C, 3), np.float32)
    skin = _SKIN[rng.integers(len(_SKIN))] * rng.uniform(0.92, 1.08, 3).astype(np.float32)
    hair = _HAIR[rng.integers(len(_HAIR))] * rng.uniform(0.9, 1.1, 3).astype(np.float32)
    img[0:64] = _garment(rng, 64, C, 0.9 * height / 1.75 / 64)
    shoe = np.array((0.06, 0.05, 0.05), np.float32) * rng.uniform(0.6, 3.0)
    img[0:4] = np.clip(shoe, 0, 0.6) * (1 + fbm(rng, 4, C, (2.0,), (0.1,)))[..., None]
    img[64:72] = skin * (1 + fbm(rng, 8, C, (2.0,), (0.04,)))[..., None]
    short_sleeve = rng.random() < 0.35
    img[72:128] = _garment(rng, 56, C, 0.6 * height / 1.75 / 56)
    # head: rows 128..159 are chin -> crown; the face around column 0
    hr = 32
    f = (np.arange(hr) + 0.5) / hr  # 0 chin .. 1 crown
    ang = (np.arange(C) + 0.5) / C * 2 * np.pi
    ang = np.where(ang > np.pi, ang - 2 * np.pi, ang)  # -pi..pi, 0 = front
    A, F = np.meshgrid(ang, f)
    head = np.empty((hr, C, 3), np.float32)
    hat = rng.random() < 0.12
    hair_line = rng.uniform(0.68, 0.8)
    bald = rng.random() < 0.06
    face = (np.abs(A) < 1.25) & (F < hair_line)
    back_hair = (np.abs(A) >= 1.25) & (F > (0.35 if rng.random() < 0.5 else 0.15))
    hair_mask = (~face & (back_hair | (F >= hair_line))) if not bald else (F > 0.92)
    head[:] = skin
    hair_tex = hair[None, None] * (1 + fbm(rng, hr, C, (1.0, 2.0, 4.0), (0.25, 0.2, 0.15)))[..., None]
    head[hair_mask] = hair_tex[hair_mask]
    # eyes, brows, mouth
    for sgn in (-1, 1):
        e = ((A - sgn * 0.33) / 0.12) ** 2 + ((F - 0.56) / 0.04) ** 2 < 1
        head[e] = np.array((0.12, 0.1, 0.1), np.float32)
        b = ((A - sgn * 0.33) / 0.18) ** 2 + ((F - 0.64) / 0.025) ** 2 < 1
        head[b] = hair * 0.9
    mouth = ((A / 0.22) ** 2 + ((F - 0.3) / 0.025) ** 2) < 1
    head[mouth] = skin * 0.6
    if hat:
        hc = _colour(rng)
        hm = F > rng.uniform(0.62, 0.72)
        head[hm] = hc * (1 + fbm(rng, hr, C, (1.5, 4.0), (0.1, 0.1)))[..., None][hm]
    img[128:160] = head
    # (short sleeves are drawn by the renderer: the arm's lower half uses the skin rows)
    traits = {"short_sleeve": bool(short_sleeve), "hat": bool(hat), "bald": bool(bald)}
    return _to_u8(np.clip(img, 0, 1)), traits
