"""Shared test fixtures: rendered synthetic scenes (one render per test run), and the
rule that skips the GUI tests where no display can be had.

Rendered scenes
---------------
``rendered_scene(preset, frames, seed, size)`` renders a scene with
:func:`crowdheads.synth.render_scene` the first time a key is asked for and returns the same
folder (``scene.toml``, ``frames/``, ``gt/``) to every later caller.  The folder is shared:
tests read it and write their outputs elsewhere (``tmp_path``).  A test that must change
the scene (edit ``scene.toml``, hide ``gt/``) renders its own.

The named fixtures are the scenes that several tests read:

- ``dense_960``: dense preset, seed 1, 6 frames at 960x540 (the size the defaults are tuned
  at): ``test_quality.py``, ``test_heightmap_accuracy.py`` (frame 0).
- ``sparse_320``: sparse preset, seed 2, 3 frames at 320x180: the end-to-end CLI runs of
  ``test_cli_detect.py``.

Every test that reads a rendered scene through these fixtures is marked ``slow``: the fast
lane ``python -m pytest -m "not slow"`` leaves them out (the default run keeps them).

GUI tests
---------
Tests marked ``gui`` (and any test using a Qt fixture: ``make_napari_viewer``, ``qtbot``,
``qapp``) need a display: an X server (``DISPLAY``; pytest-xvfb starts Xvfb and sets it where
Xvfb is installed) or Wayland.
Without one Qt aborts the whole pytest process, so they are skipped instead, with the one
reason :data:`NO_DISPLAY_REASON`.
"""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

import pytest

NO_DISPLAY_REASON = "needs a display: install xvfb (see .ci/run)"

#: fixtures (napari's, pytest-qt's) that create the Qt application
_QT_FIXTURES = frozenset({"make_napari_viewer", "make_napari_viewer_proxy", "qtbot", "qapp"})


def display_available(environ=None, platform: str | None = None, exists=os.path.exists) -> bool:
    """Whether Qt can open a window: not on Linux (macOS and Windows have one), a Wayland
    display, ``QT_QPA_PLATFORM=offscreen`` asked for explicitly, or an X display in
    ``DISPLAY`` -- set by pytest-xvfb once it has started Xvfb (its ``pytest_configure`` runs
    before collection).  A local X display (``:N``) counts only if its socket
    ``/tmp/.X11-unix/XN`` exists: a stale ``DISPLAY`` crashes Qt like none at all."""
    env = os.environ if environ is None else environ
    platform = sys.platform if platform is None else platform
    if not platform.startswith("linux"):
        return True
    if env.get("WAYLAND_DISPLAY") or env.get("QT_QPA_PLATFORM", "").startswith("offscreen"):
        return True
    display = env.get("DISPLAY", "")
    local = re.fullmatch(r"(?:unix)?:(\d+)(?:\.\d+)?", display)
    if local:
        return exists(f"/tmp/.X11-unix/X{local.group(1)}")
    return bool(display)


def is_gui_test(item) -> bool:
    """A test that opens Qt: marked ``gui`` or using a fixture that makes a Qt application."""
    return (item.get_closest_marker("gui") is not None
            or not _QT_FIXTURES.isdisjoint(getattr(item, "fixturenames", ())))


@pytest.hookimpl(tryfirst=True)     # before ``-m`` deselects by marker
def pytest_collection_modifyitems(config, items):
    slow = pytest.mark.slow
    for item in items:
        if "rendered_scene" in getattr(item, "fixturenames", ()):
            item.add_marker(slow)
    if display_available():
        return
    skip = pytest.mark.skip(reason=NO_DISPLAY_REASON)
    for item in items:
        if is_gui_test(item):
            item.add_marker(skip)


@pytest.fixture(scope="session")
def rendered_scene(tmp_path_factory):
    """``rendered_scene(preset, frames, seed, size) -> Path``: the folder of a rendered scene,
    rendered once per test run and key (read-only for the tests)."""
    from crowdheads.synth import render_scene

    cache: dict = {}

    def get(preset: str, frames: int, seed: int, size: tuple[int, int]) -> Path:
        key = (preset, int(frames), int(seed), (int(size[0]), int(size[1])))
        if key not in cache:
            base = tmp_path_factory.mktemp(f"{preset}{seed}_{size[0]}x{size[1]}_{frames}f")
            d = base / "scene"
            render_scene(preset, frames, seed=seed, size=size, out=d, progress=False)
            cache[key] = d
        return cache[key]

    return get


@pytest.fixture(scope="session")
def dense_960(rendered_scene):
    """Dense preset, seed 1, 6 frames, 960x540."""
    return rendered_scene("dense", 6, 1, (960, 540))


@pytest.fixture(scope="session")
def sparse_320(rendered_scene):
    """Sparse preset, seed 2, 3 frames, 320x180: small enough for end-to-end CLI runs."""
    return rendered_scene("sparse", 3, 2, (320, 180))
