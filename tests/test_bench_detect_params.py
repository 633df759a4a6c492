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
def scene(tmp_path_factory):
    from crowdheads.synth import render_scene

    d = tmp_path_factory.mktemp("bdp") / "sc"
    render_scene("sparse", 3, seed=2, size=(480, 270), out=d, progress=False)
    return d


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


def test_unknown_parameter_is_named(scene, tmp_path):
    bench = _bench()
    with pytest.raises(SystemExit, match="ground_g"):
        bench.main([str(scene), "--calibration", str(scene / "gt" / "cameras.json"), "--frames", "0:1",
                    "--dump", str(tmp_path / "d"), "--variant", json.dumps({"ground_g": 0.3})])
    assert not (tmp_path / "d").exists()      # nothing computed before the check
