"""ISO 10360-12 / ASME B89.4.22-style acceptance figures from measured probe centres.

All inputs are probe-ball centres [m] predicted by a calibration from joint readings, so the
same functions score a simulated arm against its truth and a real arm's measured files.

- PSize / PForm (ISO 10360-12 PSize.Sph.1x25, PForm.Sph.1x25): least-squares sphere through
  25 points; size error = fitted diameter - calibrated diameter (of the probe-centre sphere),
  form = range of radial deviations.
- LDia (LDia.5x5:Art): one sphere measured in 5 articulations x 5 points; the diameter of the
  smallest sphere enclosing the 5 fitted centres.
- EUni-style length error: centre-to-centre length of two balls (centres fitted with their
  calibrated radius) minus the calibrated length (ball bar / ball plate), per position; the
  figure is the largest magnitude.
- Single-point articulation (ASME B89.4.22): one fixed point (cone seat) in many
  articulations; deviations from their mean: 2 sigma = 2 sqrt(sum |d_i|^2 / (n - 1)) and
  delta_max = max |d_i|; with several seats the figure is the worst seat's.

Degenerate input is refused (:class:`ArmcalError` naming the label): sphere points that are
(nearly) one point, on one line or, for a free-radius fit, in one plane. A label with too few
touches for its test is not evaluated and is listed in ``skipped`` with the reason.
"""

from __future__ import annotations

import itertools

import numpy as np

from armcal.calib.errors import ArmcalError
from armcal.calib.problem.geometry import fit_sphere

#: least touches per label: a sphere's centre and radius, a fixed point's scatter
MIN_SPHERE_POINTS = 4
MIN_POINT_TOUCHES = 2


def check_sphere_points(points: np.ndarray, radius: float, label: str,
                        free_radius: bool = True) -> None:
    """Refuse points (N, 3) that cannot determine a sphere of about ``radius`` [m]: their
    spread across the two widest directions must reach 2 % of the radius, and for a
    free-radius fit the third (out of their plane) 1e-6 of it."""
    p = np.asarray(points, float)
    sv = np.linalg.svd(p - p.mean(0), compute_uv=False) / np.sqrt(len(p))
    sv = np.concatenate([sv, np.zeros(3 - len(sv))])
    if sv[1] < 0.02 * radius:
        raise ArmcalError(f"label {label!r}: its {len(p)} points span only {sv[1] * 1e6:.3g} um "
                          f"across (sphere radius {radius * 1e3:.4g} mm): they are (nearly) one "
                          "point or on one line; no sphere is determined")
    if free_radius and sv[2] < 1e-6 * radius:
        raise ArmcalError(f"label {label!r}: its {len(p)} points lie in one plane: the sphere's "
                          "size is not determined")


def psize_pform(points: np.ndarray, radius: float, label: str = "sphere") -> dict:
    """Size and form error [m] of a least-squares sphere through points (N, 3)."""
    check_sphere_points(points, radius, label)
    c, r = fit_sphere(np.asarray(points, float))
    dev = np.linalg.norm(points - c, axis=1) - r
    return {"psize": float(2 * (r - radius)), "pform": float(dev.max() - dev.min()),
            "centre": c}


def _sphere_through(pts: np.ndarray):
    """Smallest sphere with 1-4 points on its boundary (circumsphere of the subset)."""
    if len(pts) == 1:
        return pts[0], 0.0
    a = pts[0]
    A = pts[1:] - a
    # centre c = a + A^T y with A (A^T y) = |A|^2 / 2 (minimum-norm circumcentre in their span)
    G = A @ A.T
    b = 0.5 * np.sum(A**2, axis=1)
    try:
        y = np.linalg.solve(G, b)
    except np.linalg.LinAlgError:
        return None
    c = a + A.T @ y
    return c, float(np.linalg.norm(c - a))


def enclosing_sphere_diameter(points: np.ndarray) -> float:
    """Diameter of the smallest sphere enclosing a few points (exact, by subsets of 1-4)."""
    p = np.asarray(points, float)
    best = np.inf
    for k in range(1, min(4, len(p)) + 1):
        for idx in itertools.combinations(range(len(p)), k):
            s = _sphere_through(p[list(idx)])
            if s is None:
                continue
            c, r = s
            if r < best and np.all(np.linalg.norm(p - c, axis=1) <= r * (1 + 1e-12) + 1e-15):
                best = r
    return float(2 * best)


def ldia(groups: list[np.ndarray], radius: float | None = None) -> dict:
    """LDia: centres fitted per articulation (each (n, 3), n >= 4; with the calibrated
    ``radius`` when given: 5 points on a cap fix a centre, not a radius), enclosing
    diameter [m]."""
    centres = np.array([fit_sphere(np.asarray(g, float), radius)[0] for g in groups])
    return {"ldia": enclosing_sphere_diameter(centres), "centres": centres}


def length_errors(measured: np.ndarray, calibrated: np.ndarray) -> dict:
    """Length errors [m] (measured - calibrated) and the largest magnitude (EUni-style)."""
    e = np.asarray(measured, float) - np.asarray(calibrated, float)
    return {"errors": e, "euni": float(np.abs(e).max())}


def single_point(points: np.ndarray) -> dict:
    """Single-point articulation test: 2 sigma and delta_max [m] of deviations from the mean."""
    p = np.asarray(points, float)
    d = np.linalg.norm(p - p.mean(0), axis=1)
    return {"spat_2sigma": float(2 * np.sqrt(np.sum(d**2) / (len(p) - 1))),
            "spat_max": float(d.max())}


def _sphere_figures(tips, labels, artifacts, out) -> dict:
    """PSize / PForm of every sphere label; centres at the calibrated radius (for lengths)."""
    centres = {}
    for lab, radius in artifacts.spheres.items():
        pts = tips[labels == lab]
        if len(pts) < MIN_SPHERE_POINTS:
            out["skipped"].append(_skip(lab, len(pts), MIN_SPHERE_POINTS, "a sphere"))
            continue
        r = psize_pform(pts, radius, lab)
        centres[lab] = fit_sphere(pts, radius)[0]
        out["spheres"][lab] = {"n": int(len(pts)), "psize_um": r["psize"] * 1e6,
                               "pform_um": r["pform"] * 1e6}
    return centres


def _skip(label, n, needed, what) -> dict:
    return {"label": label, "n": int(n), "needed": needed,
            "why": f"{n} touches; {what} needs at least {needed}"}


def evaluate(model, params, data, artifacts) -> dict:
    """Every figure the artifacts allow, from touches ``data`` predicted with ``params``.

    Returns {"spheres": {label: {n, psize_um, pform_um}}, "lengths": [{a, b, error_um}],
    "points": {label: {n, spat_2sigma_um, spat_max_um}}, "ldia": {group: ldia_um},
    "skipped": [{label, n, needed, why}], "summary": {...worst figures in um}}.
    """
    tips = model.tips(params, data.joints)
    labels = data.labels
    out: dict = {"spheres": {}, "lengths": [], "points": {}, "ldia": {}, "skipped": []}
    centres = _sphere_figures(tips, labels, artifacts, out)
    for lab in artifacts.points:  # a length may join fixed points: their mean positions
        pts = tips[labels == lab]
        if lab not in centres and len(pts) >= MIN_POINT_TOUCHES:
            centres[lab] = pts.mean(axis=0)
    for a, b, length in artifacts.lengths:
        if a in centres and b in centres:
            e = float(np.linalg.norm(centres[a] - centres[b]) - length)
            out["lengths"].append({"a": a, "b": b, "length_mm": length * 1e3,
                                   "error_um": e * 1e6})
    for lab in artifacts.points:
        pts = tips[labels == lab]
        if len(pts) < MIN_POINT_TOUCHES:
            out["skipped"].append(_skip(lab, len(pts), MIN_POINT_TOUCHES, "a fixed point"))
            continue
        r = single_point(pts)
        out["points"][lab] = {"n": int(len(pts)), "spat_2sigma_um": r["spat_2sigma"] * 1e6,
                              "spat_max_um": r["spat_max"] * 1e6}
    for g, labs in artifacts.articulations.items():
        groups = [tips[labels == lab] for lab in labs if lab in out["spheres"]]
        if len(groups) >= 2:
            out["ldia"][g] = ldia(groups, artifacts.spheres[labs[0]])["ldia"] * 1e6
        else:
            out["skipped"].append({"label": g, "n": len(groups), "needed": 2,
                                   "why": f"{len(groups)} articulations with a fitted centre; "
                                          "LDia needs at least 2"})
    out["summary"] = _summary(out, artifacts)
    return out


def _summary(out: dict, artifacts) -> dict:
    """The worst figure of each test [um]."""
    s = {}
    # PSize/PForm: the 25-point sphere tests (ISO 10360-12): spheres that are neither ball-bar
    # ends nor articulation groups; any such sphere if none has 25 points
    in_groups = {lab for labs in artifacts.articulations.values() for lab in labs}
    in_groups |= {lab for a, b, _ in artifacts.lengths for lab in (a, b)}
    test = {k: v for k, v in out["spheres"].items() if v["n"] >= 25 and k not in in_groups}
    test = test or {k: v for k, v in out["spheres"].items() if k not in in_groups}
    if test:
        s["psize_um"] = max((v["psize_um"] for v in test.values()), key=abs)
        s["pform_um"] = max(v["pform_um"] for v in test.values())
    if out["lengths"]:
        s["euni_um"] = max(abs(v["error_um"]) for v in out["lengths"])
    if out["points"]:
        s["spat_2sigma_um"] = max(v["spat_2sigma_um"] for v in out["points"].values())
        s["spat_max_um"] = max(v["spat_max_um"] for v in out["points"].values())
    if out["ldia"]:
        s["ldia_um"] = max(out["ldia"].values())
    return s
