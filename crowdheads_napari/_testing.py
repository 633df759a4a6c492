"""Test support: a tiny three-camera scene on disk, made without the renderer.

Not a renderer: flat colour frames with a few discs, enough to open the scene, count frame
reads, place annotations and draw epipolar segments.  The geometry is exact (known look-at
cameras and their ``calibration.json``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["make_tiny_scene", "tiny_cameras"]


def tiny_cameras(size=(160, 90)):
    """Three look-at cameras ``left, center, right`` 6 m up, 12 m back, looking at the origin."""
    from crowdheads.camera import intrinsics, look_at

    w, h = size
    K = intrinsics(1.0 * w, 1.0 * w, (w - 1) / 2, (h - 1) / 2)
    eyes = {"left": (-6.0, -11.0, 6.0), "center": (0.0, -12.0, 6.0), "right": (6.0, -11.0, 6.0)}
    return {cid: look_at(K, eye, (0.0, 0.0, 0.0), width=w, height=h, id=cid)
            for cid, eye in eyes.items()}


def make_tiny_scene(folder, n_frames: int = 6, size=(160, 90), annotations: bool = True,
                    calibration: bool = True) -> Path:
    """Write ``folder/scene.toml`` with PNG frame folders; returns the scene file.

    Annotations (``annotations.csv``: frame, x, y, z, u, v, person_id) are 3 heads per frame
    walking along x; the calibration is the cameras' own (``rig_from_cameras``).
    """
    import cv2

    from crowdheads.annotations import write_annotations
    from crowdheads.rig import rig_from_cameras, save_rig

    folder = Path(folder)
    cams = tiny_cameras(size)
    w, h = size
    rows = []
    for t in range(n_frames):
        for pid in range(3):
            rows.append((t, -1.5 + 1.5 * pid + 0.1 * (t % 20), 1.0 - pid, 1.6 + 0.1 * pid, pid))
    X = np.array([[r[1], r[2], r[3]] for r in rows])
    for cid, cam in cams.items():
        d = folder / cid
        d.mkdir(parents=True, exist_ok=True)
        uv = cam.project(X)
        for t in range(n_frames):
            img = np.zeros((h, w, 3), np.uint8)
            img[...] = (40 + (10 * t) % 200, 90, 140)
            for (u, v), r in zip(uv, rows):
                if r[0] == t:
                    cv2.circle(img, (int(round(u)), int(round(v))), 3, (255, 220, 0), -1)
            cv2.imwrite(str(d / f"f{t:04d}.png"), img[..., ::-1])
    ref = cams["center"]
    uv = ref.project(X)
    if annotations:
        import pandas as pd

        write_annotations(pd.DataFrame({"frame": [r[0] for r in rows], "x": X[:, 0], "y": X[:, 1],
                                        "z": X[:, 2], "u": uv[:, 0], "v": uv[:, 1],
                                        "person_id": [r[4] for r in rows]}),
                          folder / "annotations.csv")
    if calibration:
        save_rig(rig_from_cameras(cams, "center"), folder / "calibration.json")
    lines = ["[scene]", "version = 1", 'name = "tiny"', 'reference = "center"']
    if calibration:
        lines.append('calibration = "calibration.json"')
    if annotations:
        lines.append('annotations = "annotations.csv"')
    lines += ["", "[heightmap]", "bp_iterations = 3", ""]
    for cid, cam in cams.items():
        K = cam.K
        lines += ["[[camera]]", f'id = "{cid}"', f'frames = "{cid}"', f"fx = {K[0, 0]}",
                  f"fy = {K[1, 1]}", f"cx = {K[0, 2]}", f"cy = {K[1, 2]}"]
        if cid != "center":
            lines.append(f"baseline = {float(np.linalg.norm(cam.center - ref.center))}")
        lines.append("")
    p = folder / "scene.toml"
    p.write_text("\n".join(lines))
    return p
