"""``benchmarks/bench_detect_params.py``: detection parameters replayed on dumped height maps.

The replay must be the pipeline's own detection: ``--check`` asserts that the replay of the
defaults equals :meth:`crowdheads.pipeline.FrameProcessor.process` on the first frame, and
the scores must equal those of ``crowdheads detect`` + ``crowdheads evaluate --from-image``
on the same frames.  A small sparse scene with its true cameras keeps it short.
"""

import importlib.util
import json
from pathlib import Path

import pandas as pd
import pytest

pytestmark = pytest.mark.slow

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_detect_params.py"


def _bench():
    spec = importlib.util.spec_from_file_location("bench_detect_params", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def scene(rendered_scene):
    """A small sparse scene: 3 frames at 480x270 (at 320x180 the detector finds no head of
    this scene, and equal counts would prove little)."""
    return rendered_scene("sparse", 3, 2, (480, 270))


def _table(out: str) -> pd.DataFrame:
    lines = out.strip().splitlines()
    head = next(k for k, ln in enumerate(lines) if ln.lstrip().startswith("variant"))
    rows = [ln.split() for ln in lines[head + 1:]]
    return pd.DataFrame([{"precision": float(r[-7]), "recall": float(r[-6]), "tp": int(r[-4]),
                          "fp": int(r[-3]), "fn": int(r[-2])} for r in rows])


def test_replay_equals_detect_and_evaluate(scene, tmp_path, capsys):
    from crowdheads.cli import main as cli

    bench = _bench()
    cal = scene / "gt" / "cameras.json"
    dump = tmp_path / "dump"
    # 3 frames: the paper's length rule (max_gap 1; the default 3 needs 4 detections per tracklet)
    args = [str(scene), "--calibration", str(cal), "--frames", "0:3", "--dump", str(dump),
            "--variant", json.dumps({"max_gap": 1}),
            "--variant", json.dumps({"references": "reference", "max_gap": 1}),
            "--save-stream", str(tmp_path / "stream"), "--check"]
    assert bench.main(args) == 0
    out = capsys.readouterr()
    assert "replay == FrameProcessor" in out.err
    t = _table(out.out)
    assert len(t) == 2 and t["tp"].min() > 0
    files = sorted(dump.glob("*.npz"))
    assert [f.name for f in files] == ["000000.npz", "000001.npz", "000002.npz"]
    mtimes = [f.stat().st_mtime_ns for f in files]

    # the CLI on the same frames, defaults: the same counts
    run = tmp_path / "run"
    assert cli(["detect", str(scene / "scene.toml"), "--calibration", str(cal), "--frames", "0:3",
                "--max-gap", "1", "-o", str(run), "--no-progress"]) == 0
    assert cli(["evaluate", str(run / "detections.csv"), str(scene / "gt" / "heads.csv"),
                "--scene", str(scene / "scene.toml"), "--calibration", str(cal), "--from-image",
                "-o", str(tmp_path / "ev.csv")]) == 0
    capsys.readouterr()
    ev = pd.read_csv(tmp_path / "ev.csv")
    a = ev[ev["frame"].astype(str) == "all"].iloc[0]
    assert (t.loc[0, "tp"], t.loc[0, "fp"], t.loc[0, "fn"]) == (a["tp"], a["fp"], a["fn"])
    # --save-stream wrote the first variant's per-frame detections: the CLI's frame files
    stream = pd.read_csv(tmp_path / "stream" / "detections.csv.gz")
    frames = pd.concat([pd.read_csv(f) for f in sorted((run / "frames").glob("*.csv"))])
    assert len(stream) == len(frames) > 0
    assert (stream["x"] - frames["x"].to_numpy()).abs().max() < 1e-4
    meta = json.loads((tmp_path / "stream" / "region.json").read_text())
    assert meta["frames"] == [0, 1, 2] and len(meta["region"]) >= 3
    assert len(pd.read_csv(tmp_path / "stream" / "annotations.csv.gz")) > 0

    # a second run re-uses the dump (no frame recomputed) and prints the same table
    assert bench.main(args[:-3]) == 0
    assert [f.stat().st_mtime_ns for f in files] == mtimes
    pd.testing.assert_frame_equal(_table(capsys.readouterr().out), t)

    # --map-filter post-filters the dumped maps for the replay only: the same annotations are
    # scored, the dump is left as it was, and filling the unknown label changes the detections
    assert bench.main(args[:-3] + ["--map-filter", "fill:2"]) == 0
    out = capsys.readouterr().out
    assert "height maps filtered: fill:2" in out
    tf = _table(out)
    assert ((tf["tp"] + tf["fn"]) == (t["tp"] + t["fn"])).all()
    assert not tf[["tp", "fp"]].equals(t[["tp", "fp"]])
    assert [f.stat().st_mtime_ns for f in files] == mtimes
    with pytest.raises(SystemExit, match="not with --map-filter"):
        bench.main(args + ["--map-filter", "fill:1"])


def test_unknown_parameter_is_named(scene, tmp_path):
    bench = _bench()
    with pytest.raises(SystemExit, match="ground_g"):
        bench.main([str(scene), "--calibration", str(scene / "gt" / "cameras.json"), "--frames", "0:1",
                    "--dump", str(tmp_path / "d"), "--variant", json.dumps({"ground_g": 0.3})])
    assert not (tmp_path / "d").exists()      # nothing computed before the check


def test_map_filters(tmp_path):
    """``benchmarks/map_filters.py`` (post-filters of dumped height maps), by hand and its
    doctests."""
    import doctest
    import sys

    import numpy as np

    sys.path.insert(0, str(BENCH.parent))
    try:
        import map_filters as mf
    finally:
        sys.path.remove(str(BENCH.parent))
    assert doctest.testmod(mf).failed == 0
    nan = np.nan
    h = np.array([[nan, nan, nan, nan],
                  [nan, 1.5, 1.7, nan],
                  [nan, nan, nan, nan]], np.float32)
    f = mf.fill_unknown(h, 1)
    # every unknown 4-neighbour of a label takes the highest neighbouring height; corners stay
    want = np.array([[nan, 1.5, 1.7, nan],
                     [1.5, 1.5, 1.7, 1.7],
                     [nan, 1.5, 1.7, nan]], np.float32)
    np.testing.assert_array_equal(f, want)
    assert np.isnan(h[0, 1])                              # the input is not changed
    assert not np.isnan(mf.fill_unknown(h, 2)).any()
    # speckle: a 2-pixel island two steps away from a 10-pixel plateau goes, the plateau stays
    g = np.full((3, 4), nan, np.float32)
    g[:, :3] = 1.6
    g[1, 3] = 1.65
    g[0, 3] = 1.65
    g[2, 0] = nan
    r = mf.speckle(g, 0.025, 3, 1)
    assert np.isnan(r[:2, 3]).all() and np.isfinite(r[:, 1]).all()
    np.testing.assert_array_equal(mf.speckle(g, 0.025, 3, 2), g)   # within 2 steps: one region
    with pytest.raises(ValueError, match="fill:N"):
        mf.parse_filter("fill")
