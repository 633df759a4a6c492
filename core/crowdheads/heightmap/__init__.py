"""Dense pedestrian height map (paper section 3).

Modules
-------
daisy     dense DAISY descriptors in compact exact form (:func:`daisy_maps`)
cost      data cost volume of Eq. (3) along the epipolar segments (:func:`cost_volume`)
pairwise  height-gradient term, Eqs. (4)-(7) (:func:`pairwise_term`)
ground    ground evidence for the unknown label, an optional extension (:func:`ground_cost`)
contrast  contrast-sensitive truncation K_pq of Eq. (6), an optional extension (:func:`edge_truncation`)
bp        min-sum loopy BP with O(L) messages and an active set (:func:`bp_solve`)
icm       iterated conditional modes, a baseline second solver (:func:`icm_solve`)
trws      sequential tree-reweighted message passing, a third solver (:func:`trws_solve`)
solve     :class:`HeightMapper` (per-rig / per-frame caches) and :class:`HeightMapResult`

Label convention: ``0 .. L-1`` for ``h_min - h_body + k dh`` (from the body band below
``h_min`` up to ``h_max + h_guard``, the guard band included), ``L`` = unknown; height maps
are float32 metres with NaN for unknown.
"""

from .bp import bp_solve, energy, message, message_reference
from .contrast import colour_differences, edge_truncation
from .cost import INVALID_COST, cost_volume, label_heights, label_homographies
from .daisy import DaisyMaps, DaisyParams, daisy_maps, expand
from .ground import ground_cost, unknown_shift
from .icm import icm_solve, winner_take_all
from .pairwise import PairwiseTerm, edge_terms, gradient_magnitude, pairwise_term, vertical_directions
from .solve import DescriptorCache, HeightMapper, HeightMapResult, compute_heightmap, labels_to_heights
from .trws import trws_solve

__all__ = ["HeightMapper", "DescriptorCache", "HeightMapResult", "compute_heightmap", "labels_to_heights",
           "DaisyParams", "DaisyMaps", "daisy_maps", "expand", "cost_volume", "label_heights",
           "label_homographies", "INVALID_COST", "PairwiseTerm", "pairwise_term", "edge_terms",
           "gradient_magnitude", "vertical_directions", "bp_solve", "energy", "message",
           "message_reference", "ground_cost", "unknown_shift", "icm_solve", "winner_take_all",
           "trws_solve", "colour_differences", "edge_truncation"]
