"""Tests of crowdheads.heightmap.cost (Eq. 3 cost volume)."""

import cv2
import numpy as np
import pytest
from numba import njit

from crowdheads import camera as cm
from crowdheads.heightmap._jit import STRICT_FASTMATH
from crowdheads.heightmap.cost import (INVALID_COST, _hist_dists, cost_volume, cost_volume_reference,
                                       hist_sq, label_heights, label_homographies, visibility_factors)
from crowdheads.heightmap.daisy import DaisyParams, daisy_maps, expand, prefix_histograms
from crowdheads.heightmap.support import support_colour, support_weights
from crowdheads.rig import rig_from_cameras

WALL_Y = 10.0   # the textured wall of the test scene is the plane y = WALL_Y, metres


def wall_rig(w=160, h=120):
    """Three parallel cameras 3 m high looking horizontally at a textured wall 10 m away.

    The wall is fronto-parallel, so the views differ by a translation (DAISY matches it
    well); the true height of a reference pixel is the height of its wall point.
    """
    K = cm.intrinsics(1.1 * w, 1.1 * w, (w - 1) / 2, (h - 1) / 2)
    # odd positions: no neighbour point falls exactly half-way between two pixels
    cams = {cid: cm.look_at(K, eye=(ex, 0.0, 3.0), target=(ex, WALL_Y, 3.0), width=w, height=h, id=cid)
            for cid, ex in (("left", -1.0137), ("center", 0.0), ("right", 1.1071))}
    return cams, rig_from_cameras(cams, "center")


def texture(n=512, seed=0):
    rng = np.random.default_rng(seed)
    t = sum(cv2.GaussianBlur(rng.random((n, n)).astype(np.float32), (0, 0), s) * s for s in (1, 2, 4))
    t = (t - t.min()) / (t.max() - t.min())
    return (255 * t).astype(np.uint8)


def render_wall(cam, tex, extent=12.0, gain=1.0):
    """RGB image of the wall y = WALL_Y carrying ``tex`` over ``extent`` metres (x and z)."""
    s = extent / tex.shape[0]
    A = np.array([[s, 0, -extent / 2], [0, -s, extent / 2], [0, 0, 1]])   # texel -> (X, Z)
    P = cam.P
    M = np.column_stack([P[:, 0], P[:, 2], P[:, 1] * WALL_Y + P[:, 3]]) @ A
    img = cv2.warpPerspective(tex, M, (cam.width, cam.height), flags=cv2.INTER_LINEAR)
    img = np.clip(img.astype(np.float32) * gain, 0, 255).astype(np.uint8)
    return np.repeat(img[..., None], 3, axis=2)


def wall_heights(cam):
    """True height (H, W) of the wall point seen at each pixel of ``cam``."""
    ys, xs = np.mgrid[0:cam.height, 0:cam.width]
    d = cam.rays(np.stack([xs.ravel(), ys.ravel()], 1).astype(float))
    s = (WALL_Y - cam.center[1]) / d[:, 1]
    return (cam.center[2] + s * d[:, 2]).reshape(cam.height, cam.width)


@pytest.fixture(scope="module")
def wall():
    cams, rig = wall_rig()
    tex = texture()
    imgs = {c: render_wall(cams[c], tex, gain=g) for c, g in zip(cams, (0.8, 1.0, 1.15))}
    p = DaisyParams(radius=5, rings=2)
    maps = {c: daisy_maps(imgs[c], p) for c in cams}
    hs = label_heights(1.4, 2.0, 0.025)
    Hs = label_homographies(rig, rig.neighbours, hs)
    return cams, rig, imgs, maps, hs, Hs


def _visible_3d(cams, ref, nbs, hs):
    """(J, L, H, W) visibility from the true 3D geometry (independent of l, v, alpha)."""
    c = cams[ref]
    H, W = c.height, c.width
    ys, xs = np.mgrid[0:H, 0:W]
    x = np.stack([xs.ravel(), ys.ravel()], 1).astype(float)
    d = c.rays(x)
    out = np.zeros((len(nbs), len(hs), H, W), bool)
    for k, h in enumerate(hs):
        s = (h - c.center[2]) / d[:, 2]
        X = c.center + s[:, None] * d
        for j, nb in enumerate(nbs):
            out[j, k] = ((s > 0) & (cams[nb].depth(X) > 0)).reshape(H, W)
    return out


class TestLabels:
    def test_label_heights_paper_defaults(self):
        hs = label_heights(1.40, 2.00, 0.025)
        assert len(hs) == 25 and hs[0] == pytest.approx(1.40) and hs[-1] == pytest.approx(2.00)

    def test_label_homographies_are_rig_H(self):
        _, rig = wall_rig()
        hs = np.array([1.4, 1.7])
        Hs = label_homographies(rig, rig.neighbours, hs)
        assert Hs.shape == (2, 2, 3, 3)
        np.testing.assert_allclose(Hs[1, 1], rig.H(rig.neighbours[1], 1.7))

    def test_visibility_factor_sign_is_depth_sign(self):
        cams, rig = wall_rig()
        g = rig.ref
        l, f = visibility_factors(g, np.array([1.0, 100.0]))   # below / above the camera
        X = np.array([[0.5, 10.0, 1.0], [0.5, 10.0, 100.0]])
        x = cams["center"].project(X)
        sign = (l @ np.array([x[0, 0], x[0, 1], 1.0])) * f[0]
        assert sign > 0 and cams["center"].depth(X[:1])[0] > 0


class TestCostVolume:
    def test_equals_numpy_reference(self, wall):
        cams, rig, imgs, maps, hs, Hs = wall
        nbs = rig.neighbours
        D = cost_volume(maps["center"], [maps[j] for j in nbs], Hs, rig.ref,
                        [rig.cameras[j] for j in nbs], hs, 0.35, "nearest")
        vis = _visible_3d(cams, "center", nbs, hs)
        R = cost_volume_reference(expand(maps["center"]), [expand(maps[j]) for j in nbs], Hs, vis, 0.35)
        assert D.shape == (120, 160, 26) and D.dtype == np.float32
        np.testing.assert_allclose(D, R, atol=1e-5)
        assert np.all(D[..., -1] == np.float32(0.35))

    def test_true_height_is_the_cost_minimum(self, wall):
        cams, rig, imgs, maps, hs, Hs = wall
        nbs = rig.neighbours
        D = cost_volume(maps["center"], [maps[j] for j in nbs], Hs, rig.ref,
                        [rig.cameras[j] for j in nbs], hs, 0.35, "nearest")
        best = hs[D[..., :-1].argmin(axis=2)]
        Z = wall_heights(cams["center"])
        xs = np.arange(Z.shape[1])[None, :].repeat(Z.shape[0], 0)
        sel = (Z > 1.45) & (Z < 1.95) & (np.abs(xs - 80) < 65)
        assert sel.sum() > 500
        # labels are ~0.75 px apart here and the cost is read at the nearest pixel
        assert np.mean(np.abs(best[sel] - Z[sel]) <= 0.051) > 0.8

    def test_bilinear_interpolates_pixel_costs(self, wall):
        """Integer shifts: bilinear == nearest; half-pixel shift: mean of the two neighbours."""
        cams, rig, imgs, maps, hs, Hs = wall
        g = rig.ref
        nb = maps["left"]
        T = lambda dx, dy: np.array([[1.0, 0, dx], [0, 1, dy], [0, 0, 1]])
        Hs2 = np.array([[T(2, 1), T(3, 1), T(2.5, 1)]])
        h3 = np.array([1.5, 1.6, 1.7])
        Db = cost_volume(maps["center"], [nb], Hs2, g, [g], h3, 0.3, "bilinear")
        Dn = cost_volume(maps["center"], [nb], Hs2, g, [g], h3, 0.3, "nearest")
        ok = (Dn[..., :3] < INVALID_COST).all(axis=2)
        assert ok.mean() > 0.3   # rows below the horizon
        np.testing.assert_allclose(Db[..., :2][ok], Dn[..., :2][ok], atol=1e-5)
        np.testing.assert_allclose(Db[..., 2][ok], 0.5 * (Dn[..., 0] + Dn[..., 1])[ok], atol=1e-5)

    def test_pixels_above_the_horizon_are_invalid(self):
        """A camera looking at the horizon: rows above the vanishing line get INVALID_COST."""
        w, h = 64, 48
        K = cm.intrinsics(60.0, 60.0, (w - 1) / 2, (h - 1) / 2)
        cams = {c: cm.look_at(K, eye=(ex, -10.0, 2.5), target=(ex, 10.0, 2.5), width=w, height=h, id=c)
                for c, ex in (("center", 0.0), ("left", -1.0))}
        rig = rig_from_cameras(cams, "center")
        img = (np.random.default_rng(0).random((h, w, 3)) * 255).astype(np.uint8)
        p = DaisyParams(radius=4, rings=1)
        m = daisy_maps(img, p)
        hs = np.array([1.5, 2.0])
        D = cost_volume(m, [m], label_homographies(rig, ["left"], hs), rig.ref, [rig.cameras["left"]],
                        hs, 0.4, "nearest")
        # the plane z = 2.0 (below the 2.5 m camera) is seen only below the horizon (row 23.5)
        assert np.all(D[:23, :, :2] == INVALID_COST)
        assert np.all(D[25:29, 16:48, :2] < INVALID_COST)   # far points just below it

    def test_bad_sampling_name(self, wall):
        cams, rig, imgs, maps, hs, Hs = wall
        with pytest.raises(ValueError, match="sampling"):
            cost_volume(maps["center"], [maps["left"]], Hs[:1], rig.ref, [rig.cameras["left"]], hs, 0.3, "cubic")


class TestFineDescriptors:
    def test_fused_mix_equals_the_two_volumes(self, wall):
        """``fine`` + ``fine_weight``: one pass gives (1 - w) D + w D_fine where seen; w = 0 and
        no ``fine`` give D itself."""
        cams, rig, imgs, maps, hs, Hs = wall
        fp = DaisyParams(radius=2, rings=1)
        fm = {c: daisy_maps(imgs[c], fp) for c in imgs}
        args = ([maps["left"]], Hs[:1], rig.ref, [rig.cameras["left"]], hs, 0.3)
        D = cost_volume(maps["center"], *args)
        F = cost_volume(fm["center"], [fm["left"]], *args[1:])
        M = cost_volume(maps["center"], *args, fine=(fm["center"], [fm["left"]]), fine_weight=0.4)
        seen = D[..., :-1] < INVALID_COST
        assert seen.any()
        np.testing.assert_allclose(M[..., :-1][seen], 0.6 * D[..., :-1][seen] + 0.4 * F[..., :-1][seen],
                                   rtol=1e-5, atol=1e-6)
        np.testing.assert_array_equal(M[..., :-1][~seen], D[..., :-1][~seen])
        np.testing.assert_array_equal(cost_volume(maps["center"], *args, fine=(fm["center"], [fm["left"]]),
                                                  fine_weight=0.0), D)
        with pytest.raises(ValueError, match="fine_weight"):
            cost_volume(maps["center"], *args, fine=(fm["center"], [fm["left"]]), fine_weight=1.5)
        with pytest.raises(ValueError, match="fine descriptors"):
            cost_volume(maps["center"], *args, fine=(fm["center"], []), fine_weight=0.5)
        with pytest.raises(ValueError, match="needs the fine descriptors"):
            cost_volume(maps["center"], *args, fine_weight=0.5)

    @pytest.mark.parametrize("sampling", ["nearest", "bilinear"])
    def test_prefix_equals_the_separate_fine_set_away_from_borders(self, wall, sampling):
        """``fine_prefix = 9``: the fine term read from the main descriptors' first 9 histograms
        (what the radius-2 one-ring layout is) equals the separate fine set wherever both
        paddings agree, i.e. everywhere the layers are equal; and Eq. (3) on the 9 histograms
        of the main set exactly."""
        import dataclasses

        cams, rig, imgs, _, hs, Hs = wall
        fp = DaisyParams(radius=2, rings=1)
        maps = {c: daisy_maps(imgs[c], DaisyParams(radius=4, rings=2)) for c in imgs}
        assert prefix_histograms(maps["center"].params, fp) == 9
        assert prefix_histograms(DaisyParams(radius=5, rings=2), fp) == 0   # sigmas 1.25 vs 1
        fm = {c: daisy_maps(imgs[c], fp) for c in imgs}
        args = ([maps["left"]], Hs[:1], rig.ref, [rig.cameras["left"]], hs, 0.3, sampling)
        sep = cost_volume(maps["center"], *args, fine=(fm["center"], [fm["left"]]), fine_weight=0.4)
        pre = cost_volume(maps["center"], *args, fine_weight=0.4, fine_prefix=9)
        cut = {c: dataclasses.replace(m, layers=m.layers[:1], offsets=m.offsets[:9]) for c, m in maps.items()}
        D = cost_volume(maps["center"], *args)
        F9 = cost_volume(cut["center"], [cut["left"]], *args[1:])
        seen = D[..., :-1] < INVALID_COST
        assert seen.any()
        np.testing.assert_allclose(pre[..., :-1][seen], 0.6 * D[..., :-1][seen] + 0.4 * F9[..., :-1][seen],
                                   rtol=1e-5, atol=1e-6)
        # the two fine sets have equal layers away from the image borders (different paddings)
        H, W = maps["center"].shape
        pm, pf = maps["center"].pad, fm["center"].pad
        same = np.all(maps["center"].layers[:1, pm:pm + H, pm:pm + W]
                      == fm["center"].layers[:, pf:pf + H, pf:pf + W], axis=(0, 3))
        assert same[pm + 4:-pm - 4, pm + 4:-pm - 4].all() and not same.all()
        # so the volumes agree except where a read falls near a border of one of the images
        close = np.isclose(pre, sep, rtol=1e-5, atol=1e-6)[..., :-1][seen]
        assert 0.8 < close.mean() < 1.0
        with pytest.raises(ValueError, match="fine_prefix"):
            cost_volume(maps["center"], *args, fine_weight=0.4, fine_prefix=18)


class TestSupportWeights:
    """``support``: Eq. (3)'s mean over the histograms becomes a weighted sum per reference pixel
    (adaptive support weights, :mod:`crowdheads.heightmap.support`), computed in the kernel."""

    def test_equals_numpy_reference(self, wall):
        cams, rig, imgs, maps, hs, Hs = wall
        nbs = rig.neighbours
        # the wall images are grey-textured: colour differences of 0-40 L
        sc = support_colour(imgs["center"], maps["center"], 5.0)
        wts = support_weights(imgs["center"], maps["center"], 5.0)
        D = cost_volume(maps["center"], [maps[j] for j in nbs], Hs, rig.ref,
                        [rig.cameras[j] for j in nbs], hs, 0.35, "nearest", support=sc)
        vis = _visible_3d(cams, "center", nbs, hs)
        R = cost_volume_reference(expand(maps["center"]), [expand(maps[j]) for j in nbs], Hs, vis, 0.35,
                                  support=wts)
        np.testing.assert_allclose(D, R, atol=2e-5)
        plain = cost_volume_reference(expand(maps["center"]), [expand(maps[j]) for j in nbs], Hs, vis, 0.35)
        seen = plain[..., :-1] < INVALID_COST
        assert np.abs(R - plain)[..., :-1][seen].max() > 1e-2   # the weights do change the costs

    def test_flat_colour_is_the_mean(self, wall):
        from crowdheads.heightmap.support import SupportColour

        cams, rig, imgs, maps, hs, Hs = wall
        args = ([maps["left"]], Hs[:1], rig.ref, [rig.cameras["left"]], hs, 0.3)
        H, W = maps["center"].shape
        flat = SupportColour(np.zeros((H + 10, W + 10, 3), np.float32), 5, 3.0)
        np.testing.assert_allclose(cost_volume(maps["center"], *args, support=flat),
                                   cost_volume(maps["center"], *args), rtol=1e-5, atol=1e-6)
        with pytest.raises(ValueError, match="support colour"):
            cost_volume(maps["center"], *args, support=SupportColour(flat.colour[1:], 5, 3.0))

    def test_prefix_fine_term_is_weighted_over_its_histograms(self, wall):
        """With ``fine_prefix = n``: (1 - w) sum_s a_s d_s + w sum_{s < n} b_s d_s, ``b`` the
        weights normalised over the first ``n`` histograms."""
        import dataclasses

        cams, rig, imgs, maps, hs, Hs = wall
        p = DaisyParams(radius=4, rings=2)
        m = {c: daisy_maps(imgs[c], p) for c in imgs}
        args = ([m["left"]], Hs[:1], rig.ref, [rig.cameras["left"]], hs, 0.3)
        sc = support_colour(imgs["center"], m["center"], 5.0)
        got = cost_volume(m["center"], *args, fine_weight=0.4, fine_prefix=9, support=sc)
        main = cost_volume(m["center"], *args, support=sc)
        cut = {c: dataclasses.replace(v, layers=v.layers[:1], offsets=v.offsets[:9]) for c, v in m.items()}
        fine = cost_volume(cut["center"], [cut["left"]], *args[1:],
                           support=support_colour(imgs["center"], cut["center"], 5.0))
        seen = main[..., :-1] < INVALID_COST
        assert seen.any()
        np.testing.assert_allclose(got[..., :-1][seen], 0.6 * main[..., :-1][seen] + 0.4 * fine[..., :-1][seen],
                                   rtol=1e-5, atol=2e-6)
        # support_weights gives the same mixed weights
        wmix = support_weights(imgs["center"], m["center"], 5.0, n_pre=9, fine_weight=0.4)
        wa = support_weights(imgs["center"], m["center"], 5.0)
        wb = support_weights(imgs["center"], cut["center"], 5.0)
        exp = 0.6 * wa
        exp[..., :9] += 0.4 * wb
        np.testing.assert_allclose(wmix, exp, rtol=1e-5, atol=1e-7)


class TestOcclusionMargin:
    """``occlusion_margin = tau``: a label costs ``min(mean, min + tau)`` over the neighbours
    that see the point."""

    def _volumes(self, wall, **kw):
        cams, rig, imgs, maps, hs, Hs = wall
        nbs = rig.neighbours
        args = (rig.ref, [rig.cameras[j] for j in nbs], hs, 0.35)
        both = cost_volume(maps["center"], [maps[j] for j in nbs], Hs, *args, **kw)
        one = [cost_volume(maps["center"], [maps[j]], Hs[i:i + 1], rig.ref, [rig.cameras[j]], hs,
                           0.35) for i, j in enumerate(nbs)]
        return both, one

    def test_rule_against_the_single_neighbour_volumes(self, wall):
        D, (A, B) = self._volumes(wall, occlusion_margin=0.05)
        M, _ = self._volumes(wall)
        a, b, d, m = A[..., :-1], B[..., :-1], D[..., :-1], M[..., :-1]
        two = (a < INVALID_COST) & (b < INVALID_COST)
        one = (a < INVALID_COST) ^ (b < INVALID_COST)
        assert two.mean() > 0.3 and one.any()
        expect = np.minimum(0.5 * (a + b), np.minimum(a, b) + 0.05)
        np.testing.assert_allclose(d[two], expect[two], rtol=1e-5, atol=1e-6)
        # where one neighbour sees the point, min = mean: the margin changes nothing
        np.testing.assert_array_equal(d[one], m[one])
        np.testing.assert_array_equal(d[~two & ~one], m[~two & ~one])      # invalid stays invalid
        # it never raises a cost, and it lowers those where the neighbours disagree by > 2 tau
        assert np.all(d <= m + 1e-6)
        gap = np.abs(a - b) > 0.1 + 1e-4
        assert np.any(gap & two) and np.all(d[gap & two] < m[gap & two])
        np.testing.assert_array_equal(D[..., -1], M[..., -1])

    def test_equals_numpy_reference(self, wall):
        cams, rig, imgs, maps, hs, Hs = wall
        nbs = rig.neighbours
        D, _ = self._volumes(wall, occlusion_margin=0.1)
        vis = _visible_3d(cams, "center", nbs, hs)
        R = cost_volume_reference(expand(maps["center"]), [expand(maps[j]) for j in nbs], Hs, vis,
                                  0.35, occlusion_margin=0.1)
        np.testing.assert_allclose(D, R, atol=1e-5)

    def test_hand_computed_two_neighbours(self):
        """Two neighbours at distance 0.30 (the head is seen) and 0.90 (hidden): mean 0.60,
        with tau 0.1 ``min(0.60, 0.30 + 0.10) = 0.40``; 0.50 / 0.52 keep their mean 0.51."""
        ref = np.zeros((1, 2, 8))                      # one histogram of 8 bins per pixel
        n1, n2 = np.zeros((1, 2, 8)), np.zeros((1, 2, 8))
        n1[0, :, 0] = [0.30, 0.50]                     # L2 distances to the reference
        n2[0, :, 0] = [0.90, 0.52]
        Hs = np.tile(np.eye(3), (2, 1, 1, 1))          # (J = 2, L = 1): the same pixel
        vis = np.ones((2, 1, 1, 2), bool)
        mean = cost_volume_reference(ref, [n1, n2], Hs, vis, 0.7)
        occ = cost_volume_reference(ref, [n1, n2], Hs, vis, 0.7, occlusion_margin=0.1)
        np.testing.assert_allclose(mean[0, :, 0], [0.60, 0.51])
        np.testing.assert_allclose(occ[0, :, 0], [0.40, 0.51])
        np.testing.assert_allclose(occ[0, :, 1], 0.7)

    def test_bad_value(self, wall):
        with pytest.raises(ValueError, match="occlusion_margin"):
            self._volumes(wall, occlusion_margin=-0.1)


class TestCompileVectorized:
    """numba's global vectoriser flags are switched only while a kernel is compiled."""

    def test_flags_restored_and_signature_compiled(self):
        import numba

        from crowdheads.heightmap._jit import compile_vectorized, run_vectorized
        from crowdheads.heightmap.bp import _message_py, message_reference

        h = np.array([0.5, 0.2, 0.9, 3.0], np.float32)
        args = (h, 0.0, 0.0, 0.1, 2.0, 1.5)
        before = (numba.config.SLP_VECTORIZE, numba.config.LOOP_VECTORIZE)
        compile_vectorized(_message_py, *args, loop=False)
        assert (numba.config.SLP_VECTORIZE, numba.config.LOOP_VECTORIZE) == before
        assert tuple(numba.typeof(a) for a in args) in _message_py.overloads
        np.testing.assert_allclose(run_vectorized(_message_py, *args, loop=False),
                                   message_reference(h, *args[1:]), atol=1e-6)
        assert (numba.config.SLP_VECTORIZE, numba.config.LOOP_VECTORIZE) == before


@njit(cache=False, fastmath=STRICT_FASTMATH)
def _hist_dists_of(rbuf, nb, base, row_off):
    sq = np.empty(row_off.shape[0], np.float32)
    _hist_dists(rbuf, nb, base, row_off, sq)
    return sq


@njit(cache=False, fastmath=STRICT_FASTMATH)
def _hist_dists_scalar(rbuf, nb, base, row_off):
    """One histogram at a time with the scalar tree of hist_sq (the code before _dist8)."""
    sq = np.empty(row_off.shape[0], np.float32)
    for s in range(row_off.shape[0]):
        sq[s] = np.sqrt(hist_sq(rbuf[s], nb[base + row_off[s]]))
    return sq


class TestHistDists:
    """The eight-at-a-time DAISY distances (``_dist8``) against numpy and the scalar tree."""

    @pytest.mark.parametrize("S", [1, 7, 8, 9, 15, 17, 23, 25])
    def test_against_numpy(self, S):
        rng = np.random.default_rng(S)
        rbuf = rng.random((S, 8), dtype=np.float32)
        nb = rng.random((400, 8), dtype=np.float32)
        row_off = rng.permutation(300)[:S].astype(np.int64)   # scattered rows, as in the layers
        base = 57
        got = _hist_dists_of(rbuf, nb, base, row_off)
        want = np.linalg.norm(rbuf.astype(np.float64) - nb[base + row_off].astype(np.float64), axis=1)
        np.testing.assert_allclose(got, want, rtol=2e-6, atol=1e-7)
        # each histogram's distance is its own: changing one neighbour row moves one entry,
        # in every lane of the vector blocks and in the scalar tail
        for t in range(S):
            nb2 = nb.copy()
            nb2[base + row_off[t]] += 0.5
            moved = _hist_dists_of(rbuf, nb2, base, row_off) != got
            assert np.flatnonzero(moved).tolist() == [t]

    def test_wider_rows_read_their_first_eight_bins(self):
        rng = np.random.default_rng(5)
        rbuf = rng.random((9, 12), dtype=np.float32)
        nb = rng.random((100, 16), dtype=np.float32)
        off = np.arange(0, 90, 10, dtype=np.int64)
        got = _hist_dists_of(rbuf, nb, 3, off)
        np.testing.assert_array_equal(got, _hist_dists_of(np.ascontiguousarray(rbuf[:, :8]),
                                                          np.ascontiguousarray(nb[:, :8]), 3, off))

    def test_same_tree_as_scalar(self):
        """Same sums in the same order as one histogram at a time with hist_sq: identical bits
        (both compiled with the kernels' fastmath flags on this machine)."""
        rng = np.random.default_rng(3)
        rbuf = rng.random((17, 8), dtype=np.float32)
        nb = rng.random((2000, 8), dtype=np.float32)
        off = np.sort(rng.permutation(1000)[:17]).astype(np.int64)
        for base in range(0, 900, 37):
            np.testing.assert_array_equal(_hist_dists_of(rbuf, nb, base, off),
                                          _hist_dists_scalar(rbuf, nb, base, off))
