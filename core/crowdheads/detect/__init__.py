"""Head detection from a height map, and tracklets (paper section 3, temporal filtering).

* :mod:`.ground` -- labelled height-map pixels to the ground plane (step 1);
* :mod:`.maxima` -- local height maxima on the ground, clusters, one detection per cluster
  (steps 2-3);
* :mod:`.body` -- the body check (an extension): a head must hide the ground below it;
* :mod:`.tracklets` -- tracklet creation / extension / termination with ``theta_d``,
  ``theta_h`` and the length threshold ``theta_l`` (steps 4-5), and the ``min_refs`` rule
  of multi-reference detection;
* :mod:`.fuse` -- detections of every camera as the reference merged on the ground (an
  extension);
* :mod:`.freespace` -- the free-space check of those detections against the other cameras'
  height maps (an extension);
* :mod:`.frame` -- one frame's detections from its references' height maps (detection,
  check, fusion) and the crowd-density switch (an extension).
"""

from .body import body_samples, ground_seen_fraction
from .ground import GroundPoints, ground_points, head_pixels, project_heightmap
from .maxima import (DETECTION_COLUMNS, DetectParams, cluster_points, detect_heads, empty_detections,
                     local_maxima)
from .freespace import free_space_filter
from .fuse import FUSED_COLUMNS, empty_fused, fuse_detections, fuse_references
from .frame import crowd_density, density_region, frame_detections
from .tracklets import (TRACKLET_COLUMNS, filter_refs, filter_tracklets, length_threshold,
                        link_tracklets, select_tracklets, track, tracklets_table)

__all__ = ["body_samples", "ground_seen_fraction", "GroundPoints", "ground_points", "head_pixels",
           "project_heightmap", "DETECTION_COLUMNS", "DetectParams", "cluster_points", "detect_heads",
           "empty_detections", "local_maxima",
           "FUSED_COLUMNS", "empty_fused", "fuse_detections", "fuse_references", "free_space_filter",
           "crowd_density", "density_region", "frame_detections",
           "TRACKLET_COLUMNS", "filter_refs", "filter_tracklets", "length_threshold", "link_tracklets",
           "select_tracklets", "track", "tracklets_table"]
