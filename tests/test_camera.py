"""crowdheads.camera: pinhole projection, triangulation, vanishing geometry, homologies,
plane homographies and epipolar segments, on small cases with answers computed by hand."""

import numpy as np
import pytest

from crowdheads import camera as cm

F_, CX, CY = 100.0, 50.0, 40.0
HEIGHT = 5.0


def horizontal_camera(c=HEIGHT, f=F_, cx=CX, cy=CY):
    """Camera at (0, 0, c) looking horizontally along +y.

    look_at gives R = [[1, 0, 0], [0, 0, -1], [0, 1, 0]], t = (0, c, 0), so the world point
    (X, Y, Z) is at camera coordinates (X, c - Z, Y) and projects to
    u = f X / Y + cx,  v = f (c - Z) / Y + cy.
    """
    return cm.look_at(cm.intrinsics(f, f, cx, cy), eye=(0, 0, c), target=(0, 1, c))


def rig_pair():
    K = cm.intrinsics(800.0, 800.0, 479.5, 269.5)
    ci = cm.look_at(K, eye=(0.0, -15.0, 7.0), target=(0.0, 2.0, 0.0), width=960, height=540, id="i")
    cj = cm.look_at(K, eye=(10.0, -12.0, 6.0), target=(1.0, 3.0, 0.0), width=960, height=540, id="j")
    return ci, cj


def up_to_scale(A, B):
    A = np.asarray(A, float).ravel() / np.linalg.norm(A)
    B = np.asarray(B, float).ravel() / np.linalg.norm(B)
    return min(np.abs(A - B).max(), np.abs(A + B).max())


def ground_points(n=8, seed=0):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-4, 4, n), rng.uniform(0, 8, n), np.zeros(n)])


class TestIntrinsics:
    def test_matrix(self):
        np.testing.assert_array_equal(cm.intrinsics(1, 2, 3, 4, 0.5), [[1, 0.5, 3], [0, 2, 4], [0, 0, 1]])


class TestLookAtAndProject:
    def test_horizontal_camera_by_hand(self):
        cam = horizontal_camera()
        np.testing.assert_allclose(cam.R, [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-15)
        np.testing.assert_allclose(cam.t, [0, HEIGHT, 0], atol=1e-15)
        np.testing.assert_allclose(cam.center, [0, 0, HEIGHT], atol=1e-15)
        # (2, 10, 1): u = 100 * 2/10 + 50 = 70, v = 100 * (5 - 1)/10 + 40 = 80
        # (-1, 4, 5): u = 100 * -1/4 + 50 = 25, v = 40 (at the camera's height: the horizon row)
        x = cam.project(np.array([[2.0, 10.0, 1.0], [-1.0, 4.0, 5.0]]))
        np.testing.assert_allclose(x, [[70.0, 80.0], [25.0, 40.0]], atol=1e-12)
        np.testing.assert_allclose(cam.depth(np.array([[2.0, 10.0, 1.0], [0, -3.0, 0]])), [10.0, -3.0])

    def test_target_projects_to_principal_point_and_up_is_up(self):
        cam = cm.look_at(cm.intrinsics(800, 800, 479.5, 269.5), eye=(3, -10, 5), target=(1, 2, 0.5))
        np.testing.assert_allclose(cam.project(np.array([1, 2, 0.5])), [[479.5, 269.5]], atol=1e-9)
        below, above = cam.project(np.array([[1, 2, 0.0], [1, 2, 1.0]]))
        assert above[1] < below[1]  # image y points down

    def test_P_and_rays(self):
        ci, _ = rig_pair()
        X = np.array([[1.0, 2.0, 1.7], [-3.0, 5.0, 0.0]])
        xh = np.hstack([X, np.ones((2, 1))]) @ ci.P.T
        np.testing.assert_allclose(xh[:, :2] / xh[:, 2:], ci.project(X), atol=1e-9)
        d = ci.rays(ci.project(X))
        np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)
        expect = (X - ci.center) / np.linalg.norm(X - ci.center, axis=1, keepdims=True)
        np.testing.assert_allclose(d, expect, atol=1e-12)

    def test_parallel_to_up_rejected(self):
        with pytest.raises(ValueError, match="parallel"):
            cm.look_at(np.eye(3), eye=(0, 0, 10), target=(0, 0, 0))


class TestCameraValidation:
    def test_rejects_non_rotations(self):
        K = cm.intrinsics(100, 100, 50, 40)
        with pytest.raises(ValueError, match="not a rotation"):
            cm.Camera(K, np.diag([1.0, 1.0, -1.0]), np.zeros(3))  # a reflection, det -1
        with pytest.raises(ValueError, match="not a rotation"):
            cm.Camera(K, 2 * np.eye(3), np.zeros(3))
        with pytest.raises(ValueError, match="not a rotation"):
            cm.Camera(K, [[1, 0.5, 0], [0, 1, 0], [0, 0, 1]], np.zeros(3))  # shear, det 1

    def test_rejects_nan(self):
        K = cm.intrinsics(100, 100, 50, 40)
        with pytest.raises(ValueError, match="non-finite"):
            cm.Camera(K, np.eye(3), [0, np.nan, 0])
        with pytest.raises(ValueError, match="non-finite"):
            cm.Camera(cm.intrinsics(np.inf, 100, 50, 40), np.eye(3), np.zeros(3))

    def test_dict_round_trip(self):
        ci, _ = rig_pair()
        c2 = cm.Camera.from_dict(ci.to_dict(), id="i")
        for a in ("K", "R", "t"):
            np.testing.assert_array_equal(getattr(c2, a), getattr(ci, a))
        assert (c2.width, c2.height, c2.id) == (960, 540, "i")


class TestHomogeneous:
    def test_round_trip_and_homography(self):
        x = np.array([[1.0, 2.0], [3.0, -4.0]])
        np.testing.assert_array_equal(cm.from_homogeneous(cm.to_homogeneous(x) * 3.0), x)
        Hm = np.array([[1.0, 0, 5], [0, 2, 0], [0, 0, 1]])
        np.testing.assert_allclose(cm.apply_homography(Hm, x), [[6, 4], [8, -8]])


class TestTriangulate:
    def test_noise_free_exact(self):
        ci, cj = rig_pair()
        rng = np.random.default_rng(1)
        X = np.column_stack([rng.uniform(-5, 5, 50), rng.uniform(-2, 10, 50), rng.uniform(0, 2.5, 50)])
        Xt = cm.triangulate(ci.P, cj.P, ci.project(X), cj.project(X))
        np.testing.assert_allclose(Xt, X, atol=1e-9)

    def test_half_pixel_noise_within_centimetres(self):
        ci, cj = rig_pair()
        rng = np.random.default_rng(2)
        X = np.column_stack([rng.uniform(-5, 5, 200), rng.uniform(-2, 10, 200), rng.uniform(0, 2.5, 200)])
        xi = ci.project(X) + rng.normal(0, 0.5, (200, 2))
        xj = cj.project(X) + rng.normal(0, 0.5, (200, 2))
        err = np.linalg.norm(cm.triangulate(ci.P, cj.P, xi, xj) - X, axis=1)
        # depth ~ 20 m, baseline ~ 10 m, f = 800 px: sigma_z ~ z^2 sigma / (f b) ~ 3 cm
        assert np.median(err) < 0.04 and err.max() < 0.2, (np.median(err), err.max())


class TestVerticalVanishingPoint:
    def test_by_hand_horizontal_camera(self):
        # K R e_z = K (0, -1, 0) = (0, -f, 0): the point at infinity "up" the image columns
        np.testing.assert_allclose(cm.vertical_vanishing_point(horizontal_camera()), [0, -1, 0], atol=1e-15)

    def test_intersection_of_projected_vertical_lines(self):
        ci, _ = rig_pair()
        lines = []
        for X, Y in [(-3.0, 1.0), (4.0, 6.0), (0.5, 9.0)]:
            a, b = ci.project(np.array([[X, Y, 0.0], [X, Y, 2.0]]))
            lines.append(np.cross(np.append(a, 1), np.append(b, 1)))
        v = cm.vertical_vanishing_point(ci)
        assert up_to_scale(np.cross(lines[0], lines[1]), v) < 1e-9
        assert up_to_scale(np.cross(lines[1], lines[2]), v) < 1e-9
        assert np.linalg.norm(v) == pytest.approx(1.0)
        # sign: the image of the *upward* direction
        assert v @ (ci.K @ ci.R @ np.array([0, 0, 1.0])) > 0


class TestVanishingLine:
    def test_by_hand_horizontal_camera(self):
        # p1 x p2 = (f, 0, 0) x (cx, cy, 1) = (0, -f, f cy); l.p4 must be > 0 with p4 = (0, f c, 0),
        # so l = (0, 1, -cy) / sqrt(1 + cy^2): the horizon is the row y = cy
        l = cm.vanishing_line(horizontal_camera())
        np.testing.assert_allclose(l, np.array([0, 1, -CY]) / np.hypot(1, CY), atol=1e-15)

    def test_contains_horizontal_directions_and_positive_on_ground(self):
        ci, _ = rig_pair()
        l = cm.vanishing_line(ci)
        for d in ([1, 0, 0], [0, 1, 0], [1, 1, 0], [-2, 0.3, 0]):
            vd = ci.K @ ci.R @ np.array(d, float)  # image of the horizontal direction d
            assert abs(l @ vd) / np.linalg.norm(vd) < 1e-12
        G = ground_points(20)
        assert np.all(ci.depth(G) > 0)
        assert np.all(cm.to_homogeneous(ci.project(G)) @ l > 0)
        # a point far above the camera's height is above the horizon: negative side
        high = ci.project(np.array([[0.0, 30.0, 40.0]]))
        assert (cm.to_homogeneous(high) @ l)[0] < 0


class TestHomologyAlpha:
    def test_by_hand_horizontal_camera(self):
        # sigma = p3 . v / |v|^2 = |(0, -f, 0)| = f;  l . p4 = f c / sqrt(1 + cy^2)
        # alpha = sigma / (l . p4) = sqrt(1 + cy^2) / c = sqrt(1601) / 5 = 8.00250...
        cam = horizontal_camera()
        assert cm.homology_alpha(cam) == pytest.approx(np.sqrt(1 + CY ** 2) / HEIGHT, rel=1e-12)
        # and with it B^h moves the image of (X, Y, 0) up by f h / Y pixels:
        B = cm.homology(cm.vertical_vanishing_point(cam), cm.vanishing_line(cam), cm.homology_alpha(cam), 1.5)
        x0 = cam.project(np.array([[2.0, 10.0, 0.0]]))  # (70, 90)
        np.testing.assert_allclose(cm.apply_homography(B, x0), [[70.0, 90.0 - 100 * 1.5 / 10]], atol=1e-9)

    def test_positive_and_independent_of_l_scale_sign_convention(self):
        ci, cj = rig_pair()
        assert cm.homology_alpha(ci) > 0 and cm.homology_alpha(cj) > 0


class TestHomology:
    def test_maps_ground_image_to_image_at_height(self):
        ci, _ = rig_pair()
        v, l, a = cm.vertical_vanishing_point(ci), cm.vanishing_line(ci), cm.homology_alpha(ci)
        G = ground_points(10)
        x0 = ci.project(G)
        for h in (0.0, 0.8, 1.4, 2.0):
            Xh = G + np.array([0, 0, h])
            np.testing.assert_allclose(cm.apply_homography(cm.homology(v, l, a, h), x0),
                                       ci.project(Xh), atol=1e-8)


class TestPlaneHomography:
    def test_maps_points_of_the_plane(self):
        ci, cj = rig_pair()
        for h in (0.0, 1.4, 2.0):
            X = ground_points(10) + np.array([0, 0, h])
            np.testing.assert_allclose(cm.apply_homography(cm.plane_homography(ci, cj, h), ci.project(X)),
                                       cj.project(X), atol=1e-8)

    def test_plane_to_image(self):
        ci, _ = rig_pair()
        X = ground_points(4) + np.array([0, 0, 1.2])
        np.testing.assert_allclose(cm.apply_homography(cm.plane_to_image(ci, 1.2), X[:, :2]),
                                   ci.project(X), atol=1e-9)

    def test_equals_homology_construction(self):
        ci, cj = rig_pair()
        H0 = cm.plane_homography(ci, cj, 0.0)
        args = []
        for c in (ci, cj):
            args += [cm.vertical_vanishing_point(c), cm.vanishing_line(c), cm.homology_alpha(c)]
        for h in (0.5, 1.4, 2.0):
            Hh = cm.plane_homography_from_homologies(H0, *args, h)
            assert up_to_scale(Hh, cm.plane_homography(ci, cj, h)) < 1e-9


class TestFundamentalAndEpipolarSegment:
    def test_fundamental_matrix(self):
        ci, cj = rig_pair()
        Fm = cm.fundamental_matrix(ci, cj)
        assert np.linalg.norm(Fm) == pytest.approx(1.0)
        assert abs(np.linalg.det(Fm)) < 1e-12
        X = np.column_stack([ground_points(10)[:, :2], np.linspace(0, 2, 10)])
        xi, xj = cm.to_homogeneous(ci.project(X)), cm.to_homogeneous(cj.project(X))
        lines = xi @ Fm.T  # epipolar lines in j
        dist = np.abs(np.sum(lines * xj, axis=1)) / np.linalg.norm(lines[:, :2], axis=1)
        assert dist.max() < 1e-8

    def test_segment_ends_on_epipolar_line_and_at_heights(self):
        ci, cj = rig_pair()
        h_min, h_max = 1.4, 2.0
        x = np.array([[300.0, 350.0], [480.0, 300.0], [700.0, 420.0]])
        p_min, p_max = cm.epipolar_segment(cm.plane_homography(ci, cj, h_min),
                                           cm.plane_homography(ci, cj, h_max), x)
        Fm = cm.fundamental_matrix(ci, cj)
        lines = cm.to_homogeneous(x) @ Fm.T
        for p in (p_min, p_max):
            d = np.abs(np.sum(lines * cm.to_homogeneous(p), axis=1)) / np.linalg.norm(lines[:, :2], axis=1)
            assert d.max() < 1e-8
        # the 3D points on the viewing ray of x at heights h_min and h_max, projected into j
        C, d = ci.center, ci.rays(x)
        for h, p in ((h_min, p_min), (h_max, p_max)):
            X = C + ((h - C[2]) / d[:, 2])[:, None] * d
            np.testing.assert_allclose(X[:, 2], h)
            np.testing.assert_allclose(p, cj.project(X), atol=1e-8)
        assert np.all(np.linalg.norm(p_max - p_min, axis=1) > 1.0)  # a real segment


class TestGroundPointBelow:
    def test_world_point(self):
        ci, _ = rig_pair()
        G = ground_points(6)
        h = np.array([1.4, 1.5, 1.6, 1.7, 1.8, 2.0])
        x = ci.project(G + np.column_stack([np.zeros((6, 2)), h]))
        np.testing.assert_allclose(cm.ground_point_below(ci, x, h), G[:, :2], atol=1e-9)
        np.testing.assert_allclose(cm.ground_point_below(ci, x[:1], 1.4), G[:1, :2], atol=1e-9)

    def test_image_point(self):
        ci, _ = rig_pair()
        v, l, a = cm.vertical_vanishing_point(ci), cm.vanishing_line(ci), cm.homology_alpha(ci)
        G = ground_points(6)
        x = ci.project(G + np.array([0, 0, 1.75]))
        np.testing.assert_allclose(cm.ground_point_below_image(v, l, a, x, 1.75), ci.project(G), atol=1e-8)
