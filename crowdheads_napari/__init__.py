"""napari plugin for crowdheads (npe2 manifest ``napari.yaml``).

The plugin converts core results into layers and holds no algorithm.
"""
