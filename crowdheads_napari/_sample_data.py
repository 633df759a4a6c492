"""Sample data: small synthetic sparse / dense scenes, rendered on demand (File > Open Sample).

The scene is rendered once by :func:`crowdheads.synth.render_scene` into a cache folder
(``$CROWDHEADS_CACHE`` or ``~/.cache/crowdheads/samples``) and then opened with the plugin's
reader, so a newcomer sees the tool work with no data.  Rendering goes to a temporary
folder that is renamed when complete, so an interrupted render is never reused.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from . import _core
from ._reader import read_scene

__all__ = ["sample_sparse", "sample_dense", "sample_scene", "cache_dir", "SAMPLE_SIZE", "SAMPLE_FRAMES"]

SAMPLE_SIZE = (480, 270)
SAMPLE_FRAMES = 5


def cache_dir() -> Path:
    """Folder of the rendered samples."""
    env = os.environ.get("CROWDHEADS_CACHE")
    base = Path(env) if env else Path.home() / ".cache" / "crowdheads"
    return base / "samples"


def sample_scene(preset: str, frames: int | None = None, size=None, seed: int = 0,
                 cache: Path | None = None) -> Path:
    """Scene file of a rendered sample (rendered now unless already in the cache).

    ``frames`` and ``size`` default to :data:`SAMPLE_FRAMES` and :data:`SAMPLE_SIZE`.
    """
    frames = SAMPLE_FRAMES if frames is None else int(frames)
    size = SAMPLE_SIZE if size is None else tuple(size)
    cache = Path(cache) if cache is not None else cache_dir()
    final = cache / f"{preset}-{size[0]}x{size[1]}-{frames}f-seed{seed}"
    scene = final / "scene.toml"
    if scene.is_file():
        return scene
    cache.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.", dir=cache))
    try:
        written = _core.render_sample(preset, tmp, frames=frames, size=tuple(size), seed=seed)
        rel = written.relative_to(tmp)
        try:
            os.replace(tmp, final)
        except OSError:  # another process rendered it meanwhile
            if not scene.is_file():
                raise
            shutil.rmtree(tmp, ignore_errors=True)
            return scene
        return final / rel
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def sample_sparse():
    """npe2 sample data: the synthetic sparse crowd."""
    return read_scene(str(sample_scene("sparse")))


def sample_dense():
    """npe2 sample data: the synthetic dense crowd."""
    return read_scene(str(sample_scene("dense")))
