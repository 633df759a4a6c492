"""Ray-casting renderer (numba) of one camera view of the synthetic world.

Each view is rendered independently from the 3D world: one ray through every pixel centre
is intersected with the ground plane, the facades and the quadrics of the people (only
those whose projected bounding box covers the pixel: people are binned into 16 x 16 pixel
tiles, sorted by distance so that a ray stops at the first surface that nothing nearer can
hide).  Occlusion is therefore exact, from the 3D depth order.  Pixels on a geometric edge
(the surface seen, ground, a wall or a person, differs from a 4-neighbour's) get four more rays on a 2 x 2 grid; surface
textures are mip-mapped and filtered trilinearly at each ray's footprint, so both edges
and textures are anti-aliased.

Shading is view independent (a sun plus sky light, Lambertian): ground and facades are lit
unless a wall hides the sun, people cast shadows on the ground (a shadow raster computed
once per frame in world space, so all cameras see the same shadows).  Each camera then has
its own response: gain, gamma, colour balance and Gaussian sensor noise (about 2 grey
levels), drawn from the seed: matching between views has to cope with photometric change.

Ground truth comes from the pixel-centre ray: the height above ground of the person
surface seen, the person id (-1 elsewhere) and the depth (camera z, metres; inf on sky).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit, prange

from ..camera import Camera
from . import textures as tx
from .world import (P_A, P_B, P_COS, P_NOISE, P_PART, P_PERSON, P_R, P_ROW0, P_ROW1,
                    P_SIN, P_SKIN, P_TEXEL, P_TYPE, PeopleState, World, body_primitives)

__all__ = ["FrameGeometry", "frame_geometry", "render_view", "camera_response", "trace_points",
           "undistort_pixels",
           "TILE", "SHADOW_TEXEL"]

TILE = 16
SHADOW_TEXEL = 0.03
SHADOW_EXTENT = (-13.0, -11.0, 13.0, 13.5)  # xmin, ymin, xmax, ymax of the shadow raster
AMBIENT = 0.42
DIFFUSE = 0.72
NOISE_SCALE = 0.03  # metres per voxel of the solid noise on people
EPS = 1e-6

KEY_SKY, KEY_GROUND, KEY_WALL, KEY_PRIM = 0, 1, 2, 16
KIND_SKY, KIND_GROUND, KIND_WALL, KIND_PRIM = 0, 1, 2, 3


@dataclass(frozen=True, eq=False)
class FrameGeometry:
    """What every view of one frame shares: body primitives, bounds, the shadow raster.

    Attributes
    ----------
    prims : (P, 17) float64, start : (n + 1,) int64
        See :func:`crowdheads.synth.world.body_primitives`.
    aabb : (n, 6) float64
        ``xmin, ymin, zmin, xmax, ymax, zmax`` of each person.
    prim_aabb : (P, 6) float64
        The same for each primitive.
    shadow : (rows, cols) float32
        Fraction of the sun hidden by people at each ground cell (``SHADOW_TEXEL`` m).
    """

    prims: np.ndarray
    start: np.ndarray
    aabb: np.ndarray
    prim_aabb: np.ndarray
    shadow: np.ndarray


# --------------------------------------------------------------------------- intersections

@njit(cache=True)
def _ellipsoid(ox, oy, oz, dx, dy, dz, pr):
    cx, cy, cz = pr[P_A], pr[P_A + 1], pr[P_A + 2]
    ax, ay, az = pr[P_B], pr[P_B + 1], pr[P_B + 2]
    c, s = pr[P_COS], pr[P_SIN]
    X, Y, Z = ox - cx, oy - cy, oz - cz
    lx = (X * c + Y * s) / ax
    ly = (-X * s + Y * c) / ay
    lz = Z / az
    ex = (dx * c + dy * s) / ax
    ey = (-dx * s + dy * c) / ay
    ez = dz / az
    A = ex * ex + ey * ey + ez * ez
    B = lx * ex + ly * ey + lz * ez
    C = lx * lx + ly * ly + lz * lz - 1.0
    disc = B * B - A * C
    if disc < 0.0:
        return -1.0
    t = (-B - math.sqrt(disc)) / A
    return t


@njit(cache=True)
def _capsule(ox, oy, oz, dx, dy, dz, pr):
    ax, ay, az = pr[P_A], pr[P_A + 1], pr[P_A + 2]
    bax, bay, baz = pr[P_B] - ax, pr[P_B + 1] - ay, pr[P_B + 2] - az
    r = pr[P_R]
    oax, oay, oaz = ox - ax, oy - ay, oz - az
    baba = bax * bax + bay * bay + baz * baz
    bard = bax * dx + bay * dy + baz * dz
    baoa = bax * oax + bay * oay + baz * oaz
    rdoa = dx * oax + dy * oay + dz * oaz
    oaoa = oax * oax + oay * oay + oaz * oaz
    a = baba - bard * bard
    b = baba * rdoa - baoa * bard
    c = baba * oaoa - baoa * baoa - r * r * baba
    h = b * b - a * c
    if h >= 0.0 and a > 1e-12:
        t = (-b - math.sqrt(h)) / a
        y = baoa + t * bard
        if y > 0.0 and y < baba:
            return t
        if y <= 0.0:
            cx, cy, cz = oax, oay, oaz
        else:
            cx, cy, cz = ox - pr[P_B], oy - pr[P_B + 1], oz - pr[P_B + 2]
        b2 = dx * cx + dy * cy + dz * cz
        c2 = cx * cx + cy * cy + cz * cz - r * r
        h2 = b2 * b2 - c2
        if h2 > 0.0:
            return -b2 - math.sqrt(h2)
    return -1.0


@njit(cache=True)
def _aabb_enter(ox, oy, oz, dx, dy, dz, bb, i):
    tmin = -1e30
    tmax = 1e30
    o = (ox, oy, oz)
    d = (dx, dy, dz)
    for k in range(3):
        if abs(d[k]) < 1e-12:
            if o[k] < bb[i, k] or o[k] > bb[i, k + 3]:
                return 1e30
        else:
            t1 = (bb[i, k] - o[k]) / d[k]
            t2 = (bb[i, k + 3] - o[k]) / d[k]
            if t1 > t2:
                t1, t2 = t2, t1
            if t1 > tmin:
                tmin = t1
            if t2 < tmax:
                tmax = t2
    if tmax < max(tmin, 0.0):
        return 1e30
    return max(tmin, 0.0)


@njit(cache=True)
def _wall_hit(ox, oy, oz, dx, dy, dz, walls, w):
    wx, wy, ux, uy, nx, ny, L, H = (walls[w, 0], walls[w, 1], walls[w, 2], walls[w, 3],
                                    walls[w, 4], walls[w, 5], walls[w, 6], walls[w, 7])
    den = nx * dx + ny * dy
    if abs(den) < 1e-12:
        return -1.0
    t = (nx * (wx - ox) + ny * (wy - oy)) / den
    if t <= 0.0:
        return -1.0
    px = ox + t * dx - wx
    py = oy + t * dy - wy
    s = px * ux + py * uy
    z = oz + t * dz
    if s < 0.0 or s > L or z < 0.0 or z > H:
        return -1.0
    return t


@njit(cache=True)
def _trace(ox, oy, oz, dx, dy, dz, px, py, walls, prims, pstart, qbox, pbox, pdist, tlist, c0, c1):
    """Nearest surface along a ray: (t, kind, index)."""
    t_best = 1e30
    kind = KIND_SKY
    idx = -1
    if dz < -1e-12:
        tg = -oz / dz
        if tg > 0.0:
            t_best = tg
            kind = KIND_GROUND
            idx = 0
    for w in range(walls.shape[0]):
        tw = _wall_hit(ox, oy, oz, dx, dy, dz, walls, w)
        if tw > 0.0 and tw < t_best:
            t_best = tw
            kind = KIND_WALL
            idx = w
    for k in range(c0, c1):
        i = tlist[k]
        if pdist[i] > t_best:
            break
        if px < pbox[i, 0] or px > pbox[i, 2] or py < pbox[i, 1] or py > pbox[i, 3]:
            continue
        for p in range(pstart[i], pstart[i + 1]):
            if px < qbox[p, 0] or px > qbox[p, 2] or py < qbox[p, 1] or py > qbox[p, 3]:
                continue
            if prims[p, P_TYPE] == 0.0:
                t = _ellipsoid(ox, oy, oz, dx, dy, dz, prims[p])
            else:
                t = _capsule(ox, oy, oz, dx, dy, dz, prims[p])
            if t > EPS and t < t_best:
                t_best = t
                kind = KIND_PRIM
                idx = p
    return t_best, kind, idx


# --------------------------------------------------------------------------- textures

@njit(cache=True)
def _wrap(i, n):
    # integer modulo is slow (a division): only take it when the index is out of range
    if i < 0 or i >= n:
        i %= n
    return i


@njit(cache=True, inline="always")
def _wrap_or_clamp(i0, i1, n, wrap):
    """The two texel indices of a bilinear read, wrapped (repeating texture) or clamped."""
    if i0 < 0 or i1 >= n:
        if wrap:
            return _wrap(i0, n), _wrap(i1, n)
        return min(max(i0, 0), n - 1), min(max(i1, 0), n - 1)
    return i0, i1


@njit(cache=True)
def _tex_level(data, off, w, h, u, v, wrap_u, wrap_v):
    x = u - 0.5
    y = v - 0.5
    xf = math.floor(x)
    yf = math.floor(y)
    fx = x - xf
    fy = y - yf
    x0 = int(xf)
    y0 = int(yf)
    x1 = x0 + 1
    y1 = y0 + 1
    x0, x1 = _wrap_or_clamp(x0, x1, w, wrap_u)
    y0, y1 = _wrap_or_clamp(y0, y1, h, wrap_v)
    r0 = off + y0 * w
    r1 = off + y1 * w
    a = data[r0 + x0]
    b = data[r0 + x1]
    c = data[r1 + x0]
    d = data[r1 + x1]
    w00 = (1.0 - fx) * (1.0 - fy)
    w01 = fx * (1.0 - fy)
    w10 = (1.0 - fx) * fy
    w11 = fx * fy
    r = w00 * (a & 255) + w01 * (b & 255) + w10 * (c & 255) + w11 * (d & 255)
    g = w00 * ((a >> 8) & 255) + w01 * ((b >> 8) & 255) + w10 * ((c >> 8) & 255) + w11 * ((d >> 8) & 255)
    bl = w00 * ((a >> 16) & 255) + w01 * ((b >> 16) & 255) + w10 * ((c >> 16) & 255) + w11 * ((d >> 16) & 255)
    k = 1.0 / 255.0
    return r * k, g * k, bl * k


@njit(cache=True)
def _tex(data, meta, nlev, ti, u0, v0, lod, wrap_u, wrap_v):
    """Trilinear sample of texture ``ti`` at level-0 texel coordinates (u0, v0)."""
    n = nlev[ti]
    if lod < 0.0:
        lod = 0.0
    if lod > n - 1:
        lod = n - 1.0
    l0 = int(math.floor(lod))
    fr = lod - l0
    w0 = meta[ti, 0, 1]
    h0 = meta[ti, 0, 2]
    off, w, h = meta[ti, l0, 0], meta[ti, l0, 1], meta[ti, l0, 2]
    r, g, b = _tex_level(data, off, w, h, u0 * w / w0, v0 * h / h0, wrap_u, wrap_v)
    if fr > 1e-3 and l0 + 1 < n:
        off, w, h = meta[ti, l0 + 1, 0], meta[ti, l0 + 1, 1], meta[ti, l0 + 1, 2]
        r2, g2, b2 = _tex_level(data, off, w, h, u0 * w / w0, v0 * h / h0, wrap_u, wrap_v)
        r = r + fr * (r2 - r)
        g = g + fr * (g2 - g)
        b = b + fr * (b2 - b)
    return r, g, b


@njit(cache=True)
def _noise3(vol, x, y, z):
    m = vol.shape[0] - 1  # the size is a power of two: wrap with a mask
    x0 = math.floor(x)
    y0 = math.floor(y)
    z0 = math.floor(z)
    fx, fy, fz = x - x0, y - y0, z - z0
    ix, iy, iz = int(x0) & m, int(y0) & m, int(z0) & m
    jx, jy, jz = (ix + 1) & m, (iy + 1) & m, (iz + 1) & m
    c00 = vol[ix, iy, iz] * (1 - fx) + vol[jx, iy, iz] * fx
    c01 = vol[ix, iy, jz] * (1 - fx) + vol[jx, iy, jz] * fx
    c10 = vol[ix, jy, iz] * (1 - fx) + vol[jx, jy, iz] * fx
    c11 = vol[ix, jy, jz] * (1 - fx) + vol[jx, jy, jz] * fx
    c0 = c00 * (1 - fy) + c10 * fy
    c1 = c01 * (1 - fy) + c11 * fy
    return c0 * (1 - fz) + c1 * fz


@njit(cache=True)
def _bilinear1(img, x, y):
    h, w = img.shape
    x -= 0.5
    y -= 0.5
    if x < 0.0 or y < 0.0 or x > w - 1 or y > h - 1:
        return 0.0
    x0 = int(x)
    y0 = int(y)
    x1 = min(x0 + 1, w - 1)
    y1 = min(y0 + 1, h - 1)
    fx = x - x0
    fy = y - y0
    return ((1 - fx) * (1 - fy) * img[y0, x0] + fx * (1 - fy) * img[y0, x1]
            + (1 - fx) * fy * img[y1, x0] + fx * fy * img[y1, x1])


@njit(cache=True)
def _sun_blocked_by_walls(px, py, pz, sun, walls, skip_wall):
    for w in range(walls.shape[0]):
        if w == skip_wall:
            continue
        if _wall_hit(px, py, pz, sun[0], sun[1], sun[2], walls, w) > 1e-6:
            return True
    return False


# --------------------------------------------------------------------------- shading

@njit(cache=True)
def _shade(ox, oy, oz, dx, dy, dz, t, kind, idx, sp, walls, tdata, tmeta, tnlev, shadow, prims, pslot, noise3):
    """Linear RGB of the surface hit by a ray (before the camera response).

    ``sp`` packs the scalars: inverse focal length, wall texel, ground texel, ground
    origin (2), shadow raster origin (2) and texel, sun (3), first wall and person texture,
    ambient and sun light strength.
    """
    inv_f, wtexel, gtexel, gox, goy = sp[0], sp[1], sp[2], sp[3], sp[4]
    amb, dif = sp[13], sp[14]
    sh_x0, sh_y0, sh_texel = sp[5], sp[6], sp[7]
    sun = sp[8:11]
    if kind == KIND_SKY:
        a = min(max(dz * 4.0 + 0.3, 0.0), 1.0)
        return 0.78 - 0.25 * a, 0.84 - 0.18 * a, 0.92 - 0.05 * a
    px = ox + t * dx
    py = oy + t * dy
    pz = oz + t * dz
    foot = t * inv_f
    if kind == KIND_GROUND:
        cosi = max(abs(dz), 0.02)
        lod = math.log2(max(foot / math.sqrt(cosi) / gtexel, 1e-6))
        r, g, b = _tex(tdata, tmeta, tnlev, 0, (px - gox) / gtexel, (py - goy) / gtexel, lod, True, True)
        direct = sun[2]
        if _sun_blocked_by_walls(px, py, 0.0, sun, walls, -1):
            direct = 0.0
        else:
            s = _bilinear1(shadow, (px - sh_x0) / sh_texel, (py - sh_y0) / sh_texel)
            direct *= 1.0 - s
        light = amb + dif * direct
        return r * light, g * light, b * light
    if kind == KIND_WALL:
        w = idx
        nx, ny = walls[w, 4], walls[w, 5]
        cosi = max(abs(nx * dx + ny * dy), 0.02)
        s = (px - walls[w, 0]) * walls[w, 2] + (py - walls[w, 1]) * walls[w, 3]
        lod = math.log2(max(foot / math.sqrt(cosi) / wtexel, 1e-6))
        r, g, b = _tex(tdata, tmeta, tnlev, int(sp[11]) + w, s / wtexel, pz / wtexel, lod, False, False)
        direct = max(nx * sun[0] + ny * sun[1], 0.0)
        if direct > 0.0 and _sun_blocked_by_walls(px, py, pz, sun, walls, w):
            direct = 0.0
        light = 0.8 * amb + dif * direct
        return r * light, g * light, b * light
    # a person
    pr = prims[idx]
    c, sn = pr[P_COS], pr[P_SIN]
    row0, row1 = pr[P_ROW0], pr[P_ROW1]
    if pr[P_TYPE] == 0.0:
        ax, ay, az = pr[P_B], pr[P_B + 1], pr[P_B + 2]
        X, Y, Z = px - pr[P_A], py - pr[P_A + 1], pz - pr[P_A + 2]
        lx = X * c + Y * sn
        ly = -X * sn + Y * c
        lz = Z
        gx, gy, gz = lx / (ax * ax), ly / (ay * ay), lz / (az * az)
        gn = math.sqrt(gx * gx + gy * gy + gz * gz) + 1e-12
        gx /= gn
        gy /= gn
        gz /= gn
        nx = gx * c - gy * sn
        ny = gx * sn + gy * c
        nz = gz
        theta = math.atan2(ly, lx)
        u = theta / (2.0 * math.pi) * tx.PERSON_COLS
        f = min(max((lz + az) / (2.0 * az), 0.0), 1.0)
        v = row0 + f * (row1 - row0)
        n1, n2, n3 = lx, ly, lz
    else:
        axp, ayp, azp = pr[P_A], pr[P_A + 1], pr[P_A + 2]
        bax, bay, baz = pr[P_B] - axp, pr[P_B + 1] - ayp, pr[P_B + 2] - azp
        bl2 = bax * bax + bay * bay + baz * baz
        bl = math.sqrt(bl2)
        f = ((px - axp) * bax + (py - ayp) * bay + (pz - azp) * baz) / bl2
        f = min(max(f, 0.0), 1.0)
        qx, qy, qz = axp + f * bax, ayp + f * bay, azp + f * baz
        nx, ny, nz = px - qx, py - qy, pz - qz
        nn = math.sqrt(nx * nx + ny * ny + nz * nz) + 1e-12
        nx /= nn
        ny /= nn
        nz /= nn
        wx, wy, wz = bax / bl, bay / bl, baz / bl
        fdw = c * wx + sn * wy
        fx, fy, fz = c - fdw * wx, sn - fdw * wy, -fdw * wz
        fl = math.sqrt(fx * fx + fy * fy + fz * fz) + 1e-12
        fx /= fl
        fy /= fl
        fz /= fl
        sx, sy, sz = wy * fz - wz * fy, wz * fx - wx * fz, wx * fy - wy * fx
        theta = math.atan2(nx * sx + ny * sy + nz * sz, nx * fx + ny * fy + nz * fz)
        r_cap = pr[P_R]
        u = theta * r_cap / tx.PERSON_TEXEL
        skin = pr[P_SKIN]
        if f < skin:
            v = 64.0 + 8.0 * f / skin
        else:
            v = row0 + (f - skin) / (1.0 - skin) * (row1 - row0)
        n1, n2, n3 = theta * r_cap, f * bl, 0.0
    cosi = max(abs(nx * dx + ny * dy + nz * dz), 0.05)
    fp = foot / math.sqrt(cosi)
    texel = pr[P_TEXEL]
    lod = math.log2(max(fp / texel, 1e-6))
    person = int(pr[P_PERSON])
    slot = pslot[person]
    r, g, b = _tex(tdata, tmeta, tnlev, int(sp[12]) + slot, u, v, lod, True, False)
    amp = pr[P_NOISE] * min(max(1.5 - fp / NOISE_SCALE, 0.0), 1.0)
    if amp > 0.0:
        part = pr[P_PART]
        off = 7.3 * slot + 3.1 * part
        nv = _noise3(noise3, n1 / NOISE_SCALE + off, n2 / NOISE_SCALE + 0.7 * off, n3 / NOISE_SCALE + 1.3 * off)
        m = 1.0 + amp * nv
        r *= m
        g *= m
        b *= m
    direct = max(nx * sun[0] + ny * sun[1] + nz * sun[2], 0.0)
    if direct > 0.0 and _sun_blocked_by_walls(px, py, pz, sun, walls, -1):
        direct = 0.0
    ao = 0.72 + 0.28 * min(pz / 0.7, 1.0)
    light = ao * (amb + dif * direct)
    return r * light, g * light, b * light


# --------------------------------------------------------------------------- kernels

@njit(cache=True)
def _tile_lists(pbox, order, W, H):
    """Person indices per tile (in the order given), CSR layout."""
    tile = TILE
    ntx = (W + tile - 1) // tile
    nty = (H + tile - 1) // tile
    counts = np.zeros(ntx * nty + 1, np.int64)
    for k in range(order.shape[0]):
        i = order[k]
        x0 = max(int(math.floor(pbox[i, 0])) // tile, 0)
        x1 = min(int(math.floor(pbox[i, 2])) // tile, ntx - 1)
        y0 = max(int(math.floor(pbox[i, 1])) // tile, 0)
        y1 = min(int(math.floor(pbox[i, 3])) // tile, nty - 1)
        for ty in range(y0, y1 + 1):
            for tx_ in range(x0, x1 + 1):
                counts[ty * ntx + tx_ + 1] += 1
    for k in range(1, counts.shape[0]):
        counts[k] += counts[k - 1]
    fill = counts[:-1].copy()
    lst = np.empty(counts[-1], np.int64)
    for k in range(order.shape[0]):
        i = order[k]
        x0 = max(int(math.floor(pbox[i, 0])) // tile, 0)
        x1 = min(int(math.floor(pbox[i, 2])) // tile, ntx - 1)
        y0 = max(int(math.floor(pbox[i, 1])) // tile, 0)
        y1 = min(int(math.floor(pbox[i, 3])) // tile, nty - 1)
        for ty in range(y0, y1 + 1):
            for tx_ in range(x0, x1 + 1):
                t = ty * ntx + tx_
                lst[fill[t]] = i
                fill[t] += 1
    return counts, lst


@njit(parallel=True, cache=True)
def _render_kernel(W, H, M, C, axis, sp, walls, tdata, tmeta, tnlev, shadow, prims, pstart, qbox, pbox, pdist,
                   pslot, pgid, tstart, tlist, noise3, rgb, key, height, pid, depth):
    ntx = (W + TILE - 1) // TILE
    ox, oy, oz = C[0], C[1], C[2]
    for y in prange(H):
        ty = y // TILE
        for x in range(W):
            ti = ty * ntx + x // TILE
            c0, c1 = tstart[ti], tstart[ti + 1]
            fx, fy = float(x), float(y)
            dx = M[0, 0] * fx + M[0, 1] * fy + M[0, 2]
            dy = M[1, 0] * fx + M[1, 1] * fy + M[1, 2]
            dz = M[2, 0] * fx + M[2, 1] * fy + M[2, 2]
            nrm = math.sqrt(dx * dx + dy * dy + dz * dz)
            dx /= nrm
            dy /= nrm
            dz /= nrm
            t, kind, idx = _trace(ox, oy, oz, dx, dy, dz, fx, fy, walls, prims, pstart, qbox, pbox, pdist,
                                  tlist, c0, c1)
            r, g, b = _shade(ox, oy, oz, dx, dy, dz, t, kind, idx, sp, walls, tdata, tmeta, tnlev, shadow,
                             prims, pslot, noise3)
            rgb[y, x, 0] = r
            rgb[y, x, 1] = g
            rgb[y, x, 2] = b
            if kind == KIND_SKY:
                key[y, x] = KEY_SKY
                depth[y, x] = np.inf
            else:
                depth[y, x] = t * (dx * axis[0] + dy * axis[1] + dz * axis[2])
                if kind == KIND_GROUND:
                    key[y, x] = KEY_GROUND
                elif kind == KIND_WALL:
                    key[y, x] = KEY_WALL + idx
                else:  # one key per person: edges between a person's own parts are not refined
                    key[y, x] = KEY_PRIM + int(prims[idx, P_PERSON])
            if kind == KIND_PRIM and pgid[int(prims[idx, P_PERSON])] >= 0:
                height[y, x] = oz + t * dz
                pid[y, x] = pgid[int(prims[idx, P_PERSON])]
            else:
                height[y, x] = np.nan
                pid[y, x] = -1


@njit(parallel=True, cache=True)
def _edge_kernel(W, H, M, C, sp, walls, tdata, tmeta, tnlev, shadow, prims, pstart, qbox, pbox, pdist,
                 pslot, tstart, tlist, noise3, rgb_in, key, rgb_out):
    """Average 4 extra rays (2 x 2 grid) with the centre ray on pixels at a geometric edge."""
    ntx = (W + TILE - 1) // TILE
    ox, oy, oz = C[0], C[1], C[2]
    for y in prange(H):
        ty = y // TILE
        for x in range(W):
            k0 = key[y, x]
            edge = False
            if x > 0 and key[y, x - 1] != k0:
                edge = True
            elif x + 1 < W and key[y, x + 1] != k0:
                edge = True
            elif y > 0 and key[y - 1, x] != k0:
                edge = True
            elif y + 1 < H and key[y + 1, x] != k0:
                edge = True
            if not edge:
                rgb_out[y, x, 0] = rgb_in[y, x, 0]
                rgb_out[y, x, 1] = rgb_in[y, x, 1]
                rgb_out[y, x, 2] = rgb_in[y, x, 2]
                continue
            ti = ty * ntx + x // TILE
            c0, c1 = tstart[ti], tstart[ti + 1]
            ar = rgb_in[y, x, 0]
            ag = rgb_in[y, x, 1]
            ab = rgb_in[y, x, 2]
            for sy in range(2):
                for sx in range(2):
                    fx = x - 0.25 + 0.5 * sx
                    fy = y - 0.25 + 0.5 * sy
                    dx = M[0, 0] * fx + M[0, 1] * fy + M[0, 2]
                    dy = M[1, 0] * fx + M[1, 1] * fy + M[1, 2]
                    dz = M[2, 0] * fx + M[2, 1] * fy + M[2, 2]
                    nrm = math.sqrt(dx * dx + dy * dy + dz * dz)
                    dx /= nrm
                    dy /= nrm
                    dz /= nrm
                    t, kind, idx = _trace(ox, oy, oz, dx, dy, dz, fx, fy, walls, prims, pstart, qbox, pbox,
                                          pdist, tlist, c0, c1)
                    r, g, b = _shade(ox, oy, oz, dx, dy, dz, t, kind, idx, sp, walls, tdata, tmeta, tnlev,
                                     shadow, prims, pslot, noise3)
                    ar += r
                    ag += g
                    ab += b
            rgb_out[y, x, 0] = ar / 5.0
            rgb_out[y, x, 1] = ag / 5.0
            rgb_out[y, x, 2] = ab / 5.0


@njit(cache=True)
def _trace_many(O, D, P, walls, prims, pstart, qbox, pbox, pdist, tstart, tlist, W, H):
    """First hit (t, kind, index) of rays (n, 3) through pixels P (n, 2) (-1 kind if off image)."""
    n = O.shape[0]
    ts = np.full(n, np.inf)
    kinds = np.full(n, -1, np.int64)
    idxs = np.full(n, -1, np.int64)
    ntx = (W + TILE - 1) // TILE
    for k in range(n):
        px, py = P[k, 0], P[k, 1]
        ix = int(math.floor(px + 0.5))
        iy = int(math.floor(py + 0.5))
        if ix < 0 or iy < 0 or ix >= W or iy >= H:
            continue
        ti = (iy // TILE) * ntx + ix // TILE
        t, kind, idx = _trace(O[k, 0], O[k, 1], O[k, 2], D[k, 0], D[k, 1], D[k, 2], px, py, walls, prims,
                              pstart, qbox, pbox, pdist, tlist, tstart[ti], tstart[ti + 1])
        ts[k] = t
        kinds[k] = kind
        idxs[k] = idx
    return ts, kinds, idxs


@njit(parallel=True, cache=True)
def _shadow_kernel(prims, pstart, aabb, sun, x0, y0, texel, rows, cols):
    n = pstart.shape[0] - 1
    out = np.zeros((rows, cols), np.float32)
    sx, sy = -sun[0] / sun[2], -sun[1] / sun[2]
    # people are processed in parallel; writes of the constant 1 to a shared cell are benign
    for i in prange(n):
        zt = aabb[i, 5]
        bx0 = min(aabb[i, 0], aabb[i, 0] + sx * zt)
        bx1 = max(aabb[i, 3], aabb[i, 3] + sx * zt)
        by0 = min(aabb[i, 1], aabb[i, 1] + sy * zt)
        by1 = max(aabb[i, 4], aabb[i, 4] + sy * zt)
        j0 = max(int((bx0 - x0) / texel), 0)
        j1 = min(int((bx1 - x0) / texel) + 1, cols)
        r0 = max(int((by0 - y0) / texel), 0)
        r1 = min(int((by1 - y0) / texel) + 1, rows)
        for r in range(r0, r1):
            gy = y0 + (r + 0.5) * texel
            for j in range(j0, j1):
                if out[r, j] > 0.0:
                    continue
                gx = x0 + (j + 0.5) * texel
                if _aabb_enter(gx, gy, 0.0, sun[0], sun[1], sun[2], aabb, i) >= 1e29:
                    continue
                for p in range(pstart[i], pstart[i + 1]):
                    if prims[p, P_TYPE] == 0.0:
                        t = _ellipsoid(gx, gy, 0.0, sun[0], sun[1], sun[2], prims[p])
                    else:
                        t = _capsule(gx, gy, 0.0, sun[0], sun[1], sun[2], prims[p])
                    if t > EPS:
                        out[r, j] = 1.0
                        break
    return out


# --------------------------------------------------------------------------- python API

def _aabbs(prims: np.ndarray, start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned boxes (xmin, ymin, zmin, xmax, ymax, zmax) of each person and primitive."""
    n = start.shape[0] - 1
    out = np.zeros((n, 6))
    pb = np.zeros((prims.shape[0], 6))
    if n == 0:
        return out, pb
    ell = prims[:, P_TYPE] == 0
    c, s = prims[:, P_COS], prims[:, P_SIN]
    ax, ay, az = prims[:, P_B], prims[:, P_B + 1], prims[:, P_B + 2]
    ex = np.sqrt((ax * c) ** 2 + (ay * s) ** 2)
    ey = np.sqrt((ax * s) ** 2 + (ay * c) ** 2)
    ext = np.column_stack([ex, ey, az])
    pb[ell, :3] = prims[ell, P_A:P_A + 3] - ext[ell]
    pb[ell, 3:] = prims[ell, P_A:P_A + 3] + ext[ell]
    cap = ~ell
    a, b, r = prims[cap, P_A:P_A + 3], prims[cap, P_B:P_B + 3], prims[cap, P_R][:, None]
    pb[cap, :3] = np.minimum(a, b) - r
    pb[cap, 3:] = np.maximum(a, b) + r
    pb[:, :3] -= 1e-4
    pb[:, 3:] += 1e-4
    person = prims[:, P_PERSON].astype(np.int64)
    out[:, :3] = np.inf
    out[:, 3:] = -np.inf
    np.minimum.at(out[:, :3], person, pb[:, :3])
    np.maximum.at(out[:, 3:], person, pb[:, 3:])
    return out, pb


def frame_geometry(world: World, state: PeopleState) -> FrameGeometry:
    """Body primitives, person bounds and the people's shadow raster of one frame."""
    prims, start = body_primitives(world, state)
    if world.static_prims is not None and len(world.static_prims):
        # static objects follow the people: object j is "person" n + j
        st = world.static_prims.copy()
        st[:, P_PERSON] += len(state)
        prims = np.vstack([prims, st])
        start = np.concatenate([start, start[-1] + world.static_start[1:]])
    aabb, prim_aabb = _aabbs(prims, start)
    x0, y0, x1, y1 = world.shadow_extent
    cols = int(round((x1 - x0) / SHADOW_TEXEL))
    rows = int(round((y1 - y0) / SHADOW_TEXEL))
    sh = _shadow_kernel(prims, start, aabb, np.ascontiguousarray(world.sun, dtype=np.float64), x0, y0,
                        SHADOW_TEXEL, rows, cols)
    sh = cv2.GaussianBlur(sh, (0, 0), world.shadow_blur) * np.float32(world.shadow_strength)
    return FrameGeometry(prims=prims, start=start, aabb=aabb, prim_aabb=prim_aabb, shadow=sh)


def camera_response(seed: int, cam_index: int) -> dict:
    """Photometric response of a camera: gain, gamma, colour balance (3,), noise sigma (grey levels)."""
    # gains and gammas are stratified over the cameras (one low, one middle, one high, in a
    # seeded order) so that no two cameras of a rig respond alike
    rng = np.random.default_rng([int(seed), 81])
    k = int(cam_index) % 3
    gain = rng.uniform([0.8, 0.94, 1.08], [0.92, 1.06, 1.2])[rng.permutation(3)][k]
    gamma = rng.uniform([0.85, 0.96, 1.05], [0.95, 1.04, 1.15])[rng.permutation(3)][k]
    rng_c = np.random.default_rng([int(seed), 82, int(cam_index)])
    return {"gain": float(gain), "gamma": float(gamma), "balance": rng_c.uniform(0.9, 1.1, 3), "noise": 2.0}


def _person_screen(cam: Camera, aabb: np.ndarray, W: int, H: int):
    n = aabb.shape[0]
    if n == 0:
        return np.zeros((0, 4)), np.zeros(0)
    corners = np.stack(np.meshgrid([0, 3], [1, 4], [2, 5], indexing="ij"), -1).reshape(-1, 3)
    P = np.stack([aabb[:, corners[:, k]] for k in range(3)], axis=-1)  # (n, 8, 3)
    flat = P.reshape(-1, 3)
    xc = flat @ cam.R.T + cam.t
    z = xc[:, 2].reshape(n, 8)
    xh = xc @ cam.K.T
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = (xh[:, :2] / xh[:, 2:3]).reshape(n, 8, 2)
    box = np.column_stack([uv[..., 0].min(1), uv[..., 1].min(1), uv[..., 0].max(1), uv[..., 1].max(1)])
    box[:, :2] -= 1.0
    box[:, 2:] += 1.0
    behind = (z <= 0.05).any(axis=1)
    box[behind] = (-1.0, -1.0, W + 1.0, H + 1.0)
    off = (box[:, 2] < -1) | (box[:, 0] > W) | (box[:, 3] < -1) | (box[:, 1] > H)
    off &= ~behind
    box[off] = (1e9, 1e9, -1e9, -1e9)  # never a candidate
    C = cam.center
    gap = np.maximum(np.maximum(aabb[:, :3] - C, C - aabb[:, 3:]), 0.0)
    dist = np.linalg.norm(gap, axis=1)
    return box, dist


def _scene_params(world: World, cam: Camera) -> np.ndarray:
    sp = np.zeros(15)
    sp[0] = 1.0 / math.sqrt(cam.K[0, 0] * cam.K[1, 1])
    sp[1], sp[2] = world.wall_texel, world.ground_texel
    sp[3], sp[4] = world.ground_origin
    sp[5], sp[6], sp[7] = world.shadow_extent[0], world.shadow_extent[1], SHADOW_TEXEL
    sp[8:11] = world.sun
    sp[11], sp[12] = world.tex_wall0, world.tex_person0
    sp[13], sp[14] = world.ambient, world.diffuse
    return sp


def _view_setup(world, geo, cam):
    W, H = int(cam.width), int(cam.height)
    box, dist = _person_screen(cam, geo.aabb, W, H)
    qbox, _ = _person_screen(cam, geo.prim_aabb, W, H)
    order = np.argsort(dist, kind="stable").astype(np.int64)
    visible = box[order, 0] < 1e8
    order = order[visible]
    tstart, tlist = _tile_lists(box, order, W, H)
    M = cam.R.T @ np.linalg.inv(cam.K)
    return W, H, box, qbox, dist, tstart, tlist, np.ascontiguousarray(M)


def _ids_and_slots(world: World, state: PeopleState) -> tuple[np.ndarray, np.ndarray]:
    """Texture slot and ground-truth id of every "person" of the frame geometry (statics: id -1)."""
    pslot = np.asarray(state.slot, dtype=np.int64)
    pgid = np.asarray(state.person_id, dtype=np.int64)
    if world.static_start is not None and len(world.static_start) > 1:
        m = len(world.static_start) - 1
        pslot = np.concatenate([pslot, world.static_slot0 + np.arange(m, dtype=np.int64)])
        pgid = np.concatenate([pgid, np.full(m, -1, np.int64)])
    return np.ascontiguousarray(pslot), np.ascontiguousarray(pgid)


def undistort_pixels(uv: np.ndarray, K: np.ndarray, dist: np.ndarray, iterations: int = 30) -> np.ndarray:
    """Pinhole pixel positions ``(n, 2)`` of distorted pixels ``uv`` (the same ``K``).

    Fixed-point iteration ``x <- (x_d - tangential(x)) / radial(x)`` (as OpenCV's
    ``undistortPoints``); exact to well below a pixel where the lens model is monotonic.
    """
    Kinv = np.linalg.inv(K)
    xd = (np.column_stack([uv, np.ones(len(uv))]) @ Kinv.T)[:, :2]
    k1, k2, p1, p2, k3 = (list(np.ravel(dist)) + [0.0] * 5)[:5]
    x = xd.copy()
    for _ in range(iterations):
        u, v = x[:, 0], x[:, 1]
        r2 = u * u + v * v
        radial = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2 ** 3
        du = 2 * p1 * u * v + p2 * (r2 + 2 * u * u)
        dv = p1 * (r2 + 2 * v * v) + 2 * p2 * u * v
        x = np.column_stack([(xd[:, 0] - du) / radial, (xd[:, 1] - dv) / radial])
    return (np.column_stack([x, np.ones(len(x))]) @ K.T)[:, :2]


@functools.lru_cache(maxsize=16)
def _distortion_maps(K_bytes: bytes, dist: tuple, W: int, H: int):
    """Where each pixel centre of a distorted image lies in the pinhole image of the same ``K``.

    Returns ``(map_x, map_y)`` (H, W) float32 and the integer offset ``(ox, oy)`` and size
    ``(Wc, Hc)`` of a pinhole canvas that covers them and the ``W x H`` pinhole window.
    """
    K = np.frombuffer(K_bytes, np.float64).reshape(3, 3)
    ys, xs = np.mgrid[0:H, 0:W].astype(np.float64)
    pts = np.stack([xs.ravel(), ys.ravel()], 1)[:, None, :]
    und = undistort_pixels(pts[:, 0, :], K, np.asarray(dist, np.float64))
    mx = und[:, 0].reshape(H, W).astype(np.float32)
    my = und[:, 1].reshape(H, W).astype(np.float32)
    ox = int(math.ceil(max(0.0, -float(mx.min())))) + 2
    oy = int(math.ceil(max(0.0, -float(my.min())))) + 2
    Wc = max(int(math.ceil(float(mx.max()))) + 3, W) + ox
    Hc = max(int(math.ceil(float(my.max()))) + 3, H) + oy
    return mx, my, (ox, oy), (Wc, Hc)


def render_view(world: World, state: PeopleState, camera: Camera, frame: int, cam_index: int,
                geometry: FrameGeometry | None = None, noise: bool = True, response: dict | None = None,
                distortion=None) -> dict:
    """Render one camera view of ``state`` (the people at ``frame``).

    Parameters
    ----------
    world : World
    state : PeopleState
    camera : Camera
        With ``width`` and ``height`` set.
    frame : int
        Frame index (seeds the sensor noise).
    cam_index : int
        Index of the camera in the rig (seeds its photometric response and noise).
    geometry : FrameGeometry, optional
        Shared per-frame data (:func:`frame_geometry`); computed when omitted.
    noise : bool
        Add the sensor noise (default True).
    response : dict, optional
        The camera's photometric response (:func:`camera_response` keys, plus an optional
        ``blur``: Gaussian sigma in pixels of the optics); default :func:`camera_response`.
    distortion : (5,) float, optional
        Lens distortion ``k1 k2 p1 p2 k3`` (OpenCV) of the camera: the image is rendered
        through the lens, while the ground truth stays on the pinhole grid of ``K`` (what the
        pipeline sees after undistorting the frame with the same ``K``).

    Returns
    -------
    dict
        ``image`` (H, W, 3) uint8 RGB (distorted when ``distortion`` is given); on the
        pinhole grid: ``height`` (H, W) float32 metres of the person surface seen at each pixel
        centre (NaN where no person); ``person_id`` (H, W) int32 (-1 where no person);
        ``depth`` (H, W) float32 camera z in metres (inf on sky); ``linear`` (H, W, 3) float32
        radiance before the camera response; ``head_visible`` (n,) bool: head top inside the
        pinhole image and not occluded.
    """
    geo = geometry if geometry is not None else frame_geometry(world, state)
    W0, H0 = int(camera.width), int(camera.height)
    if W0 <= 0 or H0 <= 0:
        raise ValueError(f"camera {camera.id!r} has no image size")
    distorted = distortion is not None and bool(np.any(np.asarray(distortion, float) != 0))
    cam = camera
    ox = oy = 0
    if distorted:
        mx, my, (ox, oy), (Wc, Hc) = _distortion_maps(np.ascontiguousarray(camera.K, np.float64).tobytes(),
                                                      tuple(float(d) for d in np.ravel(distortion)), W0, H0)
        Kc = camera.K.copy()
        Kc[0, 2] += ox
        Kc[1, 2] += oy
        cam = Camera(K=Kc, R=camera.R, t=camera.t, width=Wc, height=Hc, id=camera.id)
    W, H, box, qbox, dist, tstart, tlist, M = _view_setup(world, geo, cam)
    C = np.ascontiguousarray(cam.center)
    axis = np.ascontiguousarray(cam.R[2])
    sp = _scene_params(world, cam)
    walls = np.ascontiguousarray(world.walls)
    tt = world.textures
    pslot, pgid = _ids_and_slots(world, state)
    rgb = np.empty((H, W, 3), np.float32)
    key = np.empty((H, W), np.int32)
    height = np.empty((H, W), np.float32)
    pid = np.empty((H, W), np.int32)
    depth = np.empty((H, W), np.float32)
    _render_kernel(W, H, M, C, axis, sp, walls, tt.data, tt.meta, tt.n_levels, geo.shadow, geo.prims, geo.start,
                   qbox, box, dist, pslot, pgid, tstart, tlist, world.noise3, rgb, key, height, pid, depth)
    lin = np.empty_like(rgb)
    _edge_kernel(W, H, M, C, sp, walls, tt.data, tt.meta, tt.n_levels, geo.shadow, geo.prims, geo.start,
                 qbox, box, dist, pslot, tstart, tlist, world.noise3, rgb, key, lin)
    # head visibility: the ray to the head top must first hit that person's head near the top
    vis = np.zeros(len(state), bool)
    if len(state):
        X = state.head_points
        uv = cam.project(X)
        Dv = X - C
        dn = np.linalg.norm(Dv, axis=1)
        inside = ((cam.depth(X) > 0) & (uv[:, 0] >= ox - 0.5) & (uv[:, 0] <= ox + W0 - 0.5)
                  & (uv[:, 1] >= oy - 0.5) & (uv[:, 1] <= oy + H0 - 0.5))
        ts, kinds, idxs = _trace_many(np.repeat(C[None], len(state), 0), Dv / dn[:, None],
                                      np.ascontiguousarray(uv), walls, geo.prims, geo.start, qbox, box,
                                      dist, tstart, tlist, W, H)
        hit_person = np.where(kinds == KIND_PRIM, geo.prims[np.maximum(idxs, 0), P_PERSON].astype(np.int64), -1)
        vis = inside & (hit_person == np.arange(len(state))) & (np.abs(ts - dn) < 0.02)
    if distorted:
        window = (slice(oy, oy + H0), slice(ox, ox + W0))
        seen = cv2.remap(lin, mx + np.float32(ox), my + np.float32(oy), cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REPLICATE)
        height, pid, depth, lin = height[window], pid[window], depth[window], lin[window]
    else:
        seen = lin
    image = apply_response(seen, world.seed, frame, cam_index, noise, response)
    return {"image": image, "height": np.ascontiguousarray(height), "person_id": np.ascontiguousarray(pid),
            "depth": np.ascontiguousarray(depth), "linear": np.ascontiguousarray(lin), "head_visible": vis}


@njit(cache=True)
def _splitmix(x):
    x = (x + np.uint64(0x9E3779B97F4A7C15)) & np.uint64(0xFFFFFFFFFFFFFFFF)
    z = x
    z = ((z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)) & np.uint64(0xFFFFFFFFFFFFFFFF)
    z = ((z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)) & np.uint64(0xFFFFFFFFFFFFFFFF)
    return z ^ (z >> np.uint64(31))


@njit(parallel=True, cache=True)
def _response_kernel(lin, mult, lut, sigma, key0, out):
    H, W = lin.shape[0], lin.shape[1]
    n = lut.shape[0] - 1
    for y in prange(H):
        for x in range(W):
            for c in range(3):
                v = lin[y, x, c] * mult[c]
                v = min(max(v, 0.0), 1.0) * n
                i = min(int(v), n - 1)
                f = v - i
                g = lut[i] + f * (lut[i + 1] - lut[i])
                if sigma > 0.0:
                    # counter-based noise: the sum of four 16-bit uniforms of a hash of the
                    # sample index (Irwin-Hall, close to Gaussian), scaled to unit variance
                    h = _splitmix(key0 ^ np.uint64((y * W + x) * 3 + c))
                    m16 = np.uint64(0xFFFF)
                    u = (float(h & m16) + float((h >> np.uint64(16)) & m16) + float((h >> np.uint64(32)) & m16)
                         + float(h >> np.uint64(48))) * (1.0 / 65536.0)
                    g += sigma * 1.7320508075688772 * (u - 2.0)
                q = int(math.floor(g + 0.5))
                out[y, x, c] = min(max(q, 0), 255)


def apply_response(linear: np.ndarray, seed: int, frame: int, cam_index: int, noise: bool = True,
                   response: dict | None = None) -> np.ndarray:
    """Camera response and sensor noise: ``255 * clip(gain * balance * L) ** gamma + noise`` -> uint8 RGB.

    The noise is zero-mean with standard deviation ``sigma`` (about 2 grey levels), nearly
    Gaussian (a sum of four uniforms), independent per pixel and channel, and a
    deterministic function of ``(seed, frame, camera, pixel, channel)``.  ``response``
    (default :func:`camera_response`) may add ``blur``, the Gaussian sigma (pixels) of the
    optics, applied to the radiance before the response.
    """
    resp = camera_response(seed, cam_index) if response is None else response
    if float(resp.get("blur", 0.0)) > 0.0:
        linear = cv2.GaussianBlur(np.ascontiguousarray(linear, dtype=np.float32), (0, 0), float(resp["blur"]))
    mult = (resp["gain"] * np.asarray(resp["balance"], float)).astype(np.float64)
    lut = 255.0 * np.linspace(0.0, 1.0, 4097) ** resp["gamma"]
    key0 = np.uint64(int(np.random.default_rng([int(seed), 91, int(frame), int(cam_index)]).integers(0, 2**63)))
    out = np.empty(linear.shape, np.uint8)
    _response_kernel(np.ascontiguousarray(linear, dtype=np.float32), mult, lut,
                     float(resp["noise"]) if noise else 0.0, key0, out)
    return out


def trace_points(world: World, state: PeopleState, camera: Camera, X: np.ndarray,
                 geometry: FrameGeometry | None = None) -> tuple[np.ndarray, np.ndarray]:
    """First surface on the rays from the camera centre towards world points ``X`` (n, 3).

    Returns
    -------
    t : (n,) float64
        Distance (metres along the ray) of the first hit (inf if the point is off image).
    person : (n,) int64
        Row in ``state`` of the person hit first, -1 for ground / wall / sky / off image.
    """
    geo = geometry if geometry is not None else frame_geometry(world, state)
    W, H, box, qbox, dist, tstart, tlist, _M = _view_setup(world, geo, camera)
    X = np.atleast_2d(np.asarray(X, float))
    C = camera.center
    Dv = X - C
    Dv /= np.linalg.norm(Dv, axis=1, keepdims=True)
    ts, kinds, idxs = _trace_many(np.repeat(C[None], len(X), 0), Dv, np.ascontiguousarray(camera.project(X)),
                                  np.ascontiguousarray(world.walls), geo.prims, geo.start, qbox, box, dist,
                                  tstart, tlist, W, H)
    person = np.where(kinds == KIND_PRIM, geo.prims[np.maximum(idxs, 0), P_PERSON].astype(np.int64), -1)
    person = np.where(person >= len(state), -1, person)  # a static object is no person
    return ts, person
