"""Dimensions of a measured part, tolerance checks, and their standard uncertainty.

Without a part program the automatic set is: every circle's diameter
(``C<i>.diameter``), the distance between every pair of circle centres
(``C<i>-C<j>.distance``; only the 4 nearest neighbours of each when there are more
than 16 circles), the overall extents along the part's own axes (``overall_length``
along its longest straight edge, ``overall_width`` across it), and the distance
between every pair of parallel straight edges (``L<i>-L<j>.distance``, angle < 0.5°,
at least 1 mm apart, overlapping along their length).

Uncertainty (GUM, standard uncertainty ``u``, coverage k = 1; ``U = k u`` with the
decision rule's k, ``core.decision``): ``u² = u_fit² + u_cal² + u_T²`` with

* ``u_fit`` from the fits' covariances (edge noise: the residuals of every fit, see
  ``core.fitting``), propagated to the dimension to first order; for extents and the
  outer profile the point noise of the contour itself (:func:`point_noise`); plus,
  where a wall crescent is narrower than the blur, the effect of the wall grey's
  standard error (``core.upper_edge``: the merged step's position depends on it;
  correlated over all holes);
* ``u_cal`` and ``u_T``, the calibration's and the thickness's share: with the
  calibration record's covariance (``core.calibration.calibration_covariance``), the
  full first-order propagation ``g Σ gᵀ`` of the intrinsics, the plane pose and the
  thickness ``σ_T`` (``core.records.resolve_thickness``) through the points the
  dimension is formed from (``core.calibration_sensitivity``): the errors are common
  to every point of the image, so what they do to a distance is computed from the
  distance, not summed per point. Without a covariance (records from before it,
  imported calibrations) the conservative bound ``u_cal = sqrt(2) σ_pos + L σ_scale``
  (``σ_scale`` the focal lengths' relative standard deviation, ``σ_pos`` the mean
  reprojection error in mm) and ``u_T = L σ_T / H`` (``H`` the camera height); 0 in
  pixel mode. An imported camera, whose uncertainty nobody measured, takes the stated
  default of its record's ``calibration_uncertainty``
  (``core.calibration.imported_uncertainty``), never zero;
* ``L u_α``: the thermal correction's relative uncertainty (``core.temperature``).

Tolerances: ``tol_lower`` and ``tol_upper`` are signed deviations from the nominal
(e.g. -0.05 and +0.05 mm; ``tol_lower`` None: one-sided); a dimension's ``state``
follows the decision rule of ``core.decision`` (docs/conventions.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .calibration_sensitivity import CalibrationSensitivity, sensitivity_from_record
from .decision import DecisionRule, dimension_state

__all__ = ["Dimension", "UncertaintyModel", "check_tolerance", "calibration_uncertainty", "g_distance", "g_along",
           "g_diameter", "g_normal_distance", "profile_u_cal", "rigid_residual"]


@dataclass(frozen=True)
class UncertaintyModel:
    """What besides edge noise limits a length: see the module docstring."""

    scale_rel: float = 0.0
    position_mm: float = 0.0
    thickness_sigma_mm: float = 0.0
    camera_height_mm: float = float("inf")
    # the thermal correction to 20 °C (core.temperature): lengths are multiplied by
    # ``scale_factor``, known to the relative standard uncertainty ``scale_factor_rel_u``
    scale_factor: float = 1.0
    scale_factor_rel_u: float = 0.0
    # the calibration covariance's propagation (None: the bound of ``length``)
    sensitivity: CalibrationSensitivity | None = field(default=None, compare=False)

    def propagate(self, fn, xy, height_disp=None) -> np.ndarray | None:
        """``g`` of a dimension ``fn(points)`` formed from the plane points ``xy``
        (``CalibrationSensitivity.propagate``), None without a covariance."""
        return None if self.sensitivity is None else self.sensitivity.propagate(fn, xy, height_disp)

    def total(self, value: float, u_fit: float, g: np.ndarray | None) -> float:
        """``u`` of a length ``value`` with edge-noise share ``u_fit`` and calibration
        and thickness sensitivity ``g`` (None: the bound of :meth:`length`)."""
        if g is None or self.sensitivity is None:
            return self.length(value, u_fit)
        u_cal2 = float(np.sum(np.square(g))) * self.scale_factor**2
        return float(np.sqrt(u_fit**2 + u_cal2 + (abs(value) * self.scale_factor_rel_u) ** 2))

    def length(self, value: float, u_fit: float) -> float:
        """The conservative bound, without the calibration's covariance."""
        L = abs(value)
        u_cal = np.sqrt(2.0) * self.position_mm + L * self.scale_rel
        u_T = L * self.thickness_sigma_mm / self.camera_height_mm if np.isfinite(self.camera_height_mm) else 0.0
        return float(np.sqrt(u_fit**2 + u_cal**2 + u_T**2 + (L * self.scale_factor_rel_u) ** 2))

    def corrected(self, value: float) -> float:
        """A measured length referred to 20 °C (the identity without a temperature)."""
        return value * self.scale_factor


def calibration_uncertainty(record: dict | None, *, thickness_sigma_mm: float = 0.0) -> UncertaintyModel:
    """An :class:`UncertaintyModel` from a calibration record (the API's fields plus the
    ``std_deviations`` extra). The relative scale uncertainty is taken as the RMS of
    ``σ_fx/fx`` and ``σ_fy/fy``: conservative, since the plane pose absorbs part of a
    focal-length error."""
    if not record:
        return UncertaintyModel(thickness_sigma_mm=thickness_sigma_mm)
    K = np.asarray(record.get("camera_matrix", np.eye(3)), dtype=np.float64).reshape(3, 3)
    std = record.get("std_deviations") or {}
    rel = []
    for name, f in (("fx", K[0, 0]), ("fy", K[1, 1])):
        s = std.get(name)
        if s is not None and f > 0 and np.isfinite(s):
            rel.append(float(s) / f)
    scale_rel = float(np.sqrt(np.mean(np.square(rel)))) if rel else 0.0
    mpp = float(record.get("mm_per_px") or 0.0)
    pos = float(record.get("mean_reprojection_px") or 0.0) * mpp
    stated = record.get("calibration_uncertainty")
    if not rel and isinstance(stated, dict) and stated.get("known") is False:
        # an imported camera: its stated default (core.calibration.imported_uncertainty), never zero
        scale_rel = max(scale_rel, float(stated["scale_rel_u"]))
        pos = max(pos, float(stated["position_u_px"]) * mpp)
    H = float((record.get("plane") or {}).get("camera_height_mm") or np.inf)
    sens = sensitivity_from_record(record)
    if sens is not None:
        sens = sens.at_height(0.0, thickness_sigma_mm)
    return UncertaintyModel(scale_rel=scale_rel, position_mm=pos, thickness_sigma_mm=thickness_sigma_mm, camera_height_mm=H,
                            sensitivity=sens)


# -- the calibration sensitivity of each kind: g from the points a dimension is formed from
_RING = np.linspace(0.0, 2.0 * np.pi, 12, endpoint=False)


def _hd(*shifts) -> np.ndarray:
    """Height displacements (mm per mm of thickness) of probe points, NaN: unknown."""
    return np.array([np.full(2, np.nan) if v is None else np.asarray(v, dtype=np.float64) for v in shifts])


def g_distance(model: UncertaintyModel, p1, p2, h1=None, h2=None):
    """A distance between two points (centres, extreme points); ``h1``, ``h2`` their
    own shifts per mm of thickness (circles' centres: :func:`circle_height_shift`)."""
    return model.propagate(lambda X: np.linalg.norm(X[1] - X[0]), np.array([p1, p2], dtype=np.float64), _hd(h1, h2))


def circle_height_shift(height, cid):
    """(centre shift (2,), radius shift) per mm of thickness of circle ``cid`` from the
    pipeline's per-circle height sensitivity dict (None: unknown)."""
    return None if not height or cid not in height else height[cid]


def g_along(model: UncertaintyModel, p1, p2, axis):
    """The distance between two points along a fixed unit ``axis`` (an extent)."""
    ax = np.asarray(axis, dtype=np.float64)
    return model.propagate(lambda X: (X[1] - X[0]) @ ax, np.array([p1, p2], dtype=np.float64))


def g_diameter(model: UncertaintyModel, center, radius, hs=None):
    """A circle's diameter: its rim moved (12 points; their centroid is the centre);
    ``hs`` its (centre, radius) shift per mm of thickness."""
    c = np.asarray(center, dtype=np.float64)
    n = np.column_stack([np.cos(_RING), np.sin(_RING)])
    P = c + float(radius) * n
    hd = None if hs is None else np.asarray(hs[0], dtype=np.float64) + float(hs[1]) * n
    return model.propagate(lambda X: 2.0 * np.mean(np.linalg.norm(X - X.mean(axis=0), axis=1)), P, hd)


def g_normal_distance(model: UncertaintyModel, p_on_1, p_on_2, normal):
    """The distance between two parallel lines, measured from ``p_on_1`` to
    ``p_on_2`` along the first's unit ``normal`` (each line moves as its points)."""
    n = np.asarray(normal, dtype=np.float64)
    return model.propagate(lambda X: abs((X[1] - X[0]) @ n), np.array([p_on_1, p_on_2], dtype=np.float64))


def rigid_residual(X: np.ndarray, D: np.ndarray) -> np.ndarray:
    """Displacements ``D`` (N, 2, m) of points ``X`` (N, 2) less, per component, the
    small rigid motion that fits them best (what an alignment to the drawing absorbs)."""
    Xc = X - X.mean(axis=0)
    Dm = D - D.mean(axis=0, keepdims=True)
    den = max(float(np.sum(Xc**2)), 1e-12)
    w = (Xc[:, 0, None] * Dm[:, 1, :] - Xc[:, 1, None] * Dm[:, 0, :]).sum(axis=0) / den  # (m,)
    rot = np.stack([-Xc[:, 1, None] * w, Xc[:, 0, None] * w], axis=1)  # (N, 2, m)
    return Dm - rot


def profile_u_cal(model: UncertaintyModel, xy, max_points: int = 160) -> float | None:
    """The calibration and thickness share of one profile point's normal deviation
    after the best-fit alignment: the RMS over the contour (subsampled) of each
    point's propagated normal displacement, rigid motion removed."""
    if model.sensitivity is None:
        return None
    P = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    P = P[np.isfinite(P).all(axis=1)]
    if len(P) < 8:
        return None
    idx = np.unique(np.linspace(0, len(P) - 1, min(max_points, len(P))).astype(int))
    S = P[idx]
    tang = np.roll(S, -1, axis=0) - np.roll(S, 1, axis=0)
    tang /= np.maximum(np.linalg.norm(tang, axis=1, keepdims=True), 1e-12)
    nrm = np.column_stack([-tang[:, 1], tang[:, 0]])
    R = rigid_residual(S, model.sensitivity.displacements(S))
    dn = np.einsum("nk,nkm->nm", nrm, R)
    return float(np.sqrt(np.mean(np.sum(dn**2, axis=1)))) * model.scale_factor


def check_tolerance(value: float | None, nominal: float | None, tol_lower: float | None, tol_upper: float | None):
    """``True``/``False`` against the tolerance band, ``None`` without a nominal."""
    if value is None or nominal is None or tol_lower is None or tol_upper is None:
        return None
    return bool(nominal + tol_lower - 1e-12 <= value <= nominal + tol_upper + 1e-12)


@dataclass(frozen=True)
class Dimension:
    """One dimension.

    ``status`` is 'ok' (measured) or 'missing' (a feature it needs was not formed);
    ``features`` the ids of the measured features it comes from; ``uncertainty`` the
    standard uncertainty ``u`` (k = 1), ``u_fit`` its edge-noise share; ``rule`` the
    decision rule its ``state`` is judged by (``core.decision``)."""

    name: str
    value: float | None
    kind: str
    features: tuple[str, ...] = ()
    nominal: float | None = None
    tol_lower: float | None = None
    tol_upper: float | None = None
    uncertainty: float | None = None
    u_fit: float | None = None
    status: str = "ok"
    extra: dict = field(default_factory=dict)
    rule: DecisionRule = field(default_factory=DecisionRule)

    @property
    def u(self) -> float | None:
        return self.uncertainty

    @property
    def U(self) -> float | None:
        return None if self.uncertainty is None else self.rule.k * self.uncertainty

    def _decision(self):
        if self.status == "missing":
            return ("missing" if self.nominal is not None else None), None
        return dimension_state(self.value, self.nominal, self.tol_lower, self.tol_upper, self.U, self.rule)

    @property
    def state(self) -> str | None:
        """'pass' | 'fail' | 'indeterminate' | 'missing', None without a tolerance."""
        return self._decision()[0]

    @property
    def near_limit(self) -> bool | None:
        """Within U of a tolerance limit (what the guard band would not accept)."""
        return self._decision()[1]

    @property
    def passed(self) -> bool | None:
        """The API's ``pass``: True / False when the rule decided it, None when it did not
        (indeterminate, missing) or there is no tolerance."""
        return {"pass": True, "fail": False}.get(self.state)

    @property
    def deviation(self) -> float | None:
        if self.value is None or self.nominal is None:
            return None
        return self.value - self.nominal

    def to_dict(self) -> dict:
        r = lambda x: None if x is None else float(round(x, 6))  # noqa: E731
        state, near = self._decision()
        d = {
            "name": self.name,
            "value": r(self.value),
            "nominal": r(self.nominal),
            "tol_lower": r(self.tol_lower),
            "tol_upper": r(self.tol_upper),
            "pass": {"pass": True, "fail": False}.get(state),
            "kind": self.kind,
            "u": r(self.uncertainty),
            "U": r(self.U),
            "deviation": r(self.deviation),
            "state": state,
            "near_limit": near,
            "feature_ids": list(self.features),
            "status": self.status,
            "uncertainty": r(self.uncertainty),
        }
        d.update(self.extra)
        return d


def _circle_distance(c1, c2):
    d = c2.center - c1.center
    L = float(np.hypot(*d))
    e = d / L if L > 0 else np.array([1.0, 0.0])
    # var of e·(c2 - c1), centres independent
    u = float(np.sqrt(e @ c1.cov[:2, :2] @ e + e @ c2.cov[:2, :2] @ e))
    return L, u


def _line_distance(l1, l2):
    """Distance between two (nearly) parallel lines: l2's points over the overlap,
    measured along l1's normal, at the middle of the overlap."""
    t1 = np.sort([(l1.p1 - l1.point) @ l1.direction, (l1.p2 - l1.point) @ l1.direction])
    t2 = np.sort([(l2.p1 - l1.point) @ l1.direction, (l2.p2 - l1.point) @ l1.direction])
    lo, hi = max(t1[0], t2[0]), min(t1[1], t2[1])
    # no overlap (the steps of an L-shaped outline): the distance at l2's middle, as
    # the nominal is defined (PartProgram.nominal_value)
    tm = 0.5 * (lo + hi) if hi > lo else 0.5 * (t2[0] + t2[1])
    pm = l1.point + tm * l1.direction  # on l1
    # intersect l2 with the normal of l1 at pm
    n2 = l2.normal
    denom = n2 @ l1.normal
    if abs(denom) < 1e-9:
        return None
    s = (l2.offset - n2 @ pm) / denom
    dist = abs(float(s))
    t_on_2 = (pm + s * l1.normal - l2.point) @ l2.direction
    u = float(np.hypot(l1.position_se(tm), l2.position_se(t_on_2)))
    return dist, u, pm, pm + s * l1.normal, l1.normal


def point_noise(P: np.ndarray) -> float:
    """Standard deviation of an ordered edge-point contour's points across it, from
    its second differences: for independent normal noise σ, the normal component of
    ``P[i-1] - 2 P[i] + P[i+1]`` has variance 6σ² (the shape's own curvature adds
    ``κ h²``, negligible at the point spacing). Robust: 1.4826 × median absolute."""
    P = np.asarray(P, dtype=np.float64).reshape(-1, 2)
    P = P[np.isfinite(P).all(axis=1)]
    if len(P) < 5:
        return 0.0
    d2 = P[2:] - 2.0 * P[1:-1] + P[:-2]
    t = P[2:] - P[:-2]
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-12)
    dn = d2[:, 0] * -t[:, 1] + d2[:, 1] * t[:, 0]
    return float(1.4826 * np.median(np.abs(dn)) / np.sqrt(6.0))


def wall_u_diameter(wall, cid) -> float:
    """Standard uncertainty a diameter gets from the wall's share of merged edges."""
    if not wall or cid not in wall[0]:
        return 0.0
    return 2.0 * abs(wall[0][cid][1]) * wall[1]


def wall_u_distance(wall, ca, cb, e) -> float:
    """... and a centre distance along the unit vector ``e`` (the holes' shifts are
    correlated: one wall share for all)."""
    if not wall or ca not in wall[0] or cb not in wall[0]:
        return 0.0
    return abs(float((wall[0][cb][0] - wall[0][ca][0]) @ e)) * wall[1]


# every pair of circle centres up to this many circles; beyond, each circle's nearest
# neighbours only (module docstring)
_ALL_PAIRS_MAX_CIRCLES = 16
_NEAREST_NEIGHBOURS = 4
# straight edges closer than this to parallel (deg) have a line distance
_PARALLEL_DEG = 0.5


def auto_dimensions(circles, lines, outer_xy, *, model: UncertaintyModel, min_parallel_gap: float = 1.0,
                    wall=None, height=None) -> list[Dimension]:
    """The automatic dimension set (see the module docstring).

    ``circles``: list of (id, CircleFit); ``lines``: list of (id, LineFit);
    ``outer_xy``: (N, 2) upper-edge points of the outer contour (or None);
    ``wall``: ({circle id: (centre shift (2,), radius shift) per unit wall share},
    standard error of the wall share) where thin crescents merged with their edge;
    ``height``: {circle id: (centre shift (2,), radius shift) per mm of thickness}.
    """
    dims = _diameters(circles, model, wall, height)
    dims += _centre_distances(circles, model, wall, height)
    if outer_xy is not None and len(outer_xy) >= 3:
        dims += _extents(outer_xy, lines, model)
    dims += _line_distances(lines, model, min_parallel_gap)
    return dims


def _diameters(circles, model: UncertaintyModel, wall, height) -> list[Dimension]:
    """Every circle's diameter."""
    dims: list[Dimension] = []
    for cid, c in circles:
        u_fit = float(np.hypot(2.0 * float(c.radius_se), wall_u_diameter(wall, cid)))
        D = model.corrected(2.0 * c.radius)
        u = model.total(D, u_fit, g_diameter(model, c.center, c.radius, circle_height_shift(height, cid)))
        dims.append(Dimension(f"{cid}.diameter", D, "diameter", (cid,), uncertainty=u, u_fit=u_fit))
    return dims


def _circle_pairs(centers: np.ndarray) -> list[tuple[int, int]]:
    """Index pairs ``i < j`` of the circles whose centre distance is dimensioned: all of
    them for up to ``_ALL_PAIRS_MAX_CIRCLES``, else each circle's nearest neighbours."""
    n = len(centers)
    if n <= _ALL_PAIRS_MAX_CIRCLES:
        return sorted({(i, j) for i in range(n) for j in range(i + 1, n)})
    D = np.hypot(*(centers[:, None, :] - centers[None, :, :]).transpose(2, 0, 1))
    nn = np.argsort(D, axis=1)[:, 1:_NEAREST_NEIGHBOURS + 1]
    return sorted({tuple(sorted((i, int(j)))) for i in range(n) for j in nn[i]})


def _centre_distances(circles, model: UncertaintyModel, wall, height) -> list[Dimension]:
    """The distances between circle centres (:func:`_circle_pairs`)."""
    if len(circles) < 2:
        return []
    dims: list[Dimension] = []
    for i, j in _circle_pairs(np.array([c.center for _, c in circles])):
        (ia, ca), (ib, cb) = circles[i], circles[j]
        L, u = _circle_distance(ca, cb)
        e = (cb.center - ca.center) / max(L, 1e-12)
        u = float(np.hypot(u, wall_u_distance(wall, ia, ib, e)))
        L = model.corrected(L)
        hA, hB = circle_height_shift(height, ia), circle_height_shift(height, ib)
        uu = model.total(L, u, g_distance(model, ca.center, cb.center, None if hA is None else hA[0],
                                          None if hB is None else hB[0]))
        dims.append(Dimension(f"{ia}-{ib}.distance", L, "center_distance", (ia, ib), uncertainty=uu, u_fit=u))
    return dims


def _extents(outer_xy, lines, model: UncertaintyModel) -> list[Dimension]:
    """Overall length and width of the outer contour's points, along the longest
    straight edge (or the points' principal axis) and across it."""
    P = np.asarray(outer_xy, dtype=np.float64)
    P = P[np.isfinite(P).all(axis=1)]
    if lines:
        lid, lf = max(lines, key=lambda it: it[1].length)
        axis = lf.direction
        ref = (lid,)
    else:
        m = P.mean(axis=0)
        _, _, Vt = np.linalg.svd(P - m, full_matrices=False)
        axis = Vt[0]
        ref = ()
    if axis[0] < 0 or (axis[0] == 0 and axis[1] < 0):
        axis = -axis
    perp = np.array([-axis[1], axis[0]])
    # extremes of an edge-point cloud: each end is one point's noise
    u_ext = float(np.sqrt(2.0) * point_noise(P))
    dims: list[Dimension] = []
    for name, ax in (("overall_length", axis), ("overall_width", perp)):
        s = P @ ax
        L = model.corrected(float(s.max() - s.min()))
        g = g_along(model, P[int(np.argmin(s))], P[int(np.argmax(s))], ax)
        dims.append(
            Dimension(name, L, "extent", ref, uncertainty=model.total(L, u_ext, g), u_fit=u_ext,
                      extra={"axis": [float(ax[0]), float(ax[1])]})
        )
    return dims


def _line_distances(lines, model: UncertaintyModel, min_parallel_gap: float) -> list[Dimension]:
    """The distance between every pair of parallel straight edges at least
    ``min_parallel_gap`` apart that overlap along their length."""
    dims: list[Dimension] = []
    for a in range(len(lines)):
        for b in range(a + 1, len(lines)):
            (ia, la), (ib, lb) = lines[a], lines[b]
            ang = np.degrees(np.arccos(min(1.0, abs(float(la.direction @ lb.direction)))))
            if ang > _PARALLEL_DEG:
                continue
            r = _line_distance(la, lb)
            if r is None or r[0] < min_parallel_gap:
                continue
            Ld = model.corrected(r[0])
            uu = model.total(Ld, r[1], g_normal_distance(model, r[2], r[3], r[4]))
            dims.append(Dimension(f"{ia}-{ib}.distance", Ld, "line_distance", (ia, ib), uncertainty=uu, u_fit=r[1],
                                  extra={"angle_deg": float(ang)}))
    return dims
