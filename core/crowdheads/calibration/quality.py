"""The calibration's own quality figures, their limits, and the weakest link.

Every figure below is computed from what the calibration saw (never from known cameras) and
written in ``calibration.json`` under ``diagnostics.quality``:

==========================  ===================================================================
``inliers``                 per pair, matches that agree with the adjusted poses (Sampson
                            distance below 2 px)
``sampson_rms_px``          per pair, RMS Sampson distance of those matches
``ground_matches``          per pair, its matches on the common ground plane (the plane of the
                            pairs adjusted together, transferred with this pair's pose): a wrong
                            pose puts none of its matches on the ground the others see
``ground_fraction``         the same over the pair's inliers
``scale_vs_laser``          per pair, the baseline propagated through triple matches over the
                            laser distance, minus 1 (judged with enough triple matches whose
                            depth ratios agree: ``scale_spread``, their robust relative spread)
``vertical_disagreement``   degrees between the ground plane's and the line segments' verticals
                            (both known, reported; only a weak ground makes it a limit)
``ground_inliers``          matches on the common ground plane (all pairs)
==========================  ===================================================================

:data:`LIMITS` holds the documented limits; :func:`assess` compares the figures with them and
names the weakest link (the figure furthest beyond its limit, with what to try);
``crowdheads calibrate`` exits 2 with that message and writes nothing unless ``--force``
(:func:`check`).

Examples
--------
>>> d = {"reference": "c", "quality_figures": {"pairs": {"l": {"inliers": 40, "sampson_rms_px": 0.5}},
...      "ground_inliers": 500}}
>>> q = assess(d)
>>> q["ok"], q["weakest"]["camera"]
(False, 'l')
"""

from __future__ import annotations

import math

from ..errors import UserError

__all__ = ["LIMITS", "assess", "check", "CalibrationQualityError"]

#: documented limits of the quality figures (``diagnostics.quality.limits``)
LIMITS = {
    "min_inliers": 150,               # matches per pair agreeing with the adjusted poses
    "max_sampson_rms_px": 1.5,        # their RMS Sampson distance, pixels
    "min_ground_matches": 30,         # a pair's matches on the common ground plane
    "min_ground_fraction": 0.03,      # the same over its inliers
    "max_scale_vs_laser": 0.05,       # |propagated baseline / laser - 1|
    "min_triples_for_scale": 50,      # triple matches for the scale figure to count
    "max_scale_spread": 0.05,         # and the robust spread of their depth ratios
    "min_ground_inliers": 100,        # matches on the common ground plane
    "max_vertical_disagreement_deg": 2.0,   # when the ground plane is weak (below min_ground_inliers)
}


class CalibrationQualityError(UserError):
    """A calibration whose quality figures are beyond :data:`LIMITS` (``--force`` writes it anyway)."""


def _finite(x) -> bool:
    return x is not None and isinstance(x, (int, float)) and math.isfinite(x)


def assess(diagnostics: dict, limits: dict | None = None) -> dict:
    """Compare ``diagnostics["quality_figures"]`` with the limits.

    Returns
    -------
    dict
        ``{"ok": bool, "limits": {...}, "failures": [{"figure", "camera", "value", "limit",
        "excess", "message"}], "weakest": failure or None}``; ``excess`` is the value over the
        limit (or the limit over the value), 1 at the limit.
    """
    L = dict(LIMITS, **(limits or {}))
    fig = diagnostics.get("quality_figures", {})
    ref = diagnostics.get("reference", "")
    fails = []

    def add(figure, cam, value, limit, excess, msg):
        fails.append({"figure": figure, "camera": cam, "value": value, "limit": limit,
                      "excess": float(excess), "message": msg})

    more = "more frames (--frames / [frames] range), frames with people walking in the common view"
    for j, p in fig.get("pairs", {}).items():
        n = p.get("inliers")
        if _finite(n) and n < L["min_inliers"]:
            add("inliers", j, n, L["min_inliers"], L["min_inliers"] / max(n, 1),
                f"cameras {ref}-{j}: only {n} matches agree with the adjusted poses (limit "
                f"{L['min_inliers']}); try {more}, or a larger image size")
        s = p.get("sampson_rms_px")
        if _finite(s) and s > L["max_sampson_rms_px"]:
            add("sampson_rms_px", j, s, L["max_sampson_rms_px"], s / L["max_sampson_rms_px"],
                f"cameras {ref}-{j}: the matches are {s:.2f} px RMS from the epipolar geometry (limit "
                f"{L['max_sampson_rms_px']} px); check that the cameras are synchronized and that the "
                f"intrinsics and distortion of camera {j!r} are right")
        g, gf = p.get("ground_matches"), p.get("ground_fraction")
        if _finite(g) and _finite(gf) and (g < L["min_ground_matches"] or gf < L["min_ground_fraction"]):
            ex = max(L["min_ground_matches"] / max(g, 1), L["min_ground_fraction"] / max(gf, 1e-6))
            add("ground_matches", j, g, L["min_ground_matches"], ex,
                f"camera {j!r}: only {g} of its {n} matches with {ref!r} lie on the ground the other "
                f"cameras see (limits {L['min_ground_matches']} and {100 * L['min_ground_fraction']:.0f}%): "
                f"its pose is wrong or its view of the ground poor; try {more}, or check camera {j!r}'s "
                f"intrinsics, distortion and laser baseline")
        r = p.get("scale_vs_laser")
        nt = p.get("n_triples", 0) or 0
        sp = p.get("scale_spread")
        judged = nt >= L["min_triples_for_scale"] and (not _finite(sp) or sp <= L["max_scale_spread"])
        if _finite(r) and judged and abs(r) > L["max_scale_vs_laser"]:
            add("scale_vs_laser", j, r, L["max_scale_vs_laser"], abs(r) / L["max_scale_vs_laser"],
                f"camera {j!r}: the triple matches give a baseline {100 * r:+.1f}% from its laser distance "
                f"(limit {100 * L['max_scale_vs_laser']:.0f}%): check the `baseline` of camera {j!r} in "
                f"the scene file")
    gi = fig.get("ground_inliers")
    weak_ground = not _finite(gi) or gi < L["min_ground_inliers"]
    if weak_ground:
        add("ground_inliers", ref, gi if _finite(gi) else 0, L["min_ground_inliers"],
            L["min_ground_inliers"] / max(gi if _finite(gi) else 0, 1),
            f"only {gi or 0} matches lie on the ground plane (limit {L['min_ground_inliers']}): the "
            f"vertical direction is uncertain; try {more}, or give `vertical_vp = [x, y]` in the "
            f"reference [[camera]] {ref!r}")
    vd = fig.get("vertical_disagreement_deg")
    if weak_ground and _finite(vd) and vd > L["max_vertical_disagreement_deg"]:
        add("vertical_disagreement_deg", ref, vd, L["max_vertical_disagreement_deg"],
            vd / L["max_vertical_disagreement_deg"],
            f"the ground plane and the line segments give verticals {vd:.1f} degrees apart (limit "
            f"{L['max_vertical_disagreement_deg']}): give `vertical_vp = [x, y]` (pixels) in the "
            f"reference [[camera]] {ref!r}")
    weakest = max(fails, key=lambda f: f["excess"]) if fails else None
    return {"ok": not fails, "limits": L, "failures": fails, "weakest": weakest}


def check(rig) -> None:
    """Raise :class:`CalibrationQualityError` (one message: the weakest link) if ``rig`` fails its limits."""
    q = rig.diagnostics.get("quality") or assess(rig.diagnostics)
    if q.get("ok", True):
        return
    w = q["weakest"]
    n = len(q["failures"])
    others = f" ({n - 1} other figure{'s' if n > 2 else ''} beyond limits in diagnostics.quality)" if n > 1 else ""
    raise CalibrationQualityError(f"calibration: {w['message']}{others}; nothing written (--force writes "
                                  f"it anyway)")
