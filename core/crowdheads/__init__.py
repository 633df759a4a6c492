"""crowdheads: geometry-based multiple-camera head detection in dense crowds.

The core library (no Qt, no napari).  Stages are functions from plain data to plain
data; ``docs/development.md`` has the map of modules.
"""

from importlib.metadata import PackageNotFoundError, version as _version

try:
    __version__ = _version("crowdheads")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
