"""The synthetic camera rig: a reference camera ``"center"`` and two neighbours.

The rig imitates the paper's (Regents Park Mosque, section 4): three cameras on an arc
about 18 m from the centre of the observed area (the world origin), mounted 5.6-6.8 m high
and pitched about 18-23 degrees below the horizon, the neighbours turned about 30 degrees
around the vertical axis through the area centre, so that the baselines to the reference
are about 9.3-10 m.  Every camera differs slightly (height, distance, aim point, a roll of
up to 1 degree, focal length, principal point), all drawn from the seed, never from the
image size: ``K`` scales with the size, the 3D rig does not.

Examples
--------
>>> cams, ref = make_rig((960, 540), seed=0)
>>> ref, sorted(cams)
('center', ['center', 'left', 'right'])
>>> bool(9.0 < np.linalg.norm(cams["left"].center - cams["center"].center) < 10.2)
True
"""

from __future__ import annotations

import math

import numpy as np

from ..camera import Camera, intrinsics, look_at

__all__ = ["CAMERA_IDS", "REFERENCE", "make_rig", "pitch_deg", "baselines"]

CAMERA_IDS = ("left", "center", "right")
REFERENCE = "center"

# nominal yaw (degrees, around the vertical axis through the origin) of each camera
_YAW = {"left": -30.5, "center": 0.0, "right": 31.0}


def make_rig(size=(960, 540), seed: int = 0) -> tuple[dict, str]:
    """Three cameras looking at the area around the world origin.

    Parameters
    ----------
    size : (int, int)
        Image ``(width, height)`` in pixels.
    seed : int
        Scene seed (the rig uses its own random stream of it).

    Returns
    -------
    cameras : dict of str -> Camera
        ``"left"``, ``"center"``, ``"right"``; world frame in metres, z up, ground z = 0,
        ``x ~ K (R X + t)``.
    reference : str
        ``"center"``.
    """
    W, H = int(size[0]), int(size[1])
    if W < 16 or H < 16:
        raise ValueError(f"image size {W}x{H} is too small (at least 16x16)")
    rng = np.random.default_rng([int(seed), 11])
    cams = {}
    for cid in CAMERA_IDS:
        yaw = math.radians(_YAW[cid] + rng.uniform(-0.8, 0.8))
        r = 18.0 + rng.uniform(-0.4, 0.4)
        h = rng.uniform(5.6, 6.8)
        eye = np.array([r * math.sin(yaw), -r * math.cos(yaw), h])
        # aim a little in front of the area centre, jittered
        aim = np.array([rng.uniform(-0.8, 0.8), rng.uniform(-2.0, -0.8), 0.0])
        roll = math.radians(rng.uniform(-1.0, 1.0))
        f = 0.85 * W * (1.0 + rng.uniform(-0.03, 0.03))
        fy = f * (1.0 + rng.uniform(-0.002, 0.002))
        cx = (W - 1) / 2.0 + rng.uniform(-0.01, 0.01) * W
        cy = (H - 1) / 2.0 + rng.uniform(-0.01, 0.01) * H
        K = intrinsics(f, fy, cx, cy)
        cam = look_at(K, eye, aim, width=W, height=H, id=cid)
        c, s = math.cos(roll), math.sin(roll)
        Rroll = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        R = Rroll @ cam.R
        cams[cid] = Camera(K=K, R=R, t=-R @ eye, width=W, height=H, id=cid)
    return cams, REFERENCE


def pitch_deg(cam: Camera) -> float:
    """Angle of the optical axis below the horizon, degrees."""
    axis = cam.R[2]  # optical axis in world coordinates
    return float(math.degrees(math.asin(-axis[2])))


def baselines(cameras: dict, reference: str = REFERENCE) -> dict:
    """True distance (metres) from each non-reference camera centre to the reference's."""
    c0 = cameras[reference].center
    return {cid: float(np.linalg.norm(c.center - c0)) for cid, c in cameras.items() if cid != reference}
