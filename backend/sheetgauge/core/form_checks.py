"""A part program's slot, arc and line-profile dimensions, and its minimax circle
fits, measured from the matched features (``core.parts.evaluate_part`` wires them).

* ``slot_width`` / ``slot_length``: the measured slot (``core.features.SlotFeature``,
  a stadium fit of the whole contour) whose centre lies within the gate of the
  nominal slot's (the mean of its two end centres) after the alignment;
* ``arc_radius``: the measured arc of the outline (or of a hole) whose centre and
  radius lie within the gate of a named nominal arc's;
* ``line_profile``: the zone ``2 max |d|`` of the outer upper-edge points along a
  named line or arc (``core.form.line_profile``), corners left out by the corner gap;
  a one-sided tolerance (the zone width ``t``);
* ``fit: "mcc" | "mic"`` of a round hole's dimensions: the minimax circle of its
  inlier rim points, their profile filtered to 15 UPR (ISO 12181-2), instead of the
  least-squares one, less the filtered noise's expected extreme-value bias
  (``core.form.minimax_noise_bias``).

A slot's length and width rest on the whole rim, part of which (where its wall is seen)
is the lower edge at z = 0 and the rest the upper edge at z = T: a thickness error moves
only the upper-edge points (each along its ray, ``-(X - N)/H``), a wall-grey error only
the lower-edge ones (by ``-Δ`` along the normal), and a calibration error every point.
So a slot's ``u`` is propagated through the stadium fit itself (:func:`stadium_gain`:
the least-squares response of length and width to a normal shift of each rim point,
``δθ = -(JᵀJ)⁻¹ Jᵀ δr``), the points' own displacements per error component
(:class:`SlotRim`), not through two end points moved as if both were upper edges.

Uncertainty as for every length (``core.dimensions``): the fits' standard errors
(slots: the stadium fit's; arcs: the circle fit's; a minimax circle: one filtered rim
point's noise; a profile zone: one edge point's, ``core.dimensions.point_noise``, as a
minimax value rests on a few extreme points), with the calibration and thickness propagated through the
points the dimension is formed from. Lengths are referred to 20 °C by the model's
scale factor (``core.temperature``), profile points scaled about their centroid
before they are compared with the drawing.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .dimensions import Dimension, UncertaintyModel, g_diameter, g_distance, point_noise, profile_u_cal
from .features import FORM_UPR
from .form import (MINIMAX_DRAWS, circle_by_fit, filter_noise_gain, line_profile, minimax_noise_bias, rim_angles,
                   rim_noise, rim_noise_correlation)

__all__ = ["check_form_dimension", "refit_circles", "scaled_about_centroid", "SlotRim", "slot_rim", "stadium_gain"]

# a line profile needs this many points along its element
MIN_PROFILE_POINTS = 5


def scaled_about_centroid(xy, factor: float) -> np.ndarray:
    """Points referred to 20 °C: scaled by the thermal factor about their centroid (a
    rigid alignment follows, so the centre of the scaling does not matter)."""
    P = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if factor == 1.0 or not len(P):
        return P
    c = np.nanmean(P, axis=0)
    return c + factor * (P - c)


def refit_circles(fit: str, fits: list, ids: tuple, rims: dict) -> list:
    """The measured CircleFits replaced by their minimax circles (``fit``) from their
    rim points, the radius less the filtered noise's expected bias
    (``core.form.minimax_noise_bias`` at the rim's angles, its noise level just above
    the filter's band, ``core.form.rim_noise``, and its correlation between
    neighbouring points, ``core.form.rim_noise_correlation``: correlated edge noise
    has more power inside the band than above it); the radius's standard error the
    minimax radius's spread under that noise with the correction's own uncertainty
    (its Monte Carlo sampling error and the noise level's), the centre's one filtered
    rim point's noise at the band's level (the minimax circle rests on a few of them)."""
    out = []
    for f, cid in zip(fits, ids):
        P = rims.get(cid)
        if P is None or len(P) < 3:
            out.append(f)
            continue
        c, r = circle_by_fit(fit, P, f.center, f.radius, upr=FORM_UPR)
        th = rim_angles(P, f.center)
        sigma, sigma_rel_se = rim_noise(P, f.center, f.radius, FORM_UPR)
        rho = rim_noise_correlation(P, f.center, f.radius, FORM_UPR)
        bias, sd = minimax_noise_bias(fit, th, sigma, FORM_UPR, rho=rho)
        # the spread, the correction's Monte Carlo error, and its error through the
        # estimated noise level (the bias is proportional to it)
        u_r = math.sqrt(sd * sd * (1.0 + 1.0 / MINIMAX_DRAWS) + (bias * sigma_rel_se) ** 2)
        s = sigma * filter_noise_gain(len(th), FORM_UPR)
        out.append(dataclasses.replace(f, center=np.asarray(c), radius=float(r) - bias, center_se=np.array([s, s]),
                                       radius_se=u_r, cov=np.diag([s * s, s * s, u_r * u_r])))
    return out


@dataclass(frozen=True)
class SlotRim:
    """A measured slot's rim for its uncertainty: the plane points ``xy`` (N, 2; mm),
    how each moves per mm of thickness error ``height_disp`` (N, 2; mm/mm: along its ray
    on the upper face, 0 where the boundary is the lower edge) and per unit error of
    the wall's share ``wall_shift`` (N,; mm along the outward normal: ``-Δ`` where the
    wall is seen, 0 elsewhere)."""

    xy: np.ndarray
    height_disp: np.ndarray
    wall_shift: np.ndarray


def slot_rim(xy, plane, *, lower, thick: bool, up_px=None, material_normal_px=None, visible=None, delta_px=None,
             scale: float = 1.0) -> SlotRim:
    """A :class:`SlotRim` from a slot contour's valid points: ``xy`` plane points (mm),
    ``lower`` the points whose boundary is the lower edge (the wall seen), ``plane`` the
    measurement plane (its nadir and camera height); ``thick``: the points are at the
    part's upper face (T > 0). The wall's share moves the visible points by ``-Δ``
    (``delta_px`` × ``scale`` mm/px) along the material normal ``material_normal_px``
    (its sign against the outward direction taken from ``up_px``), as
    ``core.pipeline``'s circles."""
    P = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    low = np.asarray(lower, dtype=bool)
    hd = np.zeros_like(P)
    if thick:
        hd = -(P - plane.nadir_plane_xy()) / plane.camera_height_mm
        hd[low] = 0.0
    ws = np.zeros(len(P))
    if visible is not None and up_px is not None and material_normal_px is not None and delta_px is not None:
        U = np.asarray(up_px, dtype=np.float64).reshape(-1, 2)
        out = U - U.mean(axis=0)  # outward from the centroid: a slot is convex
        sgn = np.sign(np.einsum("ij,ij->i", np.asarray(material_normal_px, dtype=np.float64), out))
        ws = -np.where(np.asarray(visible, bool), np.asarray(delta_px, dtype=np.float64), 0.0) * sgn * scale
    return SlotRim(P, hd, ws)


def stadium_gain(xy, center, axis, length: float, width: float) -> tuple[np.ndarray, np.ndarray]:
    """How a least-squares stadium's (length, width) respond to a shift of each point
    along its outward normal: (2, N) gains and the (N, 2) normals.

    The stadium: the segment ``c ± a u`` (``a = (length - width)/2``, ``u`` the unit
    ``axis``) widened by ``R = width/2``; a point's residual ``r_i = |p_i - q_i| - R``,
    ``q_i`` its nearest point of the segment. Parameters ``θ = (cx, cy, φ, a, R)``,
    ``∂r_i/∂θ = -n_i·∂q_i/∂θ`` (``∂q/∂c = I``, ``∂q/∂φ = t_i u⊥``, ``∂q/∂a = ±u`` on
    the end caps) and ``∂r_i/∂R = -1``. Shifted residuals ``δr`` move the fit by
    ``δθ = -(JᵀJ)⁻¹ Jᵀ δr`` (Gauss–Newton at the optimum); ``length = 2a + 2R``,
    ``width = 2R``. The end caps' correlation (a shared radius, centre and axis) is
    in ``J``, not assumed away."""
    P = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    c = np.asarray(center, dtype=np.float64)
    u = np.asarray(axis, dtype=np.float64) / max(float(np.hypot(*axis)), 1e-12)
    v = np.array([-u[1], u[0]])
    a = max(0.5 * (float(length) - float(width)), 0.0)
    t = (P - c) @ u
    tc = np.clip(t, -a, a)
    d = P - (c + tc[:, None] * u)
    n = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    cap = np.abs(t) >= a
    J = np.column_stack([-n[:, 0], -n[:, 1], -(n @ v) * tc, -(n @ u) * np.sign(t) * cap, -np.ones(len(P))])
    dtheta = -np.linalg.pinv(J)  # (5, N): δθ per unit δr_i
    return np.vstack([2.0 * dtheta[3] + 2.0 * dtheta[4], 2.0 * dtheta[4]]), n


def _slot_u(model: UncertaintyModel, rim: SlotRim | None, c, axis, s: dict, which: int, value: float, u_fit: float,
            wall_share_se: float, probe_e) -> float:
    """A slot dimension's ``u``: the stadium fit's standard error, the wall grey's and
    the calibration's and thickness's through the rim's own points (``which``: 0 the
    length, 1 the width); without a rim or a covariance, the two probe points ``c ±
    value/2 e`` as a plain distance."""
    if rim is None or len(rim.xy) < 6:
        g = g_distance(model, c - 0.5 * value * probe_e, c + 0.5 * value * probe_e)
        return model.total(value, u_fit, g)
    gain, n = stadium_gain(rim.xy, c, axis, float(s["length_mm"]), float(s["width_mm"]))
    gw = gain[which]
    u_wall = abs(float(gw @ rim.wall_shift)) * wall_share_se
    uf = math.hypot(u_fit, u_wall)
    if model.sensitivity is None:
        g = g_distance(model, c - 0.5 * value * probe_e, c + 0.5 * value * probe_e)
        return model.total(value, uf, g)
    D = model.sensitivity.displacements(rim.xy, rim.height_disp)  # (N, 2, m)
    g = gw @ np.einsum("nk,nkm->nm", n, D)
    return model.total(value, uf, g)


def _missing(pd, rule, why: str) -> Dimension:
    return Dimension(pd.name, None, pd.kind, (), pd.nominal, pd.tol_lower, pd.tol_upper, status="missing",
                     extra={"missing": list(pd.refs), "reason": why}, rule=rule)


def _to_plane(A, t, X) -> np.ndarray:
    """Drawing -> measurement coordinates (A orthogonal: x = Aᵀ (X - t))."""
    return (np.asarray(X, dtype=np.float64) - t) @ A


def check_form_dimension(pd, part, A, t, model: UncertaintyModel, rule, more: dict) -> Dimension:
    gate = float(more.get("gate_mm", 2.0))
    if pd.kind in ("slot_width", "slot_length"):
        return _slot(pd, part, A, t, model, rule, more.get("slots") or [], gate, more.get("rims") or {},
                     float(more.get("wall_share_se") or 0.0))
    if pd.kind == "arc_radius":
        return _arc(pd, part, A, t, model, rule, more.get("arcs") or [], gate)
    return _line_profile(pd, part, A, t, model, rule, more.get("outer"), gate, float(more.get("corner_gap_mm", 1.0)))


def _slot(pd, part, A, t, model, rule, slots, gate, rims=None, wall_share_se: float = 0.0) -> Dimension:
    c1, c2, R = part.slot(pd.refs[0])
    cn = 0.5 * (c1 + c2)
    best = None
    for s in slots:
        if s.get("center_mm") is None or s.get("length_mm") is None:
            continue
        dist = float(np.hypot(*(A @ np.asarray(s["center_mm"], float) + t - cn)))
        if dist <= gate and (best is None or dist < best[0]):
            best = (dist, s)
    if best is None:
        return _missing(pd, rule, "no measured slot at the nominal slot's place")
    s = best[1]
    axis_d = (c2 - c1) / max(float(np.hypot(*(c2 - c1))), 1e-12)
    axis = A.T @ axis_d  # the slot's length direction in measurement coordinates
    across = np.array([-axis[1], axis[0]])
    c = np.asarray(s["center_mm"], float)
    if pd.kind == "slot_width":
        raw, u_fit, e, which = float(s["width_mm"]), float(s.get("width_mm_se") or 0.0), across, 1
    else:
        raw, u_fit, e, which = float(s["length_mm"]), float(s.get("length_mm_se") or 0.0), axis, 0
    value = model.corrected(raw)
    u = _slot_u(model, (rims or {}).get(s.get("id")), c, axis, s, which, value, u_fit, wall_share_se, e)
    return Dimension(pd.name, value, pd.kind, (s.get("id", ""),), pd.nominal, pd.tol_lower, pd.tol_upper,
                     uncertainty=u, u_fit=u_fit, rule=rule)


def _arc(pd, part, A, t, model, rule, arcs, gate) -> Dimension:
    nom = part.outer[part.arcs[pd.refs[0]]]
    best = None
    for aid, f in arcs:
        dc = float(np.hypot(*(A @ np.asarray(f.center, float) + t - nom.center)))
        dr = abs(float(f.radius) - float(nom.radius))
        if dc <= gate and dr <= gate and (best is None or dc + dr < best[0]):
            best = (dc + dr, aid, f)
    if best is None:
        return _missing(pd, rule, "no measured arc at the nominal arc's place")
    _, aid, f = best
    value = model.corrected(float(f.radius))
    u_fit = float(f.radius_se)
    g = g_diameter(model, f.center, f.radius)
    g = None if g is None else 0.5 * g
    return Dimension(pd.name, value, pd.kind, (aid,), pd.nominal, pd.tol_lower, pd.tol_upper,
                     uncertainty=model.total(value, u_fit, g), u_fit=u_fit, rule=rule)


def _line_profile(pd, part, A, t, model, rule, outer_xy, gate, corner_gap) -> Dimension:
    if outer_xy is None or not len(outer_xy):
        return _missing(pd, rule, "no outer contour measured")
    ent = part.element(pd.refs[0])
    x = scaled_about_centroid(outer_xy, model.scale_factor)
    X = x @ A.T + t
    prof = line_profile(X, ent, band_mm=gate, end_gap_mm=corner_gap)
    if len(prof.deviations) < MIN_PROFILE_POINTS:
        return _missing(pd, rule, f"{len(prof.deviations)} measured points along the element")
    pts = np.asarray(outer_xy, dtype=np.float64)[prof.index]
    u_pt = point_noise(pts) if len(pts) >= 5 else point_noise(np.asarray(outer_xy, dtype=np.float64))
    u_cal = profile_u_cal(model, np.asarray(outer_xy, dtype=np.float64))
    # the zone is twice one (extreme) point's deviation
    u_fit = 2.0 * u_pt
    u = 2.0 * (math.hypot(u_pt, u_cal) if u_cal is not None else model.length(0.0, u_pt))
    d = prof.deviations
    extra = {"max_mm": float(d.max()), "min_mm": float(d.min()), "n_points": int(len(d)),
             "element": "line" if pd.refs[0] in part.lines else "arc", "corner_gap_mm": corner_gap}
    if model.scale_factor != 1.0:
        extra["scale_factor"] = float(model.scale_factor)
    return Dimension(pd.name, prof.zone, pd.kind, (), 0.0, None, pd.tol_upper, uncertainty=u, u_fit=u_fit,
                     extra=extra, rule=rule)
