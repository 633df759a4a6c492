"""Write a scene (a rendered synthetic one, or any scene with cameras and heads) in the WILDTRACK layout.

``crowdheads export-wildtrack SCENE_DIR -o DATASET`` writes::

    DATASET/Image_subsets/<camera>/<frame:08d>.png        the frames (copies, see below)
    DATASET/calibrations/intrinsic_zero/intr_<camera>.xml  camera_matrix, zero distortion
    DATASET/calibrations/extrinsic/extr_<camera>.xml       rvec (cv2.Rodrigues), tvec
    DATASET/annotations_positions/<frame:08d>.json        personID, positionID, views
    DATASET/crowdheads_export.json                         grid, unit, cameras, import command

* **Cameras** come from the scene's ``gt/cameras.json`` (a rendered scene) or, failing
  that, its ``calibration.json``; the calibration names are the camera ids, so the sorted
  pairing of the importer gives each folder its own calibration, and ``viewNum`` is the
  camera's position in natural sorted id order.
* **Frames are copied** (not linked): a dataset folder must survive being zipped, moved or
  shared, which symbolic links do not (``symlink=True`` links instead, for a quick local
  round trip).  Frames of a camera with lens distortion, and frames from videos, are
  decoded (undistorted by :mod:`crowdheads.frames`) and written as PNG, so the dataset's
  intrinsics are always the ``intrinsic_zero`` kind.
* **tvec** is written in centimetres (WILDTRACK's unit, ``unit="cm"``) or metres; the XML
  is the bare WILDTRACK variant (numbers inside ``<rvec>``/``<tvec>``) or ``opencv-matrix``
  nodes (``extrinsic_format="matrix"``).  Numbers are written with 17 significant digits,
  so the import gives back the cameras to ~1e-12.
* **Annotations.**  The heads table (``gt/heads.csv``: ``frame, person_id, x, y, z``; ``x, y``
  the head top, directly above the feet for an upright person, ``z`` its height) gives the
  feet ``(x, y, 0)``, quantised to the ``positionID`` grid.  The grid is WILDTRACK's
  layout with an origin chosen to cover the scene (whole metres, 1 m margin around every
  head; cell 0.025 m) unless given; people outside it are left out (and counted).  Per
  view, the box is the projection of a ``box_width`` (0.5 m) wide upright rectangle facing
  the camera from the feet to the head top, clipped to the image, or -1 when the rectangle
  is behind the camera or outside the image (field of view, as WILDTRACK's boxes; not
  occlusion).
"""

from __future__ import annotations

import math
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..camera import Camera
from ..errors import UserError
from ..io import atomic_write_bytes, atomic_write_json, atomic_write_text
from .wildtrack import EXPORT_INFO, Grid, natural_key

__all__ = ["ExportError", "ExportResult", "export_wildtrack", "intrinsics_xml", "extrinsics_xml",
           "person_boxes", "grid_for"]


class ExportError(UserError):
    """The scene cannot be exported (missing cameras or heads, bad option)."""


def _f(v: float) -> str:
    return repr(float(v))


def _matrix_node(name: str, a: np.ndarray) -> str:
    a = np.atleast_2d(np.asarray(a, dtype=np.float64))
    data = " ".join(_f(v) for v in a.ravel())
    return (f'<{name} type_id="opencv-matrix">\n  <rows>{a.shape[0]}</rows>\n  <cols>{a.shape[1]}'
            f'</cols>\n  <dt>d</dt>\n  <data>\n    {data}</data></{name}>\n')


def intrinsics_xml(K: np.ndarray, distortion=None) -> str:
    """OpenCV FileStorage XML text with ``camera_matrix`` (3, 3) and ``distortion_coefficients`` (1, 5)."""
    d = np.zeros(5) if distortion is None else np.asarray(distortion, dtype=np.float64).ravel()
    return ('<?xml version="1.0"?>\n<opencv_storage>\n' + _matrix_node("camera_matrix", K)
            + _matrix_node("distortion_coefficients", d.reshape(1, -1)) + "</opencv_storage>\n")


def extrinsics_xml(R: np.ndarray, t: np.ndarray, unit: str = "cm", variant: str = "bare") -> str:
    """Extrinsics XML text: ``rvec = Rodrigues(R)``, ``tvec = t`` in ``unit``.

    Parameters
    ----------
    R : (3, 3) rotation world to camera
    t : (3,) translation, metres
    unit : {"cm", "m"}
    variant : {"bare", "matrix"}
        Bare numbers inside the tags (WILDTRACK) or ``opencv-matrix`` (3, 1) nodes.
    """
    import cv2

    rvec, _ = cv2.Rodrigues(np.asarray(R, dtype=np.float64))
    tvec = np.asarray(t, dtype=np.float64).ravel() * (100.0 if unit == "cm" else 1.0)
    if variant == "bare":
        body = (f"<rvec>{' '.join(_f(v) for v in rvec.ravel())} </rvec>\n"
                f"<tvec>{' '.join(_f(v) for v in tvec)} </tvec>\n")
        return '<?xml version="1.0" encoding="UTF-8"?>\n<opencv_storage>\n' + body + "</opencv_storage>\n"
    if variant == "matrix":
        return ('<?xml version="1.0"?>\n<opencv_storage>\n' + _matrix_node("rvec", rvec.reshape(3, 1))
                + _matrix_node("tvec", tvec.reshape(3, 1)) + "</opencv_storage>\n")
    raise ExportError(f"--extrinsic-format: expected 'bare' or 'matrix', got {variant!r}")


def person_boxes(cam: Camera, feet_xy: np.ndarray, height: np.ndarray,
                 box_width: float = 0.5) -> np.ndarray:
    """Image boxes of upright people: the projected rectangle feet..head, ``box_width`` wide.

    Parameters
    ----------
    cam : Camera
        With ``width`` and ``height`` set.
    feet_xy : (N, 2) ground positions of the feet, metres.
    height : (N,) head-top heights, metres.
    box_width : float
        Width of the rectangle, metres (it faces the camera: its horizontal side is
        perpendicular to the ground direction from the camera centre to the person).

    Returns
    -------
    (N, 4) int64 array
        ``xmin, ymin, xmax, ymax`` clipped to the image, pixels; all ``-1`` when the
        rectangle is (partly) behind the camera or does not overlap the image.
    """
    feet_xy = np.atleast_2d(np.asarray(feet_xy, dtype=np.float64))
    n = feet_xy.shape[0]
    h = np.broadcast_to(np.asarray(height, dtype=np.float64), (n,))
    C = cam.center
    d = feet_xy - C[None, :2]
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    perp = np.column_stack([-d[:, 1], d[:, 0]]) / np.maximum(norm, 1e-9)
    half = 0.5 * float(box_width) * perp
    corners = []
    for side in (-1.0, 1.0):
        for z in (np.zeros(n), h):
            corners.append(np.column_stack([feet_xy + side * half, z]))
    P = np.stack(corners, axis=1).reshape(-1, 3)  # (N*4, 3)
    depth = cam.depth(P).reshape(n, 4)
    with np.errstate(divide="ignore", invalid="ignore"):
        px = cam.project(P).reshape(n, 4, 2)
    out = np.full((n, 4), -1, dtype=np.int64)
    W, H = cam.width, cam.height
    front = np.all(depth > 1e-6, axis=1)
    x0, y0 = px[..., 0].min(axis=1), px[..., 1].min(axis=1)
    x1, y1 = px[..., 0].max(axis=1), px[..., 1].max(axis=1)
    cx0, cy0 = np.clip(x0, 0, W - 1), np.clip(y0, 0, H - 1)
    cx1, cy1 = np.clip(x1, 0, W - 1), np.clip(y1, 0, H - 1)
    ok = front & (x1 >= 0) & (x0 <= W - 1) & (y1 >= 0) & (y0 <= H - 1)
    ok &= (np.round(cx1) > np.round(cx0)) & (np.round(cy1) > np.round(cy0))
    out[ok] = np.column_stack([np.round(cx0), np.round(cy0), np.round(cx1),
                               np.round(cy1)])[ok].astype(np.int64)
    return out


def grid_for(xy: np.ndarray, cell: float = 0.025, margin: float = 1.0) -> Grid:
    """A ``positionID`` grid covering ground points (N, 2): whole-metre origin, ``margin`` metres around."""
    xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
    if xy.size == 0:
        return Grid(0.0, 0.0, cell, 1000)
    ox = math.floor(xy[:, 0].min() - margin)
    oy = math.floor(xy[:, 1].min() - margin)
    width = int(math.ceil((xy[:, 0].max() + margin - ox) / cell)) + 1
    return Grid(float(ox), float(oy), float(cell), width)


@dataclass(frozen=True)
class ExportResult:
    """What :func:`export_wildtrack` wrote.

    Attributes
    ----------
    root : Path
    cameras : tuple of str
        Camera ids (= image folders = calibration names), natural order (= ``viewNum``).
    reference : str
    grid : Grid
    unit : str
    n_frames : int
    n_people : int
        Annotated (person, frame) entries written.
    n_outside : int
        Entries left out because their position is outside the grid.
    import_command : str
        The ``crowdheads import-wildtrack`` command that reads the dataset back.
    """

    root: Path
    cameras: tuple
    reference: str
    grid: Grid
    unit: str
    n_frames: int
    n_people: int
    n_outside: int
    import_command: str


def _scene_path(scene) -> Path:
    p = Path(scene)
    if p.is_dir():
        p = p / "scene.toml"
    if not p.is_file():
        raise ExportError(f"{p}: no scene file (give a scene file or a rendered scene folder "
                          f"holding scene.toml)")
    return p


def _load_cameras(scene, base: Path, cameras_json) -> dict:
    from ..rig import load_cameras_json, load_rig

    if cameras_json is not None:
        cams, _ = load_cameras_json(cameras_json)
        return cams
    gt = base / "gt" / "cameras.json"
    if gt.is_file():
        cams, _ = load_cameras_json(gt)
        return cams
    if scene.calibration is not None and Path(scene.calibration).is_file():
        rig = load_rig(scene.calibration)
        return {cid: g.camera for cid, g in rig.cameras.items()}
    raise ExportError(f"{base}: no cameras to export: expected gt/cameras.json (a rendered "
                      f"scene) or the scene's calibration file; give --cameras-json")


def _load_heads(scene, base: Path, heads) -> pd.DataFrame:
    from ..annotations import read_annotations

    path = Path(heads) if heads is not None else base / "gt" / "heads.csv"
    if heads is None and not path.is_file():
        if scene.annotations is not None and Path(scene.annotations).is_file():
            path = Path(scene.annotations)
        else:
            return pd.DataFrame({"frame": [], "x": [], "y": []})
    df = read_annotations(path)
    if "x" not in df.columns:
        raise ExportError(f"{path}: needs ground positions x, y (metres) to export annotations")
    return df[df["x"].notna()].reset_index(drop=True)


def export_wildtrack(scene, output, unit: str = "cm", grid: Grid | str | None = None,
                     extrinsic_format: str = "bare", symlink: bool = False,
                     box_width: float = 0.5, cameras_json=None, heads=None,
                     default_height: float = 1.7) -> ExportResult:
    """Write ``scene`` in the WILDTRACK layout (see the module docstring).

    Parameters
    ----------
    scene : path
        A scene file, or a rendered scene folder (with ``scene.toml``, ``gt/``).
    output : path
        Dataset folder to write (created; files in it are overwritten).
    unit : {"cm", "m"}
        Unit of the written ``tvec``.
    grid : Grid or str, optional
        ``positionID`` grid (default: :func:`grid_for` the annotated heads).
    extrinsic_format : {"bare", "matrix"}
    symlink : bool
        Link the frames instead of copying them.
    box_width : float
        Width of the annotation boxes, metres.
    cameras_json, heads : path, optional
        Override the cameras (``cameras.json`` format) and the heads table.
    default_height : float
        Head height for heads without ``z``, metres.

    Returns
    -------
    ExportResult
    """
    import cv2

    from ..config import load_scene
    from ..frames import FrameError, ImageSequence, open_frames

    if unit not in ("cm", "m"):
        raise ExportError(f"--unit: expected 'cm' or 'm', got {unit!r}")
    if extrinsic_format not in ("bare", "matrix"):
        raise ExportError(f"--extrinsic-format: expected 'bare' or 'matrix', got {extrinsic_format!r}")
    if not box_width > 0:
        raise ExportError(f"--box-width: expected a width > 0 metres, got {box_width}")
    spath = _scene_path(scene)
    sc = load_scene(spath, check_frames=False)
    base = spath.resolve().parent
    cams = _load_cameras(sc, base, cameras_json)
    ids = list(sc.camera_ids)
    for cid in ids:
        if cid not in cams:
            raise ExportError(f"camera {cid!r} of {spath} has no camera in the cameras file "
                              f"(cameras: {', '.join(cams)})")
    order = sorted(ids, key=natural_key)
    heads_df = _load_heads(sc, base, heads)
    if isinstance(grid, str):
        grid = Grid.parse(grid)
    if grid is None:
        grid = grid_for(heads_df[["x", "y"]].to_numpy() if len(heads_df) else np.zeros((0, 2)))

    root = Path(output)
    root.mkdir(parents=True, exist_ok=True)
    (root / "Image_subsets").mkdir(exist_ok=True)
    idir = root / "calibrations" / "intrinsic_zero"
    edir = root / "calibrations" / "extrinsic"
    adir = root / "annotations_positions"
    for d in (idir, edir, adir):
        d.mkdir(parents=True, exist_ok=True)

    # frames
    n_frames = None
    sizes = {}
    for spec in sc.cameras:
        try:
            src = open_frames(spec)
        except FrameError as e:
            raise ExportError(f"camera {spec.id!r}: {e}") from None
        try:
            n = len(src)
            if n_frames is not None and n != n_frames:
                raise ExportError(f"camera {spec.id!r} has {n} frames, another camera {n_frames}")
            n_frames = n
            sizes[spec.id] = src.size
            out = root / "Image_subsets" / spec.id
            out.mkdir(parents=True, exist_ok=True)
            copy_files = isinstance(src, ImageSequence) and not src.undistorts
            for i in range(n):
                if copy_files:
                    f = src.paths[i]
                    dst = out / f"{i:08d}{f.suffix.lower()}"
                    if dst.exists() or dst.is_symlink():
                        dst.unlink()
                    if symlink:
                        os.symlink(f.resolve(), dst)
                    else:
                        shutil.copyfile(f, dst)
                else:
                    rgb = src.read(i)
                    ok, buf = cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]))
                    if not ok:  # pragma: no cover
                        raise ExportError(f"camera {spec.id!r}: cannot encode frame {i}")
                    atomic_write_bytes(out / f"{i:08d}.png", buf.tobytes())
        finally:
            src.close()

    # calibration
    cam_objs = {}
    for cid in ids:
        c = cams[cid]
        w, h = sizes[cid]
        if (c.width, c.height) not in ((0, 0), (w, h)):
            raise ExportError(f"camera {cid!r}: the cameras file says {c.width}x{c.height} but "
                              f"the frames are {w}x{h} (mismatched sizes)")
        cam_objs[cid] = Camera(c.K, c.R, c.t, w, h, cid)
        atomic_write_text(idir / f"intr_{cid}.xml", intrinsics_xml(c.K))
        atomic_write_text(edir / f"extr_{cid}.xml", extrinsics_xml(c.R, c.t, unit, extrinsic_format))

    # annotations
    n_people = n_outside = 0
    heads_df = heads_df[heads_df["frame"] < (n_frames or 0)]
    zcol = heads_df["z"] if "z" in heads_df.columns else pd.Series(np.nan, index=heads_df.index)
    pid_col = heads_df["person_id"] if "person_id" in heads_df.columns else None
    for i in range(n_frames or 0):
        rows = heads_df[heads_df["frame"] == i]
        people = []
        if len(rows):
            xy = rows[["x", "y"]].to_numpy(dtype=np.float64)
            z = zcol.loc[rows.index].to_numpy(dtype=np.float64)
            z = np.where(np.isfinite(z), z, default_height)
            pos = grid.position_id(xy)
            n_outside += int((pos < 0).sum())
            boxes = {cid: person_boxes(cam_objs[cid], xy, z, box_width) for cid in order}
            pids = (pid_col.loc[rows.index].to_numpy() if pid_col is not None
                    else np.arange(len(rows)))
            for k in range(len(rows)):
                if pos[k] < 0:
                    continue
                views = []
                for vn, cid in enumerate(order):
                    b = boxes[cid][k]
                    views.append({"viewNum": vn, "xmin": int(b[0]), "ymin": int(b[1]),
                                  "xmax": int(b[2]), "ymax": int(b[3])})
                pid = pids[k]
                people.append({"personID": int(pid) if pd.notna(pid) else k,
                               "positionID": int(pos[k]), "views": views})
        n_people += len(people)
        atomic_write_json(adir / f"{i:08d}.json", people)

    cmd = (f"crowdheads import-wildtrack {root} --cameras {','.join(ids)} --reference "
           f"{sc.reference} --unit {unit} --grid={grid} -o scene.toml")
    atomic_write_json(root / EXPORT_INFO, {
        "format": "crowdheads-wildtrack-export", "version": 1, "source": str(spath.resolve()),
        "cameras": ids, "reference": sc.reference, "view_order": order, "unit": unit,
        "grid": str(grid), "extrinsic_format": extrinsic_format, "box_width": float(box_width),
        "frames": int(n_frames or 0), "annotated": n_people, "outside_grid": n_outside,
        "frames_copied": not symlink, "import_command": cmd})
    return ExportResult(root, tuple(order), sc.reference, grid, unit, int(n_frames or 0),
                        n_people, n_outside, cmd)
