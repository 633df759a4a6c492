"""Public multi-camera pedestrian datasets: import into scenes, export synthetic scenes.

* :mod:`crowdheads.datasets.wildtrack` reads the WILDTRACK layout (calibrated cameras,
  synchronized frames, ground-plane annotations) and writes a scene file, a
  ``calibration.json`` from the known cameras and an annotations CSV;
* :mod:`crowdheads.datasets.export_wildtrack` writes a rendered synthetic scene in that
  layout, so synthetic scenes can be shared with tools that read WILDTRACK.
"""
