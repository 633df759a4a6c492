"""Step 1: SIFT matches accumulated over frames (crowdheads.calibration.matches)."""

import cv2
import numpy as np
import pytest

from crowdheads.calibration.matches import (Tracks, accumulate_matches, detect_features,
                                            match_descriptors, merge_duplicates, to_gray)


def _texture(h=180, w=240, seed=0):
    rng = np.random.default_rng(seed)
    img = cv2.resize(rng.uniform(0, 255, (h // 6, w // 6)).astype(np.float32), (w, h),
                     interpolation=cv2.INTER_CUBIC)
    img += rng.normal(0, 25, (h, w)).astype(np.float32)
    img = cv2.GaussianBlur(img, (0, 0), 1.0)
    return np.clip(img, 0, 255).astype(np.uint8)


def _shift(img, dx, dy):
    M = np.float32([[1, 0, dx], [0, 1, dy]])
    return cv2.warpAffine(img, M, (img.shape[1], img.shape[0]), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REFLECT)


class TestToGray:
    def test_rgb_to_gray_uint8(self):
        rgb = np.zeros((4, 5, 3), np.uint8)
        rgb[..., 1] = 200
        g = to_gray(rgb)
        assert g.shape == (4, 5) and g.dtype == np.uint8
        assert 100 < g[0, 0] < 140          # green weight ~0.587


class TestMatchDescriptors:
    def test_shifted_image_matches_are_correct(self):
        a = _texture()
        b = _shift(a, 7.0, -4.0)
        pa, da = detect_features(a, 500)
        pb, db = detect_features(b, 500)
        assert len(pa) > 50
        i1, i2 = match_descriptors(da, db, ratio=0.8)
        assert len(i1) > 30
        d = pb[i2] - pa[i1]
        err = np.linalg.norm(d - [7.0, -4.0], axis=1)
        assert np.median(err) < 0.3
        assert np.mean(err < 2.0) > 0.95

    def test_mutual_check_is_a_subset(self):
        a, b = _texture(seed=1), _texture(seed=2)      # unrelated images: many ambiguous matches
        _, da = detect_features(a, 300)
        _, db = detect_features(b, 300)
        m1 = set(zip(*match_descriptors(da, db, ratio=0.95, mutual=False)))
        m2 = set(zip(*match_descriptors(da, db, ratio=0.95, mutual=True)))
        assert m2 <= m1 and len(m2) < len(m1)

    def test_too_few_descriptors(self):
        i1, i2 = match_descriptors(np.zeros((1, 128), np.float32), np.zeros((5, 128), np.float32))
        assert i1.size == 0 and i2.size == 0


class TestMergeDuplicates:
    def test_repeats_are_averaged(self):
        ids = ("c", "l")
        x = {"c": np.array([[10.0, 10.0], [10.2, 10.1], [50.0, 5.0]]),
             "l": np.array([[20.0, 10.0], [20.2, 10.1], [np.nan, np.nan]])}
        out, frame, support = merge_duplicates(x, np.array([0, 1, 1]), ids, 1.0)
        assert len(frame) == 2
        assert support.tolist() == [2, 1]
        np.testing.assert_allclose(out["c"][0], [10.1, 10.05])
        assert np.isnan(out["l"][1, 0])


class TestAccumulateMatches:
    def test_tracks_and_triples(self):
        base = _texture(seed=3)
        frames = []
        for f in range(3):
            moving = _shift(base, 3.0 * f, 0.0)           # content changes over frames
            frames.append((f, {"c": moving, "l": _shift(moving, 6.0, 0.0), "r": _shift(moving, -5.0, 1.0)}))
        tr = accumulate_matches(frames, "c", ["l", "c", "r"], max_features=400)
        assert isinstance(tr, Tracks)
        assert tr.ids == ("c", "l", "r") and tr.n_frames == 3
        xi, xl, _ = tr.pair("l")
        assert len(xi) > 50
        assert np.median(np.linalg.norm(xl - xi - [6.0, 0.0], axis=1)) < 0.3
        rows = tr.triple_rows()
        assert rows.size > 20 and tr.n_triple == rows.size
        assert np.all(np.isfinite(tr.x["l"][rows])) and np.all(np.isfinite(tr.x["r"][rows]))
        assert set(np.unique(tr.frame)) <= {0, 1, 2}

    def test_static_scene_is_merged(self):
        img = _texture(seed=4)
        frames = [(f, {"c": img, "l": _shift(img, 5.0, 0.0)}) for f in range(3)]
        tr = accumulate_matches(frames, "c", max_features=300)
        one = accumulate_matches(frames[:1], "c", max_features=300)
        assert abs(len(tr) - len(one)) <= 0.05 * len(one)
        assert np.all(tr.support % 3 == 0)          # every static match is found in every frame

    def test_missing_reference_raises(self):
        with pytest.raises(KeyError):
            accumulate_matches([(0, {"l": _texture()})], "c")


class TestGroundViews:
    @pytest.fixture(scope="class")
    def ground_images(self):
        from crowdheads import camera as cm
        from crowdheads.calibration.synthetic import synthetic_rig

        cams, ref = synthetic_rig(size=(480, 270), f=450.0)
        tex = _texture(1000, 1000, seed=7)                       # 4 cm per texel
        S = np.array([[0.04, 0, -20.0], [0, 0.04, -10.0], [0, 0, 1.0]])   # texel -> ground (X, Y)
        imgs = {}
        for c, cam in cams.items():
            H = cm.plane_to_image(cam, 0.0) @ S
            imgs[c] = cv2.warpPerspective(tex, H, (cam.width, cam.height), flags=cv2.INTER_LINEAR)
        return cams, ref, imgs

    def test_rectifier_maps_ground_by_a_similarity(self, ground_images):
        from crowdheads import camera as cm
        from crowdheads.calibration.matches import ground_rectifier

        cams, ref, _ = ground_images
        for c, cam in cams.items():
            H, out = ground_rectifier(cam.K, cam.R[:, 2], (cam.width, cam.height), max_side=800)
            assert 800 <= max(out) <= 802
            # ground (X, Y) -> rectified pixels must be a similarity: compose with plane_to_image
            A = H @ cm.plane_to_image(cam, 0.0)
            A = A / A[2, 2]
            np.testing.assert_allclose(A[2, :2], 0.0, atol=1e-9)
            M = A[:2, :2]
            np.testing.assert_allclose(M @ M.T, np.eye(2) * abs(np.linalg.det(M)), rtol=1e-6, atol=1e-9)

    def test_ground_matches_follow_the_ground_homography(self, ground_images):
        from crowdheads import camera as cm
        from crowdheads.calibration.matches import match_ground_views

        cams, ref, imgs = ground_images
        tr = match_ground_views(imgs, {c: cam.K for c, cam in cams.items()},
                                {c: cam.R[:, 2] for c, cam in cams.items()}, ref, max_features=3000,
                                max_side=800)
        assert tr.ids[0] == ref and np.all(tr.frame == -1)
        for j in ("left", "right"):
            xi, xj, _ = tr.pair(j)
            e = np.linalg.norm(cm.apply_homography(cm.plane_homography(cams[ref], cams[j], 0.0), xi) - xj, axis=1)
            assert len(xi) > 200
            assert np.mean(e < 1.5) > 0.9
        # plain SIFT on the oblique views finds far fewer correct ground matches
        p0, d0 = detect_features(imgs[ref], 3000)
        p1, d1 = detect_features(imgs["left"], 3000)
        i0, i1 = match_descriptors(d0, d1)
        e = np.linalg.norm(cm.apply_homography(cm.plane_homography(cams[ref], cams["left"], 0.0), p0[i0]) - p1[i1], axis=1)
        assert np.sum(e < 1.5) < 0.7 * tr.n_pair("left")
