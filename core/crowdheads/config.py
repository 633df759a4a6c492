"""The scene file (TOML, format version 1) -> a validated, typed :class:`Scene`.

The format is documented field by field in ``sample_configs/real_rig_template.toml``.
:func:`load_scene` never lets a ``KeyError`` or a NaN through: every mistake raises one
:class:`SceneError` (a :class:`~crowdheads.errors.UserError`, exit code 2 in the CLI) whose
message names the file, the field and what was expected, e.g.::

    scene.toml: field camera 'left'.fx: expected a number > 0, got 'abc'
    scene.toml: field heightmap.lamda: unknown field (did you mean 'lam'?); allowed: h_min, ...

Field paths: ``scene.reference``, ``frames.stop``, ``heightmap.h_min``, ``tracking.theta_l``;
a camera is ``camera 'ID'`` once its id is known and ``camera[i]`` (0-based position of its
``[[camera]]`` table) before that.

Rules that are a choice (documented in the template too):

* the reference camera must *not* have a ``baseline`` (it is the distance *to* the
  reference); every other camera must have one, ``> 0`` metres;
* camera ids match ``[A-Za-z0-9_][A-Za-z0-9_.-]*`` (they end up in file names and columns);
* a distortion of all zeros is stored as ``None`` (pinhole camera, frames are not remapped);
* the calibration and annotations files are resolved but not required to exist
  (``crowdheads calibrate`` writes the first; ``validate`` reports whether they exist).

The parameter dataclasses validate themselves in ``__post_init__``, so
``dataclasses.replace(scene.heightmap, lam=0.2)`` (the GUI's and CLI's way to override a
parameter) is checked with the same rules; they raise :class:`ParameterError`.

Examples
--------
>>> p = HeightmapParams()
>>> p.n_labels, p.n_guard, p.n_body, round(float(p.heights[0]), 3), round(float(p.heights[-1]), 3)
(25, 8, 28, 0.7, 2.2)
>>> p.K_vu_effective
0.5
>>> import dataclasses
>>> dataclasses.replace(p, lam=-1)
Traceback (most recent call last):
...
crowdheads.config.ParameterError: heightmap.lam: expected a number >= 0, got -1
"""

from __future__ import annotations

import dataclasses
import difflib
import glob as _glob
import math
import os
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import UserError
from .frames import FrameError, is_glob, open_frames

__all__ = ["Scene", "CameraSpec", "FrameRange", "HeightmapParams", "TrackingParams",
           "SceneError", "ParameterError", "load_scene", "scene_from_dict", "FORMAT_VERSION"]

FORMAT_VERSION = 1
#: sane bounds: height labels (cost volume and BP grow with them; the defaults give 62),
#: head heights (metres), focal lengths and principal points (pixels), baselines (metres)
MAX_LABELS = 500
MAX_HEIGHT = 10.0
MAX_PIXELS = 1e6
MAX_BASELINE = 1e4
_ID_RE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.\-]*$")


# --------------------------------------------------------------------------- errors

class SceneError(UserError):
    """A mistake in a scene file.

    Attributes
    ----------
    file : str
        The scene file as given by the user.
    field : str or None
        Field path, e.g. ``"camera 'left'.fx"`` or ``"heightmap.h_min"``.
    detail : str
        What is wrong / what was expected.
    """

    def __init__(self, file, field: str | None, detail: str):
        self.file, self.field, self.detail = str(file), field, detail
        super().__init__(f"{file}: field {field}: {detail}" if field else f"{file}: {detail}")


class ParameterError(UserError, ValueError):
    """An invalid parameter value (``field`` e.g. ``"heightmap.lam"``, ``detail``)."""

    def __init__(self, field: str, detail: str):
        self.field, self.detail = field, detail
        super().__init__(f"{field}: {detail}")


def _describe(v) -> str:
    if isinstance(v, bool):
        return f"{str(v).lower()} (a boolean)"
    if isinstance(v, dict):
        return "a table"
    if isinstance(v, list):
        return f"a list {v!r}" if len(repr(v)) < 60 else f"a list of {len(v)} items"
    if isinstance(v, (float, np.floating)) and not math.isfinite(v):
        return str(float(v))
    if isinstance(v, np.generic):
        return repr(v.item())
    return repr(v)


def _number(fld: str, v, *, gt=None, ge=None, le=None, integer: bool = False, unit: str = ""):
    """Check one scalar parameter; return it as float (or int).

    ``gt``, ``ge`` and ``le`` are bounds (``le`` a sane physical upper bound, e.g. a focal
    length of at most a million pixels); ``unit`` is named in the message.
    """
    bound = (f" > {gt:g}" if gt is not None else "") + (f" >= {ge:g}" if ge is not None else "")
    full = bound     # the upper bound is named only to a number above it
    if le is not None:
        full += f"{' and' if full else ''} <= {le:g}{' ' + unit if unit else ''}"
    if integer:
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)):
            raise ParameterError(fld, f"expected an integer{bound}, got {_describe(v)}")
        v = int(v)
    else:
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
            raise ParameterError(fld, f"expected a number{bound}, got {_describe(v)}")
        if not math.isfinite(v):
            raise ParameterError(fld, f"expected a finite number{bound}, got {_describe(v)}")
    if (gt is not None and not v > gt) or (ge is not None and not v >= ge) or \
            (le is not None and not v <= le):
        raise ParameterError(fld, f"expected {'an integer' if integer else 'a number'}{full}, got {v!r}")
    return v if integer else float(v)


def _boolean(fld: str, v) -> bool:
    """Check one boolean parameter (TOML ``true`` / ``false``)."""
    if not isinstance(v, (bool, np.bool_)):
        raise ParameterError(fld, f"expected true or false, got {_describe(v)}")
    return bool(v)


def _set(obj, name, value):
    object.__setattr__(obj, name, value)


# --------------------------------------------------------------------------- parameters

@dataclass(frozen=True)
class FrameRange:
    """Frames to use: ``range(start, stop, step)``; ``stop=None`` means to the end."""

    start: int = 0
    stop: int | None = None
    step: int = 1

    def __post_init__(self):
        _set(self, "start", _number("frames.start", self.start, ge=0, integer=True))
        if self.stop is not None:
            _set(self, "stop", _number("frames.stop", self.stop, gt=self.start, integer=True))
        _set(self, "step", _number("frames.step", self.step, ge=1, integer=True))

    def indices(self, n_frames: int) -> range:
        """Frame indices for a source of ``n_frames`` frames.

        Raises
        ------
        ParameterError
            If the range does not fit in ``n_frames``.
        """
        if self.start >= n_frames:
            raise ParameterError("frames.start", f"expected less than {n_frames} (the number of "
                                                 f"frames), got {self.start}")
        if self.stop is not None and self.stop > n_frames:
            raise ParameterError("frames.stop", f"expected at most {n_frames} (the number of "
                                                f"frames), got {self.stop}")
        return range(self.start, n_frames if self.stop is None else self.stop, self.step)

    @classmethod
    def parse(cls, text: str) -> FrameRange:
        """``"START:STOP[:STEP]"`` (either end may be empty), e.g. ``"0:500"``, ``"10::2"``.

        Examples
        --------
        >>> FrameRange.parse("10::2")
        FrameRange(start=10, stop=None, step=2)
        """
        parts = str(text).split(":")
        if not 1 <= len(parts) <= 3:
            raise ParameterError("frames", f"expected START:STOP[:STEP], got {text!r}")
        try:
            vals = [int(p) if p.strip() else None for p in parts]
        except ValueError:
            raise ParameterError("frames", f"expected integers START:STOP[:STEP], got {text!r}") from None
        if len(vals) == 1:  # a single frame
            return cls(vals[0] or 0, (vals[0] or 0) + 1, 1)
        start, stop = vals[0], vals[1]
        step = vals[2] if len(vals) == 3 else None
        return cls(0 if start is None else start, stop, 1 if step is None else step)

    def __str__(self) -> str:
        return f"{self.start}:{'' if self.stop is None else self.stop}:{self.step}"


@dataclass(frozen=True)
class HeightmapParams:
    """Height-map parameters (paper section 3).

    ``h_min, h_max, dh`` are the paper's.  The paper gives no values for ``K`` and ``K_du``
    and several for ``lam``: the defaults here were tuned on synthetic scenes (960x540, the
    DAISY layout of :mod:`crowdheads.heightmap.daisy`; ``docs/method.md``).  ``K_vu``
    defaults to 0.5, well below the paper's ``K_vu = K``, which labels far more ground pixels
    on these scenes; ``K_vu = None`` here (or the same number as ``K`` in the scene file)
    restores ``K_vu = K``.  The fields after ``bp_iterations`` are extensions of the paper;
    each has a value that turns it off and gives the paper's model back.

    Attributes
    ----------
    h_min, h_max : float
        Pedestrian head heights, metres (``h_min < h_max``): the paper's search interval;
        BP also searches the body band below ``h_min`` and the guard band above ``h_max``,
        and the detector keeps only pixels at ``h_min`` or above.
    dh : float
        Height label step ``Delta_h``, metres; must divide ``h_max - h_min``.
    lam : float
        Regularisation weight ``lambda`` of Eq. (2), ``>= 0``.  Default 0.45, tuned together
        with ``fine_weight = 0.5`` (with the single descriptor, ``fine_weight = 0``, 0.6 does
        better).
    K : float
        Truncation of the height-gradient term, Eq. (6), in labels, ``> 0``.
    K_du : float
        Data cost of the unknown label ``K_{d,u}``, ``>= 0``.
    K_vu : float or None
        Pairwise cost unknown <-> known, Eq. (7); None means ``K`` (the paper's choice),
        see :attr:`K_vu_effective`.
    head_length : float
        ``L`` of Eq. (4), metres, ``> 0``.
    bp_iterations : int
        Maximum number of loopy-BP iterations, ``>= 1``.
    ground_margin : float or None
        Ground evidence (an extension, :mod:`crowdheads.heightmap.ground`): the unknown label
        costs ``min(K_du, G_p + ground_margin)`` with ``G_p`` the DAISY distance to the
        neighbours warped into the reference by the ground homography (same units as
        ``K_du``), so that visible ground is labelled unknown instead of taking a head height.
        Default 0.2.  None (or any negative number, which is stored as None): off, the
        paper's constant ``K_du``.
    h_guard : float
        Guard band (an extension): BP also gets the labels ``h_max + dh, ..., h_max + h_guard``
        (a multiple of ``dh``; 0 = the paper's label set).  A surface taller than ``h_max``
        (a facade) is then labelled in the band instead of being clipped to ``h_max``, and the
        detector drops the clusters made of such points (:class:`crowdheads.detect.DetectParams`
        ``max_tall_fraction``).  Height maps report the band's heights as they are
        (> ``h_max``).  Default 0.2 m.
    h_body : float
        Body band (an extension): BP also gets the labels ``h_min - h_body, ..., h_min - dh``
        (a multiple of ``dh``, at most ``h_min``; 0 = the paper's label set).  Bodies,
        shoulders and arms (true heights 0.5-1.35 m) have no label in ``[h_min, h_max]``:
        without the band they take whichever head height matches a little better than
        ``K_du`` and project to the ground as phantom heads in front of the person.  With it
        they are labelled in the band, height maps report those heights (< ``h_min``) and the
        detector ignores them (:func:`crowdheads.detect.detect_heads` ``h_min``).  Default
        (None): 0.7 m, or the largest multiple of ``dh`` at most ``min(0.7, h_min)`` when
        ``dh`` does not divide 0.7 or ``h_min`` is lower (labels from 0.70 m with the paper's
        ``h_min, dh``, 28 more).  It costs time: the cost volume and BP grow with the number
        of labels (62 instead of 34).
    fine_weight : float
        Two-scale data term (an extension, default 0.5): the cost of Eq. (3) becomes
        ``(1 - w) D + w D_fine`` with ``D_fine`` the same Eq. (3) on a finer DAISY (half the
        radius, one ring; :class:`crowdheads.heightmap.HeightMapper`); ``w`` in ``[0, 1]``,
        0 = the paper's single descriptor.  The fine descriptor sees less of the background
        around a small head.  With the default layout the fine descriptor is the main one's
        centre and inner ring (same positions and smoothing), so it costs only a second
        weighted mean over the 17 distances (:func:`crowdheads.heightmap.daisy.prefix_histograms`);
        other layouts compute it as a second descriptor set.
    occlusion_margin : float or None
        Occlusion margin (an extension, default 0.1; None or a negative number: the paper's
        mean): a height label costs ``min(mean_j D^j, min_j D^j + tau)`` over the neighbours
        ``j`` that see the point instead of the mean of Eq. (3), so a head hidden behind
        another one in one neighbour costs at most ``tau`` more than in the neighbour that
        sees it; where both match alike (``|D^1 - D^2| <= 2 tau``) it is the mean (same units
        as ``K_du``; :func:`crowdheads.heightmap.cost.cost_volume`).  It makes BP's stopping
        rule fire a few iterations later.
    support_gamma : float or None
        Adaptive support weights (an extension, default 3.0; None or a number <= 0: off, the
        paper's plain mean over the histograms): each histogram of a reference descriptor
        weighs ``exp(-||c(p + o_s) - c(p)|| / gamma)`` by its colour difference to the
        descriptor's centre in the reference image (CIE Lab), normalised, so that the
        histograms that fall on the background behind a head count less
        (:mod:`crowdheads.heightmap.support`).
    contrast_sigma : float or None
        Contrast-sensitive truncation (an extension, Lab units; default None or any number
        <= 0: off, the paper's ``K`` on every edge): the edge ``(p, q)`` truncates at
        ``K_pq = min(K, max(K_min, K exp(-||c_p - c_q|| / contrast_sigma)))`` with ``c`` the
        reference image's CIE Lab colour, so a jump between two surfaces is cheap where the
        image has an edge (:mod:`crowdheads.heightmap.contrast`).  A height-map setting
        (``contrast_sigma = 6``, ``K_vu = 0.8`` gives more complete head tops), off by default
        because it costs the detector precision: body pixels take the height of a
        neighbouring head where a colour edge makes the jump cheap, and the detector projects
        them to the ground as extra heads.
    K_min : float
        Floor of the contrast-sensitive truncation, labels (default 0.5, ``>= 0``).
    """

    h_min: float = 1.40
    h_max: float = 2.00
    dh: float = 0.025
    lam: float = 0.45
    K: float = 5.0
    K_du: float = 0.70
    K_vu: float | None = 0.5
    head_length: float = 0.25
    bp_iterations: int = 30
    ground_margin: float | None = 0.2
    h_guard: float = 0.2
    h_body: float | None = None
    fine_weight: float = 0.5
    occlusion_margin: float | None = 0.1
    support_gamma: float | None = 3.0
    contrast_sigma: float | None = None
    K_min: float = 0.5

    def __post_init__(self):
        f = "heightmap."
        _set(self, "h_min", _number(f + "h_min", self.h_min, ge=0))
        _set(self, "h_max", _number(f + "h_max", self.h_max, gt=0, le=MAX_HEIGHT, unit="m"))
        if not self.h_min < self.h_max:
            raise ParameterError(f + "h_min", f"expected h_min < h_max, got h_min = {self.h_min:g} "
                                              f"and h_max = {self.h_max:g}")
        _set(self, "dh", _number(f + "dh", self.dh, gt=0))
        n = (self.h_max - self.h_min) / self.dh
        if n + 1 > MAX_LABELS:
            raise ParameterError(f + "dh", f"{self.h_max - self.h_min:g} m / dh = {self.dh:g} m gives "
                                           f"{n + 1:.4g} height labels, expected at most {MAX_LABELS} "
                                           f"(memory and time grow with them): use a larger dh "
                                           f"(default 0.025) or a narrower h_min .. h_max")
        if abs(n - round(n)) > 1e-6 * max(1.0, n):
            raise ParameterError(f + "dh", f"expected a step that divides h_max - h_min = "
                                           f"{self.h_max - self.h_min:g} m, got {self.dh:g} "
                                           f"({n:.4g} steps)")
        _set(self, "lam", _number(f + "lam", self.lam, ge=0))
        _set(self, "K", _number(f + "K", self.K, gt=0))
        _set(self, "K_du", _number(f + "K_du", self.K_du, ge=0))
        if self.K_vu is not None:
            _set(self, "K_vu", _number(f + "K_vu", self.K_vu, ge=0))
        _set(self, "head_length", _number(f + "head_length", self.head_length, gt=0))
        _set(self, "bp_iterations", _number(f + "bp_iterations", self.bp_iterations, ge=1,
                                            integer=True))
        if self.ground_margin is not None:
            m = _number(f + "ground_margin", self.ground_margin)
            _set(self, "ground_margin", None if m < 0 else m)     # negative: off
        w = _number(f + "fine_weight", self.fine_weight, ge=0)
        if w > 1:
            raise ParameterError(f + "fine_weight", f"expected a weight in [0, 1], got {w:g}")
        _set(self, "fine_weight", w)
        if self.occlusion_margin is not None:
            m = _number(f + "occlusion_margin", self.occlusion_margin)
            _set(self, "occlusion_margin", None if m < 0 else m)  # negative: off (the mean)
        if self.support_gamma is not None:
            g = _number(f + "support_gamma", self.support_gamma)
            _set(self, "support_gamma", None if g <= 0 else g)    # <= 0: off (the mean)
        if self.contrast_sigma is not None:
            c = _number(f + "contrast_sigma", self.contrast_sigma)
            _set(self, "contrast_sigma", None if c <= 0 else c)   # <= 0: off (the paper's K)
        _set(self, "K_min", _number(f + "K_min", self.K_min, ge=0))
        if self.h_body is None:     # the default: 0.7 m, on the label grid and above the ground
            nb = int(math.floor(min(0.7, self.h_min) / self.dh + 1e-9))
            _set(self, "h_body", round(nb * self.dh, 10))
        for band in ("h_guard", "h_body"):      # extra labels: whole steps of dh
            _set(self, band, _number(f + band, getattr(self, band), ge=0))
            k = getattr(self, band) / self.dh
            if abs(k - round(k)) > 1e-6 * max(1.0, k):
                raise ParameterError(f + band, f"expected a multiple of dh = {self.dh:g} m, got "
                                               f"{getattr(self, band):g} m ({k:.4g} steps)")
        n_all = self.n_body + self.n_labels + self.n_guard
        if n_all > MAX_LABELS:
            big = max((self.n_labels, "dh"), (self.n_body, "h_body"), (self.n_guard, "h_guard"))[1]
            raise ParameterError(f + big, f"dh = {self.dh:g} m gives {n_all} height labels with the "
                                           f"body and guard bands (h_body = {self.h_body:g} m, "
                                           f"h_guard = {self.h_guard:g} m), expected at most "
                                           f"{MAX_LABELS}: use a larger dh or narrower bands")
        if self.h_min - self.n_body * self.dh < -1e-9:
            raise ParameterError(f + "h_body", f"expected at most h_min = {self.h_min:g} m (the band "
                                               f"ends on the ground), got {self.h_body:g} m; set "
                                               f"heightmap.h_body (0 turns the band off)")

    @property
    def n_labels(self) -> int:
        """Number of height labels ``L`` (``0 .. L-1``; label ``L`` is *unknown*)."""
        return int(round((self.h_max - self.h_min) / self.dh)) + 1

    @property
    def n_guard(self) -> int:
        """Number of guard labels above ``h_max`` (``h_guard / dh``)."""
        return int(round(self.h_guard / self.dh))

    @property
    def n_body(self) -> int:
        """Number of body labels below ``h_min`` (``h_body / dh``)."""
        return int(round(self.h_body / self.dh))

    @property
    def h_floor(self) -> float:
        """Height of label 0, ``h_min - h_body``, metres (>= 0)."""
        return max(0.0, round(self.h_min - self.n_body * self.dh, 9))

    @property
    def unknown_label(self) -> int:
        """Index of the *unknown* label (``= n_body + n_labels + n_guard``, after the guard band)."""
        return self.n_body + self.n_labels + self.n_guard

    @property
    def heights(self) -> np.ndarray:
        """Heights of the BP labels, ``h_floor + k dh`` up to ``h_max + h_guard``,
        (n_body + n_labels + n_guard,) float32 metres: the body band, then ``[h_min, h_max]``
        (labels ``n_body .. n_body + n_labels - 1``), then the guard band."""
        return (self.h_floor + self.dh * np.arange(self.unknown_label)).astype(np.float32)

    @property
    def h_mid(self) -> float:
        """Centre ``h_bar`` of the height interval (used by Eq. 4), metres."""
        return 0.5 * (self.h_min + self.h_max)

    @property
    def K_vu_effective(self) -> float:
        """``K_vu`` if set, else ``K`` (the paper's ``K_{V,u} = K``)."""
        return self.K if self.K_vu is None else self.K_vu

    def label_heights(self, labels: np.ndarray) -> np.ndarray:
        """Height map (float32 metres, NaN for the unknown label) from integer labels.

        Examples
        --------
        >>> HeightmapParams(h_guard=0, h_body=0).label_heights(np.array([0, 24, 25]))
        array([1.4, 2. , nan], dtype=float32)
        """
        labels = np.asarray(labels)
        table = np.append(self.heights, np.float32(np.nan))
        return table[np.clip(labels, 0, self.unknown_label)]


@dataclass(frozen=True)
class TrackingParams:
    """Temporal filtering parameters (paper section 3, "Temporal filtering").

    Attributes
    ----------
    theta_d : float
        Max distance to the linearly predicted tracklet position, metres, ``>= 0``.
    theta_h : float
        Max difference to the tracklet's mean height, metres, ``>= 0``.
    theta_l : int
        Tracklets of length ``<= theta_l`` are dropped (0 keeps all), ``>= 0``; with
        ``max_gap > 1`` (the default 3) of length ``<= theta_l + max_gap - 1`` (see ``max_gap``).
    min_refs : int
        With multi-reference detection only (``crowdheads detect --references all``, the
        default, an extension, :mod:`crowdheads.detect.fuse`): a tracklet is kept only if at least one
        of its detections was seen by this many references, ``>= 1`` (1 keeps all); like the
        length rule, off with ``theta_l = 0`` (every detection kept).
    max_gap : int
        Processed frames a tracklet may miss and still be extended, ``>= 0`` (an extension,
        :func:`crowdheads.detect.tracklets.link_tracklets`; 0 = the paper's step 5, a
        tracklet not extended ends).  Above 1 a tracklet must also hold more than
        ``theta_l + max_gap - 1`` detections to be kept
        (:func:`crowdheads.detect.tracklets.length_threshold`), so that phantoms scattered
        over a few frames do not chain into kept tracklets.  Default 3.
    fill_gaps : bool
        With ``max_gap > 0``: write an interpolated detection (``support = 0``) in each frame
        a kept tracklet missed (:func:`crowdheads.detect.tracklets.fill_gaps`).
    predict_window : int
        The paper's "linearly predicted" tracklet position is the least-squares line through
        the tracklet's last ``predict_window`` detections, ``>= 1`` (default 5, which averages
        the detector's position noise; 2 = the line through the last two,
        ``p_k + (p_k - p_{k-1})``; 1 = the last position; :mod:`crowdheads.detect.tracklets`).
    """

    theta_d: float = 0.20
    theta_h: float = 0.15
    theta_l: int = 1
    min_refs: int = 2
    max_gap: int = 3
    fill_gaps: bool = True
    predict_window: int = 5

    def __post_init__(self):
        _set(self, "theta_d", _number("tracking.theta_d", self.theta_d, ge=0))
        _set(self, "theta_h", _number("tracking.theta_h", self.theta_h, ge=0))
        _set(self, "theta_l", _number("tracking.theta_l", self.theta_l, ge=0, integer=True))
        _set(self, "min_refs", _number("tracking.min_refs", self.min_refs, ge=1, integer=True))
        _set(self, "max_gap", _number("tracking.max_gap", self.max_gap, ge=0, integer=True))
        _set(self, "fill_gaps", _boolean("tracking.fill_gaps", self.fill_gaps))
        _set(self, "predict_window", _number("tracking.predict_window", self.predict_window, ge=1,
                                             integer=True))


# --------------------------------------------------------------------------- scene

def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class CameraSpec:
    """One camera of the scene file.

    Attributes
    ----------
    id : str
    frames : Path or str
        Absolute ``Path`` of a video file, a folder or an image; or an absolute glob
        pattern (a ``str``, and only then a ``str``), resolved relative to the scene file.
    K : (3, 3) float64 array
        Intrinsics, pixels (read-only).
    distortion : (5,) float64 array or None
        k1 k2 p1 p2 k3 (OpenCV order); None for a pinhole camera.
    baseline : float or None
        Laser-measured distance to the reference camera, metres (None for the reference).
    n_frames : int or None
        Number of frames (known when the scene was loaded with ``check_frames=True``).
    size : (int, int) or None
        Frame size ``(width, height)`` (idem).
    intrinsics_file : Path or None
        The OpenCV FileStorage file K came from, if any.
    vertical_vp : (2,) or (3,) float64 array or None
        Vertical vanishing point given by hand, pixels ``[x, y]`` or homogeneous ``[x, y, w]``
        (``w = 0`` for a point at infinity); for scenes without buildings.
    horizon : (3,) float64 array or None
        Ground vanishing line given by hand, ``[a, b, c]`` with ``a x + b y + c = 0``.
    """

    id: str
    frames: Path | str
    K: np.ndarray
    distortion: np.ndarray | None = None
    baseline: float | None = None
    n_frames: int | None = None
    size: tuple[int, int] | None = None
    intrinsics_file: Path | None = None
    vertical_vp: np.ndarray | None = None
    horizon: np.ndarray | None = None

    def __post_init__(self):
        for name, sizes in (("vertical_vp", (2, 3)), ("horizon", (3,))):
            val = getattr(self, name)
            if val is None:
                continue
            a = np.asarray(val, dtype=np.float64).ravel()
            if a.size not in sizes or not np.all(np.isfinite(a)) or not np.any(a):
                raise ParameterError(f"camera {self.id!r}.{name}",
                                     f"expected {' or '.join(map(str, sizes))} finite numbers, not all 0")
            if name == "horizon" and np.hypot(a[0], a[1]) == 0:
                raise ParameterError(f"camera {self.id!r}.horizon", "a and b of [a, b, c] are both 0: "
                                                                   "that is not a line")
            _set(self, name, _readonly(a))
        K = np.asarray(self.K, dtype=np.float64)
        if K.shape != (3, 3) or not np.all(np.isfinite(K)):
            raise ParameterError(f"camera {self.id!r}.K", "expected a finite 3x3 matrix")
        _set(self, "K", _readonly(K))
        if self.distortion is not None:
            d = np.asarray(self.distortion, dtype=np.float64).ravel()
            if d.shape != (5,) or not np.all(np.isfinite(d)):
                raise ParameterError(f"camera {self.id!r}.distortion",
                                     "expected 5 finite numbers k1 k2 p1 p2 k3")
            _set(self, "distortion", _readonly(d) if np.any(d != 0) else None)
        if isinstance(self.frames, str) and not is_glob(self.frames):
            _set(self, "frames", Path(self.frames))
        elif not isinstance(self.frames, (str, Path)):
            _set(self, "frames", Path(self.frames))

    fx = property(lambda self: float(self.K[0, 0]), doc="focal length x, pixels")
    fy = property(lambda self: float(self.K[1, 1]), doc="focal length y, pixels")
    cx = property(lambda self: float(self.K[0, 2]), doc="principal point x, pixels")
    cy = property(lambda self: float(self.K[1, 2]), doc="principal point y, pixels")

    @property
    def is_glob(self) -> bool:
        """True if :attr:`frames` is a glob pattern."""
        return isinstance(self.frames, str)


@dataclass(frozen=True, eq=False)
class Scene:
    """A validated scene file (see :func:`load_scene`).

    Attributes
    ----------
    path : Path
        The scene file (absolute).
    name : str
    reference : str
        Id of the reference camera.
    cameras : tuple of CameraSpec
        In file order.
    frames : FrameRange
    calibration, annotations : Path or None
        Absolute paths (may not exist yet).
    heightmap : HeightmapParams
    tracking : TrackingParams
    """

    path: Path
    name: str
    reference: str
    cameras: tuple
    frames: FrameRange = field(default_factory=FrameRange)
    calibration: Path | None = None
    annotations: Path | None = None
    heightmap: HeightmapParams = field(default_factory=HeightmapParams)
    tracking: TrackingParams = field(default_factory=TrackingParams)

    def __post_init__(self):
        _set(self, "cameras", tuple(self.cameras))
        ids = [c.id for c in self.cameras]
        if len(set(ids)) != len(ids):
            raise ParameterError("camera", f"camera ids must be unique, got {ids}")
        if self.reference not in ids:
            raise ParameterError("scene.reference", f"{self.reference!r} is not one of the camera "
                                                    f"ids {ids}")

    @property
    def directory(self) -> Path:
        """Folder of the scene file (relative paths in it are relative to this)."""
        return Path(self.path).parent

    @property
    def camera_ids(self) -> tuple[str, ...]:
        return tuple(c.id for c in self.cameras)

    def camera(self, id: str) -> CameraSpec:
        """The camera with this id (:class:`ParameterError` naming the ids if there is none)."""
        for c in self.cameras:
            if c.id == id:
                return c
        raise ParameterError("camera", f"no camera {id!r} in scene {self.path} "
                                       f"(cameras: {', '.join(self.camera_ids)})")

    @property
    def reference_camera(self) -> CameraSpec:
        return self.camera(self.reference)

    @property
    def neighbours(self) -> tuple[CameraSpec, ...]:
        """The non-reference cameras, in file order."""
        return tuple(c for c in self.cameras if c.id != self.reference)

    @property
    def n_frames(self) -> int | None:
        """Frames per camera (None if the scene was loaded without checking frames)."""
        return self.cameras[0].n_frames

    def frame_indices(self, n_frames: int | None = None) -> range:
        """Indices selected by :attr:`frames` (``n_frames`` defaults to :attr:`n_frames`)."""
        n = self.n_frames if n_frames is None else n_frames
        if n is None:
            if self.frames.stop is None:
                raise ParameterError("frames.stop", "the number of frames is unknown (scene loaded "
                                                    "with check_frames=False): give n_frames")
            return range(self.frames.start, self.frames.stop, self.frames.step)
        return self.frames.indices(n)


# --------------------------------------------------------------------------- parsing

# [evaluation] is checked by crowdheads.evaluate
_TOP = ("scene", "frames", "camera", "heightmap", "tracking", "evaluation")
_SCENE_KEYS = ("version", "name", "reference", "calibration", "annotations")
_CAMERA_KEYS = ("id", "frames", "fx", "fy", "cx", "cy", "distortion", "intrinsics", "baseline",
                "vertical_vp", "horizon")
_FRAMES_KEYS = tuple(f.name for f in dataclasses.fields(FrameRange))
_HEIGHTMAP_KEYS = tuple(f.name for f in dataclasses.fields(HeightmapParams))
_TRACKING_KEYS = tuple(f.name for f in dataclasses.fields(TrackingParams))


class _Parser:
    def __init__(self, path: Path, label: str):
        self.path, self.label = path, label
        self.base = path.resolve().parent

    def error(self, fld, detail) -> SceneError:
        return SceneError(self.label, fld, detail)

    def unknown(self, table: dict, allowed, prefix: str):
        for k in table:
            if k not in allowed:
                close = difflib.get_close_matches(k, allowed, n=1, cutoff=0.6)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                where = f"{prefix}.{k}" if prefix else k
                home = [t for t, keys in (("[scene]", _SCENE_KEYS), ("[[camera]]", _CAMERA_KEYS),
                                          ("[frames]", _FRAMES_KEYS), ("[heightmap]", _HEIGHTMAP_KEYS),
                                          ("[tracking]", _TRACKING_KEYS)) if k in keys]
                if not prefix and home:
                    hint = f" (it belongs inside the table {' or '.join(home)})"
                raise self.error(where, f"unknown field{hint}; allowed: {', '.join(allowed)}")

    def table(self, d: dict, key: str, required: bool = False) -> dict:
        v = d.get(key)
        if v is None:
            if required:
                raise self.error(key, f"missing: expected a [{key}] table")
            return {}
        if not isinstance(v, dict):
            raise self.error(key, f"expected a [{key}] table, got {_describe(v)}")
        return v

    def string(self, d: dict, key: str, fld: str, required: bool = False, what: str = "a string"):
        if key not in d:
            if required:
                raise self.error(fld, f"missing: expected {what}")
            return None
        v = d[key]
        if not isinstance(v, str) or not v.strip():
            raise self.error(fld, f"expected {what}, got {_describe(v)}")
        return v

    def filepath(self, d: dict, key: str, fld: str, required: bool = False, what: str = "a path"):
        s = self.string(d, key, fld, required, what)
        if s is None:
            return None
        p = os.path.expanduser(s)
        return p if os.path.isabs(p) else str(self.base / p)

    def number(self, d: dict, key: str, fld: str, **kw):
        try:
            return _number(fld, d[key], **kw)
        except ParameterError as e:
            raise self.error(fld, e.detail) from None

    def params(self, cls, d: dict, key: str, allowed):
        tbl = self.table(d, key)
        self.unknown(tbl, allowed, key)
        try:
            return cls(**tbl)
        except ParameterError as e:
            raise self.error(e.field, e.detail) from None

    # -- sections ----------------------------------------------------------------------
    def scene(self, d: dict, check_frames: bool) -> Scene:
        if not isinstance(d, dict):
            raise self.error(None, "expected TOML tables at the top level")
        self.unknown(d, _TOP, "")
        s = self.table(d, "scene", required=True)
        self.unknown(s, _SCENE_KEYS, "scene")
        if "version" not in s:
            raise self.error("scene.version", f"missing: expected version = {FORMAT_VERSION}")
        v = s["version"]
        if isinstance(v, bool) or v != FORMAT_VERSION:
            raise self.error("scene.version", f"expected {FORMAT_VERSION} (the scene format this "
                                              f"crowdheads reads), got {_describe(v)}")
        name = self.string(s, "name", "scene.name") or self.path.stem
        reference = self.string(s, "reference", "scene.reference", required=True,
                                what="the id of the reference camera")
        calibration = self.filepath(s, "calibration", "scene.calibration")
        annotations = self.filepath(s, "annotations", "scene.annotations")

        cams = self.cameras(d, reference)
        frames = self.params(FrameRange, d, "frames", _FRAMES_KEYS)
        heightmap = self.params(HeightmapParams, d, "heightmap", _HEIGHTMAP_KEYS)
        tracking = self.params(TrackingParams, d, "tracking", _TRACKING_KEYS)
        scene = Scene(self.path.resolve(), name, reference, tuple(cams), frames,
                      None if calibration is None else Path(calibration),
                      None if annotations is None else Path(annotations), heightmap, tracking)
        return self.check_frames(scene) if check_frames else scene

    def cameras(self, d: dict, reference: str) -> list[CameraSpec]:
        if "camera" not in d:
            raise self.error("camera", "missing: expected three or more [[camera]] tables")
        raw = d["camera"]
        if isinstance(raw, dict):
            raise self.error("camera", "expected one [[camera]] table per camera (an array of "
                                       "tables: write [[camera]], not [camera])")
        if not isinstance(raw, list) or not all(isinstance(c, dict) for c in raw):
            raise self.error("camera", f"expected [[camera]] tables, got {_describe(raw)}")
        if len(raw) < 3:
            raise self.error("camera", f"expected three or more [[camera]] tables (a reference "
                                       f"and two neighbours), got {len(raw)}")
        parsed, seen = [], {}
        for i, c in enumerate(raw):
            cid = self.string(c, "id", f"camera[{i}].id", required=True, what="a camera id string")
            if not _ID_RE.match(cid):
                raise self.error(f"camera[{i}].id", f"expected letters, digits, '_', '-' or '.' "
                                                    f"(no spaces), got {cid!r}")
            if cid in seen:
                raise self.error(f"camera[{i}].id", f"duplicate id {cid!r} (also camera[{seen[cid]}]); "
                                                    f"ids must be unique")
            seen[cid] = i
            parsed.append(self.camera(c, cid))
        ids = [c[0] for c in parsed]
        if reference not in ids:
            raise self.error("scene.reference", f"{reference!r} is not one of the camera ids "
                                                f"({', '.join(map(repr, ids))})")
        out = []
        for (cid, frames, K, dist, xml), c in zip(parsed, raw):
            pre = f"camera {cid!r}"
            if cid == reference:
                if "baseline" in c:
                    raise self.error(f"{pre}.baseline", "not allowed on the reference camera (a "
                                                        "baseline is the distance of a neighbour "
                                                        "*to* the reference); remove it")
                baseline = None
            else:
                if "baseline" not in c:
                    raise self.error(f"{pre}.baseline", f"missing: expected the laser-measured "
                                                        f"distance to the reference camera "
                                                        f"{reference!r}, metres (> 0)")
                baseline = self.number(c, "baseline", f"{pre}.baseline", gt=0, le=MAX_BASELINE,
                                       unit="m")
            manual = {}
            for name, what in (("vertical_vp", "[x, y] pixels (or [x, y, w])"), ("horizon", "[a, b, c]")):
                if name in c:
                    v = c[name]
                    if not isinstance(v, list):
                        raise self.error(f"{pre}.{name}", f"expected a list {what}, got {_describe(v)}")
                    manual[name] = [self.number({"v": x}, "v", f"{pre}.{name}[{k}]") for k, x in enumerate(v)]
            try:
                out.append(CameraSpec(cid, frames, K, dist, baseline, intrinsics_file=xml, **manual))
            except ParameterError as e:
                raise self.error(e.field, e.detail) from None
        return out

    def camera(self, c: dict, cid: str):
        pre = f"camera {cid!r}"
        self.unknown(c, _CAMERA_KEYS, pre)
        raw = self.string(c, "frames", f"{pre}.frames", required=True,
                          what="a video file, a folder of images or a glob like 'left/*.png'")
        raw = os.path.expanduser(raw)
        if is_glob(raw):  # a pattern (str); the scene folder itself may contain '[' etc.
            frames = raw if os.path.isabs(raw) else os.path.join(_glob.escape(str(self.base)), raw)
        else:
            frames = Path(raw) if os.path.isabs(raw) else self.base / raw
        inline = [k for k in ("fx", "fy", "cx", "cy") if k in c]
        if "intrinsics" in c:
            if inline:
                raise self.error(f"{pre}.intrinsics", f"give either fx, fy, cx, cy or intrinsics = "
                                                      f"'file.xml', not both (found {', '.join(inline)})")
            if "distortion" in c:
                raise self.error(f"{pre}.distortion", "not allowed with intrinsics = 'file.xml' "
                                                      "(the distortion comes from its node "
                                                      "distortion_coefficients); remove it")
            xml = Path(self.filepath(c, "intrinsics", f"{pre}.intrinsics",
                                 what="the path of an OpenCV FileStorage XML file"))
            K, dist = self.xml(xml, f"{pre}.intrinsics")
            return cid, frames, K, dist, xml
        if not inline:
            raise self.error(f"{pre}.fx", "missing: expected fx, fy, cx, cy (pixels) or "
                                          "intrinsics = 'file.xml'")
        vals = {}
        for k in ("fx", "fy", "cx", "cy"):
            if k not in c:
                raise self.error(f"{pre}.{k}", "missing: expected a number, pixels (fx, fy, cx, cy "
                                               "go together)")
            vals[k] = self.number(c, k, f"{pre}.{k}", **({"gt": 0} if k in ("fx", "fy") else
                                                         {"ge": -MAX_PIXELS}), le=MAX_PIXELS,
                                  unit="pixels")
        K = np.array([[vals["fx"], 0, vals["cx"]], [0, vals["fy"], vals["cy"]], [0, 0, 1]], float)
        dist = None
        if "distortion" in c:
            dv = c["distortion"]
            fld = f"{pre}.distortion"
            if not isinstance(dv, list) or len(dv) != 5:
                raise self.error(fld, f"expected a list of 5 numbers [k1, k2, p1, p2, k3], "
                                      f"got {_describe(dv)}")
            dist = np.array([self.number({"d": x}, "d", f"{fld}[{k}]") for k, x in enumerate(dv)])
        return cid, frames, K, dist, None

    def xml(self, path: Path, fld: str):
        import cv2

        if not path.is_file():
            raise self.error(fld, f"intrinsics file {path} does not exist")
        old = cv2.utils.logging.getLogLevel()
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
        try:
            fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
            if not fs.isOpened():
                raise self.error(fld, f"cannot open {path} as an OpenCV FileStorage file")
            mats = {}
            for node in ("camera_matrix", "distortion_coefficients"):
                n = fs.getNode(node)
                if n.isNone():
                    try:
                        found = ", ".join(fs.root().keys()) or "none"
                    except cv2.error:
                        found = "?"
                    raise self.error(fld, f"{path} has no node {node} (expected nodes camera_matrix "
                                          f"and distortion_coefficients; found: {found})")
                mats[node] = n.mat()
            fs.release()
        except SceneError:
            raise
        except Exception as e:  # cv2.error / SystemError from the parser
            msg = str(getattr(e, "__cause__", None) or e).strip().splitlines()[-1]
            raise self.error(fld, f"cannot parse {path} as an OpenCV FileStorage file (XML/YAML): "
                                  f"{msg}") from None
        finally:
            cv2.utils.logging.setLogLevel(old)
        K, d = mats["camera_matrix"], mats["distortion_coefficients"]
        if K is None or K.shape != (3, 3):
            raise self.error(fld, f"{path}: camera_matrix: expected a 3x3 matrix, got "
                                  f"{'no matrix' if K is None else 'shape ' + str(K.shape)}")
        K = K.astype(np.float64)
        if not np.all(np.isfinite(K)):
            raise self.error(fld, f"{path}: camera_matrix contains NaN or infinity")
        if not np.allclose(K[2], [0, 0, 1]) or K[1, 0] != 0 or not (K[0, 0] > 0 and K[1, 1] > 0):
            raise self.error(fld, f"{path}: camera_matrix: expected [[fx, s, cx], [0, fy, cy], "
                                  f"[0, 0, 1]] with fx, fy > 0, got {K.tolist()}")
        if d is None:
            raise self.error(fld, f"{path}: distortion_coefficients: expected 4 or 5 numbers "
                                  f"(k1 k2 p1 p2 [k3]), got no matrix")
        d = d.astype(np.float64).ravel()
        if d.size < 4 or (d.size > 5 and np.any(d[5:] != 0)):
            raise self.error(fld, f"{path}: distortion_coefficients: expected 4 or 5 numbers "
                                  f"(k1 k2 p1 p2 [k3]; higher-order models are not supported), "
                                  f"got {d.size}")
        if not np.all(np.isfinite(d)):
            raise self.error(fld, f"{path}: distortion_coefficients contains NaN or infinity")
        d5 = np.zeros(5)
        d5[:min(5, d.size)] = d[:5]
        return K, d5

    # -- frames ------------------------------------------------------------------------
    def check_frames(self, scene: Scene) -> Scene:
        sources = {}
        try:
            for c in scene.cameras:
                try:
                    sources[c.id] = open_frames(c)
                except FrameError as e:
                    raise self.error(f"camera {c.id!r}.frames", str(e)) from None
            counts = {cid: len(s) for cid, s in sources.items()}
            n_ref = counts[scene.reference]
            for cid, n in counts.items():
                if n != n_ref:
                    listing = ", ".join(f"{k}: {v}" for k, v in counts.items())
                    raise self.error(f"camera {cid!r}.frames",
                                     f"has {n} frames but the reference camera {scene.reference!r} "
                                     f"has {n_ref} ({listing}); all cameras need the same number "
                                     f"of synchronized frames")
            try:
                idx = scene.frames.indices(n_ref)
            except ParameterError as e:
                raise self.error(e.field, e.detail) from None
            cams = []
            for c in scene.cameras:
                src = sources[c.id]
                try:
                    src.verify(last=idx[-1])
                except FrameError as e:
                    raise self.error(f"camera {c.id!r}.frames", str(e)) from None
                w, h = src.size
                if not (-0.5 <= c.cx <= w - 0.5 and -0.5 <= c.cy <= h - 0.5):
                    fld = f"camera {c.id!r}." + ("intrinsics" if c.intrinsics_file else "cx")
                    raise self.error(fld, f"principal point (cx, cy) = ({c.cx:g}, {c.cy:g}) lies "
                                          f"outside the {w}x{h} frames; are the intrinsics for "
                                          f"another resolution?")
                cams.append(dataclasses.replace(c, n_frames=len(src), size=(w, h)))
        finally:
            for s in sources.values():
                s.close()
        return dataclasses.replace(scene, cameras=tuple(cams))


def scene_from_dict(d: dict, path: str | os.PathLike, check_frames: bool = True) -> Scene:
    """Validate an already-parsed scene (the dict of a TOML file) as if read from ``path``.

    Relative paths are resolved against ``path``'s folder; errors name ``path``.
    """
    path = Path(path)
    return _Parser(path, str(path)).scene(d, check_frames)


def load_scene(path: str | os.PathLike, check_frames: bool = True) -> Scene:
    """Read and validate a scene file.

    Parameters
    ----------
    path : path
        The TOML scene file.
    check_frames : bool
        Also open every camera's frames: they must exist and be readable (first and last
        used frame decoded, every image header read), share one size per camera, have the
        same count in every camera, and contain the frame range.  Fills
        :attr:`CameraSpec.n_frames` and :attr:`CameraSpec.size`.

    Returns
    -------
    Scene

    Raises
    ------
    SceneError
        For every mistake; the message names the file, the field and what was expected.
    """
    path = Path(path)
    label = str(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise SceneError(label, None, "scene file does not exist") from None
    except IsADirectoryError:
        raise SceneError(label, None, "is a folder; expected a scene file (.toml)") from None
    except OSError as e:
        raise SceneError(label, None, f"cannot read the scene file ({e.strerror or e})") from None
    try:
        d = tomllib.loads(data.decode("utf-8-sig"))   # a byte-order mark (Windows editors) is fine
    except UnicodeDecodeError:
        raise SceneError(label, None, "is not UTF-8 text; expected a TOML scene file") from None
    except tomllib.TOMLDecodeError as e:
        raise SceneError(label, None, f"not valid TOML: {e}") from None
    return _Parser(path, label).scene(d, check_frames)
