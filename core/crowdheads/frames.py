"""Frames in: one lazy :class:`FrameSource` per camera (image folder, glob or video).

A camera's ``frames`` entry of the scene file is one of

* a **video file** (anything OpenCV's FFMPEG backend opens: .mp4, .avi, .mkv, ...);
* a **folder**: every ``.png .jpg .jpeg .tif .tiff .bmp`` file in it, in natural name order
  (``f2.png`` before ``f10.png``; zero-padded names sort the same either way);
* a **glob** such as ``"left/*.png"`` (any of ``* ? [``): the matching files, natural order;
* a single image file (a one-frame sequence).

Opening a source never reads all frames: it lists the files (or opens the video) and reads
frames on demand.  :meth:`FrameSource.read` returns ``(H, W, 3) uint8`` **RGB**; when the
camera has non-zero lens distortion (k1 k2 p1 p2 k3, OpenCV order) the frame is undistorted
with the *same* ``K`` (maps of ``cv2.initUndistortRectifyMap`` computed once per source), so
every later stage sees a pinhole camera with the scene's intrinsics.

:meth:`FrameSource.verify` is the cheap consistency check used by
:func:`crowdheads.config.load_scene`: for an image sequence it decodes the first and the last
frame fully and reads only the *header* of every other file (PNG, JPEG, BMP and TIFF headers
are parsed here without decoding; other formats are decoded with ``cv2.imread``), so a
missing, empty or truncated-header file, or a frame of another size, is found at load time;
for a video it takes the frame count and size from the container and decodes the first and
the last frame of the range used.

Examples
--------
>>> import tempfile, numpy as np, cv2, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> for i in range(3):
...     _ = cv2.imwrite(str(d / f"f{i}.png"), np.full((4, 6, 3), i, np.uint8))
>>> src = open_frames(d)
>>> len(src), src.size, src.read(2).shape
(3, (6, 4), (4, 6, 3))
"""

from __future__ import annotations

import glob as _glob
import os
import re
import struct
import threading
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from .errors import UserError

if TYPE_CHECKING:  # pragma: no cover
    from .config import CameraSpec, Scene

__all__ = ["FrameError", "FrameSource", "ImageSequence", "VideoSource", "open_frames",
           "open_rig", "read_rig_frame", "list_images", "image_size", "is_glob",
           "IMAGE_EXTENSIONS"]

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp")


class FrameError(UserError):
    """A frame is missing, unreadable or of the wrong size (names camera, index and file)."""


def is_glob(pattern: str | os.PathLike) -> bool:
    """True if ``pattern`` contains a glob character (``* ? [``)."""
    return _glob.has_magic(str(pattern))


def _natural_key(p: Path):
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", p.name)] + [str(p)]


def list_images(frames: str | os.PathLike) -> list[Path]:
    """Image files of a folder (known image extensions) or a glob pattern, natural order.

    A ``str`` containing ``* ? [`` is a glob pattern; a ``Path`` is always a folder.

    Raises
    ------
    FrameError
        If the folder does not exist or nothing matches.
    """
    if isinstance(frames, str) and is_glob(frames):
        paths = [Path(p) for p in _glob.glob(frames) if os.path.isfile(p)]
        if not paths:
            raise FrameError(f"no files match the pattern {str(frames)!r}")
    else:
        folder = Path(frames)
        if not folder.is_dir():
            raise FrameError(f"{folder} is not a folder")
        paths = [p for p in folder.iterdir()
                 if p.suffix.lower() in IMAGE_EXTENSIONS and p.is_file()]
        if not paths:
            raise FrameError(f"folder {folder} has no images ({' '.join(IMAGE_EXTENSIONS)})")
    return sorted(paths, key=_natural_key)


# --------------------------------------------------------------------------- image headers

_JPEG_SOF = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}


def _jpeg_size(f) -> tuple[int, int] | None:
    f.seek(2)
    while True:
        b = f.read(1)
        if not b:
            return None
        if b != b"\xff":
            continue
        m = f.read(1)
        while m == b"\xff":  # fill bytes
            m = f.read(1)
        if not m:
            return None
        m = m[0]
        if m == 0xD8 or 0xD0 <= m <= 0xD7 or m == 0x01:  # stand-alone markers
            continue
        if m == 0xD9:  # EOI before any frame header
            return None
        seg = f.read(2)
        if len(seg) < 2:
            return None
        n = struct.unpack(">H", seg)[0]
        if m in _JPEG_SOF:
            data = f.read(5)
            if len(data) < 5:
                return None
            h, w = struct.unpack(">HH", data[1:5])
            return (w, h) if h > 0 and w > 0 else None
        f.seek(n - 2, os.SEEK_CUR)


def _tiff_size(f, head: bytes) -> tuple[int, int] | None:
    e = "<" if head[:2] == b"II" else ">"
    if struct.unpack(e + "H", head[2:4])[0] != 42:  # BigTIFF and others: decode instead
        return None
    f.seek(struct.unpack(e + "I", head[4:8])[0])
    raw = f.read(2)
    if len(raw) < 2:
        return None
    n = struct.unpack(e + "H", raw)[0]
    entries = f.read(12 * n)
    wh = {}
    for k in range(len(entries) // 12):
        tag, typ, _count = struct.unpack(e + "HHI", entries[12 * k: 12 * k + 8])
        val = entries[12 * k + 8: 12 * k + 12]
        if tag in (256, 257):
            wh[tag] = struct.unpack(e + "H", val[:2])[0] if typ == 3 else struct.unpack(e + "I", val)[0]
    if 256 in wh and 257 in wh and wh[256] > 0 and wh[257] > 0:
        return wh[256], wh[257]
    return None


def _header_size(path: Path) -> tuple[int, int] | None:
    """(width, height) from the file header, None if the format is not parsed here."""
    with open(path, "rb") as f:
        head = f.read(32)
        if head[:8] == b"\x89PNG\r\n\x1a\n":
            if head[12:16] != b"IHDR":
                return None
            return struct.unpack(">II", head[16:24])
        if head[:2] == b"\xff\xd8":
            return _jpeg_size(f)
        if head[:2] == b"BM" and len(head) >= 26:
            dib = struct.unpack("<I", head[14:18])[0]
            if dib == 12:
                return struct.unpack("<HH", head[18:22])
            w, h = struct.unpack("<ii", head[18:26])
            return (w, abs(h)) if w > 0 and h != 0 else None
        if head[:4] in (b"II*\x00", b"MM\x00*"):
            return _tiff_size(f, head)
    return None


def image_size(path: str | os.PathLike) -> tuple[int, int]:
    """Size ``(width, height)`` of an image file, from its header where possible.

    PNG, JPEG, BMP and classic TIFF headers are parsed without decoding the pixels; other
    files are decoded with ``cv2.imread``.

    Raises
    ------
    FrameError
        If the file is missing or not a readable image.
    """
    path = Path(path)
    try:
        size = _header_size(path)
    except FileNotFoundError:
        raise FrameError(f"image file {path} does not exist") from None
    except OSError as e:
        raise FrameError(f"cannot read image file {path} ({e.strerror or e})") from None
    except struct.error:
        size = None
    if size is not None:
        return int(size[0]), int(size[1])
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise FrameError(f"{path} is not a readable image")
    return int(img.shape[1]), int(img.shape[0])


# --------------------------------------------------------------------------- sources

class FrameSource:
    """Frames of one camera, read lazily.

    Attributes
    ----------
    camera_id : str
        Id of the camera (used in error messages).
    K : (3, 3) float64 array or None
        Intrinsics (needed only for undistortion).
    distortion : (5,) float64 array or None
        k1 k2 p1 p2 k3; None or all zeros means a pinhole camera (no remapping).
    """

    kind = "frames"

    def __init__(self, camera_id: str = "", K=None, distortion=None):
        self.camera_id = camera_id
        self.K = None if K is None else np.asarray(K, dtype=np.float64).reshape(3, 3)
        d = None if distortion is None else np.asarray(distortion, dtype=np.float64).ravel()
        self.distortion = d if d is not None and np.any(d != 0) else None
        if self.distortion is not None and self.K is None:
            raise ValueError("undistortion needs K")
        self._maps = None

    # -- interface ---------------------------------------------------------------------
    def __len__(self) -> int:  # pragma: no cover - abstract
        raise NotImplementedError

    @property
    def size(self) -> tuple[int, int]:  # pragma: no cover - abstract
        """Frame size ``(width, height)`` in pixels."""
        raise NotImplementedError

    def _read_bgr(self, index: int) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def describe(self) -> str:  # pragma: no cover - abstract
        """Where the frames come from, for messages and summaries."""
        raise NotImplementedError

    def verify(self, last: int | None = None) -> None:  # pragma: no cover - abstract
        """Cheap check that the frames exist, are readable and share one size.

        Parameters
        ----------
        last : int, optional
            Last frame index that will be used (default ``len(self) - 1``); it is decoded.
        """
        raise NotImplementedError

    def close(self) -> None:
        """Release the file handles (the source reopens on the next read)."""

    # -- shared ------------------------------------------------------------------------
    @property
    def undistorts(self) -> bool:
        """True if :meth:`read` removes lens distortion."""
        return self.distortion is not None

    def _where(self) -> str:
        return f"camera {self.camera_id!r}" if self.camera_id else self.describe()

    def _check_index(self, index) -> int:
        if isinstance(index, (bool, np.bool_)) or not isinstance(index, (int, np.integer)):
            raise TypeError(f"frame index must be an integer, got {index!r}")
        index = int(index)
        n = len(self)
        if not 0 <= index < n:
            raise FrameError(f"{self._where()}: frame {index} is out of range "
                             f"(0..{n - 1}: {n} frames in {self.describe()})")
        return index

    def _undistort_maps(self, w: int, h: int):
        if self._maps is None or self._maps[0] != (w, h):
            m1, m2 = cv2.initUndistortRectifyMap(self.K, self.distortion, None, self.K, (w, h),
                                                 cv2.CV_16SC2)
            self._maps = ((w, h), m1, m2)
        return self._maps[1], self._maps[2]

    def read(self, index: int) -> np.ndarray:
        """Frame ``index`` as ``(H, W, 3) uint8`` RGB, undistorted if the camera has distortion.

        Raises
        ------
        FrameError
            If the frame is missing, unreadable or not of the source's size.
        """
        index = self._check_index(index)
        bgr = self._read_bgr(index)
        w, h = self.size
        if bgr.shape[1] != w or bgr.shape[0] != h:
            raise FrameError(f"{self._where()}: frame {index} ({self._frame_file(index)}) is "
                             f"{bgr.shape[1]}x{bgr.shape[0]}, expected {w}x{h} like the other "
                             f"frames of this camera")
        if bgr.ndim == 2:
            rgb = cv2.cvtColor(bgr, cv2.COLOR_GRAY2RGB)
        else:
            rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        if self.distortion is not None:
            m1, m2 = self._undistort_maps(w, h)
            rgb = cv2.remap(rgb, m1, m2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        return rgb

    def _frame_file(self, index: int) -> str:
        return self.describe()

    def __getitem__(self, index: int) -> np.ndarray:
        return self.read(index)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __getstate__(self):  # picklable (e.g. for dask workers): drop handles and maps
        d = self.__dict__.copy()
        d["_maps"] = None
        return d

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self._where()}: {self.describe()}>"


class ImageSequence(FrameSource):
    """Frames from a list of image files (a folder or a glob)."""

    kind = "images"

    def __init__(self, paths, camera_id: str = "", K=None, distortion=None, origin: str = ""):
        super().__init__(camera_id, K, distortion)
        self.paths = [Path(p) for p in paths]
        if not self.paths:
            raise FrameError(f"{self._where()}: no image files")
        self.origin = origin or str(self.paths[0].parent)
        self._size = None

    def __len__(self) -> int:
        return len(self.paths)

    def describe(self) -> str:
        return self.origin

    def _frame_file(self, index: int) -> str:
        return str(self.paths[index])

    @property
    def size(self) -> tuple[int, int]:
        if self._size is None:
            try:
                self._size = image_size(self.paths[0])
            except FrameError as e:
                raise FrameError(f"{self._where()}: frame 0: {e}") from None
        return self._size

    def _read_bgr(self, index: int) -> np.ndarray:
        p = self.paths[index]
        img = cv2.imread(str(p), cv2.IMREAD_COLOR)
        if img is None:
            why = "does not exist" if not p.exists() else "is not a readable image"
            raise FrameError(f"{self._where()}: frame {index}: image file {p} {why}")
        return img

    def verify(self, last: int | None = None) -> None:
        w, h = self.size
        for i, p in enumerate(self.paths):
            try:
                s = image_size(p)
            except FrameError as e:
                raise FrameError(f"{self._where()}: frame {i}: {e}") from None
            if s != (w, h):
                raise FrameError(f"{self._where()}: frame {i} ({p}) is {s[0]}x{s[1]}, but frame 0 "
                                 f"({self.paths[0].name}) is {w}x{h}; all frames of one camera "
                                 f"must have the same size")
        self.read(0)
        self.read(len(self) - 1 if last is None else last)


class VideoSource(FrameSource):
    """Frames from a video file (OpenCV ``VideoCapture``).

    Sequential reads continue the decoder; a short forward jump (``< 16`` frames) grabs the
    frames in between; any other jump seeks with ``CAP_PROP_POS_FRAMES``.  Reads are
    serialised with a lock, so one source can be shared between threads.
    """

    kind = "video"
    _MAX_GRAB = 16

    def __init__(self, path, camera_id: str = "", K=None, distortion=None):
        super().__init__(camera_id, K, distortion)
        self.path = Path(path)
        self._lock = threading.Lock()
        self._cap = None
        self._next = 0
        cap = self._open()
        w = int(round(cap.get(cv2.CAP_PROP_FRAME_WIDTH)))
        h = int(round(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
        n = int(round(cap.get(cv2.CAP_PROP_FRAME_COUNT)))
        if w <= 0 or h <= 0:
            ok, img = cap.read()
            if not ok:
                raise FrameError(f"{self._where()}: cannot decode the first frame of video {self.path}")
            h, w = img.shape[:2]
            self._next = 1
        if n <= 0:  # container without a frame count: count by grabbing through once
            cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
            n = 0
            while cap.grab():
                n += 1
            cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
            self._next = 0
        if n <= 0:
            raise FrameError(f"{self._where()}: video {self.path} has no frames")
        self._size = (w, h)
        self._n = n

    def _open(self):
        if self._cap is None:
            if not self.path.is_file():
                raise FrameError(f"{self._where()}: video file {self.path} does not exist")
            cap = cv2.VideoCapture(str(self.path))
            if not cap.isOpened():
                raise FrameError(f"{self._where()}: cannot open video {self.path} "
                                 f"(not a video, or a codec OpenCV's FFMPEG cannot decode)")
            self._cap = cap
            self._next = 0
        return self._cap

    def __len__(self) -> int:
        return self._n

    @property
    def size(self) -> tuple[int, int]:
        return self._size

    def describe(self) -> str:
        return str(self.path)

    def _read_bgr(self, index: int) -> np.ndarray:
        with self._lock:
            cap = self._open()
            if index != self._next:
                if 0 <= self._next < index < self._next + self._MAX_GRAB:
                    while self._next < index and cap.grab():
                        self._next += 1
                if index != self._next:
                    cap.set(cv2.CAP_PROP_POS_FRAMES, index)
                    self._next = index
            ok, img = cap.read()
            if not ok or img is None:
                self._next = -1  # unknown position: seek on the next read
                raise FrameError(f"{self._where()}: cannot decode frame {index} of video "
                                 f"{self.path} (its header says {self._n} frames; the file may be "
                                 f"truncated: try a smaller [frames] stop)")
            self._next = index + 1
            return img

    def verify(self, last: int | None = None) -> None:
        self.read(0)
        self.read(len(self) - 1 if last is None else last)

    def close(self) -> None:
        with self._lock:
            if self._cap is not None:
                self._cap.release()
                self._cap = None

    def __getstate__(self):
        d = super().__getstate__()
        d["_cap"] = None
        d["_next"] = 0
        del d["_lock"]
        return d

    def __setstate__(self, d):
        self.__dict__.update(d)
        self._lock = threading.Lock()

    def __del__(self):
        cap = getattr(self, "_cap", None)
        if cap is not None:
            cap.release()


def open_frames(spec: CameraSpec | str | os.PathLike, camera_id: str | None = None) -> FrameSource:
    """Open the frames of one camera (lazily).

    Parameters
    ----------
    spec : CameraSpec or path
        A camera of a :class:`crowdheads.config.Scene` (frames path or glob already resolved,
        ``K`` and ``distortion`` used for undistortion), or a plain path / glob pattern
        (no undistortion).  A ``str`` with ``* ? [`` is a glob; a ``Path`` never is.
    camera_id : str, optional
        Overrides the id used in messages.

    Returns
    -------
    FrameSource
        :class:`ImageSequence` for a folder, glob or single image; :class:`VideoSource` for
        any other file.

    Raises
    ------
    FrameError
        If the path does not exist, nothing matches, or the video cannot be opened.
    """
    if isinstance(spec, (str, os.PathLike)):
        frames, cid, K, dist = spec, camera_id or "", None, None
    else:
        frames, K, dist = spec.frames, spec.K, spec.distortion
        cid = spec.id if camera_id is None else camera_id
    where = f"camera {cid!r}: " if cid else ""
    try:
        if isinstance(frames, str) and is_glob(frames):
            return ImageSequence(list_images(frames), cid, K, dist, origin=str(frames))
        p = Path(frames)
        if p.is_dir():
            return ImageSequence(list_images(p), cid, K, dist, origin=str(p))
        if p.is_file():
            if p.suffix.lower() in IMAGE_EXTENSIONS:
                return ImageSequence([p], cid, K, dist, origin=str(p))
            return VideoSource(p, cid, K, dist)
    except FrameError as e:
        msg = str(e)
        raise FrameError(msg if msg.startswith(where) else where + msg) from None
    raise FrameError(f"{where}{p} does not exist (expected a video file, a folder of images "
                     f"or a glob such as 'left/*.png')")


def open_rig(scene: Scene) -> dict[str, FrameSource]:
    """One :class:`FrameSource` per camera of ``scene``, keyed by camera id (scene order)."""
    return {c.id: open_frames(c) for c in scene.cameras}


_RIG_SOURCES: dict[int, tuple[object, dict]] = {}
_RIG_LOCK = threading.Lock()


def read_rig_frame(scene: Scene, index: int,
                   sources: dict[str, FrameSource] | None = None) -> dict[str, np.ndarray]:
    """Frame ``index`` of every camera: ``{camera id: (H, W, 3) uint8 RGB}`` (scene order).

    ``index`` is the frame number in the sources (not an offset into ``scene.frames``).
    Without ``sources``, the sources of the last scene object passed here are kept open and
    reused, so a loop over frames does not reopen the videos.

    Raises
    ------
    FrameError
        Naming the camera, the index and the file.
    """
    if sources is None:
        with _RIG_LOCK:
            cached = _RIG_SOURCES.get(0)
            if cached is None or cached[0] is not scene:
                if cached is not None:
                    for s in cached[1].values():
                        s.close()
                cached = (scene, open_rig(scene))
                _RIG_SOURCES[0] = cached
            sources = cached[1]
    return {cid: src.read(index) for cid, src in sources.items()}
