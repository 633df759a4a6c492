"""Ground-plane geometry shared by detection and evaluation.

Image <-> ground (paper section 2)
    A reference pixel ``p`` seen at height ``h`` is the image of a 3D point ``h`` metres above
    the ground.  The image of the ground point below it is ``g = (B^h)^-1 p`` with the
    homology ``B^h = I + alpha h v l^T`` of the camera, and its world coordinates on the
    ground are ``G0^-1 g`` with ``G0`` the ground-plane-to-image homography of the camera
    (:func:`crowdheads.camera.plane_to_image` at ``h = 0``).  Only ``v``, ``l``, ``alpha`` and
    the ground homography are used, so a rig inferred from video behaves like a known one.
    By Sherman-Morrison, ``(B^h)^-1 = I - alpha h v l^T / (1 + alpha h l.v)``, so the
    projection is closed-form and vectorised over pixels.

Polygons and regions
    Ground polygons (metres): area, clipping, point-in-polygon, and the ground region each
    camera sees (:func:`camera_footprint`) and all cameras see (:func:`visible_region`), the
    default evaluation region and the region the crowd-density switch counts detections in.

:mod:`crowdheads.detect` and :mod:`crowdheads.evaluate` import these from here and re-export
them: evaluation does not import the detector, and the detector imports from
:mod:`crowdheads.evaluate` only the scene's evaluation region, which the crowd-density switch
counts detections in (:func:`crowdheads.evaluate.evaluation_region`).
"""

from __future__ import annotations

import numpy as np

from . import camera as cm
from .errors import UserError

__all__ = ["ground_geometry", "ground_points", "head_pixels", "ground_to_world",
           "world_to_ground_image", "polygon_area", "clip_polygon", "points_in_polygon",
           "camera_footprint", "visible_region"]


# --------------------------------------------------------------------------- image <-> ground

def ground_geometry(geom):
    """``(v, l, alpha, G0)`` of a :class:`crowdheads.rig.CameraGeometry`."""
    return (np.asarray(geom.v, dtype=np.float64), np.asarray(geom.l, dtype=np.float64),
            float(geom.alpha), cm.plane_to_image(geom.camera, 0.0))


def ground_to_world(geom, g: np.ndarray) -> np.ndarray:
    """World ground coordinates (N, 2) m of ground image points ``g`` (N, 3) homogeneous."""
    G0 = cm.plane_to_image(geom.camera, 0.0)
    w = np.linalg.solve(G0, np.atleast_2d(g).T).T
    return w[:, :2] / w[:, 2:3]


def world_to_ground_image(geom, xy: np.ndarray) -> np.ndarray:
    """Homogeneous images (N, 3) of ground points ``xy`` (N, 2) m in the reference view."""
    G0 = cm.plane_to_image(geom.camera, 0.0)
    return cm.to_homogeneous(xy) @ G0.T


def ground_points(geom, pixels: np.ndarray, h: np.ndarray) -> np.ndarray:
    """World ground point below each pixel seen at height ``h``.

    ``XY ~ G0^-1 (B^h)^-1 p`` (homology of paper section 2, inverted in closed form).

    Parameters
    ----------
    geom : crowdheads.rig.CameraGeometry
        The reference camera (``v``, ``l``, ``alpha`` and its ground homography).
    pixels : (N, 2) array
        Image points ``(x, y)`` = (column, row), pixels.
    h : (N,) array or float
        Height of the observed point above the ground, metres.

    Returns
    -------
    xy : (N, 2) float64 array
        Ground coordinates, metres.

    Examples
    --------
    >>> from crowdheads.camera import look_at, intrinsics
    >>> from crowdheads.rig import rig_from_cameras
    >>> cam = look_at(intrinsics(800, 800, 480, 270), eye=(0, -10, 6), target=(0, 5, 0), id="c")
    >>> rig = rig_from_cameras({"c": cam}, "c")
    >>> p = cam.project(np.array([[1.0, 2.0, 1.7]]))
    >>> np.round(ground_points(rig.ref, p, 1.7), 6)
    array([[1., 2.]])
    """
    v, l, alpha, G0 = ground_geometry(geom)
    pixels = np.atleast_2d(np.asarray(pixels, dtype=np.float64))
    x, y = pixels[:, 0], pixels[:, 1]
    h = np.asarray(h, dtype=np.float64)
    # g = (B^h)^-1 p = p - c (l . p) v, then w = G0^-1 g (element-wise: no BLAS call per frame)
    s = (alpha * h / (1.0 + alpha * h * float(l @ v))) * (l[0] * x + l[1] * y + l[2])
    g0, g1, g2 = x - s * v[0], y - s * v[1], 1.0 - s * v[2]
    M = np.linalg.inv(G0)
    w2 = M[2, 0] * g0 + M[2, 1] * g1 + M[2, 2] * g2
    return np.column_stack([(M[0, 0] * g0 + M[0, 1] * g1 + M[0, 2] * g2) / w2,
                            (M[1, 0] * g0 + M[1, 1] * g1 + M[1, 2] * g2) / w2])


def head_pixels(geom, xy: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Reference-image position (N, 2) of the point ``h`` m above ground point ``xy`` (N, 2).

    ``p ~ B^h G0 (x, y, 1)^T``, the inverse of :func:`ground_points`.
    """
    v, l, alpha, G0 = ground_geometry(geom)
    g = cm.to_homogeneous(xy) @ G0.T
    h = np.broadcast_to(np.asarray(h, dtype=np.float64), (g.shape[0],))
    p = g + (alpha * h * (g @ l))[:, None] * v[None, :]
    return p[:, :2] / p[:, 2:3]


# --------------------------------------------------------------------------- polygons

def polygon_area(poly: np.ndarray) -> float:
    """Signed area (shoelace) of a polygon (P, 2); positive when counter-clockwise."""
    p = np.asarray(poly, dtype=np.float64)
    if len(p) < 3:
        return 0.0
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _clip_halfplane(poly: np.ndarray, a: np.ndarray, b: float) -> np.ndarray:
    """Part of ``poly`` (P, 2) with ``a . p >= b`` (Sutherland-Hodgman, one edge)."""
    if len(poly) == 0:
        return poly
    s = poly @ a - b
    out = []
    n = len(poly)
    for k in range(n):
        p, q = poly[k], poly[(k + 1) % n]
        sp, sq = s[k], s[(k + 1) % n]
        if sp >= 0:
            out.append(p)
        if (sp >= 0) != (sq >= 0):
            t = sp / (sp - sq)
            out.append(p + t * (q - p))
    return np.array(out, dtype=np.float64).reshape(-1, 2)


def clip_polygon(subject: np.ndarray, clip: np.ndarray) -> np.ndarray:
    """Intersection of a polygon (P, 2) with a *convex* polygon (Q, 2) (Sutherland-Hodgman).

    Examples
    --------
    >>> sq = np.array([[0, 0], [2, 0], [2, 2], [0, 2]], float)
    >>> abs(polygon_area(clip_polygon(sq, sq + 1)))
    1.0
    """
    poly = np.asarray(subject, dtype=np.float64).reshape(-1, 2)
    c = np.asarray(clip, dtype=np.float64).reshape(-1, 2)
    if polygon_area(c) < 0:
        c = c[::-1]
    for k in range(len(c)):
        p, q = c[k], c[(k + 1) % len(c)]
        e = q - p
        a = np.array([-e[1], e[0]])  # inward normal of a CCW edge
        poly = _clip_halfplane(poly, a, float(a @ p))
        if len(poly) == 0:
            break
    if len(poly) >= 3 and polygon_area(poly) < 0:
        poly = poly[::-1]
    return poly


def points_in_polygon(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd test (N,) bool of points (N, 2) in a polygon (P, 2), any shape.

    Examples
    --------
    >>> sq = np.array([[0, 0], [2, 0], [2, 2], [0, 2]], float)
    >>> points_in_polygon(np.array([[1, 1], [3, 1]], float), sq).tolist()
    [True, False]
    """
    pts = np.atleast_2d(np.asarray(points, dtype=np.float64))
    poly = np.asarray(poly, dtype=np.float64).reshape(-1, 2)
    inside = np.zeros(len(pts), dtype=bool)
    if len(poly) < 3 or len(pts) == 0:
        return inside
    x, y = pts[:, 0:1], pts[:, 1:2]
    x0, y0 = poly[:, 0][None, :], poly[:, 1][None, :]
    x1, y1 = np.roll(poly[:, 0], -1)[None, :], np.roll(poly[:, 1], -1)[None, :]
    crosses = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xint = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    hit = crosses & (x < xint)
    return (np.count_nonzero(hit, axis=1) % 2) == 1


def camera_footprint(geom, h: float = 0.0, horizon_margin: float = 1.0, max_range: float = 1000.0
                     ) -> np.ndarray:
    """Ground region (P, 2) m whose point ``h`` m above is inside the image of a camera.

    The image rectangle (pixel edges ``-0.5 .. W-0.5``) is clipped ``horizon_margin`` pixels
    below the vanishing line ``l`` (the horizon of every horizontal plane), its corners are
    taken to the ground below the plane ``z = h`` by :func:`ground_points`
    (the homology path of the rig) and the result is clipped to a square of half-side
    ``max_range`` m around the camera.

    Parameters
    ----------
    geom : crowdheads.rig.CameraGeometry
        A camera of the rig with a known image size.
    h : float
        Height of the plane, metres.
    """
    cam = geom.camera
    if cam.width <= 0 or cam.height <= 0:
        raise UserError(f"camera {cam.id!r} has no image size (width/height) in the calibration: "
                        "cannot compute the region seen by all cameras; give [evaluation] region "
                        "in the scene file")
    W, H = cam.width, cam.height
    rect = np.array([[-0.5, -0.5], [W - 0.5, -0.5], [W - 0.5, H - 0.5], [-0.5, H - 0.5]])
    l = np.asarray(geom.l, dtype=np.float64)
    nrm = float(np.hypot(l[0], l[1]))
    # l . (x, y, 1) >= margin * |l[:2]|  <=>  at least `margin` pixels on the ground side
    img = _clip_halfplane(rect, l[:2], horizon_margin * nrm - l[2]) if nrm > 0 else rect
    if len(img) < 3:
        return np.zeros((0, 2))
    xy = ground_points(geom, img, h)
    if not np.all(np.isfinite(xy)):
        return np.zeros((0, 2))
    c = cam.center[:2]
    box = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float) * max_range + c
    if polygon_area(xy) < 0:
        xy = xy[::-1]
    return clip_polygon(xy, box)


def visible_region(rig, heights=(0.0, 2.0), horizon_margin: float = 1.0) -> np.ndarray:
    """Ground polygon (P, 2) m seen by every camera of the rig at every given height.

    The intersection of :func:`camera_footprint` over the cameras and ``heights``: by default a
    ground point counts when both it and the point 2 m above it (a standing person, feet and
    head) are in every image.

    Returns
    -------
    (P, 2) float64, counter-clockwise; empty (0, 2) when the cameras share no ground.
    """
    region = None
    for geom in rig.cameras.values():
        for h in heights:
            fp = camera_footprint(geom, float(h), horizon_margin)
            if len(fp) < 3:
                return np.zeros((0, 2))
            region = fp if region is None else clip_polygon(region, fp)
            if len(region) < 3:
                return np.zeros((0, 2))
    return region if region is not None else np.zeros((0, 2))
