"""`crowdheads evaluate --from-image`: annotations placed on the ground from the reference view.

A calibration inferred from the videos has a world frame of its own; annotations clicked on
the reference image (u, v) are valid in any frame, their x, y only in the frame they were
made in.  Here the annotations' x, y are deliberately in another frame (shifted 100 m).
"""

import numpy as np
import pandas as pd

from crowdheads.camera import intrinsics, look_at
from crowdheads.cli import main
from crowdheads.rig import rig_from_cameras, save_rig


def _setup(tmp_path):
    K = intrinsics(800, 800, 479.5, 269.5)
    cams = {cid: look_at(K, eye=(x, -18, 6), target=(0, 0, 0), width=960, height=540, id=cid)
            for cid, x in (("left", -9), ("center", 0), ("right", 9))}
    rig = rig_from_cameras(cams, "center")
    cal = save_rig(rig, tmp_path / "calibration.json")
    rng = np.random.default_rng(0)
    heads = np.column_stack([rng.uniform(-4, 4, 6), rng.uniform(-3, 3, 6), rng.uniform(1.5, 1.9, 6)])
    uv = cams["center"].project(heads)
    det = pd.DataFrame({"frame": 0, "x": heads[:, 0] + 0.05, "y": heads[:, 1], "height": heads[:, 2],
                        "support": 50, "score": 0.9, "u": uv[:, 0], "v": uv[:, 1], "track_id": 1})
    det.to_csv(tmp_path / "detections.csv", index=False)
    ann = pd.DataFrame({"frame": 0, "person_id": range(6), "x": heads[:, 0] + 100.0,
                        "y": heads[:, 1], "z": heads[:, 2], "u": uv[:, 0], "v": uv[:, 1]})
    ann.loc[len(ann)] = [0, 99, 0.0, 0.0, 1.7, 5000.0, 20.0]  # outside the reference image
    ann.to_csv(tmp_path / "ann.csv", index=False)
    return cal


def _overall(path):
    t = pd.read_csv(path)
    return t[t["frame"].astype(str) == "all"].iloc[0]


def test_from_image_uses_u_v_not_x_y(tmp_path, capsys):
    cal = _setup(tmp_path)
    args = ["evaluate", str(tmp_path / "detections.csv"), str(tmp_path / "ann.csv"),
            "--calibration", str(cal), "--no-region"]
    assert main(args + ["-o", str(tmp_path / "a.csv")]) == 0
    assert _overall(tmp_path / "a.csv")["tp"] == 0          # x, y are in another frame
    assert main(args + ["--from-image", "-o", str(tmp_path / "b.csv")]) == 0
    o = _overall(tmp_path / "b.csv")
    assert o["tp"] == 6 and o["fp"] == 0 and o["fn"] == 0   # the row outside the image is dropped
    assert "1 rows outside the reference image dropped" in capsys.readouterr().out


def test_from_image_needs_u_v(tmp_path, capsys):
    cal = _setup(tmp_path)
    pd.read_csv(tmp_path / "ann.csv").drop(columns=["u", "v"]).to_csv(tmp_path / "xy.csv", index=False)
    rc = main(["evaluate", str(tmp_path / "detections.csv"), str(tmp_path / "xy.csv"),
               "--calibration", str(cal), "--from-image"])
    assert rc == 2 and "u, v" in capsys.readouterr().err
