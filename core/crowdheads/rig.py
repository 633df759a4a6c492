"""The calibrated rig and its file, ``calibration.json`` (schema version 1).

Every stage after calibration reads a :class:`Rig`: the cameras (K, R, t), and per camera
the vertical vanishing point ``v``, the ground vanishing line ``l`` and the homology
coefficient ``alpha``; per neighbour of the reference the fundamental matrix ``F`` and the
ground homography ``H0`` (both from the reference: ``x_j^T F x_i = 0``, ``x_j ~ H0 x_i``).

``calibration.json`` layout::

    {
      "format": "crowdheads-calibration",
      "version": 1,
      "source": "known" | "video",          # how it was made
      "reference": "center",                # id of the reference camera
      "cameras": {                           # one entry per camera id
        "left": {"K": 3x3, "R": 3x3, "t": [3], "width": int, "height": int,
                 "v": [3], "l": [3], "alpha": float}
      },
      "neighbours": {                        # one entry per non-reference camera id
        "left": {"F": 3x3, "H0": 3x3}
      },
      "diagnostics": {...}                   # free-form, filled by the calibration stage
    }

Matrices are lists of rows; world frame metres, z up, ground z = 0; ``R, t`` world to
camera; ``v`` and ``l`` unit 3-vectors with the signs of :mod:`crowdheads.camera`.
Stages use ``v, l, alpha, H0`` (the paper's path), never the raw K, R, t, for the
variable-height homographies, so that a rig inferred from video behaves like a known one.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import camera as cm
from .errors import UserError
from .io import atomic_write_json

__all__ = ["CameraGeometry", "Rig", "RigFileError", "rig_from_cameras", "load_rig", "save_rig",
           "load_cameras_json", "save_cameras_json", "check_rig_matches_scene", "FORMAT", "VERSION"]

FORMAT = "crowdheads-calibration"
VERSION = 1


class RigFileError(UserError, ValueError):
    """A calibration or cameras file is missing, malformed or inconsistent."""


@dataclass(frozen=True, eq=False)
class CameraGeometry:
    """One camera of a rig: the pinhole camera plus ``v`` (3,), ``l`` (3,), ``alpha``."""

    camera: cm.Camera
    v: np.ndarray
    l: np.ndarray
    alpha: float

    @property
    def id(self) -> str:
        return self.camera.id

    def homology(self, h: float) -> np.ndarray:
        """``B^h = I + alpha h v l^T`` (3, 3)."""
        return cm.homology(self.v, self.l, self.alpha, h)


@dataclass(frozen=True, eq=False)
class Rig:
    """A calibrated rig: reference camera, neighbours, F and H0 per neighbour."""

    reference: str
    cameras: dict  # id -> CameraGeometry (insertion order = scene order)
    F: dict  # neighbour id -> (3, 3)
    H0: dict  # neighbour id -> (3, 3)
    source: str = "known"
    diagnostics: dict = field(default_factory=dict)

    @property
    def ref(self) -> CameraGeometry:
        return self.cameras[self.reference]

    @property
    def neighbours(self) -> list[str]:
        return [c for c in self.cameras if c != self.reference]

    def H(self, j: str, h: float) -> np.ndarray:
        """Variable-height homography ``H_ij^h = B_j^h H_ij^0 (B_i^h)^-1`` (3, 3), reference i."""
        gi, gj = self.ref, self.cameras[j]
        return cm.plane_homography_from_homologies(self.H0[j], gi.v, gi.l, gi.alpha,
                                                   gj.v, gj.l, gj.alpha, h)

    def epipolar_segment(self, j: str, x: np.ndarray, h_min: float, h_max: float):
        """End points ``(p_min, p_max)`` (N, 2) in view ``j`` of reference pixels ``x`` (N, 2)."""
        return cm.epipolar_segment(self.H(j, h_min), self.H(j, h_max), x)

    def with_reference(self, reference: str) -> Rig:
        """The same rig seen from another reference camera (multi-reference detection).

        ``v, l, alpha`` of every camera are kept; the ground homographies are composed from
        this rig's, ``H0'_j = H0_j H0_r^-1`` (``r`` the new reference, ``H0'`` of the old
        reference ``= H0_r^-1``), so a rig inferred from video keeps its own ground plane;
        ``F`` of each new pair comes from the cameras.  Each ``H0'`` is scaled to unit
        Frobenius norm.

        Parameters
        ----------
        reference : str
            Id of one of :attr:`cameras`.
        """
        if reference not in self.cameras:
            raise RigFileError(f"reference camera {reference!r} is not one of {sorted(self.cameras)}")
        if reference == self.reference:
            return self
        Hr_inv = np.linalg.inv(np.asarray(self.H0[reference], dtype=np.float64))
        H0, F = {}, {}
        ref_cam = self.cameras[reference].camera
        for j, g in self.cameras.items():
            if j == reference:
                continue
            H = Hr_inv if j == self.reference else np.asarray(self.H0[j], np.float64) @ Hr_inv
            H0[j] = H / np.linalg.norm(H)
            F[j] = cm.fundamental_matrix(ref_cam, g.camera)
        return Rig(reference, dict(self.cameras), F, H0, self.source, dict(self.diagnostics))

    def to_dict(self) -> dict:
        cams = {}
        for cid, g in self.cameras.items():
            d = g.camera.to_dict()
            d.update(v=np.asarray(g.v).tolist(), l=np.asarray(g.l).tolist(), alpha=float(g.alpha))
            cams[cid] = d
        neigh = {j: {"F": np.asarray(self.F[j]).tolist(), "H0": np.asarray(self.H0[j]).tolist()}
                 for j in self.neighbours}
        return {"format": FORMAT, "version": VERSION, "source": self.source,
                "reference": self.reference, "cameras": cams, "neighbours": neigh,
                "diagnostics": self.diagnostics}


def rig_from_cameras(cameras: dict, reference: str, source: str = "known",
                     diagnostics: dict | None = None) -> Rig:
    """Rig from known cameras: ``v, l, alpha`` from each camera, ``F`` and ``H0`` per pair.

    Parameters
    ----------
    cameras : dict of str -> Camera
    reference : str
        Id of the reference camera (a key of ``cameras``).
    """
    if reference not in cameras:
        raise RigFileError(f"reference camera {reference!r} is not one of {sorted(cameras)}")
    geo = {}
    for cid, cam in cameras.items():
        cam = cam if cam.id == cid else cam.with_id(cid)
        v = cm.vertical_vanishing_point(cam)
        l = cm.vanishing_line(cam)
        geo[cid] = CameraGeometry(cam, v, l, cm.homology_alpha(cam, v, l))
    ref = geo[reference].camera
    F = {j: cm.fundamental_matrix(ref, g.camera) for j, g in geo.items() if j != reference}
    H0 = {j: cm.plane_homography(ref, g.camera, 0.0) for j, g in geo.items() if j != reference}
    return Rig(reference, geo, F, H0, source, dict(diagnostics or {}))


def _matrix(d: dict, key: str, shape: tuple, where: str, path) -> np.ndarray:
    if key not in d:
        raise RigFileError(f"{path}: {where} has no field '{key}' (expected a {shape} array)")
    try:
        a = np.array(d[key], dtype=np.float64)
    except (TypeError, ValueError):
        raise RigFileError(f"{path}: {where}.{key} is not numeric (expected a {shape} array)") from None
    if a.shape != shape:
        raise RigFileError(f"{path}: {where}.{key} has shape {a.shape}, expected {shape}")
    if not np.all(np.isfinite(a)):
        raise RigFileError(f"{path}: {where}.{key} contains NaN or infinity")
    return a


#: largest focal length or principal-point coordinate accepted, pixels
MAX_PIXELS = 1e6


def _check_K(K: np.ndarray, where: str, path) -> None:
    """An intrinsic matrix ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` with ``0 < fx, fy <=
    MAX_PIXELS`` (so invertible); raises :class:`RigFileError` naming the field."""
    low = np.array([K[1, 0], K[2, 0], K[2, 1]])
    if np.any(np.abs(low) > 1e-9 * max(1.0, np.abs(K).max())) or abs(K[2, 2] - 1) > 1e-6:
        raise RigFileError(f"{path}: {where} is not an intrinsic matrix [[fx, s, cx], [0, fy, cy], "
                           f"[0, 0, 1]] (got {np.round(K, 6).tolist()})")
    for name, v in (("fx", K[0, 0]), ("fy", K[1, 1])):
        if not 0 < v <= MAX_PIXELS:
            raise RigFileError(f"{path}: {where}: {name} is {v:g}, expected a focal length "
                               f"0 < {name} <= {MAX_PIXELS:g} pixels (the matrix must be invertible)")
    for name, v in (("s", K[0, 1]), ("cx", K[0, 2]), ("cy", K[1, 2])):
        if abs(v) > MAX_PIXELS:
            raise RigFileError(f"{path}: {where}: {name} is {v:g}, expected at most "
                               f"{MAX_PIXELS:g} pixels in size")


def _check_geometry(path, where: str, v: np.ndarray, l: np.ndarray) -> None:
    """The vertical vanishing point ``v`` and the vanishing line ``l`` of one camera: not zero,
    ``l`` a line (its first two entries not both zero)."""
    if not np.linalg.norm(v) > 1e-12:
        raise RigFileError(f"{path}: {where}.v is zero, expected the vertical vanishing point (a "
                           f"unit 3-vector); re-run crowdheads calibrate")
    if not np.hypot(l[0], l[1]) > 1e-12 * max(1.0, abs(l[2])):
        raise RigFileError(f"{path}: {where}.l is {l.tolist()}, not a line (its first two entries "
                           f"are zero); expected the ground vanishing line; re-run crowdheads "
                           f"calibrate")


#: largest angle, degrees, between the vertical of ``v`` (or of ``l``) and the camera's
#: ``R e_z`` in a calibration file (video calibrations agree to a few degrees)
MAX_VERTICAL_ANGLE = 20.0


def vertical_angles(camera: cm.Camera, v: np.ndarray, l: np.ndarray) -> tuple[float, float]:
    """Angles, degrees, between the world vertical ``R e_z`` of ``camera`` and the directions
    that its ``v`` (``K^-1 v``) and ``l`` (``K^T l``) give; 0 for a rig from known cameras.

    Parameters
    ----------
    camera : Camera
    v, l : (3,) arrays
        Vertical vanishing point and ground vanishing line.

    Returns
    -------
    (float, float)
        Angles of ``v`` and of ``l``, in [0, 90].
    """
    up = camera.R[:, 2]
    out = []
    for d in (np.linalg.solve(camera.K, v), camera.K.T @ l):
        n = np.linalg.norm(d)
        c = abs(float(d @ up)) / n if n > 0 else 0.0
        out.append(float(np.degrees(np.arccos(min(1.0, c)))))
    return out[0], out[1]


def _check_vertical(path, where: str, camera: cm.Camera, v: np.ndarray, l: np.ndarray) -> None:
    """``v`` and ``l`` must agree with ``K R`` (:func:`vertical_angles`) within
    :data:`MAX_VERTICAL_ANGLE`."""
    av, al = vertical_angles(camera, v, l)
    for name, a in (("v", av), ("l", al)):
        if a > MAX_VERTICAL_ANGLE:
            raise RigFileError(f"{path}: {where}.{name} is {a:.0f} degrees away from the vertical of "
                               f"the camera's K and R (at most {MAX_VERTICAL_ANGLE:g} expected): "
                               f"the file mixes two calibrations; re-run crowdheads calibrate")


def _check_homography(path, where: str, H: np.ndarray) -> None:
    """A ground homography must be invertible (condition number below 1e12)."""
    with np.errstate(all="ignore"):
        c = np.linalg.cond(H) if np.any(H) else np.inf
    if not np.isfinite(c) or c > 1e12:
        raise RigFileError(f"{path}: {where} is singular (not invertible), expected the ground "
                           f"homography from the reference; re-run crowdheads calibrate")


def _read_json(path) -> dict:
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise RigFileError(f"{path}: cannot read ({e.strerror})") from None
    try:
        d = json.loads(text)
    except json.JSONDecodeError as e:
        raise RigFileError(f"{path}: not valid JSON (line {e.lineno}: {e.msg})") from None
    if not isinstance(d, dict):
        raise RigFileError(f"{path}: expected a JSON object at the top level")
    return d


def _camera(d, cid, path) -> cm.Camera:
    where = f"cameras.{cid}"
    if not isinstance(d, dict):
        raise RigFileError(f"{path}: {where} must be an object")
    K = _matrix(d, "K", (3, 3), where, path)
    R = _matrix(d, "R", (3, 3), where, path)
    t = _matrix(d, "t", (3,), where, path)
    _check_K(K, f"{where}.K", path)
    if abs(np.linalg.det(R) - 1) > 1e-4 or not np.allclose(R @ R.T, np.eye(3), atol=1e-4):
        raise RigFileError(f"{path}: {where}.R is not a rotation matrix (det {np.linalg.det(R):.4g}); "
                           f"expected an orthonormal matrix with determinant 1")
    size = []
    for key in ("width", "height"):
        n = d.get(key, 0)
        if isinstance(n, bool) or not isinstance(n, int) or n < 0:
            raise RigFileError(f"{path}: {where}.{key} is {n!r}, expected an integer >= 0 (pixels)")
        size.append(n)
    try:
        return cm.Camera(K, R, t, size[0], size[1], cid)
    except ValueError as e:
        raise RigFileError(f"{path}: {where}: {e}") from None


def load_rig(path) -> Rig:
    """Read and validate ``calibration.json``; raises :class:`RigFileError` naming the field."""
    d = _read_json(path)
    if d.get("format") != FORMAT:
        raise RigFileError(f"{path}: field 'format' is {d.get('format')!r}, expected {FORMAT!r}")
    if d.get("version") != VERSION:
        raise RigFileError(f"{path}: field 'version' is {d.get('version')!r}, "
                           f"this crowdheads reads {VERSION}")
    ref = d.get("reference")
    cams = d.get("cameras")
    if not isinstance(cams, dict) or not cams:
        raise RigFileError(f"{path}: field 'cameras' must be a non-empty object keyed by camera id")
    if ref not in cams:
        raise RigFileError(f"{path}: field 'reference' is {ref!r}, not one of the cameras {sorted(cams)}")
    geo = {}
    for cid, c in cams.items():
        cam = _camera(c, cid, path)
        v = _matrix(c, "v", (3,), f"cameras.{cid}", path)
        l = _matrix(c, "l", (3,), f"cameras.{cid}", path)
        _check_geometry(path, f"cameras.{cid}", v, l)
        _check_vertical(path, f"cameras.{cid}", cam, v, l)
        a = c.get("alpha")
        if not isinstance(a, (int, float)) or not math.isfinite(a) or a == 0:
            raise RigFileError(f"{path}: cameras.{cid}.alpha is {a!r}, expected a finite non-zero number")
        geo[cid] = CameraGeometry(cam, v, l, float(a))
    neigh = d.get("neighbours", {})
    if not isinstance(neigh, dict):
        raise RigFileError(f"{path}: field 'neighbours' must be an object keyed by camera id")
    diag = d.get("diagnostics", {})
    if not isinstance(diag, dict):
        raise RigFileError(f"{path}: field 'diagnostics' must be an object")
    F, H0 = {}, {}
    for j in cams:
        if j == ref:
            continue
        if j not in neigh:
            if ref in neigh:
                raise RigFileError(f"{path}: field 'neighbours' has no entry for camera {j!r} but "
                                   f"one for {ref!r}, the file's 'reference': its neighbours were "
                                   f"computed for another reference camera; re-run crowdheads "
                                   f"calibrate instead of editing 'reference'")
            raise RigFileError(f"{path}: field 'neighbours' has no entry for camera {j!r}")
        if not isinstance(neigh[j], dict):
            raise RigFileError(f"{path}: neighbours.{j} must be an object with fields F and H0")
        F[j] = _matrix(neigh[j], "F", (3, 3), f"neighbours.{j}", path)
        H0[j] = _matrix(neigh[j], "H0", (3, 3), f"neighbours.{j}", path)
        if not np.any(F[j]):
            raise RigFileError(f"{path}: neighbours.{j}.F is all zero, expected the fundamental "
                               f"matrix from the reference; re-run crowdheads calibrate")
        _check_homography(path, f"neighbours.{j}.H0", H0[j])
    return Rig(ref, geo, F, H0, str(d.get("source", "known")), dict(diag))


def check_rig_matches_scene(rig, scene, rig_file) -> None:
    """Raise :class:`UserError` if a loaded :class:`~crowdheads.rig.Rig` does not fit ``scene``.

    Checks the camera ids, the reference and (where both are known) the image sizes.
    """
    if set(rig.cameras) != set(scene.camera_ids):
        raise RigFileError(f"{rig_file}: cameras {sorted(rig.cameras)} do not match the cameras "
                        f"{sorted(scene.camera_ids)} of {scene.path}; re-run crowdheads calibrate")
    if rig.reference != scene.reference:
        raise RigFileError(f"{rig_file}: field 'reference' is {rig.reference!r} but the scene "
                        f"{scene.path} has reference {scene.reference!r}; re-run crowdheads calibrate")
    for c in scene.cameras:
        cam = rig.cameras[c.id].camera
        if c.size is not None and cam.width and cam.height and (cam.width, cam.height) != c.size:
            raise RigFileError(f"{rig_file}: cameras.{c.id} is {cam.width}x{cam.height} but the frames "
                            f"of camera {c.id!r} are {c.size[0]}x{c.size[1]}; re-run crowdheads "
                            f"calibrate")


def save_rig(rig: Rig, path) -> Path:
    """Write ``calibration.json`` atomically."""
    return atomic_write_json(path, rig.to_dict())


def load_cameras_json(path) -> tuple[dict, str | None]:
    """Read a ``cameras.json`` (the synthetic ``gt/cameras.json`` format).

    Format: ``{"format": "crowdheads-cameras", "version": 1, "reference": id,
    "cameras": {id: {"K": 3x3, "R": 3x3, "t": [3], "width": int, "height": int}}}``.

    Returns
    -------
    cameras : dict of str -> Camera
    reference : str or None
    """
    d = _read_json(path)
    cams = d.get("cameras")
    if not isinstance(cams, dict) or not cams:
        raise RigFileError(f"{path}: field 'cameras' must be a non-empty object keyed by camera id")
    return {cid: _camera(c, cid, path) for cid, c in cams.items()}, d.get("reference")


def save_cameras_json(cameras: dict, path, reference: str | None = None) -> Path:
    """Write a ``cameras.json`` atomically (see :func:`load_cameras_json`)."""
    d = {"format": "crowdheads-cameras", "version": 1, "reference": reference,
         "cameras": {cid: c.to_dict() for cid, c in cameras.items()}}
    return atomic_write_json(path, d)
