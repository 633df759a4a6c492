"""napari plugin for crowdheads (npe2 manifest ``napari.yaml``).

The plugin converts core results into layers and holds no algorithm and no file format of
its own: every computation and every file goes through :mod:`crowdheads_napari._core`, one
adapter function per core entry point.

Contributions
-------------
reader       ``*.toml`` scene -> one lazy image layer per camera, side by side, over the
             frames (:mod:`._reader`), plus the scene's annotations as Points
writer       Points -> annotations CSV, or detections CSV for the detections layer
             (:mod:`._writer`)
sample data  synthetic sparse / dense scenes rendered on demand (:mod:`._sample_data`)
widgets      Calibration, Detection and tuning, Epipolar inspector, Annotation and
             evaluation (:mod:`._widgets`); ``crowdheads gui scene.toml`` opens them all
"""
