"""The detection / tuning widget on a rendered synthetic scene, with the other widgets.

One tiny sparse scene (320x180, 4 frames) is rendered per module; the rig is the scene's
known cameras (the `crowdheads calibrate --known` path), BP runs 4 iterations.
"""

import numpy as np
import pytest

pytest.importorskip("napari")

from crowdheads.rig import save_rig  # noqa: E402
from crowdheads_napari import _core  # noqa: E402
from crowdheads_napari._widgets.annotation import AnnotationWidget  # noqa: E402
from crowdheads_napari._widgets.detection import DetectionWidget  # noqa: E402
from crowdheads_napari._widgets.epipolar import EpipolarWidget  # noqa: E402

pytestmark = [pytest.mark.gui, pytest.mark.slow]

N_FRAMES = 4


@pytest.fixture(scope="module")
def scene_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("synth")
    p = _core.render_sample("sparse", d / "scene", frames=N_FRAMES, size=(320, 180), seed=1)
    scene = _core.load_scene(p)
    save_rig(_core.rig_for_scene(scene, p.parent / "gt" / "cameras.json"), p.parent / "calibration.json")
    text = p.read_text().replace('reference = "center"',
                                 'reference = "center"\ncalibration = "calibration.json"')
    p.write_text(text)
    return p


def _open(make_napari_viewer, scene_file, show=False):
    viewer = make_napari_viewer(show=show)
    viewer.open(str(scene_file), plugin="crowdheads")
    w = DetectionWidget(viewer)
    viewer.window.add_dock_widget(w)
    w.bp_iterations.value = 4
    return viewer, w


def _wait(qtbot, w, timeout=60000):
    qtbot.waitUntil(lambda: not w.busy, timeout=timeout)


def test_lam_rerun_changes_heightmap(make_napari_viewer, scene_file, qtbot):
    viewer, w = _open(make_napari_viewer, scene_file)
    w.lam.value = 0.05
    w.run_button.changed.emit(True)  # press "Run current frame"
    _wait(qtbot, w)
    layer = viewer.layers["height map"]
    before = layer.data.copy()
    assert before.shape == (180, 320) and np.isfinite(before).any()
    assert len(viewer.layers["detections"].data) > 0
    f = w.session.frame()
    mapper = w.session.mapper(w.params())
    assert mapper.cached_frames() == [f]
    w.lam.value = 0.8  # auto update: only BP re-runs on the cached cost volume
    _wait(qtbot, w)
    after = viewer.layers["height map"].data
    assert mapper.cached_frames() == [f] and w.session.mapper(w.params()) is mapper
    assert not np.array_equal(np.nan_to_num(before, nan=-1), np.nan_to_num(after, nan=-1))
    # stronger regularisation labels fewer pixels with a height (the paper's Table 1 trend)
    assert np.isfinite(after).sum() < np.isfinite(before).sum()


def test_multi_frame_run_gives_tracks(make_napari_viewer, scene_file, qtbot):
    viewer, w = _open(make_napari_viewer, scene_file)
    w.theta_l.value = 0
    assert "tracklets" not in viewer.layers
    w.run_all_button.changed.emit(True)  # "Run frames" 0..3
    _wait(qtbot, w)
    assert sorted(w.session.detections) == list(range(N_FRAMES))
    tracks = viewer.layers["tracklets"].data
    ids, counts = np.unique(tracks[:, 0], return_counts=True)
    assert counts.max() >= 2  # at least one head linked over frames
    assert set(tracks[:, 1]) <= set(range(N_FRAMES))
    det = viewer.layers["detections"]
    assert len(det.data) == len(w.session.tracked) and "track_id" in det.features
    # a stricter tracklet filter relinks without recomputing: never more tracks (max gap 1:
    # with the default 3, theta_l 2 needs 5 detections, more than the 4 frames)
    n0 = len(ids)
    w.max_gap.value = 1
    w.theta_l.value = 1
    n1 = len(w.session.tracked)
    assert n1 > 0
    w.theta_l.value = 2
    assert 0 < len(w.session.tracked) <= n1
    ids2 = np.unique(viewer.layers["tracklets"].data[:, 0]) if "tracklets" in viewer.layers else []
    assert len(ids2) <= n0 and not w.busy
    # the gap bridging relinks too: the tracked table is the core's track() with the widgets'
    # max_gap / fill_gaps (interpolated rows have support 0)
    from crowdheads.detect import track

    for mg, fill in ((0, True), (2, True), (2, False)):
        w.max_gap.value, w.fill_gaps.value = mg, fill
        assert w.tracking().max_gap == mg and w.tracking().fill_gaps is fill and not w.busy
        exp, _ = track(w.session.all_detections(), w.tracking(), frames=list(range(N_FRAMES)))
        got = w.session.tracked
        assert len(got) == len(exp) and (got["support"] == 0).sum() == (exp["support"] == 0).sum()
        if mg == 0 or not fill:
            assert (got["support"] > 0).all()
    # the predict window (the scene's default 5) relinks the same way
    assert w.predict_window.value == 5
    for n in (2, 8):
        w.predict_window.value = n
        assert w.tracking().predict_window == n and not w.busy
        exp, _ = track(w.session.all_detections(), w.tracking(), frames=list(range(N_FRAMES)))
        assert w.session.tracked["track_id"].tolist() == exp["track_id"].tolist()
    # a length threshold the computed frames cannot pass (max gap 5, theta_l 1: more than 5
    # detections of 4 frames): nothing kept, and the status line says why
    w.theta_l.value, w.max_gap.value = 1, 5
    assert len(w.session.tracked) == 0 and not w.busy
    assert len(viewer.layers["detections"].data) == 0
    assert "more than 5 detections" in w.status.value
    w.max_gap.value = 3   # the default: more than 3 detections, the 4 frames pass
    assert len(w.session.tracked) > 0 and len(viewer.layers["detections"].data) == len(w.session.tracked)
    # the height map layer follows the frame slider
    viewer.dims.set_point(0, 2)
    np.testing.assert_array_equal(viewer.layers["height map"].data, w.session.heightmaps[2])


def test_every_camera_as_the_reference(make_napari_viewer, scene_file, qtbot):
    """References = all: one mapper per camera, fused detections with n_refs (equal to the
    core's free-space check and fusion of the per-reference detections), min refs relinks
    without recomputing."""
    from crowdheads.detect import DetectParams, frame_detections
    from crowdheads.evaluate import evaluation_region

    viewer, w = _open(make_napari_viewer, scene_file)
    w.theta_l.value = 0
    w.run_all_button.changed.emit(True)
    _wait(qtbot, w)
    single = w.session.all_detections()
    assert "n_refs" not in single.columns
    w.references.value = "all"      # auto update: the results of the old setting are dropped
    _wait(qtbot, w)
    assert len(w.session.detections) == 1
    described = w.session._descriptors.computed
    w.run_all_button.changed.emit(True)
    _wait(qtbot, w)
    s = w.session
    rig = s.require_rig()
    # the two new mappers share the views' descriptors: 3 per frame, not 3 per reference
    assert 0 < s._descriptors.computed - described <= 3 * N_FRAMES
    assert sorted(s._mappers) == sorted(rig.cameras)
    assert all(s.mapper(w.params(), c).rig.reference == c for c in rig.cameras)
    det = s.all_detections()
    assert sorted(s.detections) == list(range(N_FRAMES)) and "n_refs" in det.columns
    assert det["n_refs"].between(1, 3).all() and (det["n_refs"] >= 2).any()
    # frame 1 by hand: each reference's height map -> the core's detections, check and fusion,
    # with the density switch in the evaluation region, as crowdheads detect runs them
    f, p = 1, w.params()
    order = _core.reference_order(rig)
    maps = [_core.solve_heightmap(s.mapper(p, c), f, None, p) for c in order]
    evidence = [_core.ground_evidence(s.mapper(p, c), f, None) for c in order]
    region, _ = evaluation_region(s.scene.path, rig, p.h_max)
    exp = frame_detections(maps, [s.reference_rig(c).ref for c in order], DetectParams(references="all"),
                           frame=f, evidence=evidence, h_max=p.h_max, h_min=p.h_min, region=region)
    got = s.detections[f]
    assert len(got) == len(exp)
    np.testing.assert_allclose(got[["x", "y", "height"]].to_numpy(), exp[["x", "y", "height"]].to_numpy())
    # the height map shown stays the main reference's
    np.testing.assert_array_equal(s.heightmaps[f], _core.solve_heightmap(s.mapper(p), f, None, p))
    # min refs only relinks: with 1 every fused tracklet is kept, with 3 at most as many (at
    # theta_l >= 1: theta_l = 0 keeps every detection)
    w.theta_l.value = 1
    w.min_refs.value = 1
    n1 = len(s.tracked)
    assert n1 > 0
    w.min_refs.value = 3
    assert len(s.tracked) <= n1 and not w.busy
    assert (s.tracked.groupby("track_id")["n_refs"].max() >= 3).all()
    # back to the single reference: the other mappers (and their caches) are let go
    w.references.value = "reference"
    _wait(qtbot, w)
    assert list(s._mappers) == [rig.reference]
    assert "n_refs" not in s.all_detections().columns


def test_cancel_stops_a_run(make_napari_viewer, scene_file, qtbot):
    viewer, w = _open(make_napari_viewer, scene_file)
    w.bp_iterations.value = 50
    w.run_frames()
    qtbot.wait(20)
    w.cancel_button.changed.emit(True)
    _wait(qtbot, w)
    assert len(w.session.detections) < N_FRAMES
    assert "cancel" in w.status.value


def test_scores_and_inspector_after_run(make_napari_viewer, scene_file, qtbot):
    viewer, w = _open(make_napari_viewer, scene_file)
    ann = AnnotationWidget(viewer)
    viewer.window.add_dock_widget(ann)
    ann.load(scene_file.parent / "gt" / "heads.csv")  # a synthetic scene's ground truth loads
    assert len(viewer.layers["annotations"].data) > 0
    insp = EpipolarWidget(viewer)
    viewer.window.add_dock_widget(insp)
    w.run_current()
    _wait(qtbot, w)
    assert "precision" in w.scores.value and "recall" in w.scores.value
    ev = ann.evaluate_current()
    assert ev is not None and ev.overall["tp"] + ev.overall["fn"] > 0
    st = set(viewer.layers["detections"].features["status"])
    assert st <= {"TP", "FP", "ignored", "detection"} and st & {"TP", "FP"}
    # the inspector plots the data cost along the segment of a clicked pixel
    hm = w.session.heightmaps[w.session.frame()]
    v, u = np.argwhere(np.isfinite(hm))[0]
    insp.inspect(float(u), float(v))
    total, _ = insp.plotted
    assert total.shape == (w.params().unknown_label + 1,)   # heights, guard band, unknown
    assert np.all(np.isfinite(total))


def test_overlay_screenshot(make_napari_viewer, scene_file, qtbot):
    viewer, w = _open(make_napari_viewer, scene_file, show=True)
    viewer.window._qt_viewer.dockLayerList.setVisible(False)
    w.lam.value = 0.05
    w.run_current()
    _wait(qtbot, w)
    viewer.layers["detections"].visible = False
    viewer.reset_view()
    with_overlay = viewer.screenshot(canvas_only=True, flash=False)
    viewer.layers["height map"].visible = False
    without = viewer.screenshot(canvas_only=True, flash=False)
    for shot in (with_overlay, without):
        assert shot.std() > 10  # not blank
    diff = np.abs(with_overlay.astype(int) - without.astype(int)).sum(axis=-1)
    assert (diff > 30).mean() > 0.001  # the overlay changes a visible part of the image


def test_dense_density_setting(make_napari_viewer, scene_file, qtbot):
    """The widget's density switch starts at the core default and detects as the core does with
    the value set (0 = off; 0.01 per m^2 makes this sparse frame dense); a change re-runs
    the current frame."""
    from crowdheads.detect import DetectParams, crowd_density, density_region, frame_detections

    viewer, w = _open(make_napari_viewer, scene_file)
    assert w.dense_density.value == DetectParams().dense_density
    s = w.session
    f = s.frame()
    for rho in (0.0, 0.01):
        w.dense_density.value = rho
        assert w.dense_density.value == rho
        w.run_button.changed.emit(True)
        _wait(qtbot, w)
        p = w.params()
        rig = s.require_rig()
        h = _core.solve_heightmap(s.mapper(p), f, None, p)
        ev = _core.ground_evidence(s.mapper(p), f, None)
        region, area = density_region(s.scene.path, rig, p.h_max)
        exp = frame_detections([h], [rig.ref], DetectParams(references="reference", dense_density=rho),
                               frame=f, evidence=[ev], h_max=p.h_max, h_min=p.h_min, region=region,
                               region_area=area)
        got = s.detections[f]
        assert len(got) == len(exp)
        np.testing.assert_allclose(got[["x", "y", "height"]].to_numpy(), exp[["x", "y", "height"]].to_numpy())
        if rho == 0.0:      # the first pass of this frame: dense for the switch at 0.01
            assert crowd_density(exp, region, area) >= 0.01
    # auto update: a change re-runs the current frame
    before = dict(s.detections)
    w.dense_density.value = 0.5
    _wait(qtbot, w)
    assert f in s.detections and s.detections[f] is not before[f]
