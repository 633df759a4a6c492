"""Guided matching (crowdheads.calibration.matches.match_guided, match_frames) and RootSIFT."""

import cv2
import numpy as np

from crowdheads.calibration.matches import (detect_features, frame_features, match_descriptors, match_frames,
                                            match_guided, root_sift)
from crowdheads.calibration.synthetic import synthetic_points, synthetic_rig


def _texture(h=180, w=240, seed=0, cell=6):
    rng = np.random.default_rng(seed)
    img = cv2.resize(rng.uniform(0, 255, (h // cell, w // cell)).astype(np.float32), (w, h),
                     interpolation=cv2.INTER_CUBIC)
    img += rng.normal(0, 25, (h, w)).astype(np.float32)
    img = cv2.GaussianBlur(img, (0, 0), 1.0)
    return np.clip(img, 0, 255).astype(np.uint8)


def _shift(img, dx, dy):
    M = np.float32([[1, 0, dx], [0, 1, dy]])
    return cv2.warpAffine(img, M, (img.shape[1], img.shape[0]), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REFLECT)


F_X = np.array([[0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])      # x-translation: y_2 = y_1


def test_root_sift_is_unit_hellinger():
    d = np.random.default_rng(0).integers(0, 200, (5, 128)).astype(np.float32)
    r = root_sift(d)
    np.testing.assert_allclose(np.sum(r * r, axis=1), 1.0, rtol=1e-5)
    assert np.all(r >= 0)


def test_epipolar_guided_matches_are_on_their_lines():
    a = _texture()
    b = _shift(a, 9.0, 0.0)
    pa, da = detect_features(a, 600)
    pb, db = detect_features(b, 600)
    i1, i2, r = match_guided(pa, root_sift(da), pb, root_sift(db), F=F_X, tol_px=2.0)
    assert len(i1) > 50
    assert np.all(np.abs(pb[i2, 1] - pa[i1, 1]) < 2.0)              # on the epipolar line
    assert np.median(np.abs(pb[i2, 0] - pa[i1, 0] - 9.0)) < 0.3       # and the right point
    assert np.all(r < 0.8)


def test_homography_guided_matching_resolves_a_periodic_pattern():
    tile = _texture(24, 24, seed=5, cell=3)
    a = np.tile(tile, (8, 10))
    b = _shift(a, 5.0, 3.0)
    pa, da = detect_features(a, 800)
    pb, db = detect_features(b, 800)
    u1, u2 = match_descriptors(da, db, ratio=0.8)
    H = np.array([[1, 0, 5.0], [0, 1, 3.0], [0, 0, 1]])
    i1, i2, _ = match_guided(pa, da, pb, db, H=H, tol_px=4.0)
    assert len(i1) > 3 * max(len(u1), 1)                               # the ratio test alone fails
    err = np.linalg.norm(pb[i2] - pa[i1] - [5.0, 3.0], axis=1)
    assert np.mean(err < 1.0) > 0.95


def test_cheirality_and_the_ground_leave_candidates_out():
    cams, ref = synthetic_rig()
    pts = synthetic_points(cams, n_ground=300, n_person=0, n_facade=0, n_outliers=0, noise_px=0.0)
    j = "left"
    R = cams[j].R @ cams[ref].R.T
    t = cams[j].t - R @ cams[ref].t
    from crowdheads import camera as cm
    F = cm.fundamental_matrix(cams[ref], cams[j])
    rng = np.random.default_rng(0)
    d1 = rng.normal(size=(300, 32)).astype(np.float32)
    perm = rng.permutation(300)
    d2 = np.empty_like(d1)
    d2[perm] = d1 + rng.normal(0, 0.05, d1.shape).astype(np.float32)
    p2 = np.empty((300, 2))
    p2[perm] = pts.x[j]
    pose = (cams[ref].K, cams[j].K, R, t)
    i1, i2, _ = match_guided(pts.x[ref], d1, p2, d2, F=F, tol_px=1.0, rival_factor=30.0, pose=pose)
    assert len(i1) > 250 and np.all(i2 == perm[i1])
    up = cams[ref].R[:, 2]
    h = cams[ref].center[2]
    i1, i2, _ = match_guided(pts.x[ref], d1, p2, d2, F=F, tol_px=1.0, rival_factor=30.0, pose=pose, plane=(up, h - 1.0))
    assert len(i1) < 30 and not np.any(i2 == perm[i1])                # 1 m below that "ground"
    i1, _, _ = match_guided(pts.x[ref], d1, p2, d2, F=F, tol_px=1.0, rival_factor=30.0, pose=pose, plane=(up, h + 1.0))
    assert len(i1) > 250


def test_match_frames_guided_finds_more_than_unguided():
    base = _texture(seed=3)
    frames = []
    for f in range(3):
        moving = _shift(base, 3.0 * f, 0.0)
        frames.append((f, {"c": moving, "l": _shift(moving, 6.0, 0.0)}))
    feats = frame_features(frames, ["c", "l"], 500, contrast=0.01)
    assert all(ff.desc["c"].dtype == np.uint8 for ff in feats)
    un = match_frames(feats, "c", ratio=0.6)
    gd = match_frames(feats, "c", ratio=0.6, guide={"l": F_X}, guide_px=1.5, guide_ratio=0.8)
    assert gd.n_pair("l") > un.n_pair("l") > 20
    xi, xl, _ = gd.pair("l")
    assert np.median(np.abs(xl[:, 0] - xi[:, 0] - 6.0)) < 0.3
    assert np.all(np.isfinite(gd.pair_ratio("l")))
