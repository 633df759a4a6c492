"""Tests of crowdheads.heightmap.pairwise (Eqs. 4-7)."""

import numpy as np
import pytest

from crowdheads import camera as cm
from crowdheads.heightmap.pairwise import (edge_offset, edge_terms, gradient_magnitude, pairwise_cost,
                                           pairwise_term, vertical_directions)
from crowdheads.rig import rig_from_cameras


def _camera(w=200, h=120):
    K = cm.intrinsics(180.0, 180.0, 99.5, 59.5)
    return cm.look_at(K, eye=(1.0, -12.0, 6.0), target=(0.0, 5.0, 0.0), width=w, height=h, id="center")


def _geometry(cam):
    return rig_from_cameras({"center": cam, "other": cm.look_at(cam.K, eye=(5.0, -10.0, 6.0),
                                                                  target=(0.0, 5.0, 0.0), id="other")},
                            "center").ref


class TestGradientMagnitude:
    def test_matches_a_vertical_3d_patch(self):
        """|grad_p| = L / d(p, p^L): project the top (h_bar) and bottom (h_bar - L) of a
        vertical segment seen at p and compare (Eq. 4)."""
        cam = _camera()
        g = _geometry(cam)
        h_bar, L = 1.70, 0.25
        grad = gradient_magnitude(g.v, g.l, g.alpha, (120, 200), h_bar, L)
        for p in [(50, 80), (150, 100), (100, 60)]:
            ray = cam.rays(np.array([p], float))[0]
            s = (h_bar - cam.center[2]) / ray[2]
            top = cam.center + s * ray                       # the point seen at p, at h_bar
            bottom = top - np.array([0.0, 0.0, L])
            d = np.linalg.norm(cam.project(bottom[None])[0] - np.array(p, float))
            assert grad[p[1], p[0]] == pytest.approx(L / d, rel=1e-4)

    def test_units_metres_per_pixel(self):
        cam = _camera()
        g = _geometry(cam)
        grad = gradient_magnitude(g.v, g.l, g.alpha, (120, 200), 1.7, 0.25)
        # a person 20 m away with f = 180 px: 0.25 m spans ~2.25 px -> ~0.11 m/px
        assert 0.01 < float(np.median(grad[60:])) < 0.5


class TestVerticalDirections:
    def test_parallel_to_projected_verticals(self):
        cam = _camera()
        g = _geometry(cam)
        u = vertical_directions(g.v, (120, 200))
        np.testing.assert_allclose(np.linalg.norm(u, axis=-1), 1.0, atol=1e-6)
        X = np.array([[2.0, 3.0, 1.0], [-3.0, 8.0, 0.5]])
        for Xi in X:
            a, b = cam.project(np.array([Xi, Xi + [0, 0, 0.5]]))
            d = (b - a) / np.linalg.norm(b - a)
            ua = u[int(round(a[1])), int(round(a[0]))]
            assert abs(abs(float(ua @ d)) - 1.0) < 1e-3


class TestEdgeOffset:
    def test_hand_computed(self):
        # p = (0, 0), q = (0, 1) below it, r_p vertical u = (0, 1): q_perp = q, d = 1,
        # y_p = 0 < y_qperp = 1 -> s_p = +1 -> c_pq = +0.02 * 1
        assert edge_offset((0, 0), (0, 1), 0.02, (0.0, 1.0)) == pytest.approx(0.02)
        # q above p: q_perp = (0, -1), y_p = 0 > -1 -> s_p = -1 -> c = -0.02
        assert edge_offset((0, 0), (0, -1), 0.02, (0.0, 1.0)) == pytest.approx(-0.02)
        # right neighbour, tilted r_p u = (0.6, 0.8): t = (1, 0).u = 0.6,
        # q_perp = (0.36, 0.48), y_p = 0 < 0.48 -> s = +1, d = 0.6 -> c = 0.05 * 0.6 = 0.03
        assert edge_offset((0, 0), (1, 0), 0.05, (0.6, 0.8)) == pytest.approx(0.03)
        # u = (0.6, -0.8): q_perp = (0.36, -0.48) above p -> s = -1 -> c = -0.03
        assert edge_offset((0, 0), (1, 0), 0.05, (0.6, -0.8)) == pytest.approx(-0.03)
        # the direction's sign does not matter (only the line r_p does)
        assert edge_offset((3, 4), (3, 5), 0.04, (0.0, -1.0)) == pytest.approx(0.04)


class TestPairwiseCost:
    def test_hand_computed_eq5_to_7(self):
        # l_p = 1.70, l_q = 1.65, c_pq = 0.02, c_qp = -0.03, dh = 0.025, K = 5:
        # D_pq = |1.70 - 1.65 - 0.02| = 0.03 ; D_qp = |1.65 - 1.70 + 0.03| = 0.02
        # max = 0.03 -> / dh = 1.2 -> min(1.2, 5) = 1.2
        assert pairwise_cost(1.70, 1.65, 0.02, -0.03, 0.025, 5.0, 4.0) == pytest.approx(1.2)
        # truncation: l_p - l_q = 0.5 m -> 19.2 labels -> K
        assert pairwise_cost(1.90, 1.40, 0.02, -0.03, 0.025, 5.0, 4.0) == 5.0
        # Eq. (7): unknown against a height -> K_vu, two unknowns -> 0
        assert pairwise_cost(None, 1.5, 0.02, -0.03, 0.025, 5.0, 4.0) == 4.0
        assert pairwise_cost(1.5, None, 0.02, -0.03, 0.025, 5.0, 4.0) == 4.0
        assert pairwise_cost(None, None, 0.02, -0.03, 0.025, 5.0, 4.0) == 0.0
        # the expected drop itself costs nothing when both directions agree (c_qp = -c_pq)
        assert pairwise_cost(1.70, 1.68, 0.02, -0.02, 0.025, 5.0, 4.0) == pytest.approx(0.0, abs=1e-12)

    def test_edge_terms_reproduce_eq6(self):
        """min(|a - b - m| + g, K) with the per-edge (m, g) equals Eq. (6) written literally."""
        cam = _camera()
        g = _geometry(cam)
        shape, dh, K = (120, 200), 0.025, 5.0
        pw = pairwise_term(g, shape, 1.4, 2.0, dh, 0.25)
        rng = np.random.default_rng(0)
        for _ in range(200):
            y, x = int(rng.integers(60, 119)), int(rng.integers(0, 199))
            down = bool(rng.integers(0, 2))
            q = (x, y + 1) if down else (x + 1, y)
            c_pq = edge_offset((x, y), q, pw.grad[y, x], pw.u[y, x])
            c_qp = edge_offset(q, (x, y), pw.grad[q[1], q[0]], pw.u[q[1], q[0]])
            m = (pw.m_down if down else pw.m_right)[y, x]
            gg = (pw.g_down if down else pw.g_right)[y, x]
            a, b = rng.integers(0, 25, 2)
            lit = pairwise_cost(1.4 + a * dh, 1.4 + b * dh, c_pq, c_qp, dh, K, K)
            assert min(abs(a - b - m) + gg, K) == pytest.approx(lit, abs=2e-4)

    def test_down_edges_expect_lower_heights_below(self):
        cam = _camera()
        pw = pairwise_term(_geometry(cam), (120, 200), 1.4, 2.0, 0.025, 0.25)
        # below the horizon the lower pixel is expected lower: m > 0 (labels), g ~ 0
        m = pw.m_down[70:-1]
        assert np.all(m > 0) and float(np.max(pw.g_down[70:-1])) < 0.1 * float(np.median(m))
        assert np.all(pw.m_down[-1] == 0) and np.all(pw.m_right[:, -1] == 0)


def test_edge_terms_shapes_and_dtype():
    grad = np.full((4, 5), 0.05, np.float32)
    u = np.zeros((4, 5, 2), np.float32)
    u[..., 1] = 1.0
    mr, gr, md, gd = edge_terms(grad, u, 0.025)
    assert all(a.shape == (4, 5) and a.dtype == np.float32 for a in (mr, gr, md, gd))
    np.testing.assert_allclose(md[:-1], 2.0)   # 0.05 m per pixel = 2 labels
    np.testing.assert_allclose(mr, 0.0)
    np.testing.assert_allclose(gd, 0.0)
