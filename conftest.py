"""Repository-wide pytest set-up: a numba cache folder, so kernels compile once per machine."""

import os
from pathlib import Path

os.environ.setdefault("NUMBA_CACHE_DIR", str(Path(__file__).parent / ".numba_cache"))

# `python -m crowdheads` runs the CLI on import: keep it out of doctest collection.
collect_ignore_glob = ["core/crowdheads/__main__.py"]
