r"""Import a WILDTRACK-layout dataset: known cameras, frames in place, ground annotations.

``crowdheads import-wildtrack DATASET --cameras C1,C2,C3 --reference C2 -o scene.toml``
writes a scene file (the format of ``sample_configs/real_rig_template.toml``), a
``calibration.json`` made from the dataset's cameras (``source = "known"``) and an
annotations CSV (``frame, person_id, x, y``, ground metres), next to the scene file.
The frames are *not* copied: each ``[[camera]].frames`` points at the dataset's
``Image_subsets/<camera>`` folder (relative to the scene file).

The layout
----------
::

    DATASET/Image_subsets/<camera>/<frame>.png|jpg        frames, same names in all cameras
    DATASET/calibrations/intrinsic_zero/intr_<name>.xml   camera_matrix, distortion_coefficients
           (or intrinsic/ or intrinsic_original/)          (OpenCV FileStorage)
    DATASET/calibrations/extrinsic/extr_<name>.xml        rvec, tvec (world to camera)
    DATASET/annotations_positions/<frame>.json            people: personID, positionID, views

* **Intrinsics** are read with ``cv2.FileStorage``.  ``intrinsic_zero`` (for images that
  are already undistorted, zero distortion) is preferred, then ``intrinsic``, then
  ``intrinsic_original`` (``--intrinsics NAME`` picks one).  A non-zero distortion goes
  into the scene file, and :mod:`crowdheads.frames` undistorts each frame on load with the
  same ``K``, so the rest of the pipeline sees a pinhole camera.
* **Extrinsics** exist in two variants in the wild: ``<rvec type_id="opencv-matrix">``
  nodes (rows, cols, dt, data), or bare space-separated numbers inside ``<rvec>`` and
  ``<tvec>`` (WILDTRACK's own files, which ``cv2.FileStorage`` does not read); both are
  parsed here with :mod:`xml.etree.ElementTree` (YAML FileStorage files fall back to
  ``cv2.FileStorage``).  ``R = Rodrigues(rvec)``; ``tvec`` is in centimetres (WILDTRACK,
  ``--unit cm``, the default) or metres (``--unit m``), converted to metres.
* **Camera names.**  The calibration ``<name>``\ s need not be the image folder names
  (WILDTRACK pairs C1..C7 with CVLab1..4, IDIAP1..3): both lists are put in natural sorted
  order and paired one to one.  That order is also the order of ``viewNum`` in the
  annotations: view ``k`` is the ``k``-th image folder.  ``--calibration-names`` overrides
  the pairing (see :func:`pair_calibration_names`).  Camera ids of the scene are the image
  folder names.
* **Annotations.**  ``positionID`` indexes a ground grid (:class:`Grid`):
  ``x = origin_x + cell * (id mod width)``, ``y = origin_y + cell * (id div width)``;
  WILDTRACK: origin (-3.0, -9.0) m, cell 0.025 m, width 480 (the default); datasets made
  like MultiviewX: origin (0, 0), width 1000 (``--grid 0,0,0.025,1000``).  An annotation
  file numbered ``n`` belongs to the image whose number is ``n + annotation_offset``; the
  CSV's ``frame`` is that image's index in the camera's (natural-order) frame list, as the
  scene's frame indices count.  A view's box is "not visible" when it is ``-1``.
* **Laser baselines** of the scene file are the distances between the calibrated camera
  centres (metres).

Frame orientation (left-handed worlds, people behind cameras)
-------------------------------------------------------------
Datasets made in game engines may have a left-handed world, a world with z down, or
extrinsics that put the annotated people at negative depth.  The annotations say where the
truth is: an annotated person is in front of the cameras whose box says it is visible,
projects inside those views, and its head (1.7 m up) projects above its feet.
:func:`detect_frame_fix` tries every candidate fix -- the dataset's world point of a grid
position is ``X_D = S X_G`` with ``S = diag(+-1, +-1, +-1)`` (axis flips), and the depth
sign ``c = +-1`` (``x ~ K (R X + t)`` and ``K (-R X - t)`` are the same pixel) -- and keeps
the one under which most observations pass those tests, breaking near-ties by the median
distance of the projected feet to the boxes' bottom centres.  The fixed cameras are
``R' = c R_D T``, ``t' = c t_D`` with ``T = diag(F S)``; ``F = diag(1, -1, 1)`` is applied
to the annotation grid (``y -> -y``) only when the grid with z up is a left-handed frame
for these cameras (``c det S = -1``), so the result is always a proper rotation, world z
up, ground z = 0, people in front of the cameras.  What was done is said in the import
summary and stored in ``calibration.json``'s ``diagnostics.import``; an import whose best
orientation still fails for most people is refused (wrong ``--unit``, ``--grid``,
``--calibration-names`` or ``--annotation-offset``), never written.  Without
annotations, only the camera heights (above the ground) and the depth sign are checked.

Benchmark protocol
------------------
``crowdheads evaluate`` on an imported scene matches detections to the annotations one to
one (Hungarian) within 0.5 m on the ground plane and reports precision, recall, MODA, MODP,
counting only the annotated people inside the ground area seen by all chosen cameras (the
count of ignored ones is shown).  WILDTRACK's positions are *feet*; crowdheads' detections
are *heads projected vertically to the ground*.  For an upright person the two coincide up
to the body's lean and gait: the head of a walking person is within its body footprint
above the feet, typically 0.1-0.3 m from the mid-point of the feet (stride half-length and
forward lean), and the annotation itself is quantised to the grid (2.5 cm) and placed by
hand.  The 0.5 m radius -- WILDTRACK's own, about a shoulder width, the distance below
which two people cannot stand -- absorbs this offset while still never matching a
detection to a neighbour instead of the right person.  So the numbers are comparable to
published WILDTRACK ground-plane results, which use the same radius and region rule.

Examples
--------
>>> g = Grid.parse("-3.0,-9.0,0.025,480")
>>> g.position(np.array([0, 481]))
array([[-3.   , -9.   ],
       [-2.975, -8.975]])
>>> g.position_id(np.array([[-2.975, -8.975]]))
array([481])
"""

from __future__ import annotations

import json
import math
import os
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ..camera import Camera
from ..errors import UserError
from ..io import atomic_write_text

__all__ = ["WildtrackError", "Grid", "DEFAULT_GRID", "HEAD_HEIGHT", "natural_key",
           "read_intrinsics", "read_extrinsics", "read_xml_vector", "DatasetLayout",
           "scan_dataset", "pair_calibration_names", "read_annotation_files", "FrameFix",
           "score_frame_fixes", "detect_frame_fix", "ImportResult", "import_wildtrack",
           "scene_toml", "EXPORT_INFO"]

#: height of the "head" test point above an annotated ground position, metres
HEAD_HEIGHT = 1.7
#: file the exporter writes in a dataset it made (grid, unit); read as defaults on import
EXPORT_INFO = "crowdheads_export.json"
_INTRINSIC_DIRS = ("intrinsic_zero", "intrinsic", "intrinsic_original")


class WildtrackError(UserError):
    """A WILDTRACK-layout dataset is incomplete or inconsistent (names file and field)."""


# --------------------------------------------------------------------------- grid

@dataclass(frozen=True)
class Grid:
    """The ground grid of ``positionID``: ``x = ox + cell (id mod width)``, ``y = oy + cell (id div width)``.

    Attributes
    ----------
    origin_x, origin_y : float
        Ground position of ``positionID = 0``, metres.
    cell : float
        Grid step, metres.
    width : int
        Cells per row (x direction).
    """

    origin_x: float
    origin_y: float
    cell: float
    width: int

    def __post_init__(self):
        if not (math.isfinite(self.origin_x) and math.isfinite(self.origin_y)):
            raise WildtrackError(f"--grid: origin must be finite, got ({self.origin_x}, {self.origin_y})")
        if not (math.isfinite(self.cell) and self.cell > 0):
            raise WildtrackError(f"--grid: CELL must be a number > 0 (metres), got {self.cell}")
        if int(self.width) != self.width or self.width < 1:
            raise WildtrackError(f"--grid: WIDTH must be an integer >= 1 (cells), got {self.width}")
        object.__setattr__(self, "width", int(self.width))

    @classmethod
    def parse(cls, text: str) -> Grid:
        """``"ORIGIN_X,ORIGIN_Y,CELL,WIDTH"`` (metres, metres, metres, cells)."""
        parts = [p.strip() for p in str(text).split(",")]
        if len(parts) != 4:
            raise WildtrackError(f"--grid: expected ORIGIN_X,ORIGIN_Y,CELL,WIDTH (e.g. "
                                 f"-3.0,-9.0,0.025,480), got {text!r}")
        try:
            ox, oy, cell = (float(p) for p in parts[:3])
            w = float(parts[3])
        except ValueError:
            raise WildtrackError(f"--grid: expected four numbers ORIGIN_X,ORIGIN_Y,CELL,WIDTH, "
                                 f"got {text!r}") from None
        return cls(ox, oy, cell, w)

    def position(self, position_id) -> np.ndarray:
        """Ground positions (N, 2), metres, of grid ids (N,)."""
        pid = np.asarray(position_id, dtype=np.int64).ravel()
        return np.column_stack([self.origin_x + self.cell * (pid % self.width),
                                self.origin_y + self.cell * (pid // self.width)]).astype(np.float64)

    def position_id(self, xy) -> np.ndarray:
        """Grid ids (N,) of the cells nearest to ground points (N, 2); -1 outside the grid."""
        xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        i = np.round((xy[:, 0] - self.origin_x) / self.cell).astype(np.int64)
        j = np.round((xy[:, 1] - self.origin_y) / self.cell).astype(np.int64)
        ok = (i >= 0) & (i < self.width) & (j >= 0)
        return np.where(ok, j * self.width + i, -1)

    def __str__(self) -> str:
        return f"{float(self.origin_x)!r},{float(self.origin_y)!r},{float(self.cell)!r},{self.width}"


DEFAULT_GRID = Grid(-3.0, -9.0, 0.025, 480)


def natural_key(s: str):
    """Sort key: digit runs compare as numbers, text case-insensitively (``C2 < C10``)."""
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", str(s))] + [str(s)]


# --------------------------------------------------------------------------- XML files

def read_intrinsics(path) -> tuple[np.ndarray, np.ndarray]:
    """Read ``camera_matrix`` and ``distortion_coefficients`` of an OpenCV FileStorage file.

    Returns
    -------
    K : (3, 3) float64, pixels
    dist : (5,) float64, k1 k2 p1 p2 k3

    Raises
    ------
    WildtrackError
        Missing file or node, not a 3x3 matrix, or a distortion model with more than five
        non-zero coefficients.
    """
    import cv2

    path = Path(path)
    if not path.is_file():
        raise WildtrackError(f"intrinsics file {path} does not exist")
    old = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
        if not fs.isOpened():
            raise WildtrackError(f"{path}: cannot open as an OpenCV FileStorage file")
        mats = {}
        for name in ("camera_matrix", "distortion_coefficients"):
            node = fs.getNode(name)
            mats[name] = None if node.isNone() else node.mat()
        fs.release()
    except WildtrackError:
        raise
    except Exception as e:  # cv2.error from the parser
        msg = str(e).strip().splitlines()[-1] if str(e).strip() else type(e).__name__
        raise WildtrackError(f"{path}: cannot parse as an OpenCV FileStorage file: {msg}") from None
    finally:
        cv2.utils.logging.setLogLevel(old)
    K = mats["camera_matrix"]
    if K is None or K.shape != (3, 3):
        raise WildtrackError(f"{path}: node camera_matrix: expected a 3x3 opencv-matrix, got "
                             f"{'nothing' if K is None else 'shape ' + str(K.shape)}")
    K = K.astype(np.float64)
    if not np.all(np.isfinite(K)) or not (K[0, 0] > 0 and K[1, 1] > 0) or \
            not np.allclose(K[2], [0, 0, 1]) or K[1, 0] != 0:
        raise WildtrackError(f"{path}: camera_matrix: expected [[fx, s, cx], [0, fy, cy], "
                             f"[0, 0, 1]] with fx, fy > 0, got {K.tolist()}")
    d = mats["distortion_coefficients"]
    if d is None:
        d5 = np.zeros(5)
    else:
        d = d.astype(np.float64).ravel()
        if d.size < 4 or (d.size > 5 and np.any(d[5:] != 0)) or not np.all(np.isfinite(d)):
            raise WildtrackError(f"{path}: distortion_coefficients: expected 4 or 5 finite "
                                 f"numbers k1 k2 p1 p2 [k3] (higher-order models are not "
                                 f"supported), got {d.tolist()}")
        d5 = np.zeros(5)
        d5[:min(5, d.size)] = d[:5]
    return K, d5


def _numbers(text: str | None, path, tag) -> np.ndarray:
    try:
        return np.array([float(v) for v in (text or "").split()], dtype=np.float64)
    except ValueError:
        raise WildtrackError(f"{path}: <{tag}>: expected space-separated numbers, got "
                             f"{(text or '').strip()[:60]!r}") from None


def read_xml_vector(path, tag: str) -> np.ndarray:
    """The numbers of node ``tag`` of an extrinsics file, as a flat float64 array.

    Both variants: an ``opencv-matrix`` node (``<rows>``, ``<cols>``, ``<data>``) or bare
    space-separated numbers inside ``<tag>...</tag>``.  YAML FileStorage files are read with
    ``cv2.FileStorage``.
    """
    path = Path(path)
    if not path.is_file():
        raise WildtrackError(f"extrinsics file {path} does not exist")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        text = path.read_text(errors="replace").lstrip()
        if text.startswith("%YAML") or text.startswith("---"):
            return _read_fs_vector(path, tag)
        raise WildtrackError(f"{path}: not valid XML ({e})") from None
    node = root if root.tag == tag else root.find(tag)
    if node is None:
        node = root.find(f".//{tag}")
    if node is None:
        found = ", ".join(c.tag for c in root) or "none"
        raise WildtrackError(f"{path}: no <{tag}> node (expected <rvec> and <tvec>; found: {found})")
    data = node.find("data")
    if data is not None:  # opencv-matrix
        vals = _numbers(data.text, path, f"{tag}/data")
        rows, cols = node.findtext("rows"), node.findtext("cols")
        try:
            n = int(rows) * int(cols) if rows is not None and cols is not None else vals.size
        except ValueError:
            raise WildtrackError(f"{path}: <{tag}>: rows/cols are not integers") from None
        if n != vals.size:
            raise WildtrackError(f"{path}: <{tag}>: rows x cols = {n} but <data> holds "
                                 f"{vals.size} numbers")
        return vals
    return _numbers(node.text, path, tag)


def _read_fs_vector(path: Path, tag: str) -> np.ndarray:
    import cv2

    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
        node = fs.getNode(tag)
        m = None if node.isNone() else node.mat()
        if m is None and not node.isNone() and node.isSeq():
            m = np.array([node.at(i).real() for i in range(node.size())])
        fs.release()
    except Exception as e:
        raise WildtrackError(f"{path}: cannot parse as an OpenCV FileStorage file: {e}") from None
    if m is None:
        raise WildtrackError(f"{path}: no node {tag!r} (expected rvec and tvec)")
    return np.asarray(m, dtype=np.float64).ravel()


def read_extrinsics(path, unit: str = "cm") -> tuple[np.ndarray, np.ndarray]:
    """World-to-camera rotation and translation from an ``extr_<name>.xml`` file.

    Parameters
    ----------
    path : path
    unit : {"cm", "m"}
        Unit of ``tvec`` in the file.

    Returns
    -------
    R : (3, 3) float64, ``cv2.Rodrigues(rvec)``
    t : (3,) float64, metres
    """
    import cv2

    if unit not in ("cm", "m"):
        raise WildtrackError(f"--unit: expected 'cm' or 'm', got {unit!r}")
    rvec = read_xml_vector(path, "rvec")
    tvec = read_xml_vector(path, "tvec")
    for name, v in (("rvec", rvec), ("tvec", tvec)):
        if v.size != 3 or not np.all(np.isfinite(v)):
            raise WildtrackError(f"{path}: <{name}>: expected 3 finite numbers, got {v.tolist()}")
    R, _ = cv2.Rodrigues(rvec.reshape(3, 1))
    return R.astype(np.float64), tvec * (0.01 if unit == "cm" else 1.0)


# --------------------------------------------------------------------------- layout

@dataclass(frozen=True)
class DatasetLayout:
    """The files of a WILDTRACK-layout dataset (see :func:`scan_dataset`).

    Attributes
    ----------
    root : Path
    image_dirs : dict of str -> Path
        Image folder name -> folder, natural order (= ``viewNum`` order).
    intrinsic_dir, extrinsic_dir : Path
    calibration_names : tuple of str
        Names ``<name>`` of ``extr_<name>.xml``, natural order.
    annotations_dir : Path or None
    """

    root: Path
    image_dirs: dict
    intrinsic_dir: Path
    extrinsic_dir: Path
    calibration_names: tuple
    annotations_dir: Path | None

    @property
    def image_names(self) -> list[str]:
        return list(self.image_dirs)

    def intrinsic_file(self, name: str) -> Path:
        return self.intrinsic_dir / f"intr_{name}.xml"

    def extrinsic_file(self, name: str) -> Path:
        return self.extrinsic_dir / f"extr_{name}.xml"


def scan_dataset(root, intrinsics: str | None = None) -> DatasetLayout:
    """Find the folders and calibration files of a WILDTRACK-layout dataset.

    Parameters
    ----------
    root : path
        The dataset folder (holds ``Image_subsets`` and ``calibrations``).
    intrinsics : str, optional
        Name of the intrinsics folder under ``calibrations`` (default: the first of
        ``intrinsic_zero``, ``intrinsic``, ``intrinsic_original`` that exists).
    """
    root = Path(root)
    if not root.is_dir():
        raise WildtrackError(f"dataset folder {root} does not exist")
    img = root / "Image_subsets"
    if not img.is_dir():
        raise WildtrackError(f"{root}: no folder Image_subsets (expected "
                             f"Image_subsets/<camera>/<frame>.png, the WILDTRACK layout)")
    dirs = sorted((p for p in img.iterdir() if p.is_dir()), key=lambda p: natural_key(p.name))
    if not dirs:
        raise WildtrackError(f"{img}: no camera folders (expected Image_subsets/<camera>/)")
    cal = root / "calibrations"
    if intrinsics is not None:
        idir = cal / intrinsics
        if not idir.is_dir():
            have = sorted(p.name for p in cal.iterdir() if p.is_dir()) if cal.is_dir() else []
            raise WildtrackError(f"--intrinsics: folder {idir} does not exist (found: "
                                 f"{', '.join(have) or 'none'})")
    else:
        idir = next((cal / n for n in _INTRINSIC_DIRS if (cal / n).is_dir()), None)
        if idir is None:
            raise WildtrackError(f"{cal}: no intrinsics folder (expected one of "
                                 f"{', '.join(_INTRINSIC_DIRS)} with intr_<name>.xml files)")
    edir = cal / "extrinsic"
    if not edir.is_dir():
        raise WildtrackError(f"{cal}: no folder extrinsic (expected extrinsic/extr_<name>.xml)")
    names = sorted((p.name[len("extr_"):-len(".xml")] for p in edir.iterdir()
                    if p.name.startswith("extr_") and p.name.endswith(".xml")), key=natural_key)
    if not names:
        raise WildtrackError(f"{edir}: no extr_<name>.xml files")
    ann = root / "annotations_positions"
    return DatasetLayout(root, {p.name: p for p in dirs}, idir, edir, tuple(names),
                         ann if ann.is_dir() else None)


def _split_list(text) -> list[str]:
    if text is None:
        return []
    if isinstance(text, str):
        return [s.strip() for s in text.split(",") if s.strip()]
    return [str(s) for s in text]


def pair_calibration_names(image_names, calibration_names, explicit=None,
                           cameras=None) -> dict:
    """Pair image folder names with calibration names.

    Parameters
    ----------
    image_names : list of str
        Image folders, natural order.
    calibration_names : list of str
        Names found in ``calibrations/extrinsic`` (natural order).
    explicit : str or list of str, optional
        ``--calibration-names``: either ``FOLDER=NAME`` pairs, or a plain list of names
        paired with ``cameras`` (the ``--cameras`` order) when it has as many entries, else
        with all image folders in natural order.
    cameras : list of str, optional
        The chosen cameras.

    Returns
    -------
    dict of str -> str
        Image folder -> calibration name (only the folders that get one).
    """
    image_names = list(image_names)
    calibration_names = list(calibration_names)
    items = _split_list(explicit)
    if not items:
        if len(image_names) != len(calibration_names):
            raise WildtrackError(
                f"the dataset has {len(image_names)} image folders ({', '.join(image_names)}) "
                f"but {len(calibration_names)} calibrations ({', '.join(calibration_names)}); "
                f"they pair up in sorted order only when the counts agree: give "
                f"--calibration-names FOLDER=NAME,...")
        return dict(zip(image_names, calibration_names))
    if all("=" in s for s in items):
        pairs = dict(tuple(p.strip() for p in s.split("=", 1)) for s in items)
    elif any("=" in s for s in items):
        raise WildtrackError(f"--calibration-names: mix of FOLDER=NAME pairs and plain names: "
                             f"{','.join(items)}")
    else:
        cams = list(cameras or [])
        if cams and len(items) == len(cams):
            pairs = dict(zip(cams, items))
        elif len(items) == len(image_names):
            pairs = dict(zip(image_names, items))
        else:
            raise WildtrackError(
                f"--calibration-names: {len(items)} names given, expected one per chosen "
                f"camera ({len(cams)}) or one per image folder ({len(image_names)}: "
                f"{', '.join(image_names)})")
    for folder, name in pairs.items():
        if folder not in image_names:
            raise WildtrackError(f"--calibration-names: {folder!r} is not an image folder of the "
                                 f"dataset (folders: {', '.join(image_names)})")
        if name not in calibration_names:
            raise WildtrackError(f"--calibration-names: no calibration {name!r} (found extr_<name>"
                                 f".xml for: {', '.join(calibration_names)})")
    return pairs


# --------------------------------------------------------------------------- annotations

def read_annotation_files(folder, n_views: int) -> tuple[pd.DataFrame, np.ndarray]:
    """Read every ``<number>.json`` of ``annotations_positions``.

    Parameters
    ----------
    folder : path
    n_views : int
        Number of views (image folders); a ``viewNum`` outside ``0..n_views-1`` is ignored.

    Returns
    -------
    table : DataFrame
        Columns ``number`` (annotation file number), ``person_id``, ``position_id`` (one
        row per annotated person per file, files in numeric order).
    boxes : (N, n_views, 4) float64
        ``xmin, ymin, xmax, ymax`` per view, pixels; NaN where the view does not see the
        person (``-1`` in the file).
    """
    folder = Path(folder)
    files = [p for p in folder.iterdir() if p.suffix.lower() == ".json" and p.is_file()]
    numbered = []
    for p in files:
        try:
            numbered.append((int(p.stem), p))
        except ValueError:
            raise WildtrackError(f"{p}: annotation file names must be frame numbers "
                                 f"(e.g. 00000000.json)") from None
    numbered.sort()
    numbers, pids, posids, boxes = [], [], [], []
    for n, p in numbered:
        try:
            people = json.loads(p.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise WildtrackError(f"{p}: cannot read the annotations ({e})") from None
        if not isinstance(people, list):
            raise WildtrackError(f"{p}: expected a JSON list of people (personID, positionID, views)")
        for k, person in enumerate(people):
            try:
                pid = int(person["personID"])
                pos = int(person["positionID"])
                views = person.get("views", [])
                b = np.full((n_views, 4), np.nan)
                for v in views:
                    vn = int(v["viewNum"])
                    box = [float(v[c]) for c in ("xmin", "ymin", "xmax", "ymax")]
                    if not 0 <= vn < n_views:
                        continue
                    if all(c == -1 for c in box) or box[2] <= box[0] or box[3] <= box[1]:
                        continue
                    b[vn] = box
            except (KeyError, TypeError, ValueError) as e:
                raise WildtrackError(f"{p}: person {k}: expected personID, positionID and views "
                                     f"with viewNum, xmin, ymin, xmax, ymax ({type(e).__name__}: "
                                     f"{e})") from None
            numbers.append(n)
            pids.append(pid)
            posids.append(pos)
            boxes.append(b)
    table = pd.DataFrame({"number": np.array(numbers, dtype=np.int64),
                          "person_id": np.array(pids, dtype=np.int64),
                          "position_id": np.array(posids, dtype=np.int64)})
    return table, (np.array(boxes) if boxes else np.zeros((0, n_views, 4)))


# --------------------------------------------------------------------------- frame fix

_FLIP_Y = np.array([1, -1, 1])


@dataclass(frozen=True)
class FrameFix:
    """A change of world frame that makes a dataset right-handed, z up, people in front.

    ``X_D = S X_G`` (dataset world from the annotation grid frame), depth sign ``c``,
    ``X_P = F X_G`` (project world).  Cameras: ``R' = c R_D T``, ``t' = c t_D`` with
    ``T = diag(F S)``; annotations ``(x, y) -> (F_x x, F_y y)``.

    Attributes
    ----------
    c : int
    S, F : (3,) int arrays (diagonals)
    score : float
        Fraction of the checked (person, view) observations that pass (in front, inside,
        head above feet); NaN when not checked from annotations.
    bbox_error : float
        Median distance of projected feet to the boxes' bottom centres, in box heights.
    size_ratio : float
        Median ratio of the projected person height (feet to head, pixels) to the box
        height: about 1 when the unit of ``tvec`` is right, 100 times off when it is not.
    n_checked : int
        Observations checked.
    method : str
        ``"annotations"``, ``"cameras"`` (no annotations: heights and depth sign only).
    """

    c: int = 1
    S: tuple = (1, 1, 1)
    F: tuple = (1, 1, 1)
    score: float = float("nan")
    bbox_error: float = float("nan")
    size_ratio: float = float("nan")
    n_checked: int = 0
    method: str = "annotations"

    @property
    def T(self) -> np.ndarray:
        """Diagonal (3,) of the dataset-world to project-world change ``X_P = T X_D``."""
        return np.asarray(self.F) * np.asarray(self.S)

    @property
    def is_identity(self) -> bool:
        return self.c == 1 and all(s == 1 for s in self.S) and all(f == 1 for f in self.F)

    def camera(self, cam: Camera) -> Camera:
        """The dataset camera ``cam`` expressed in the project world frame."""
        R = self.c * cam.R * self.T[None, :]
        return Camera(cam.K, R, self.c * cam.t, cam.width, cam.height, cam.id)

    def ground(self, xy) -> np.ndarray:
        """Annotation grid positions (N, 2) in the project world frame (N, 2)."""
        return np.atleast_2d(np.asarray(xy, dtype=np.float64)) * np.asarray(self.F[:2])[None, :]

    def describe(self) -> list[str]:
        """What was found and done, one sentence per item (empty if nothing was changed)."""
        if self.is_identity:
            return []
        out = []
        if self.S[2] == -1:
            out.append("the calibration's world z axis points down (heads projected below feet)")
        if self.c == -1:
            out.append("the extrinsics put the annotated people behind the cameras (negative depth)")
        if self.S[0] == -1 or self.S[1] == -1:
            ax = " and ".join(a for a, s in zip("xy", self.S[:2]) if s == -1)
            out.append(f"the annotation grid's {ax} axis is mirrored relative to the calibration")
        if self.F[1] == -1:
            out.append("the annotation grid with z up is a left-handed frame for these cameras")
        T = self.T
        if np.any(T != 1):
            axes = ", ".join(f"{'-' if s < 0 else ''}{a}" for a, s in zip("xyz", T))
            out.append(f"converted the cameras' world (x, y, z) -> ({axes})")
        if self.c == -1:
            out.append("negated R and t of every camera (same pixels, positive depth)")
        if self.F[1] == -1:
            out.append("converted the annotations (x, y) -> (x, -y) to a right-handed frame")
        return out


def _hypotheses():
    out = []
    for c in (1, -1):
        for flips in ((1, 1, 1), (1, 1, -1), (1, -1, 1), (-1, 1, 1), (-1, -1, 1), (1, -1, -1),
                      (-1, 1, -1), (-1, -1, -1)):
            det = flips[0] * flips[1] * flips[2]
            F = (1, 1, 1) if c * det == 1 else tuple(int(v) for v in _FLIP_Y)
            out.append((c, flips, F))
    return out


def score_frame_fixes(cameras: dict, ground_xy: np.ndarray, boxes: dict,
                      head_height: float = HEAD_HEIGHT, margin: float = 0.1) -> list[FrameFix]:
    """Score every candidate frame fix against the annotations.

    Parameters
    ----------
    cameras : dict of str -> Camera
        Cameras as the dataset gives them (dataset world frame; ``width``/``height`` set).
    ground_xy : (N, 2) array
        Annotated ground positions in the grid frame, metres.
    boxes : dict of str -> (N, 4) array
        Per camera, each person's box ``xmin, ymin, xmax, ymax`` (NaN: not visible).
    head_height : float
        Height of the head test point, metres.
    margin : float
        A point is "inside" a view if it is within ``margin`` image sizes of it.

    Returns
    -------
    list of FrameFix
        In candidate order (identity first), each with its ``score`` and ``bbox_error``.
    """
    ground_xy = np.atleast_2d(np.asarray(ground_xy, dtype=np.float64))
    n = ground_xy.shape[0]
    feet = np.column_stack([ground_xy, np.zeros(n)])
    head = np.column_stack([ground_xy, np.full(n, float(head_height))])
    out = []
    for c, S, F in _hypotheses():
        s = np.asarray(S, dtype=np.float64)
        ok_all, err_all, size_all = [], [], []
        for cid, cam in cameras.items():
            b = boxes[cid]
            vis = np.all(np.isfinite(b), axis=1)
            if not vis.any():
                continue
            Xf, Xh = feet[vis] * s, head[vis] * s
            cf = Xf @ cam.R.T + cam.t
            ch = Xh @ cam.R.T + cam.t
            df, dh = c * cf[:, 2], c * ch[:, 2]
            with np.errstate(divide="ignore", invalid="ignore"):
                pf = (cf @ cam.K.T)
                ph = (ch @ cam.K.T)
                pf = pf[:, :2] / pf[:, 2:3]
                ph = ph[:, :2] / ph[:, 2:3]
            W = cam.width or 2 * cam.K[0, 2]
            H = cam.height or 2 * cam.K[1, 2]

            def inside(p):
                return ((p[:, 0] >= -margin * W) & (p[:, 0] <= (1 + margin) * W)
                        & (p[:, 1] >= -margin * H) & (p[:, 1] <= (1 + margin) * H))

            front = (df > 0) & (dh > 0)
            ok = front & (inside(pf) | inside(ph)) & (ph[:, 1] < pf[:, 1])
            bb = b[vis]
            bottom = np.column_stack([(bb[:, 0] + bb[:, 2]) / 2, bb[:, 3]])
            hgt = np.maximum(bb[:, 3] - bb[:, 1], 1.0)
            err = np.where(front, np.linalg.norm(pf - bottom, axis=1) / hgt, np.inf)
            size = np.linalg.norm(ph - pf, axis=1) / hgt
            ok_all.append(ok)
            err_all.append(np.where(np.isnan(err), np.inf, err))
            size_all.append(size[front & np.isfinite(size)])
        if ok_all:
            ok = np.concatenate(ok_all)
            err = np.concatenate(err_all)
            size = np.concatenate(size_all)
            out.append(FrameFix(c, S, F, float(ok.mean()), float(np.median(err)),
                                float(np.median(size)) if size.size else float("nan"),
                                int(ok.size)))
        else:
            out.append(FrameFix(c, S, F))
    return out


def _camera_only_fix(cameras: dict) -> FrameFix:
    """Without annotations: camera centres above the ground, image-bottom ground in front."""
    best, best_score = None, -1.0
    for c, S, F in _hypotheses():
        if S[0] != 1 or S[1] != 1:  # x/y mirrors cannot be seen without annotations
            continue
        good = 0
        for cam in cameras.values():
            fixed = FrameFix(c, S, F).camera(cam)
            C = fixed.center
            W = cam.width or 2 * cam.K[0, 2]
            H = cam.height or 2 * cam.K[1, 2]
            x = np.array([[W / 2, H - 1]])
            d = fixed.rays(x)[0]
            lam = -C[2] / d[2] if d[2] != 0 else -1.0
            good += int(C[2] > 0) + int(lam > 0)
        score = good / (2 * len(cameras))
        if score > best_score + 1e-12:
            best, best_score = (c, S, F), score
    c, S, F = best
    return FrameFix(c, S, F, best_score, method="cameras")


def detect_frame_fix(cameras: dict, ground_xy=None, boxes=None, head_height: float = HEAD_HEIGHT,
                     tolerance: float = 0.05) -> FrameFix:
    """Pick the frame fix the annotations support best (see the module docstring).

    The candidates within ``tolerance`` of the best ``score`` are compared by
    ``bbox_error``; ties keep the earlier candidate (identity first).  With no visible
    annotation, falls back to a camera-only check (``method = "cameras"``).
    """
    if ground_xy is None or boxes is None or len(np.atleast_2d(ground_xy)) == 0:
        return _camera_only_fix(cameras)
    cands = [f for f in score_frame_fixes(cameras, ground_xy, boxes, head_height) if f.n_checked]
    if not cands:
        return _camera_only_fix(cameras)
    top = max(f.score for f in cands)
    near = [f for f in cands if f.score >= top - tolerance]
    return min(near, key=lambda f: (f.bbox_error, -f.score))  # min() keeps the first of ties


# --------------------------------------------------------------------------- scene file

def _toml_str(s: str) -> str:
    return json.dumps(str(s), ensure_ascii=False)


def _toml_float(v: float) -> str:
    v = float(v)
    if not math.isfinite(v):
        raise ValueError(f"cannot write {v} to TOML")
    r = repr(v)
    return r if any(ch in r for ch in ".en") else r + ".0"


def scene_toml(name: str, reference: str, cameras: list[dict], calibration: str | None,
               annotations: str | None, header: str = "") -> str:
    """Text of a scene file (format version 1, ``sample_configs/real_rig_template.toml``).

    Parameters
    ----------
    cameras : list of dict
        ``id``, ``frames`` (path string), ``fx``, ``fy``, ``cx``, ``cy``, ``distortion``
        (5 numbers) and, except for the reference, ``baseline`` (metres).
    """
    lines = [f"# {line}".rstrip() for line in header.splitlines()] if header else []
    lines += ["", "[scene]", "version = 1", f"name = {_toml_str(name)}",
              f"reference = {_toml_str(reference)}"]
    if calibration:
        lines.append(f"calibration = {_toml_str(calibration)}")
    if annotations:
        lines.append(f"annotations = {_toml_str(annotations)}")
    lines += ["", "[frames]", "start = 0", "step = 1"]
    for c in cameras:
        lines += ["", "[[camera]]", f"id = {_toml_str(c['id'])}", f"frames = {_toml_str(c['frames'])}"]
        for k in ("fx", "fy", "cx", "cy"):
            lines.append(f"{k} = {_toml_float(c[k])}")
        lines.append("distortion = [" + ", ".join(_toml_float(v) for v in c["distortion"]) + "]")
        if c.get("baseline") is not None:
            lines.append(f"baseline = {_toml_float(c['baseline'])}")
    return "\n".join(lines).lstrip("\n") + "\n"


# --------------------------------------------------------------------------- import

@dataclass(frozen=True, eq=False)
class ImportResult:
    """What :func:`import_wildtrack` wrote and found.

    Attributes
    ----------
    scene_path, calibration_path : Path
    annotations_path : Path or None
    cameras : dict of str -> Camera
        The cameras written (project world frame), scene order.
    annotations : DataFrame
        ``frame, person_id, x, y, n_views`` (project world frame, metres).
    fix : FrameFix
    pairs : dict of str -> str
        Camera id (image folder) -> calibration name.
    summary : str
        The import summary (printed by the CLI).
    """

    scene_path: Path
    calibration_path: Path
    annotations_path: Path | None
    cameras: dict
    annotations: pd.DataFrame
    fix: FrameFix
    pairs: dict
    summary: str
    info: dict = field(default_factory=dict)


def _frames_of(cid: str, folder: Path):
    from ..frames import FrameError, image_size, list_images

    try:
        files = list_images(folder)
    except FrameError as e:
        raise WildtrackError(f"camera {cid!r}: {e}") from None
    sizes = {}
    for f in files:
        try:
            sizes.setdefault(image_size(f), f)
        except FrameError as e:
            raise WildtrackError(f"camera {cid!r}: {e}") from None
        if len(sizes) > 1:
            (s0, f0), (s1, f1) = list(sizes.items())[:2]
            raise WildtrackError(f"camera {cid!r}: frames of different sizes: {f0.name} is "
                                 f"{s0[0]}x{s0[1]} but {f1.name} is {s1[0]}x{s1[1]} "
                                 f"(every frame of a camera must have one size)")
    return files, next(iter(sizes))


def _export_info(root: Path) -> dict:
    p = root / EXPORT_INFO
    if not p.is_file():
        return {}
    try:
        d = json.loads(p.read_text())
    except (OSError, json.JSONDecodeError):
        return {}
    return d if isinstance(d, dict) else {}


def _check_fix(fix: FrameFix, raw: dict, gxy, boxes, head_height, unit, grid, root,
               check_boxes: bool) -> None:
    """Refuse an import whose cameras disagree with the annotations (with the likely cause)."""
    alt_unit = "m" if unit == "cm" else "cm"
    scale = 100.0 if unit == "cm" else 0.01  # the numbers of the file read in the other unit
    alt = {cid: Camera(c.K, c.R, c.t * scale, c.width, c.height, cid) for cid, c in raw.items()}
    afix = detect_frame_fix(alt, gxy, boxes, head_height)

    def off(r):
        return abs(math.log(r)) if r > 0 and math.isfinite(r) else math.inf

    if off(fix.size_ratio) > math.log(3) and off(afix.size_ratio) < math.log(2) and afix.score >= 0.5:
        raise WildtrackError(
            f"{root}: with tvec in {unit} the annotated people project {fix.size_ratio:.3g} times "
            f"the height of their boxes, with tvec in {alt_unit} {afix.size_ratio:.3g} times: the "
            f"extrinsics are in {alt_unit}; try --unit {alt_unit}")
    if not fix.score >= 0.5:
        raise WildtrackError(
            f"{root}: the calibrated cameras disagree with the annotations: in the best frame "
            f"orientation only {fix.score:.0%} of {fix.n_checked} annotated (person, view) pairs "
            f"project in front of and inside the views whose boxes see them, with the head above "
            f"the feet. Check --unit (tvec in cm or m, now {unit}), --grid (now {grid}), "
            f"--calibration-names and --annotation-offset.")
    if check_boxes and fix.bbox_error > 1.5:
        raise WildtrackError(
            f"{root}: the annotated feet project {fix.bbox_error:.1f} box heights (median) from "
            f"the bottom centres of their boxes: the positions do not match the boxes. Check "
            f"--grid (now {grid}; WILDTRACK -3.0,-9.0,0.025,480, MultiviewX-like 0,0,0.025,1000), "
            f"--annotation-offset and --calibration-names (or pass --no-box-check if the "
            f"dataset's boxes are known to be loose).")



def import_wildtrack(dataset, output, cameras=None, reference: str | None = None,
                     unit: str | None = None, grid: Grid | str | None = None,
                     annotation_offset: int = 0, calibration_names=None,
                     intrinsics: str | None = None, name: str | None = None,
                     head_height: float = HEAD_HEIGHT, check_boxes: bool = True) -> ImportResult:
    """Import a WILDTRACK-layout dataset as a crowdheads scene (see the module docstring).

    Parameters
    ----------
    dataset : path
        Dataset folder.
    output : path
        Scene file to write; ``calibration.json`` and ``annotations.csv`` go next to it.
    cameras : str or list of str, optional
        Image folder names to use, in scene order (default: all, natural order).
    reference : str, optional
        Reference camera (default: the middle one of ``cameras``).
    unit : {"cm", "m"}, optional
        Unit of the extrinsics' ``tvec`` (default ``cm``, WILDTRACK's; a dataset written by
        ``export-wildtrack`` says its own in ``crowdheads_export.json``).
    grid : Grid or str, optional
        ``positionID`` grid (default WILDTRACK's, or the one in ``crowdheads_export.json``).
    annotation_offset : int
        Image number = annotation file number + ``annotation_offset``.
    calibration_names : str or list, optional
        See :func:`pair_calibration_names`.
    intrinsics : str, optional
        Intrinsics folder name under ``calibrations``.
    name : str, optional
        Scene name (default: the dataset folder name).
    head_height : float
        Height of the head test point of the frame check, metres.
    check_boxes : bool
        Refuse the import when the annotated feet project more than 1.5 box heights (median)
        from their boxes (a wrong grid or offset); ``False`` only warns.

    Returns
    -------
    ImportResult

    Raises
    ------
    WildtrackError
        Missing camera file, unknown camera name, frames missing in a camera, frames of
        mismatched sizes, principal point outside the frames, or cameras that disagree with
        the annotations in every frame orientation.
    """
    from ..annotations import write_annotations
    from ..rig import rig_from_cameras, save_rig

    root = Path(dataset)
    output = Path(output)
    layout = scan_dataset(root, intrinsics)
    info = _export_info(root)
    notes = []
    if unit is None:
        unit = info.get("unit", "cm")
        if "unit" in info:
            notes.append(f"unit {unit!r} from {EXPORT_INFO}")
    if grid is None:
        if "grid" in info:
            grid = Grid.parse(info["grid"])
            notes.append(f"grid {grid} from {EXPORT_INFO}")
        else:
            grid = DEFAULT_GRID
    elif isinstance(grid, str):
        grid = Grid.parse(grid)
    if unit not in ("cm", "m"):
        raise WildtrackError(f"--unit: expected 'cm' or 'm', got {unit!r}")

    names = layout.image_names
    chosen = _split_list(cameras) or list(names)
    for cid in chosen:
        if cid not in layout.image_dirs:
            raise WildtrackError(f"--cameras: no camera {cid!r} in {root / 'Image_subsets'} "
                                 f"(cameras: {', '.join(names)})")
    if len(set(chosen)) != len(chosen):
        raise WildtrackError(f"--cameras: a camera is listed twice: {','.join(chosen)}")
    if len(chosen) < 3:
        raise WildtrackError(f"--cameras: expected three or more cameras (a reference and two "
                             f"neighbours), got {len(chosen)}: {','.join(chosen)}")
    if reference is None:
        reference = chosen[len(chosen) // 2]
    if reference not in chosen:
        where = "is not one of --cameras" if reference in names else "is not a camera of the dataset"
        raise WildtrackError(f"--reference: {reference!r} {where} ({', '.join(chosen)})")
    pairs_all = pair_calibration_names(names, layout.calibration_names, calibration_names, chosen)
    for cid in chosen:
        if cid not in pairs_all:
            raise WildtrackError(f"--calibration-names: no calibration name for camera {cid!r}")
    pairs = {cid: pairs_all[cid] for cid in chosen}

    # frames: same names in every camera, one size per camera
    frames, sizes = {}, {}
    for cid in chosen:
        frames[cid], sizes[cid] = _frames_of(cid, layout.image_dirs[cid])
    ref_stems = [f.stem for f in frames[reference]]
    for cid in chosen:
        stems = [f.stem for f in frames[cid]]
        if stems != ref_stems:
            missing = sorted(set(ref_stems) - set(stems), key=natural_key)
            extra = sorted(set(stems) - set(ref_stems), key=natural_key)
            if missing:
                what = (f"has no frame {', '.join(missing[:5])}{' ...' if len(missing) > 5 else ''}"
                        f" ({len(missing)} missing) that camera {reference!r} has")
            elif extra:
                what = (f"has frames {', '.join(extra[:5])}{' ...' if len(extra) > 5 else ''} "
                        f"that camera {reference!r} lacks")
            else:
                what = "lists its frames in another order"
            raise WildtrackError(f"camera {cid!r} ({layout.image_dirs[cid]}) {what}; every camera "
                                 f"needs the same synchronized frame names")

    # cameras as the dataset gives them
    raw, dists = {}, {}
    for cid in chosen:
        cname = pairs[cid]
        ifile, efile = layout.intrinsic_file(cname), layout.extrinsic_file(cname)
        if not ifile.is_file():
            raise WildtrackError(f"camera {cid!r}: intrinsics file {ifile} does not exist "
                                 f"(calibration name {cname!r})")
        if not efile.is_file():
            raise WildtrackError(f"camera {cid!r}: extrinsics file {efile} does not exist "
                                 f"(calibration name {cname!r})")
        K, d = read_intrinsics(ifile)
        R, t = read_extrinsics(efile, unit)
        w, h = sizes[cid]
        if not (-0.5 <= K[0, 2] <= w - 0.5 and -0.5 <= K[1, 2] <= h - 0.5):
            raise WildtrackError(f"camera {cid!r}: {ifile}: principal point ({K[0, 2]:g}, "
                                 f"{K[1, 2]:g}) lies outside the {w}x{h} frames of "
                                 f"{layout.image_dirs[cid]}; are the intrinsics for another "
                                 f"resolution (mismatched sizes)?")
        raw[cid] = Camera(K, R, t, w, h, cid)
        dists[cid] = d

    # annotations: grid frame, image frame index
    view_of = {n: k for k, n in enumerate(names)}
    table = pd.DataFrame({"number": [], "person_id": [], "position_id": []})
    boxes = np.zeros((0, len(names), 4))
    n_unmatched_files = 0
    if layout.annotations_dir is not None:
        table, boxes = read_annotation_files(layout.annotations_dir, len(names))
    index_of = {}
    for k, f in enumerate(frames[reference]):
        try:
            index_of.setdefault(int(f.stem), k)
        except ValueError:
            pass
    ann = pd.DataFrame({"frame": [], "person_id": [], "x": [], "y": []})
    keep_boxes = {cid: np.zeros((0, 4)) for cid in chosen}
    gxy = np.zeros((0, 2))
    n_bad_pos = 0
    if len(table):
        img_number = table["number"].to_numpy() + int(annotation_offset)
        fidx = np.array([index_of.get(int(n), -1) for n in img_number], dtype=np.int64)
        n_unmatched_files = len(set(table["number"][fidx < 0].tolist()))
        pos_ok = table["position_id"].to_numpy() >= 0
        n_bad_pos = int((~pos_ok).sum())
        keep = (fidx >= 0) & pos_ok
        if not keep.any():
            raise WildtrackError(
                f"{layout.annotations_dir}: no annotation file matches a frame of "
                f"{layout.image_dirs[reference]} (annotation numbers "
                f"{table['number'].min()}..{table['number'].max()} + offset "
                f"{annotation_offset}; frame names {ref_stems[0]}..{ref_stems[-1]}); "
                f"check --annotation-offset")
        table = table[keep].reset_index(drop=True)
        boxes = boxes[keep]
        fidx = fidx[keep]
        gxy = grid.position(table["position_id"].to_numpy())
        keep_boxes = {cid: boxes[:, view_of[cid]] for cid in chosen}
        ann = pd.DataFrame({"frame": fidx, "person_id": table["person_id"].to_numpy()})

    # frame orientation
    fix = detect_frame_fix(raw, gxy if len(gxy) else None, keep_boxes if len(gxy) else None,
                           head_height)
    if fix.method == "annotations":
        _check_fix(fix, raw, gxy, keep_boxes, head_height, unit, grid, root, check_boxes)
    cams = {cid: fix.camera(raw[cid]) for cid in chosen}
    if len(ann):
        xy = np.round(fix.ground(gxy), 9) + 0.0  # grid arithmetic noise off; -0.0 -> 0.0
        ann["x"], ann["y"] = xy[:, 0], xy[:, 1]
        vis = np.column_stack([np.all(np.isfinite(keep_boxes[c]), axis=1) for c in chosen])
        ann["n_views"] = vis.sum(axis=1).astype(np.int64)
        ann = ann.sort_values(["frame", "person_id"], kind="stable").reset_index(drop=True)

    # files
    out_dir = output.resolve().parent
    centres = {cid: c.center for cid, c in cams.items()}
    baselines = {cid: float(np.linalg.norm(centres[cid] - centres[reference]))
                 for cid in chosen if cid != reference}
    for cid, b in baselines.items():
        if not b > 0:
            raise WildtrackError(f"cameras {cid!r} and {reference!r} have the same calibrated "
                                 f"centre (baseline 0): check the extrinsics and "
                                 f"--calibration-names")
    cam_tables = []
    for cid in chosen:
        folder = layout.image_dirs[cid].resolve()
        try:
            rel = os.path.relpath(folder, out_dir)
        except ValueError:  # another drive (Windows)
            rel = str(folder)
        K = cams[cid].K
        cam_tables.append({"id": cid, "frames": Path(rel).as_posix(), "fx": K[0, 0], "fy": K[1, 1],
                           "cx": K[0, 2], "cy": K[1, 2], "distortion": dists[cid],
                           "baseline": baselines.get(cid)})
    lines = []
    lines.append(f"imported {root} (WILDTRACK layout): {len(chosen)} cameras, "
                 f"{len(ref_stems)} frames each, reference {reference!r}")
    for cid in chosen:
        w, h = sizes[cid]
        extra = f", baseline {baselines[cid]:.3f} m" if cid in baselines else " (reference)"
        skew = f", skew {cams[cid].K[0, 1]:g} dropped in the scene file" if cams[cid].K[0, 1] else ""
        dist = ", distortion (undistorted on load)" if np.any(dists[cid] != 0) else ""
        lines.append(f"  {cid} <- calibration {pairs[cid]!r} (view {view_of[cid]}), {w}x{h}"
                     f"{extra}{dist}{skew}")
    lines.append(f"intrinsics from {layout.intrinsic_dir.name}/, tvec in {unit}, grid {grid}"
                 + (f" ({'; '.join(notes)})" if notes else ""))
    if len(ann):
        lines.append(f"annotations: {len(ann)} people in {ann['frame'].nunique()} frames "
                     f"(annotation offset {annotation_offset})"
                     + (f"; {n_unmatched_files} annotation files match no frame and were skipped"
                        if n_unmatched_files else "")
                     + (f"; {n_bad_pos} entries with a negative positionID were skipped"
                        if n_bad_pos else ""))
    else:
        lines.append("annotations: none (no annotations_positions folder or no entries)")
    if fix.method == "annotations":
        check = (f"frame check: {fix.score:.1%} of {fix.n_checked} (person, view) pairs in front, "
                 f"inside, head above feet; feet {fix.bbox_error:.2f} box heights from the boxes")
    else:
        check = ("frame check: no annotations, only camera heights and depth sign checked "
                 "(a mirrored x or y axis cannot be detected)")
    lines.append(check)
    said = fix.describe()
    lines.append("world frame: " + ("; ".join(said) if said else
                                    "right-handed, z up, people in front of the cameras "
                                    "(used as given)"))
    if fix.method == "annotations" and fix.bbox_error > 0.5:
        lines.append(f"warning: the annotated feet project {fix.bbox_error:.2f} box heights from "
                     f"the boxes' bottom centres (median); check --grid and --annotation-offset")

    diag = {"import": {"dataset": str(root.resolve()), "format": "wildtrack",
                       "pairs": pairs, "unit": unit, "grid": str(grid),
                       "intrinsics": layout.intrinsic_dir.name,
                       "annotation_offset": int(annotation_offset),
                       "frame_fix": {"c": fix.c, "S": list(fix.S), "F": list(fix.F),
                                     "T": [int(v) for v in fix.T], "method": fix.method,
                                     "score": fix.score, "bbox_error": fix.bbox_error,
                                     "n_checked": fix.n_checked, "description": said}}}
    rig = rig_from_cameras(cams, reference, source="known", diagnostics=diag)
    cal_path = out_dir / "calibration.json"
    ann_path = out_dir / "annotations.csv" if len(ann) else None
    header = (f"crowdheads scene imported from the WILDTRACK-layout dataset {root.resolve()}\n"
              f"by `crowdheads import-wildtrack` (frames are read in place; cameras from the\n"
              f"dataset's calibration, see calibration.json; baselines = distances between the\n"
              f"calibrated camera centres, metres).")
    text = scene_toml(name or root.resolve().name, reference, cam_tables, "calibration.json",
                      "annotations.csv" if ann_path else None, header)
    save_rig(rig, cal_path)
    if ann_path is not None:
        cols = ["frame", "person_id", "x", "y", "n_views"]
        write_annotations(ann[cols], ann_path)
    atomic_write_text(output, text)
    lines.append(f"wrote {output}, {cal_path}" + (f", {ann_path}" if ann_path else ""))
    lines.append(f"next: crowdheads detect {output} (uses the known calibration); to compare with "
                 f"the geometry inferred from the videos: crowdheads calibrate {output} -o "
                 f"{out_dir / 'calibration_video.json'} (not over calibration.json), then python "
                 f"scripts/compare_calibration.py {cal_path} {out_dir / 'calibration_video.json'}")
    return ImportResult(output, cal_path, ann_path, cams, ann, fix, pairs, "\n".join(lines),
                        diag["import"])
