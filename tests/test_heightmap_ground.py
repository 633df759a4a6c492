"""Tests of crowdheads.heightmap.ground (ground evidence for the unknown label)."""

import cv2
import numpy as np
import pytest

from crowdheads import camera as cm
from crowdheads.config import HeightmapParams
from crowdheads.heightmap import HeightMapper
from crowdheads.heightmap.daisy import DaisyParams, daisy_maps
from crowdheads.heightmap.ground import (descriptor_distance, ground_cost, unknown_shift,
                                         warp_to_reference)
from crowdheads.rig import rig_from_cameras

W, H = 320, 180
SCALE = 0.01                                    # ground texture: 1 cm per texel
ORIGIN = (-6.0, 2.0)                            # world (X, Y) of texel (0, 0)


def _texture(seed, n=1400):
    rng = np.random.default_rng(seed)
    t = cv2.resize(rng.integers(0, 256, (n // 8, n // 8, 3), dtype=np.uint8), (n, n),
                   interpolation=cv2.INTER_CUBIC)
    return cv2.GaussianBlur(t, (0, 0), 1.5)


def _render(cam, tex):
    """Image of the textured ground plane z = 0 seen by ``cam`` (cv2.warpPerspective)."""
    T = np.array([[SCALE, 0, ORIGIN[0]], [0, SCALE, ORIGIN[1]], [0, 0, 1.0]])
    A = cm.plane_to_image(cam, 0.0) @ T          # texel -> pixel
    return cv2.warpPerspective(tex, A, (cam.width, cam.height), flags=cv2.INTER_LINEAR)


@pytest.fixture(scope="module")
def ground_pair():
    K = cm.intrinsics(300, 300, W / 2, H / 2)
    ref = cm.look_at(K, eye=(0.0, -2.0, 6.0), target=(0.0, 8.0, 0.0), width=W, height=H, id="ref")
    nb = cm.look_at(K, eye=(4.0, -1.0, 6.0), target=(0.0, 8.0, 0.0), width=W, height=H, id="nb")
    rig = rig_from_cameras({"ref": ref, "nb": nb}, "ref")
    tex = _texture(0)
    imgs = {"ref": _render(ref, tex), "nb": _render(nb, tex)}
    # an object that is not on the ground: a different texture in the reference view only
    patch = (slice(70, 110), slice(140, 200))
    imgs["ref"][patch] = _texture(1, 400)[:40, :60]
    return rig, imgs, patch


def _G(rig, imgs, daisy=DaisyParams(radius=4)):
    return ground_cost(imgs["ref"], [imgs["nb"]], [rig.H("nb", 0.0)], rig.ref, [rig.cameras["nb"]],
                       daisy)


class TestDescriptorDistance:
    def test_zero_on_itself_and_matches_expanded(self):
        rng = np.random.default_rng(2)
        a = daisy_maps(rng.random((30, 40)).astype(np.float32), DaisyParams(radius=3))
        b = daisy_maps(rng.random((30, 40)).astype(np.float32), DaisyParams(radius=3))
        assert np.abs(descriptor_distance(a, a)).max() < 1e-6
        from crowdheads.heightmap import expand
        ea, eb = expand(a), expand(b)
        S = len(a.offsets)
        ref = np.linalg.norm((ea - eb).reshape(30, 40, S, -1), axis=3).mean(axis=2)
        np.testing.assert_allclose(descriptor_distance(a, b), ref, rtol=1e-4, atol=1e-5)

    def test_layout_mismatch(self):
        a = daisy_maps(np.zeros((20, 20), np.float32), DaisyParams(radius=3))
        b = daisy_maps(np.zeros((20, 20), np.float32), DaisyParams(radius=4))
        with pytest.raises(ValueError):
            descriptor_distance(a, b)


class TestWarp:
    def test_inside_mask(self, ground_pair):
        rig, imgs, _ = ground_pair
        Hm = rig.H("nb", 0.0)
        _, inside = warp_to_reference(imgs["nb"], Hm, (H, W))
        ys, xs = np.mgrid[0:H, 0:W]
        q = cm.apply_homography(Hm, np.stack([xs.ravel(), ys.ravel()], 1).astype(float))
        expect = ((q[:, 0] >= 0) & (q[:, 0] <= W - 1) & (q[:, 1] >= 0) & (q[:, 1] <= H - 1)).reshape(H, W)
        assert np.mean(inside == expect) > 0.99 and 0.2 < inside.mean() < 1.0


class TestGroundCost:
    def test_ground_low_other_texture_high(self, ground_pair):
        rig, imgs, patch = ground_pair
        G = _G(rig, imgs)
        assert G.shape == (H, W) and G.dtype == np.float32
        _, inside = warp_to_reference(imgs["nb"], rig.H("nb", 0.0), (H, W))
        r = 6                                   # away from the patch and the image borders
        ground = np.zeros((H, W), bool)
        ground[r:-r, r:-r] = True
        ground[patch[0].start - r:patch[0].stop + r, patch[1].start - r:patch[1].stop + r] = False
        ground &= inside
        core = (slice(patch[0].start + r, patch[0].stop - r), slice(patch[1].start + r, patch[1].stop - r))
        g_ground = np.median(G[ground])
        g_obj = np.median(G[core])
        print(f"ground cost: ground {g_ground:.3f}, other texture {g_obj:.3f}")
        assert np.isfinite(G[ground]).all()
        assert g_ground < 0.15 and g_obj > 0.4 and np.percentile(G[ground], 90) < g_obj

    def test_outside_neighbour_is_inf(self, ground_pair):
        rig, imgs, _ = ground_pair
        G = _G(rig, imgs)
        _, inside = warp_to_reference(imgs["nb"], rig.H("nb", 0.0), (H, W))
        assert np.isinf(G[~inside]).all() and np.isfinite(G[inside]).all()


class TestUnknownShift:
    def test_hand_computed(self):
        G = np.array([[0.0, 0.2, 0.45], [0.6, np.inf, 1.0]], np.float32)
        d = unknown_shift(G, 0.7, 0.25)
        np.testing.assert_allclose(d, [[0.45, 0.25, 0.0], [0.0, 0.0, 0.0]], atol=1e-6)
        # D_p(u) = K_du - delta = min(K_du, G + margin)
        np.testing.assert_allclose(0.7 - d[0], np.minimum(0.7, G[0] + 0.25), atol=1e-6)


class TestHeightMapperGround:
    def test_off_by_default_and_same_as_shifted_unknown(self, ground_pair):
        rig, imgs, _ = ground_pair
        # lam 0.6, single descriptor: the setting this toy's threshold was measured with (0.954
        # unknown; the defaults lam 0.45 + fine_weight 0.5 give 0.915, lam 0.45 alone 0.923: on
        # this 300 px-focal random texture a lower lam labels more of the ground; the rendered
        # scenes' check is tests/test_heightmap_accuracy.py::test_visible_ground_is_unknown)
        p = HeightmapParams(bp_iterations=5, lam=0.6, fine_weight=0.0)
        hm = HeightMapper(rig, p)
        off = hm.solve(0, imgs, ground_margin=None)
        on = hm.solve(0, imgs, ground_margin=0.2)
        assert on.params["ground_margin"] == 0.2 and off.params["ground_margin"] is None
        # the ground (all of this scene) is labelled unknown at least as often with the evidence
        assert np.isnan(on.heights).mean() >= np.isnan(off.heights).mean()
        assert np.isnan(on.heights).mean() > 0.95
        # the reported energy is that of D_p(u) = min(K_du, G_p + margin): recompute it
        from crowdheads.heightmap.bp import energy
        D = hm.cost_volume(0).copy()
        G = hm.ground_cost(0)
        delta = unknown_shift(G, p.K_du, 0.2)
        D[..., :-1] += delta[..., None]
        e = energy(D, on.labels.astype(np.int32), hm.pairwise().edges, p.lam, p.K,
                   p.K_vu_effective, p.K_du) - float(delta.sum(dtype=np.float64))
        assert abs(e - on.energy) <= 1e-3 * max(1.0, abs(e))

    def test_params_field_and_cache(self, ground_pair):
        rig, imgs, _ = ground_pair
        hm = HeightMapper(rig, HeightmapParams(bp_iterations=3, ground_margin=0.2), cache_frames=1)
        res = hm.solve(0, imgs)
        assert res.params["ground_margin"] == 0.2
        assert 0 in hm._grounds                 # computed with the cost volume
        hm.solve(1, imgs)
        assert 0 not in hm._grounds and hm.cached_frames() == [1]


class TestCommandLine:
    def test_ground_margin_override(self):
        from types import SimpleNamespace

        from crowdheads.cli import build_parser
        from crowdheads.cli.detect import parameters_from_args

        a = build_parser().parse_args(["detect", "s.toml", "-o", "out", "--ground-margin", "0.3"])
        assert a.ground_margin == 0.3
        from crowdheads.config import TrackingParams

        scene = SimpleNamespace(heightmap=HeightmapParams(), tracking=TrackingParams())
        hm, _, _ = parameters_from_args(a, scene)
        assert hm.ground_margin == 0.3 and hm.lam == HeightmapParams().lam
        h = build_parser().parse_args(["heightmap", "s.toml", "--frame", "0", "-o", "x.npy",
                                       "--ground-margin", "-1"])
        assert h.ground_margin == -1.0
        assert HeightmapParams(ground_margin=h.ground_margin).ground_margin is None


@pytest.fixture(scope="module")
def ground_triple():
    """Reference and two neighbours over a textured ground; an object that only the second
    neighbour sees covers part of the ground there (it sees that ground hidden)."""
    K = cm.intrinsics(300, 300, W / 2, H / 2)
    ref = cm.look_at(K, eye=(0.0, -2.0, 6.0), target=(0.0, 8.0, 0.0), width=W, height=H, id="ref")
    nb = cm.look_at(K, eye=(4.0, -1.0, 6.0), target=(0.0, 8.0, 0.0), width=W, height=H, id="nb")
    nb2 = cm.look_at(K, eye=(-4.0, -1.0, 6.0), target=(0.0, 8.0, 0.0), width=W, height=H, id="nb2")
    rig = rig_from_cameras({"ref": ref, "nb": nb, "nb2": nb2}, "ref")
    tex = _texture(0)
    imgs = {c: _render(cam, tex) for c, cam in (("ref", ref), ("nb", nb), ("nb2", nb2))}
    imgs["nb2"][60:120, 120:220] = _texture(3, 400)[:60, :100]
    return rig, imgs


class TestGroundCostReduce:
    def _one(self, rig, imgs, j):
        return ground_cost(imgs["ref"], [imgs[j]], [rig.H(j, 0.0)], rig.ref, [rig.cameras[j]],
                           DaisyParams(radius=4))

    def test_min_and_mean_of_the_neighbours(self, ground_triple):
        rig, imgs = ground_triple
        args = (imgs["ref"], [imgs["nb"], imgs["nb2"]], [rig.H("nb", 0.0), rig.H("nb2", 0.0)],
                rig.ref, [rig.cameras["nb"], rig.cameras["nb2"]], DaisyParams(radius=4))
        mean, low = ground_cost(*args, reduce="both")
        g1, g2 = self._one(rig, imgs, "nb"), self._one(rig, imgs, "nb2")
        both = np.isfinite(g1) & np.isfinite(g2)
        assert both.mean() > 0.3
        # the same sums: the mean equals reduce="mean" bit for bit, the min is the smaller one
        np.testing.assert_array_equal(mean, ground_cost(*args))
        np.testing.assert_array_equal(low, ground_cost(*args, reduce="min"))
        np.testing.assert_allclose(mean[both], (g1[both] + g2[both]) / 2, rtol=1e-5, atol=1e-6)
        np.testing.assert_array_equal(low[both], np.minimum(g1, g2)[both])
        only1 = np.isfinite(g1) & ~np.isfinite(g2)
        np.testing.assert_array_equal(low[only1], g1[only1])
        np.testing.assert_array_equal(np.isfinite(low), np.isfinite(mean))
        # where nb2 sees the object instead of the ground, the mean says "not ground" and the
        # min (the reference and nb see the ground) still says ground
        hidden = both & (g2 > 0.4)
        assert hidden.sum() > 200
        assert np.median(mean[hidden]) > 0.25 and np.median(low[hidden]) < 0.1

    def test_bad_reduce(self, ground_triple):
        rig, imgs = ground_triple
        with pytest.raises(ValueError, match="reduce"):
            ground_cost(imgs["ref"], [imgs["nb"]], [rig.H("nb", 0.0)], rig.ref, [rig.cameras["nb"]],
                        DaisyParams(radius=4), reduce="max")

    def test_mapper_caches_both(self, ground_triple):
        rig, imgs = ground_triple
        hm = HeightMapper(rig, HeightmapParams(bp_iterations=2, ground_margin=0.2))
        hm.solve(0, imgs)
        mean, low = hm.ground_cost(0), hm.ground_cost(0, reduce="min")   # cached: no images
        assert np.all(low[np.isfinite(low)] <= mean[np.isfinite(low)])
        assert (low < mean - 0.1).sum() > 200
        both = hm.ground_cost(0, reduce="both")
        assert both[0] is mean and both[1] is low
        with pytest.raises(ValueError, match="reduce"):
            hm.ground_cost(0, reduce="max")
        with pytest.raises(KeyError):
            hm.ground_cost(5, reduce="min")
