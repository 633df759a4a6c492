"""Synthetic three-view crowd scenes with ground truth (``crowdheads synth``).

A scene is rendered independently for each camera from one 3D world (ground plane with
paving, three facades with windows, walking and standing people made of quadrics), with
per-camera photometric response and sensor noise, and written with the scene file a user
would write plus the ground truth apart (see :mod:`crowdheads.synth.write`).

Public API
----------
render_scene(preset, frames, seed, size=(960, 540), out, progress=True) -> dict
    Write a whole scene folder.
make_rig(size, seed) -> (dict id -> Camera, reference)
make_world(preset, seed, n_frames=300) -> World
people_state(world, frame) -> PeopleState
frame_geometry(world, state) -> FrameGeometry
render_view(world, state, camera, frame, cam_index, geometry=None) -> dict
    ``image`` (H, W, 3) uint8, ``height`` (H, W) float32, ``person_id`` (H, W) int32,
    ``depth`` (H, W) float32, ``head_visible`` (n,) bool.

Motion runs at ``FPS = 10`` frames per second (people move 8-15 cm per frame).
"""

from .render import FrameGeometry, camera_response, frame_geometry, render_view, trace_points
from .rigs import CAMERA_IDS, REFERENCE, make_rig
from .world import FPS, PRESETS, PeopleState, World, make_world, people_state
from .write import render_scene

__all__ = ["render_scene", "make_rig", "make_world", "people_state", "frame_geometry", "render_view",
           "trace_points", "camera_response", "World", "PeopleState", "FrameGeometry", "FPS", "PRESETS",
           "CAMERA_IDS", "REFERENCE"]
