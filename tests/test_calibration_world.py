"""World frame of an inferred rig (crowdheads.calibration.world)."""

import numpy as np
import pytest

from crowdheads import camera as cm
from crowdheads.calibration.synthetic import synthetic_points, synthetic_rig
from crowdheads.calibration.world import plane_fit, world_cameras, world_frame


def test_plane_fit():
    P = np.array([[0, 0, 1.0], [1, 0, 1.0], [0, 2, 1.0], [3, 1, 1.0]])
    n, d = plane_fit(P)
    assert abs(n[2]) == pytest.approx(1.0) and d * np.sign(n[2]) == pytest.approx(1.0)


def test_world_cameras_reproduce_the_true_rig_up_to_the_rule():
    cams, ref = synthetic_rig()
    sp = synthetic_points(cams, n_ground=200, n_person=0, n_facade=0, n_outliers=0, seed=7)
    ci = cams[ref]
    up = ci.R[:, 2]                                          # up in the reference frame
    G = sp.X[sp.kind == "ground"] @ ci.R.T + ci.t            # ground points, reference frame
    wf = world_frame(up, G)
    assert wf.camera_height == pytest.approx(ci.center[2])
    assert wf.ground_normal_angle_deg < 1e-6
    poses = {j: (cams[j].R @ ci.R.T, cams[j].t - cams[j].R @ ci.R.T @ ci.t) for j in cams if j != ref}
    out = world_cameras(wf, {c: cams[c].K for c in cams}, poses, ref, {c: (960, 540) for c in cams})
    # rule: the reference centre is above the origin, x axis = its x axis on the ground
    np.testing.assert_allclose(out[ref].center, [0, 0, ci.center[2]], atol=1e-9)
    xw = out[ref].R[0]                                       # camera x axis in world coordinates
    assert abs(xw[1]) < 1e-9 and xw[0] > 0
    # the world differs from the truth by a rotation about z and a ground translation only
    for c in cams:
        assert out[c].center[2] == pytest.approx(cams[c].center[2], abs=1e-9)
        np.testing.assert_allclose(cm.vertical_vanishing_point(out[c]), cm.vertical_vanishing_point(cams[c]), atol=1e-9)
        assert cm.homology_alpha(out[c]) == pytest.approx(cm.homology_alpha(cams[c]), rel=1e-9)
        d = np.linalg.norm(out[c].center - out[ref].center)
        assert d == pytest.approx(np.linalg.norm(cams[c].center - ci.center))
    H = cm.plane_homography(out[ref], out["left"], 1.7)
    Ht = cm.plane_homography(ci, cams["left"], 1.7)
    np.testing.assert_allclose(H / H[2, 2], Ht / Ht[2, 2], atol=1e-9)
    # and maps points to world coordinates consistently
    np.testing.assert_allclose(wf.to_world(np.zeros((1, 3))), [[0, 0, ci.center[2]]], atol=1e-9)


def test_ground_normal_is_robust():
    from crowdheads.calibration.world import ground_normal

    rng = np.random.default_rng(0)
    P = np.column_stack([rng.uniform(-10, 10, 500), rng.uniform(0, 20, 500), rng.normal(0, 0.01, 500)])
    P[:50, 2] += rng.uniform(0.5, 2.0, 50)                  # people points above the ground
    n, cov, s = ground_normal(P, np.array([0.0, 0.0, 1.0]))
    assert n[2] > 0 and np.degrees(np.arccos(n[2])) < 0.1
    assert s == pytest.approx(0.01, rel=0.2)
    assert np.all(np.isfinite(cov)) and np.trace(cov) < 1e-5
