"""Tests of crowdheads.heightmap.solve (HeightMapper, caching, result)."""

import dataclasses

import cv2
import numpy as np
import pytest

from crowdheads.config import HeightmapParams
from crowdheads.heightmap import (DescriptorCache, HeightMapper, HeightMapResult, compute_heightmap,
                                  labels_to_heights)
from crowdheads.rig import load_cameras_json, rig_from_cameras


@pytest.fixture(scope="module")
def small_scene(rendered_scene):
    out = rendered_scene("dense", 1, 3, (320, 180))
    cams, ref = load_cameras_json(out / "gt" / "cameras.json")
    rig = rig_from_cameras(cams, ref or "center")
    imgs = {c: cv2.cvtColor(cv2.imread(str(out / "frames" / c / "000000.png")), cv2.COLOR_BGR2RGB)
            for c in cams}
    return rig, imgs, out


def test_labels_to_heights():
    h = labels_to_heights(np.array([[0, 2], [3, 1]]), np.array([1.4, 1.5, 1.6]))
    assert h.dtype == np.float32
    np.testing.assert_allclose(h, [[1.4, 1.6], [np.nan, 1.5]])


class TestHeightMapper:
    def test_result_contract(self, small_scene):
        rig, imgs, _ = small_scene
        hm = HeightMapper(rig, HeightmapParams(bp_iterations=5))
        res = hm.solve(0, imgs)
        assert isinstance(res, HeightMapResult)
        assert res.labels.shape == (180, 320) and res.labels.dtype == np.int16
        assert res.heights.shape == (180, 320) and res.heights.dtype == np.float32
        # the 28 labels of the body band from 0.70 m, 25 in [1.40, 2.00] m and the 8 of the
        # guard band up to 2.20 m
        assert res.labels.min() >= 0 and res.labels.max() <= hm.n_labels == 61
        assert hm.n_body == 28
        unknown = res.labels == hm.n_labels
        assert np.all(np.isnan(res.heights[unknown])) and np.all(np.isfinite(res.heights[~unknown]))
        known = res.heights[~unknown]
        assert known.size == 0 or (known.min() >= 0.7 - 1e-6 and known.max() <= 2.2 + 1e-6)
        np.testing.assert_allclose(hm.heights, HeightmapParams().heights, atol=1e-6)
        assert res.energies.dtype == np.float64 and res.iterations == len(res.energies) <= 5
        assert res.energy == pytest.approx(res.energies.min())
        assert set(res.timings) >= {"descriptors", "cost", "bp"}
        assert hm.homographies.shape == (2, 61, 3, 3)
        assert HeightMapper(rig, HeightmapParams(h_guard=0, h_body=0)).homographies.shape == (2, 25, 3, 3)
        assert HeightMapper(rig, HeightmapParams(h_guard=0)).homographies.shape == (2, 53, 3, 3)
        with pytest.raises(dataclasses.FrozenInstanceError):
            res.iterations = 3

    def test_retuning_reuses_the_cost_volume(self, small_scene):
        rig, imgs, _ = small_scene
        hm = HeightMapper(rig, HeightmapParams(bp_iterations=8, K_vu=None))  # K_vu = K (the paper)
        r1 = hm.solve(7, imgs, lam=0.02)
        D = hm.cost_volume(7)
        r2 = hm.solve(7, lam=0.5, K=3.0, K_vu=1.0, K_du=0.5)       # no images: cached
        assert hm.cost_volume(7) is D
        assert r1.timings["cost"] > 0 and r2.timings["cost"] == 0.0 and r2.timings["descriptors"] == 0.0
        assert r2.params["lam"] == 0.5 and r2.params["K_vu"] == 1.0 and r1.params["K_vu"] == 5.0
        assert not np.array_equal(r1.labels, r2.labels)
        assert hm.cached_frames() == [7]
        with pytest.raises(KeyError):
            hm.solve(8)                                             # not cached, no images

    def test_contrast_sensitive_truncation(self, small_scene):
        """Per-edge K_pq from the cached colour edges: scaled by the K of the call, the
        paper's K everywhere when turned off (solve override or parameter), same labels as
        bp_solve given the same edges."""
        from crowdheads.heightmap.bp import bp_solve
        from crowdheads.heightmap.ground import unknown_shift

        rig, imgs, _ = small_scene
        p = HeightmapParams(bp_iterations=6, contrast_sigma=6.0)
        hm = HeightMapper(rig, p)
        on = hm.solve(2, imgs)
        kr, kd = hm.edge_truncation(2)                  # no images: cached with the cost volume
        assert kr.shape == kd.shape == (180, 320) and kr.dtype == np.float32
        assert kr.max() <= p.K and kr.min() >= p.K_min and np.mean(kr < 1.0) > 0.01
        kr3, _ = hm.edge_truncation(2, K=3.0)
        np.testing.assert_allclose(kr3, np.clip(kr * np.float32(3.0 / p.K), p.K_min, 3.0), rtol=1e-5)
        assert hm.edge_truncation(2, contrast_sigma=None) is None
        # the same BP by hand with the per-edge K
        D = hm.cost_volume(2) + unknown_shift(hm.ground_cost(2), p.K_du, p.ground_margin)[..., None]
        lab = bp_solve(D, tuple(hm.pairwise().edges) + (kr, kd), p.lam, p.K, p.K_vu, p.K_du, 6)[0]
        np.testing.assert_array_equal(on.labels, lab)
        off = hm.solve(2, contrast_sigma=0)
        assert off.params["contrast_sigma"] is None and on.params["contrast_sigma"] == 6.0
        off2 = HeightMapper(rig, dataclasses.replace(p, contrast_sigma=None)).solve(2, imgs)
        assert HeightMapper(rig, dataclasses.replace(p, contrast_sigma=None)).edge_truncation(2, imgs) is None
        np.testing.assert_array_equal(off.labels, off2.labels)
        assert not np.array_equal(on.labels, off.labels)
        # the default (off) turned on for one solve
        assert HeightMapper(rig).solve(2, imgs, contrast_sigma=6.0, iterations=1).params["contrast_sigma"] == 6.0

    def test_lru_cache_size(self, small_scene):
        rig, imgs, _ = small_scene
        hm = HeightMapper(rig, HeightmapParams(bp_iterations=1), cache_frames=2)
        for k in (1, 2, 3):
            hm.solve(k, imgs)
        assert hm.cached_frames() == [2, 3]
        hm.clear()
        assert hm.cached_frames() == []

    def test_warm_start_continues(self, small_scene):
        rig, imgs, _ = small_scene
        hm = HeightMapper(rig, HeightmapParams(bp_iterations=4))
        a = hm.solve(0, imgs, warm_start=True)
        b = hm.solve(0, warm_start=True)
        assert b.energies[0] <= a.energies[0]

    def test_missing_camera(self, small_scene):
        rig, imgs, _ = small_scene
        with pytest.raises(ValueError, match="lack cameras"):
            HeightMapper(rig).solve(0, {"center": imgs["center"]})

    def test_compute_heightmap_one_call(self, small_scene):
        rig, imgs, _ = small_scene
        res = compute_heightmap(rig, imgs, HeightmapParams(bp_iterations=2))
        assert res.heights.shape == (180, 320) and res.iterations <= 2


class TestDescriptorCache:
    """Mappers of every reference sharing one DescriptorCache: each view described once per
    frame, the same cost volumes as unshared mappers."""

    def test_shared_descriptors_same_costs_computed_once(self, small_scene):
        rig, imgs, _ = small_scene
        params = HeightmapParams(bp_iterations=1)
        shared = DescriptorCache()
        refs = [rig.reference] + list(rig.neighbours)
        for r in refs:
            rr = rig.with_reference(r)
            a = HeightMapper(rr, params, shared=shared).cost_volume(0, imgs)
            b = HeightMapper(rr, params).cost_volume(0, imgs)
            np.testing.assert_array_equal(a, b)
        assert shared.computed == len(refs) == 3        # not 3 per reference
        HeightMapper(rig, params, shared=shared).cost_volume(1, imgs)   # a new frame: recomputed
        assert shared.computed == 6 and list(shared._maps) == [1]       # one frame kept

    def test_different_layouts_are_different_entries(self, small_scene):
        from crowdheads.heightmap.daisy import DaisyParams

        _, imgs, _ = small_scene
        c = DescriptorCache(frames=2)
        a = c.get(0, "left", imgs["left"], DaisyParams(radius=2))
        b = c.get(0, "left", imgs["left"], DaisyParams(radius=3))
        assert a is not b and a.layers.shape != b.layers.shape and c.computed == 2
        assert c.get(0, "left", imgs["left"], DaisyParams(radius=2)) is a
        c.clear()
        assert c.get(0, "left", imgs["left"], DaisyParams(radius=2)) is not a


def test_icm_solver_option(small_scene):
    """solver="icm": the baseline runs on the same cached costs; BP reaches a lower energy."""
    rig, imgs, _ = small_scene
    hm = HeightMapper(rig, HeightmapParams(bp_iterations=15))
    bp = hm.solve(0, imgs)
    icm = hm.solve(0, solver="icm")
    assert icm.params["solver"] == "icm" and bp.params["solver"] == "bp"
    assert np.all(np.diff(icm.energies) <= 1e-6 * abs(icm.energies[0]))
    assert bp.energy < icm.energy
    assert icm.heights.shape == bp.heights.shape and icm.heights.dtype == np.float32
    with pytest.raises(ValueError, match="solver"):
        hm.solve(0, solver="trw")


def test_trws_solver_option(small_scene):
    """solver="trws": TRW-S on the same cached costs, at least as low an energy as ICM."""
    rig, imgs, _ = small_scene
    hm = HeightMapper(rig, HeightmapParams(bp_iterations=8))
    bp = hm.solve(0, imgs)
    seen = []
    tr = hm.solve(0, solver="trws", callback=lambda it, lab, e: seen.append(e))
    icm = hm.solve(0, solver="icm")
    assert tr.params["solver"] == "trws" and len(seen) == tr.iterations <= 8
    assert tr.energy < icm.energy and tr.energy <= bp.energy * 1.01
    assert tr.heights.shape == bp.heights.shape and tr.heights.dtype == np.float32


def _prefix_cost(hm, imgs, n, sampling):
    """Eq. (3) on the first ``n`` histograms of the mapper's own descriptors (one descriptor)."""
    import dataclasses

    from crowdheads.heightmap.cost import cost_volume

    descs = hm.descriptors(0, imgs)

    def cut(m):
        return dataclasses.replace(m, layers=m.layers[:1], offsets=m.offsets[:n])

    rig = hm.rig
    return cost_volume(cut(descs[rig.reference]), [cut(descs[j]) for j in hm.neighbours],
                       hm._homographies, rig.ref, [rig.cameras[j] for j in hm.neighbours],
                       hm.heights, 0.7, sampling)


@pytest.mark.parametrize("radius", [None, 5])
@pytest.mark.parametrize("sampling", ["nearest", "bilinear"])
def test_two_scale_data_term(small_scene, sampling, radius):
    """fine_weight = w: the cost volume (one fused pass) is (1 - w) D + w D_fine on the labels a
    neighbour sees (D_fine: the same Eq. 3 with the finer DAISY), the rest as without it.

    With the default layout the fine one is the main one's first 9 histograms, read there
    (``fine_prefix``: D_fine is Eq. 3 on those); with radius 5 it is not (fine sigmas 1 vs
    1.25) and is computed as its own descriptor set."""
    from crowdheads.heightmap.cost import INVALID_COST
    from crowdheads.heightmap.daisy import DaisyParams, prefix_histograms

    rig, imgs, _ = small_scene
    daisy = DaisyParams(radius=radius) if radius else None
    # the mean over the neighbours (occlusion margin off) and over the histograms (support
    # weights off): the mix is then linear per neighbour
    hm = HeightMapper(rig, HeightmapParams(fine_weight=0.25, occlusion_margin=None, support_gamma=None),
                      sampling=sampling, daisy=daisy)
    mixed = hm.cost_volume(0, imgs)
    main_p = hm._daisy_params(imgs[rig.reference].shape[1])
    fine_p = hm._fine_daisy_params(imgs[rig.reference].shape[1])
    assert fine_p.rings == 1 and fine_p.radius == max(1, round(main_p.radius / 2))
    n_pre = prefix_histograms(main_p, fine_p)
    assert n_pre == (0 if radius else 9)
    single = HeightmapParams(fine_weight=0.0, occlusion_margin=None, support_gamma=None)   # one descriptor
    D = HeightMapper(rig, single, sampling=sampling, daisy=daisy).cost_volume(0, imgs)
    if n_pre:
        F = _prefix_cost(HeightMapper(rig, single, daisy=daisy, keep_descriptors=True), imgs, n_pre,
                         sampling)
    else:
        F = HeightMapper(rig, single, daisy=fine_p, sampling=sampling).cost_volume(0, imgs)
    seen = D[..., :-1] < INVALID_COST
    assert seen.mean() > 0.3 and (~seen).any()
    np.testing.assert_allclose(mixed[..., :-1][seen], 0.75 * D[..., :-1][seen] + 0.25 * F[..., :-1][seen],
                               rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(mixed[..., :-1][~seen], D[..., :-1][~seen])
    np.testing.assert_array_equal(mixed[..., -1], D[..., -1])
    assert not np.allclose(mixed[..., :-1][seen], D[..., :-1][seen])
    assert hm.solve(0, iterations=1).params["fine_weight"] == 0.25      # (one BP iteration: the report)
    with pytest.raises(ValueError, match="fine_weight"):
        HeightmapParams(fine_weight=-0.1)


def test_support_weights_reach_the_cost_volume(small_scene):
    """``support_gamma`` of the parameters: the mapper's cost volume is the cost module's
    weighted one (tested there) with the reference image's colour, and the result reports it."""
    from crowdheads.heightmap.cost import cost_volume
    from crowdheads.heightmap.support import support_colour

    rig, imgs, _ = small_scene
    hm = HeightMapper(rig, HeightmapParams(support_gamma=4.0), keep_descriptors=True)
    got = hm.cost_volume(0, imgs)
    d = hm.descriptors(0)
    ref = rig.reference
    exp = cost_volume(d[ref], [d[j] for j in hm.neighbours], hm.homographies, rig.ref,
                      [rig.cameras[j] for j in hm.neighbours], hm.heights, hm.params.K_du,
                      fine_weight=0.5, occlusion_margin=0.1, fine_prefix=9,
                      support=support_colour(imgs[ref], d[ref], 4.0))
    np.testing.assert_array_equal(got, exp)
    off = HeightMapper(rig, HeightmapParams(support_gamma=0)).cost_volume(0, imgs)
    assert not np.allclose(off, got)
    assert hm.solve(0, iterations=1).params["support_gamma"] == 4.0
    assert HeightMapper(rig, HeightmapParams()).support_gamma == 3.0     # the default
    assert HeightMapper(rig, HeightmapParams(support_gamma=None)).solve(0, imgs, iterations=1).params[
        "support_gamma"] is None


def test_occlusion_margin_reaches_the_cost_volume(small_scene):
    """``occlusion_margin`` of the parameters: the mapper's cost volume is the cost module's
    ``min(mean, min + tau)`` (tested there), lower than the mean where the neighbours disagree,
    and the result reports it."""
    rig, imgs, _ = small_scene
    mean = HeightMapper(rig, HeightmapParams(occlusion_margin=None)).cost_volume(0, imgs)
    hm = HeightMapper(rig, HeightmapParams(occlusion_margin=0.05))
    occ = hm.cost_volume(0, imgs)
    assert np.all(occ <= mean + 1e-6) and np.mean(occ[..., :-1] < mean[..., :-1] - 1e-4) > 0.01
    assert hm.solve(0, iterations=1).params["occlusion_margin"] == 0.05
    off = HeightMapper(rig, HeightmapParams(occlusion_margin=-1)).solve(0, imgs, iterations=1)
    assert off.params["occlusion_margin"] is None
    assert HeightMapper(rig, HeightmapParams()).occlusion_margin == 0.1     # the default


def test_frame_processor_describes_each_view_once_for_every_reference(small_scene):
    """``references = "all"``: three estimators, one shared DescriptorCache, three DAISY maps
    per frame (not nine); one reference: no shared cache."""
    from crowdheads.config import load_scene
    from crowdheads.detect import DetectParams
    from crowdheads.pipeline import FrameProcessor, FrameSpec

    rig, imgs, out = small_scene
    scene = load_scene(out / "scene.toml", check_frames=False)
    hp = HeightmapParams(bp_iterations=1)
    proc = FrameProcessor(FrameSpec(str(out / "scene.toml"), "unused.json", hp,
                                    DetectParams(references="all")), scene, rig)
    det, h = proc.detect_frame(0, imgs)
    assert proc.shared_descriptors is not None and proc.shared_descriptors.computed == 3
    assert h.shape == (180, 320) and "n_refs" in det.columns
    one = FrameProcessor(FrameSpec(str(out / "scene.toml"), "unused.json", hp,
                                   DetectParams(references="reference")), scene, rig)
    np.testing.assert_array_equal(one.detect_frame(0, imgs)[1], h)   # same main height map
    assert one.shared_descriptors is None


def test_frame_processor_passes_the_contrast_setting_of_its_params(small_scene):
    """Height-map overrides given to ``FrameProcessor.heights`` reach BP, the contrast-sensitive
    truncation included (it re-runs only BP, like ``lam``): the same map as the mapper's own
    solve with that setting, and not the map without it."""
    import dataclasses

    from crowdheads.config import load_scene
    from crowdheads.detect import DetectParams
    from crowdheads.pipeline import FrameProcessor, FrameSpec

    rig, imgs, out = small_scene
    scene = load_scene(out / "scene.toml", check_frames=False)
    hp = HeightmapParams(bp_iterations=3)
    on = dataclasses.replace(hp, contrast_sigma=6.0, K_min=0.5)
    proc = FrameProcessor(FrameSpec(str(out / "scene.toml"), "unused.json", hp,
                                    DetectParams(references="reference")), scene, rig)
    h_off = proc.heights(0, imgs)
    h_on = proc.heights(0, imgs, on)
    want = HeightMapper(rig, on).solve(0, imgs).heights
    np.testing.assert_array_equal(h_on, want)
    assert not np.array_equal(h_on, h_off, equal_nan=True)
    np.testing.assert_array_equal(proc.heights(0, imgs), h_off)     # the scene's setting again
