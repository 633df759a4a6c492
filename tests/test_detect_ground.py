"""Ground projection of labelled height-map pixels (crowdheads.detect.ground)."""

import numpy as np
import pytest

from crowdheads.camera import ground_point_below, intrinsics, look_at
from crowdheads.detect.ground import ground_points, head_pixels, project_heightmap
from crowdheads.rig import rig_from_cameras


@pytest.fixture(scope="module")
def rig():
    K = intrinsics(400, 410, 239.5, 134.5)
    cams = {"left": look_at(K, (-8, -12, 6), (0, 4, 0), width=480, height=270),
            "center": look_at(K, (0.5, -14, 7.5), (0, 4, 0), width=480, height=270),
            "right": look_at(K, (8, -12, 6), (0, 4, 0), width=480, height=270)}
    return rig_from_cameras(cams, "center")


class TestGroundPoints:
    def test_point_at_height_goes_to_the_ground_point_below(self, rig):
        rng = np.random.default_rng(1)
        X = np.column_stack([rng.uniform(-5, 5, 50), rng.uniform(-2, 10, 50), rng.uniform(1.4, 2.0, 50)])
        px = rig.ref.camera.project(X)
        xy = ground_points(rig.ref, px, X[:, 2])
        np.testing.assert_allclose(xy, X[:, :2], atol=1e-8)

    def test_agrees_with_the_ray_intersection(self, rig):
        px = np.array([[10.0, 200.0], [300.0, 150.0], [470.0, 260.0]])
        h = np.array([1.4, 1.7, 2.0])
        np.testing.assert_allclose(ground_points(rig.ref, px, h),
                                   ground_point_below(rig.ref.camera, px, h), atol=1e-8)

    def test_height_zero_is_the_ground_homography(self, rig):
        X = np.array([[1.0, 3.0, 0.0], [-2.0, 6.0, 0.0]])
        np.testing.assert_allclose(ground_points(rig.ref, rig.ref.camera.project(X), 0.0), X[:, :2],
                                   atol=1e-9)

    def test_head_pixels_is_the_inverse(self, rig):
        X = np.array([[1.0, 3.0, 1.8], [-2.0, 6.0, 1.5]])
        np.testing.assert_allclose(head_pixels(rig.ref, X[:, :2], X[:, 2]), rig.ref.camera.project(X),
                                   atol=1e-8)


class TestProjectHeightmap:
    def test_only_labelled_pixels_in_row_major_order(self, rig):
        hm = np.full((270, 480), np.nan, np.float32)
        hm[200, 100] = 1.6
        hm[150, 300] = 1.8
        pts = project_heightmap(hm, rig.ref)
        assert len(pts) == 2
        np.testing.assert_array_equal(pts.pixels, [[300, 150], [100, 200]])
        np.testing.assert_allclose(pts.h, [1.8, 1.6], atol=1e-6)
        np.testing.assert_allclose(pts.xy, ground_points(rig.ref, pts.pixels.astype(float), pts.h))

    def test_pixels_above_the_horizon_are_dropped(self, rig):
        # the camera looks down only slightly: the top rows of a tall image see the sky
        K = intrinsics(400, 400, 239.5, 134.5)
        cam = look_at(K, (0, -14, 3), (0, 30, 2.5), width=480, height=270, id="c")
        r = rig_from_cameras({"c": cam}, "c")
        hm = np.full((270, 480), 1.7, np.float32)
        pts = project_heightmap(hm, r.ref)
        assert 0 < len(pts) < hm.size
        # every kept point really is in front of the camera at its height
        X = np.column_stack([pts.xy, pts.h])
        assert np.all(cam.depth(X) > 0)

    def test_mask_and_empty(self, rig):
        hm = np.full((270, 480), 1.7, np.float32)
        mask = np.zeros(hm.shape, bool)
        assert len(project_heightmap(hm, rig.ref, mask)) == 0
        assert len(project_heightmap(np.full((4, 4), np.nan, np.float32), rig.ref)) == 0
        with pytest.raises(ValueError):
            project_heightmap(np.zeros(5), rig.ref)
