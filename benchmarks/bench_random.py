r"""Quality on randomized scenes (``crowdheads synth --preset random``), one row per scene.

Protocol: seeds 0-99 are the tuning set; seeds 1000 and up are the validation set and are
never used to choose a default, a threshold or a design. Report on validation seeds; tune on
tuning seeds.

For each seed, with the same commands a user runs (cached in ``--workdir``: a step whose
output exists is not run again):

1. ``crowdheads synth --preset random --seed S --frames N --size WxH``;
2. ``crowdheads calibrate --known gt/cameras.json`` and ``crowdheads calibrate`` (from the
   videos; a failure is recorded with its message);
3. the inferred calibration against the true cameras (``scripts/compare_calibration.py``):
   relative rotation and baseline direction errors (degrees), baseline error (%), median
   transfer error of ``H^1.7`` (pixels), worst neighbour of the reference;
4. ``crowdheads detect`` with each calibration and ``crowdheads evaluate`` against
   ``gt/heads.csv`` (``--from-image`` for the inferred calibration, whose world frame is its
   own): precision, recall, MODA.

Prints a Markdown table (one row per scene: drawn rig and world, calibration errors, both
detections) and the pooled figures (summed counts).

Usage::

    NUMBA_CACHE_DIR=/tmp/numba_cache python benchmarks/bench_random.py --seeds 1000:1020 \\
        --frames 30 --size 960x540 --workdir /tmp/random_scenes [--references reference]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

from crowdheads.synth.randomize import PROTOCOL  # noqa: E402


def _run(args, log: Path) -> tuple[int, str]:
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "crowdheads", *map(str, args)], capture_output=True, text=True)
    with open(log, "a") as f:
        f.write(f"$ crowdheads {' '.join(map(str, args))}\n{p.stdout}{p.stderr}[rc {p.returncode}, "
                f"{time.perf_counter() - t0:.1f} s]\n")
    lines = [ln for ln in (p.stderr or p.stdout).strip().splitlines() if ln.strip()]
    return p.returncode, (lines[-1] if lines else "")


def _evaluate(d: Path, det: Path, cal: Path, from_image: bool, log: Path) -> dict | None:
    if not (det / "detections.csv").is_file():
        return None
    args = ["evaluate", det / "detections.csv", d / "gt" / "heads.csv", "--scene", d / "scene.toml",
            "--calibration", cal, "-o", det / "evaluation.csv"] + (["--from-image"] if from_image else [])
    rc, _ = _run(args, log)
    if rc != 0:
        return None
    ev = pd.read_csv(det / "evaluation.csv")
    row = ev[ev["frame"].astype(str) == "all"].iloc[0]
    return {k: float(row[k]) for k in ("n_gt", "tp", "fp", "fn", "precision", "recall", "moda")}


def _calibration_errors(d: Path) -> dict:
    from compare_calibration import compare_rigs

    from crowdheads.rig import load_rig

    known, inferred = load_rig(d / "cal_known.json"), load_rig(d / "cal_video.json")
    pairs, _cams = compare_rigs(known, inferred, heights=(1.7,), step=16)
    bl = (pairs["baseline_inferred"] - pairs["baseline_known"]).abs() / pairs["baseline_known"] * 100
    return {"rot_deg": float(pairs["rot_err_deg"].max()), "tdir_deg": float(pairs["tdir_err_deg"].max()),
            "baseline_pct": float(bl.max()), "H17_px": float(pairs["H1.7_median_px"].max())}


def bench_seed(seed: int, frames: int, size: str, work: Path, references: str, detect: bool = True) -> dict:
    d = work / f"random_{seed}_{size}_{frames}"
    log = work / f"random_{seed}_{size}_{frames}.log"
    row: dict = {"seed": seed}
    if not (d / "gt" / "heads.csv").is_file():
        rc, msg = _run(["synth", "--preset", "random", "--seed", seed, "--frames", frames, "--size", size,
                        "--out", d, "--no-progress", "--overwrite"], log)
        if rc != 0:
            return {**row, "error": f"synth: {msg}"}
    info = json.loads((d / "gt" / "world.json").read_text())
    dr = info["drawn"]
    cams = dr["rig"]["cameras"]
    hs = [c["height_m"] for c in cams.values()]
    ps = [c["pitch_deg"] for c in cams.values()]
    row.update({
        "cams": len(info["camera_ids"]), "height_m": f"{min(hs):.0f}-{max(hs):.0f}",
        "pitch_deg": f"{min(ps):.0f}-{max(ps):.0f}",
        "distorted": sum(c["k1"] < 0 for c in cams.values()), "area_m2": round(dr["overlap_area_m2"]),
        "facades": len(dr["facades"]), "ground": dr["ground_style"], "people": dr["people"]["n_free"],
        "fps": round(dr["fps"], 1), "jpeg": any(v for v in dr["jpeg"].values()),
    })
    if not (d / "cal_known.json").is_file():
        _run(["calibrate", d / "scene.toml", "--known", d / "gt" / "cameras.json",
              "-o", d / "cal_known.json"], log)
    t0 = time.perf_counter()
    fail = d / "cal_video.failed"
    if not (d / "cal_video.json").is_file() and not fail.is_file():
        rc, msg = _run(["calibrate", d / "scene.toml", "-o", d / "cal_video.json"], log)
        if rc != 0:
            fail.write_text(msg + "\n")
        row["calib_s"] = round(time.perf_counter() - t0)
    row["calib"] = "ok" if (d / "cal_video.json").is_file() else "fail: " + fail.read_text().strip()[:90]
    if row["calib"] == "ok":
        try:
            row.update(_calibration_errors(d))
        except Exception as e:  # noqa: BLE001 - a benchmark reports, it does not stop
            row["calib"] = f"ok (compare failed: {e})"
    if not detect:
        return row
    runs = (("known", d / "cal_known.json", False), ("video", d / "cal_video.json", True))
    for tag, cal, from_image in runs:
        if not cal.is_file():
            continue
        det = d / f"det_{tag}_{references}"
        if not (det / "detections.csv").is_file():
            _run(["detect", d / "scene.toml", "--calibration", cal, "-o", det, "--no-progress",
                  "--references", references], log)
        ev = _evaluate(d, det, cal, from_image, log)
        if ev:
            row.update({f"{tag}_{k}": v for k, v in ev.items()})
    return row


def _pooled(rows: list, tag: str) -> str:
    rs = [r for r in rows if f"{tag}_tp" in r]
    if not rs:
        return f"{tag}: no scene"
    tp = sum(r[f"{tag}_tp"] for r in rs)
    fp = sum(r[f"{tag}_fp"] for r in rs)
    fn = sum(r[f"{tag}_fn"] for r in rs)
    ngt = sum(r[f"{tag}_n_gt"] for r in rs)
    p = tp / max(tp + fp, 1)
    rcl = tp / max(tp + fn, 1)
    moda = 1 - (fp + fn) / max(ngt, 1)
    return f"{tag} cameras: {len(rs)} scenes, pooled precision {p:.3f}, recall {rcl:.3f}, MODA {moda:.3f}"


COLUMNS = ["seed", "cams", "height_m", "pitch_deg", "distorted", "area_m2", "facades", "ground", "people",
           "fps", "jpeg", "calib", "rot_deg", "tdir_deg", "baseline_pct", "H17_px", "known_precision",
           "known_recall",
           "known_moda", "video_precision", "video_recall", "video_moda"]


def markdown(rows: list) -> str:
    cols = [c for c in COLUMNS if any(c in r for r in rows)]
    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        cells = []
        for c in cols:
            v = r.get(c, "")
            cells.append(f"{v:.3f}" if isinstance(v, float) and c.endswith(("precision", "recall", "moda"))
                         else f"{v:.2f}" if isinstance(v, float) else str(v))
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] + " " + PROTOCOL,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="1000:1020",
                    help="A:B (B exclusive) or a comma list (default 1000:1020, "
                                                          "the validation set)")
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--size", default="960x540")
    ap.add_argument("--workdir", default="/tmp/random_scenes",
                    help="renders, calibrations and detections (cache)")
    ap.add_argument("--references", default="all", choices=["all", "reference"],
                    help="detect's --references (default all, the library default)")
    ap.add_argument("--no-detect", action="store_true", help="calibration only")
    ap.add_argument("--json", default=None, help="also write the rows as JSON")
    args = ap.parse_args(argv)
    if ":" in args.seeds:
        a, b = args.seeds.split(":")
        seeds = list(range(int(a), int(b)))
    else:
        seeds = [int(s) for s in args.seeds.split(",")]
    work = Path(args.workdir)
    work.mkdir(parents=True, exist_ok=True)
    rows = []
    for s in seeds:
        t0 = time.perf_counter()
        rows.append(bench_seed(s, args.frames, args.size, work, args.references, not args.no_detect))
        rows[-1]["seconds"] = round(time.perf_counter() - t0)
        print(f"seed {s}: {rows[-1]}", file=sys.stderr, flush=True)
        if args.json:
            Path(args.json).write_text(json.dumps(rows, indent=1, default=str))
    ok = sum(r.get("calib") == "ok" for r in rows)
    print(f"{len(rows)} scenes, {args.size}, {args.frames} frames, detect --references {args.references}. "
          f"{PROTOCOL}\n")
    print(markdown(rows))
    print()
    print(f"calibration from video: {ok} of {len(rows)} succeeded")
    for key in ("rot_deg", "tdir_deg", "baseline_pct", "H17_px"):
        v = [r[key] for r in rows if key in r]
        if v:
            print(f"  {key}: median {np.median(v):.2f}, max {np.max(v):.2f} (worst neighbour per scene)")
    print(_pooled(rows, "known"))
    print(_pooled(rows, "video"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
