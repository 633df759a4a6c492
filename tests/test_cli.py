"""The `crowdheads` command frame: help, version, exit codes."""

import subprocess
import sys

import pytest

import crowdheads
from crowdheads.cli import COMMANDS, build_parser, main


class TestMain:
    def test_version(self, capsys):
        with pytest.raises(SystemExit) as e:
            main(["--version"])
        assert e.value.code == 0
        assert crowdheads.__version__ in capsys.readouterr().out

    def test_help_lists_every_command(self, capsys):
        with pytest.raises(SystemExit) as e:
            main(["--help"])
        assert e.value.code == 0
        out = capsys.readouterr().out
        sub = build_parser()._subparsers._group_actions[0]
        assert set(sub.choices) >= {"synth", "validate", "calibrate"}
        for name in sub.choices:
            assert name in out

    def test_every_command_has_help(self, capsys):
        sub = build_parser()._subparsers._group_actions[0]
        for name in sub.choices:
            with pytest.raises(SystemExit) as e:
                main([name, "--help"])
            assert e.value.code == 0, name
            assert "usage" in capsys.readouterr().out

    def test_no_command_prints_help_and_fails(self, capsys):
        assert main([]) == 1
        assert "usage" in capsys.readouterr().out

    def test_console_script_entry_point(self):
        r = subprocess.run([sys.executable, "-m", "crowdheads", "--version"], capture_output=True,
                           text=True, timeout=120)
        assert r.returncode == 0 and "crowdheads" in r.stdout

    def test_commands_are_modules(self):
        import importlib

        for name in COMMANDS:
            mod = importlib.import_module(f"crowdheads.cli.{name}")
            assert callable(mod.add_parser)


def test_core_has_no_gui_imports():
    """The core never imports Qt or napari (DESIGN.md: arrows point down only)."""
    from pathlib import Path

    core = Path(crowdheads.__file__).parent
    bad = []
    for f in core.rglob("*.py"):
        if f.name == "gui.py" and f.parent.name == "cli":
            continue  # `crowdheads gui` imports the plugin lazily, inside run()
        for i, line in enumerate(f.read_text().splitlines(), 1):
            s = line.strip()
            if s.startswith(("import ", "from ")) and any(k in s for k in ("napari", "qtpy", "PyQt", "PySide", "magicgui")):
                bad.append(f"{f}:{i}: {s}")
    assert not bad, bad


def test_crowdheads_warnings_are_formatted_for_the_command_line():
    """``crowdheads CMD: warning: ...`` for the package's UserWarnings, the usual format for
    any other warning (numpy's, a deprecation); recording is untouched."""
    import warnings
    from pathlib import Path

    import crowdheads.pipeline
    from crowdheads.cli import _format_warning

    ours = str(Path(crowdheads.pipeline.__file__))
    assert _format_warning("detect", warnings.formatwarning, "few frames", UserWarning, ours, 3) \
        == "crowdheads detect: warning: few frames\n"
    theirs = _format_warning("detect", warnings.formatwarning, "Mean of empty slice",
                             RuntimeWarning, "/usr/lib/numpy/core.py", 7, "x = 1")
    assert theirs.startswith("/usr/lib/numpy/core.py:7: RuntimeWarning: Mean of empty slice")
    other = _format_warning("detect", warnings.formatwarning, "old", UserWarning, "/elsewhere/x.py", 1, "")
    assert "crowdheads detect" not in other and "UserWarning" in other
    # main() restores the formatter, also after an error
    before = warnings.formatwarning
    assert main(["detect", "/nonexistent/scene.toml", "-o", "/tmp/unused-out"]) == 2
    assert warnings.formatwarning is before
