r"""Detection, fusion and tracking parameters replayed on dumped height maps (no height map re-run).

The height maps are most of the cost of ``crowdheads detect`` (about 14 s per 960x540 frame
with every camera as the reference on this 2-core machine); the detector, the free-space
check, the fusion and the tracklets take about 1 s.  This script computes, once per frame,
what the detector reads -- every reference's height map and its ground evidence ``(G_mean,
G_min)`` -- with the code of ``crowdheads detect`` (:class:`crowdheads.pipeline.FrameProcessor`)
and stores it in ``--dump DIR`` (one ``NNNNNN.npz`` per frame, written atomically; a second
run with the same folder skips the frames already there).  Then, for every ``--variant`` (a JSON
object of :class:`crowdheads.detect.DetectParams` and :class:`crowdheads.config.TrackingParams`
fields, ``{}`` = the defaults), it re-runs the detection of each reference, the fusion with
its free-space check, the tracklets, and scores the kept detections as ``crowdheads evaluate
DET gt/heads.csv --scene SC/scene.toml --calibration CAL --from-image`` does (annotations
placed from their reference-image ``u, v``, the default evaluation region, radius 0.5 m).

Usage::

    NUMBA_CACHE_DIR=.numba_cache python benchmarks/bench_detect_params.py SC --frames 0:20 \
        --dump /tmp/dump_SC --variant '{}' --variant '{"ground_G": 0.35}' [--check]

``--map-filter fill:1`` (or ``speckle:20:2``) post-filters every dumped height map before the
replay (``benchmarks/map_filters.py``: how the detector reacts to more complete maps).

``SC`` is a folder written by ``crowdheads synth`` with ``SC/calibration.json`` (from
``crowdheads calibrate``; ``--calibration`` for another).  ``--check`` also runs
``FrameProcessor.process`` on the first frame and asserts that the replay of the defaults
gives the same fused table, column for column (it does on dense seed 3).  The
dump reflects the height-map parameters of the scene file when it was made; delete it after
changing them (or the code of the height map).

Prints one row per variant: precision, recall, F1, the counts, and the seconds of the
replay.  ``gt/`` is read only for the scoring.  It gives the detection tables of
``docs/method.md``; its replay of the defaults gives ``crowdheads detect`` + ``crowdheads
evaluate``'s numbers to three digits.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd


def _processor(scene, rig, cal_path, detect):
    from crowdheads.pipeline import FrameProcessor, FrameSpec

    spec = FrameSpec(str(scene.path), str(cal_path), scene.heightmap, detect)
    return FrameProcessor(spec, scene=scene, rig=rig)


def dump_frames(scene, rig, cal_path, frames, out: Path, progress: bool = True) -> None:
    """Per frame: ``h_<ref>`` (H, W) float32 height map (metres, NaN unknown) and
    ``gm_<ref>``, ``gn_<ref>`` (H, W) float32 ground evidence (mean, min over the neighbours)
    of every reference, in ``out/NNNNNN.npz``."""
    from crowdheads.detect import DetectParams
    from crowdheads.frames import read_rig_frame

    out.mkdir(parents=True, exist_ok=True)
    proc = _processor(scene, rig, cal_path, DetectParams(references="all"))
    for i in frames:
        f = out / f"{i:06d}.npz"
        if f.exists():
            continue
        t0 = time.perf_counter()
        images = read_rig_frame(scene, i)
        maps, evidence = proc.frame_maps(i, images)
        arrays = {}
        for ref, h, (gm, gn) in zip(proc.references, maps, evidence):
            arrays[f"h_{ref}"] = h
            arrays[f"gm_{ref}"] = np.asarray(gm, np.float32)
            arrays[f"gn_{ref}"] = np.asarray(gn, np.float32)
        tmp = out / f".{i:06d}.tmp.npz"
        np.savez(tmp, **arrays)
        os.replace(tmp, f)
        if progress:
            print(f"dumped frame {i} ({time.perf_counter() - t0:.1f} s)", file=sys.stderr, flush=True)


def replay_frame(proc, index: int, arrays: dict) -> pd.DataFrame:
    """The fused (or single-reference) detections of one frame from its dumped arrays
    (:meth:`crowdheads.pipeline.FrameProcessor.detect_maps`, as ``crowdheads detect`` runs it)."""
    refs = proc.references
    return proc.detect_maps(index, [arrays[f"h_{r}"] for r in refs],
                            [(arrays[f"gm_{r}"], arrays[f"gn_{r}"]) for r in refs])


def split_variant(variant: dict, tracking):
    """``(DetectParams, TrackingParams)`` from one JSON object of overrides."""
    from crowdheads.detect import DetectParams

    dfields = {f.name for f in dataclasses.fields(DetectParams)}
    tfields = {f.name for f in dataclasses.fields(tracking)}
    bad = sorted(set(variant) - dfields - tfields)
    if bad:
        raise SystemExit(f"unknown parameter(s) {', '.join(bad)}: expected DetectParams or "
                         "TrackingParams fields")
    det = DetectParams(**{k: v for k, v in variant.items() if k in dfields})
    trk = dataclasses.replace(tracking, **{k: v for k, v in variant.items() if k in tfields})
    return det, trk


def save_stream(out: Path, det: pd.DataFrame, ann: pd.DataFrame, region, frames) -> None:
    """Write a detection stream (per-frame detections before the tracklets, rounded to 0.1 mm /
    0.01 px), its ground annotations and the evaluation region, for tracking tests."""
    out.mkdir(parents=True, exist_ok=True)
    d = det.copy()
    for c, n in (("x", 4), ("y", 4), ("height", 4), ("score", 4), ("u", 2), ("v", 2)):
        d[c] = d[c].round(n)
    d.to_csv(out / "detections.csv.gz", index=False)
    g = ann[["frame", "person_id", "x", "y", "z"]].copy()
    for c in ("x", "y", "z"):
        g[c] = g[c].round(4)
    g.to_csv(out / "annotations.csv.gz", index=False)
    (out / "region.json").write_text(json.dumps(
        {"region": np.asarray(region).round(4).tolist(), "frames": [int(i) for i in frames]}))


def main(argv=None) -> int:
    from crowdheads.synth.randomize import PROTOCOL

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], epilog=PROTOCOL)
    ap.add_argument("scene", type=Path, help="a crowdheads synth folder")
    ap.add_argument("--calibration", type=Path, default=None,
                    help="calibration (default SC/calibration.json)")
    ap.add_argument("--frames", default="0:20", help="A:B (default 0:20)")
    ap.add_argument("--dump", type=Path, required=True, help="folder of the per-frame arrays")
    ap.add_argument("--variant", action="append", default=None,
                    help="JSON object of DetectParams / TrackingParams fields (repeatable; default '{}')")
    ap.add_argument("--save-stream", type=Path, default=None, metavar="DIR",
                    help="also write the first variant's per-frame detections (before the tracklets, "
                         "detections.csv.gz), the annotations on the ground (annotations.csv.gz) and "
                         "the evaluation region (region.json) to DIR: the test data of "
                         "tests/test_tracking_stream.py")
    ap.add_argument("--map-filter", default="none", metavar="SPEC",
                    help="post-filter every dumped height map before the replay (benchmarks/map_filters.py): "
                         "none (default), fill:N (N one-pixel foreground fills of the unknown label) or "
                         "speckle:S:D (regions under S px, labels within D steps, set unknown); the dump "
                         "itself is not changed")
    ap.add_argument("--check", action="store_true",
                    help="assert the replay of the defaults equals FrameProcessor on the first frame")
    a = ap.parse_args(argv)

    from crowdheads.cli.evaluate import annotations_from_image
    from crowdheads.config import FrameRange, load_scene
    from crowdheads.detect import empty_detections, track
    from crowdheads.evaluate import evaluate, evaluation_region, load_annotations
    from crowdheads.pipeline import frame_table, prepare_annotations, resolve_rig

    scene = load_scene(a.scene / "scene.toml")
    rig, cal_path = resolve_rig(scene, a.calibration or a.scene / "calibration.json")
    fr = FrameRange.parse(a.frames)
    idx = list(range(fr.start, fr.stop, fr.step))
    variants = [json.loads(v) for v in (a.variant or ["{}"])]
    for v in variants:
        if not isinstance(v, dict):
            raise SystemExit(f"--variant {v!r}: expected a JSON object")
        split_variant(v, scene.tracking)            # fail early on a wrong field

    if a.map_filter != "none":
        if a.check:
            raise SystemExit("--check compares the replay with FrameProcessor: not with --map-filter")
        here = str(Path(__file__).resolve().parent)
        if here not in sys.path:
            sys.path.insert(0, here)
        from map_filters import parse_filter

        try:
            parse_filter(a.map_filter)
        except ValueError as e:
            raise SystemExit(str(e)) from None
    dump_frames(scene, rig, cal_path, idx, a.dump)
    data = [(i, dict(np.load(a.dump / f"{i:06d}.npz"))) for i in idx]
    if a.map_filter != "none":
        from map_filters import apply_filter

        for _, arr in data:
            for k in [k for k in arr if k.startswith("h_")]:
                arr[k] = apply_filter(arr[k], a.map_filter, float(scene.heightmap.dh))

    if a.check:
        det0, _ = split_variant({}, scene.tracking)
        want = frame_table(_processor(scene, rig, cal_path, det0).process(idx[0]).detections)
        got = frame_table(replay_frame(_processor(scene, rig, cal_path, det0), idx[0], data[0][1]))
        pd.testing.assert_frame_equal(want.reset_index(drop=True), got.reset_index(drop=True))
        print(f"check: frame {idx[0]}, replay == FrameProcessor ({len(got)} detections)", file=sys.stderr)

    ann, _ = annotations_from_image(load_annotations(a.scene / "gt" / "heads.csv"), rig,
                                    a.scene / "gt" / "heads.csv")
    region, _ = evaluation_region(scene.path, rig, scene.heightmap.h_max)
    ann = prepare_annotations(ann, rig, scene.heightmap.h_mid, "ground", need_ground=region is not None)
    rows = []
    for v in variants:
        t0 = time.perf_counter()
        det_p, trk_p = split_variant(v, scene.tracking)
        proc = _processor(scene, rig, cal_path, det_p)
        tables = [t for t in (replay_frame(proc, i, arr) for i, arr in data) if len(t)]
        det = pd.concat(tables, ignore_index=True) if tables else empty_detections()
        if a.save_stream is not None and not rows:
            save_stream(a.save_stream, frame_table(det), ann, region, idx)
        kept, _ = track(det, trk_p, frames=idx)
        o = evaluate(kept, ann, radius=0.5, region=region, frames=idx).overall
        rows.append({"variant": json.dumps(v), "precision": o["precision"], "recall": o["recall"],
                     "f1": o["f1"], "tp": o["tp"], "fp": o["fp"], "fn": o["fn"],
                     "seconds": time.perf_counter() - t0})
    pd.set_option("display.width", 200)
    pd.set_option("display.max_colwidth", 80)
    print(f"{a.scene} frames {a.frames} ({len(idx)}), calibration {cal_path}"
          + (f", height maps filtered: {a.map_filter}" if a.map_filter != "none" else ""))
    print(pd.DataFrame(rows).to_string(index=False, float_format=lambda x: f"{x:.4f}"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
