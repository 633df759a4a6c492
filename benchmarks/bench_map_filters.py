"""Head-top accuracy of height maps post-filtered after BP (a study, not part of the method).

Usage::

    NUMBA_CACHE_DIR=.numba_cache python benchmarks/bench_map_filters.py [--seeds 0,1,2]
        [--filters none,fill:1,fill:2,speckle:20:2] [--workdir DIR]

Renders frame 0 of the dense preset at 960x540 for each seed (once per work folder,
``DIR/dense<seed>``), makes the height map with the true cameras and the defaults, and again
with the contrast-sensitive truncation (``contrast_sigma 6, K_min 0.5, K_vu 0.8``, the
accuracy test's setting), applies each post-filter of ``benchmarks/map_filters.py``
and prints, per seed, map and filter: the head-top pixels within 5 cm with unknown counted as
wrong (the strict reading), the labelled head-top pixels within 5 cm and their coverage (the
literal reading), and the visible ground labelled unknown -- the masks and scores of
``tests/test_heightmap_accuracy.py`` (:mod:`crowdheads.synth.truth`).  What such a map does to
the detector: ``bench_detect_params.py --map-filter``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

CONTRAST = {"contrast_sigma": 6.0, "K_min": 0.5, "K_vu": 0.8}


def main(argv=None) -> int:
    from crowdheads.synth.randomize import PROTOCOL

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], epilog=PROTOCOL)
    ap.add_argument("--seeds", default="0,1,2", help="dense seeds (default 0,1,2)")
    ap.add_argument("--filters", default="none,fill:1,fill:2,speckle:20:2",
                    help="comma-separated filters of map_filters.py "
                         "(default none,fill:1,fill:2,speckle:20:2)")
    ap.add_argument("--workdir", type=Path, default=Path("/tmp/crowdheads_bench_map_filters"))
    a = ap.parse_args(argv)

    import cv2

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from map_filters import apply_filter, parse_filter

    from crowdheads.config import HeightmapParams
    from crowdheads.heightmap import HeightMapper
    from crowdheads.heightmap.solve import DEFAULTS
    from crowdheads.rig import load_cameras_json, rig_from_cameras
    from crowdheads.synth import render_scene
    from crowdheads.synth.truth import ground_unknown, head_top_accuracy, head_top_estimates, truth_masks

    filters = a.filters.split(",")
    for f in filters:
        parse_filter(f)
    rows = []
    for seed in (int(s) for s in a.seeds.split(",")):
        out = a.workdir / f"dense{seed}"
        if not (out / "gt" / "cameras.json").exists():
            render_scene("dense", 1, seed=seed, size=(960, 540), out=out, progress=False)
        cams, ref = load_cameras_json(out / "gt" / "cameras.json")
        ref = ref or "center"
        imgs = {c: cv2.cvtColor(cv2.imread(str(out / "frames" / c / "000000.png")), cv2.COLOR_BGR2RGB)
                for c in cams}
        params = HeightmapParams(**DEFAULTS)
        hm = HeightMapper(rig_from_cameras(cams, ref), params)
        masks = truth_masks(out, 0, cams, ref)
        for name, kw in (("defaults", {}), ("contrast 6 / 0.5 / 0.8", CONTRAST)):
            h0 = np.asarray(hm.solve(0, imgs, **kw).heights, np.float32)
            for f in filters:
                h = apply_filter(h0, f, float(params.dh))
                lit, cov = head_top_estimates(h, masks)
                rows.append({"seed": seed, "map": name, "filter": f,
                             "strict %": 100 * head_top_accuracy(h, masks),
                             "estimates %": 100 * lit, "coverage %": 100 * cov,
                             "ground unknown %": 100 * ground_unknown(h, masks)})
                print(rows[-1], file=sys.stderr, flush=True)
    pd.set_option("display.width", 200)
    print(pd.DataFrame(rows).to_string(index=False, float_format=lambda x: f"{x:.1f}"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
