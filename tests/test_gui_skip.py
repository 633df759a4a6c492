"""Without a display the GUI tests are skipped with one reason (``tests/conftest.py``), so the
rest of the suite still runs and reports instead of Qt aborting the pytest process."""

import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

CONFTEST = Path(__file__).with_name("conftest.py")


def _conftest():
    spec = importlib.util.spec_from_file_location("tests_conftest_copy", CONFTEST)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_display_rule():
    c = _conftest()
    yes, no = (lambda p: True), (lambda p: False)
    assert not c.display_available({}, "linux", yes)
    assert c.display_available({"DISPLAY": ":99"}, "linux", yes)           # Xvfb started
    assert not c.display_available({"DISPLAY": ":99"}, "linux", no)        # stale DISPLAY
    seen = []
    c.display_available({"DISPLAY": ":7.0"}, "linux", lambda p: seen.append(p) or True)
    assert seen == ["/tmp/.X11-unix/X7"]
    assert c.display_available({"DISPLAY": "host:0"}, "linux", no)         # remote X
    assert c.display_available({"WAYLAND_DISPLAY": "wayland-0"}, "linux", no)
    assert c.display_available({"QT_QPA_PLATFORM": "offscreen"}, "linux", no)
    assert not c.display_available({"QT_QPA_PLATFORM": "xcb"}, "linux", no)
    assert c.display_available({}, "darwin", no) and c.display_available({}, "win32", no)
    assert c.NO_DISPLAY_REASON == "needs a display: install xvfb (see .ci/run)"


_TESTS = '''
import pytest


def test_plain():
    assert 1 + 1 == 2


def test_widget(qtbot):
    from qtpy.QtWidgets import QLabel

    w = QLabel("x")
    qtbot.addWidget(w)
    w.show()


@pytest.mark.gui
def test_marked():
    from qtpy.QtWidgets import QApplication

    QApplication.instance() or QApplication([])
'''


def test_no_display_skips_gui_tests_and_runs_the_rest(tmp_path):
    """A fresh machine without Xvfb (``--no-xvfb``, no ``DISPLAY``): pytest exits 0, the GUI
    tests are skipped with the one reason and the others pass."""
    shutil.copy(CONFTEST, tmp_path / "conftest.py")
    (tmp_path / "test_gui_sample.py").write_text(_TESTS)
    (tmp_path / "pytest.ini").write_text("[pytest]\nmarkers =\n    gui: needs a display\n")
    env = {k: v for k, v in os.environ.items()
           if k not in ("DISPLAY", "WAYLAND_DISPLAY", "QT_QPA_PLATFORM", "PYTEST_ADDOPTS")}
    # napari's and npe2's plugins are not needed here (and slow to import)
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-rs", "--no-xvfb", "-p", "no:cacheprovider",
                        "-p", "no:napari", "-p", "no:npe2", "-p", "no:napari-plugin-engine",
                        "test_gui_sample.py"], cwd=tmp_path, env=env, capture_output=True, text=True,
                       timeout=120)
    out = r.stdout + r.stderr
    assert r.returncode == 0, out
    assert "1 passed, 2 skipped" in out, out
    assert out.count("needs a display: install xvfb (see .ci/run)") >= 1, out
