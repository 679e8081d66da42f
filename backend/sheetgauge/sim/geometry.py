"""Scene geometry of a sheet part on the measurement plane, in mm.

Coordinates are the plane frame of :class:`sheetgauge.core.camera.PlanePose` (``x, y``
in the plane); heights are "above the plane, toward the camera". A part is a prism of
thickness ``T``: a cross-section ``S`` (an outer contour minus holes) extruded from
``z = 0`` to ``z = T`` with vertical walls; its top face is ``S`` at height ``T``.

Contours are closed paths of :class:`Line` and :class:`Arc` primitives, oriented so that
the solid lies on the *left* (outer contour counter-clockwise in the plane frame, holes
clockwise). The outward normal of the solid at a boundary point with direction ``d`` is
then ``n = (d_y, -d_x)``.

Thick-part visibility (used by :mod:`sheetgauge.sim.scene`): seen from a projection
centre at height ``H`` over the nadir ``N``, a boundary point ``p`` whose wall faces
the nadir (``n · (p - N) < 0``) bounds the silhouette with its *lower* edge (the wall is
visible above it), one whose wall faces away (``n · (p - N) > 0``) with its *upper*
edge. :meth:`Contour.facing_pieces` cuts a contour where the facing changes: lines have
a constant facing; an arc of centre ``c``, radius ``r`` changes facing where
``cos(θ - φ) = -r/ρ`` (``ρ, φ`` the polar coordinates of ``c - N``), i.e. at the points
where the ray from the nadir is tangent to it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence, Union

import numpy as np

__all__ = [
    "Line",
    "Arc",
    "Contour",
    "CircleHole",
    "SlotHole",
    "Dimension",
    "Part",
    "rounded_polygon",
    "paper_part",
    "small_part",
    "PAPER000_TABLE1",
]

_TAU = 2.0 * math.pi


def _rot(angle_rad: float) -> np.ndarray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s], [s, c]])


@dataclass(frozen=True)
class Line:
    """Straight segment from ``p0`` to ``p1`` (mm)."""

    p0: tuple[float, float]
    p1: tuple[float, float]

    def __post_init__(self) -> None:
        object.__setattr__(self, "p0", (float(self.p0[0]), float(self.p0[1])))
        object.__setattr__(self, "p1", (float(self.p1[0]), float(self.p1[1])))

    @property
    def start(self) -> np.ndarray:
        return np.array(self.p0)

    @property
    def end(self) -> np.ndarray:
        return np.array(self.p1)

    @property
    def length(self) -> float:
        return float(np.hypot(self.p1[0] - self.p0[0], self.p1[1] - self.p0[1]))

    def points(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=np.float64)[:, None]
        return self.start + t * (self.end - self.start)

    def tangents(self, t: np.ndarray) -> np.ndarray:
        d = (self.end - self.start) / max(self.length, 1e-300)
        return np.broadcast_to(d, (len(np.atleast_1d(t)), 2)).copy()

    def n_samples(self, step_mm: float, sagitta_mm: float, line_step_mm: float | None = None) -> int:
        return max(1, int(math.ceil(self.length / (line_step_mm or step_mm))))

    def split(self, ts: Sequence[float]) -> list["Line"]:
        cuts = [0.0, *sorted(ts), 1.0]
        pts = self.points(np.array(cuts))
        return [Line(tuple(pts[i]), tuple(pts[i + 1])) for i in range(len(cuts) - 1)]

    def reversed(self) -> "Line":
        return Line(self.p1, self.p0)

    def transformed(self, R: np.ndarray, t: np.ndarray) -> "Line":
        return Line(tuple(R @ self.start + t), tuple(R @ self.end + t))

    def tangent_params(self, nadir: np.ndarray) -> list[float]:
        return []

    def to_dict(self) -> dict:
        return {"type": "line", "p0": list(self.p0), "p1": list(self.p1)}


@dataclass(frozen=True)
class Arc:
    """Circular arc: centre, radius, start angle and signed sweep (radians; positive =
    counter-clockwise in the plane frame)."""

    center: tuple[float, float]
    radius: float
    start_rad: float
    sweep_rad: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", (float(self.center[0]), float(self.center[1])))
        for name in ("radius", "start_rad", "sweep_rad"):
            object.__setattr__(self, name, float(getattr(self, name)))
        if self.radius <= 0:
            raise ValueError(f"arc radius must be positive, got {self.radius}")

    def _angles(self, t: np.ndarray) -> np.ndarray:
        return self.start_rad + np.asarray(t, dtype=np.float64) * self.sweep_rad

    def points(self, t: np.ndarray) -> np.ndarray:
        a = self._angles(t)
        return np.column_stack([self.center[0] + self.radius * np.cos(a), self.center[1] + self.radius * np.sin(a)])

    def tangents(self, t: np.ndarray) -> np.ndarray:
        a = self._angles(t)
        s = math.copysign(1.0, self.sweep_rad)
        return s * np.column_stack([-np.sin(a), np.cos(a)])

    @property
    def start(self) -> np.ndarray:
        return self.points(np.array([0.0]))[0]

    @property
    def end(self) -> np.ndarray:
        return self.points(np.array([1.0]))[0]

    @property
    def length(self) -> float:
        return abs(self.sweep_rad) * self.radius

    def n_samples(self, step_mm: float, sagitta_mm: float, line_step_mm: float | None = None) -> int:
        # chord sagitta s^2 / (8 r) <= sagitta_mm  and chord <= step_mm
        chord = min(step_mm, math.sqrt(8.0 * self.radius * sagitta_mm))
        return max(2, int(math.ceil(self.length / chord)))

    def split(self, ts: Sequence[float]) -> list["Arc"]:
        cuts = [0.0, *sorted(ts), 1.0]
        return [
            Arc(self.center, self.radius, self.start_rad + cuts[i] * self.sweep_rad, (cuts[i + 1] - cuts[i]) * self.sweep_rad)
            for i in range(len(cuts) - 1)
        ]

    def reversed(self) -> "Arc":
        return Arc(self.center, self.radius, self.start_rad + self.sweep_rad, -self.sweep_rad)

    def transformed(self, R: np.ndarray, t: np.ndarray) -> "Arc":
        c = R @ np.array(self.center) + t
        rot = math.atan2(R[1, 0], R[0, 0])
        return Arc(tuple(c), self.radius, self.start_rad + rot, self.sweep_rad)

    def tangent_params(self, nadir: np.ndarray) -> list[float]:
        """Parameters ``t`` in (0, 1) where the ray from the nadir is tangent to the arc."""
        v = np.array(self.center) - nadir
        rho = float(np.hypot(*v))
        if rho <= self.radius:
            return []
        phi = math.atan2(v[1], v[0])
        delta = math.acos(-self.radius / rho)
        out = []
        for a in (phi + delta, phi - delta):
            # t with start + t*sweep == a (mod 2 pi)
            if self.sweep_rad > 0:
                da = (a - self.start_rad) % _TAU
            else:
                da = -((self.start_rad - a) % _TAU)
            t = da / self.sweep_rad
            if 1e-12 < t < 1 - 1e-12:
                out.append(t)
        return sorted(out)

    def to_dict(self) -> dict:
        return {
            "type": "arc",
            "center": list(self.center),
            "radius": self.radius,
            "start_deg": math.degrees(self.start_rad),
            "sweep_deg": math.degrees(self.sweep_rad),
        }


Primitive = Union[Line, Arc]


def _primitive_from_dict(d: dict) -> Primitive:
    if d["type"] == "line":
        return Line(tuple(d["p0"]), tuple(d["p1"]))
    if d["type"] == "arc":
        return Arc(tuple(d["center"]), d["radius"], math.radians(d["start_deg"]), math.radians(d["sweep_deg"]))
    raise ValueError(f"unknown primitive type {d.get('type')!r}")


@dataclass(frozen=True)
class Contour:
    """A closed path of lines and arcs (each primitive ends where the next begins)."""

    primitives: tuple[Primitive, ...]

    def __post_init__(self) -> None:
        prims = tuple(self.primitives)
        if not prims:
            raise ValueError("a contour needs at least one primitive")
        for a, b in zip(prims, prims[1:] + prims[:1]):
            gap = float(np.hypot(*(a.end - b.start)))
            if gap > 1e-6:
                raise ValueError(f"contour is not closed: gap of {gap:.3g} mm between {a} and {b}")
        object.__setattr__(self, "primitives", prims)

    @property
    def length(self) -> float:
        return sum(p.length for p in self.primitives)

    def sample(self, step_mm: float, sagitta_mm: float, line_step_mm: float | None = None) -> np.ndarray:
        """Points along the contour (each primitive's end point omitted: it is the next
        one's start), (N, 2) mm: arcs with chords <= ``step_mm`` and sagitta <=
        ``sagitta_mm``, lines every ``line_step_mm`` (default ``step_mm``)."""
        pts = []
        for p in self.primitives:
            n = p.n_samples(step_mm, sagitta_mm, line_step_mm)
            pts.append(p.points(np.arange(n) / n))
        return np.concatenate(pts)

    def signed_area(self) -> float:
        """Shoelace area of a fine sampling (positive: counter-clockwise)."""
        p = self.sample(max(self.length / 20000, 1e-3), 1e-6)
        x, y = p[:, 0], p[:, 1]
        return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))

    def is_convex(self) -> bool:
        """True if the region the contour bounds is convex (no right turn along a
        counter-clockwise walk, or no left turn along a clockwise one)."""
        p = self.sample(max(self.length / 4000, 1e-3), 1e-4)
        d = np.roll(p, -1, axis=0) - p
        cross = d[:, 0] * np.roll(d[:, 1], -1) - d[:, 1] * np.roll(d[:, 0], -1)
        tol = 1e-9 * float(np.max(np.abs(cross)))
        return bool(np.all(cross >= -tol) or np.all(cross <= tol))

    def reversed(self) -> "Contour":
        return Contour(tuple(p.reversed() for p in reversed(self.primitives)))

    def oriented(self, ccw: bool) -> "Contour":
        return self if (self.signed_area() > 0) == ccw else self.reversed()

    def transformed(self, R: np.ndarray, t: np.ndarray) -> "Contour":
        return Contour(tuple(p.transformed(R, t) for p in self.primitives))

    def facing_pieces(self, nadir_xy: np.ndarray) -> list[tuple[Primitive, bool]]:
        """The contour cut into pieces of constant facing: ``(primitive, faces_away)``
        where ``faces_away`` means the solid's outward normal points away from the nadir
        (the wall is hidden; the upper edge bounds the silhouette). Requires the
        solid-on-the-left orientation."""
        N = np.asarray(nadir_xy, dtype=np.float64)
        out = []
        for prim in self.primitives:
            for piece in prim.split(prim.tangent_params(N)):
                tm = np.array([0.5])
                p = piece.points(tm)[0]
                d = piece.tangents(tm)[0]
                n = np.array([d[1], -d[0]])
                out.append((piece, bool(np.dot(n, p - N) > 0)))
        return out

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """Exact even-odd inside test of points (N, 2): crossings of the ray toward +x
        with each line and arc, counted analytically (vectorised over points)."""
        P = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        px, py = P[:, 0], P[:, 1]
        count = np.zeros(len(P), dtype=np.int64)
        for prim in self.primitives:
            if isinstance(prim, Line):
                (x0, y0), (x1, y1) = prim.p0, prim.p1
                if y0 == y1:
                    continue
                crosses = (y0 > py) != (y1 > py)
                xint = x0 + (py - y0) * (x1 - x0) / (y1 - y0)
                count += crosses & (xint > px)
            else:
                cx, cy = prim.center
                dy = py - cy
                h2 = prim.radius**2 - dy * dy
                ok = h2 > 0
                h = np.sqrt(np.where(ok, h2, 0.0))
                for sgn in (1.0, -1.0):
                    xi = cx + sgn * h
                    ang = np.arctan2(dy, xi - cx)
                    if prim.sweep_rad > 0:
                        on = np.mod(ang - prim.start_rad, _TAU) <= prim.sweep_rad
                    else:
                        on = np.mod(prim.start_rad - ang, _TAU) <= -prim.sweep_rad
                    count += ok & on & (xi > px)
        return (count % 2) == 1

    def to_dict(self) -> dict:
        return {"primitives": [p.to_dict() for p in self.primitives]}

    @classmethod
    def from_dict(cls, d: dict) -> "Contour":
        return cls(tuple(_primitive_from_dict(p) for p in d["primitives"]))


def rounded_polygon(vertices: Sequence[Sequence[float]], radii: Sequence[float] | float = 0.0) -> Contour:
    """A closed polygon with an optional fillet of radius ``radii[k]`` at vertex ``k``
    (0 = sharp corner); returned counter-clockwise."""
    V = np.asarray(vertices, dtype=np.float64)
    n = len(V)
    if n < 3:
        raise ValueError("a polygon needs at least 3 vertices")
    r = np.broadcast_to(np.asarray(radii, dtype=np.float64), (n,))
    area = 0.5 * float(np.dot(V[:, 0], np.roll(V[:, 1], -1)) - np.dot(np.roll(V[:, 0], -1), V[:, 1]))
    if area < 0:
        V = V[::-1].copy()
        r = r[::-1].copy()
    # for each corner: the tangent points in and out, and the arc between
    corners = []
    for k in range(n):
        prev, cur, nxt = V[k - 1], V[k], V[(k + 1) % n]
        if r[k] <= 0:
            corners.append((cur, cur, None))
            continue
        u1 = (prev - cur) / np.linalg.norm(prev - cur)
        u2 = (nxt - cur) / np.linalg.norm(nxt - cur)
        half = 0.5 * math.acos(float(np.clip(np.dot(u1, u2), -1.0, 1.0)))
        dist = r[k] / math.tan(half)
        t_in, t_out = cur + u1 * dist, cur + u2 * dist
        bis = (u1 + u2) / np.linalg.norm(u1 + u2)
        c = cur + bis * (r[k] / math.sin(half))
        a0 = math.atan2(t_in[1] - c[1], t_in[0] - c[0])
        a1 = math.atan2(t_out[1] - c[1], t_out[0] - c[0])
        # convex corner of a CCW polygon turns left: CCW arc; concave: CW arc
        cross = (cur - prev)[0] * (nxt - cur)[1] - (cur - prev)[1] * (nxt - cur)[0]
        sweep = (a1 - a0) % _TAU if cross > 0 else -((a0 - a1) % _TAU)
        corners.append((t_in, t_out, Arc(tuple(c), r[k], a0, sweep)))
    prims: list[Primitive] = []
    for k in range(n):
        t_in, t_out, arc = corners[k]
        if arc is not None:
            prims.append(arc)
        nxt_in = corners[(k + 1) % n][0]
        if np.hypot(*(nxt_in - t_out)) > 1e-9:
            prims.append(Line(tuple(t_out), tuple(nxt_in)))
    # make exact closure (arc end points are computed through trig)
    fixed: list[Primitive] = []
    for i, p in enumerate(prims):
        if isinstance(p, Line):
            s = prims[i - 1].end
            e = prims[(i + 1) % len(prims)].start
            p = Line(tuple(s), tuple(e))
        fixed.append(p)
    return Contour(tuple(fixed))


# -- features ---------------------------------------------------------------------------


@dataclass(frozen=True)
class CircleHole:
    """A round hole of diameter ``diameter_mm`` centred at ``center_mm``."""

    name: str
    center_mm: tuple[float, float]
    diameter_mm: float
    kind: str = field(default="circle", init=False)

    def contour(self) -> Contour:
        r = 0.5 * self.diameter_mm
        return Contour((Arc(self.center_mm, r, 0.0, -_TAU),))  # clockwise: solid on the left

    def signed_distance(self, xy: np.ndarray) -> np.ndarray:
        """Distance from the hole's edge, negative inside the hole (vectorised)."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return np.hypot(xy[:, 0] - self.center_mm[0], xy[:, 1] - self.center_mm[1]) - 0.5 * self.diameter_mm

    def transformed(self, R: np.ndarray, t: np.ndarray) -> "CircleHole":
        return CircleHole(self.name, tuple(R @ np.array(self.center_mm) + t), self.diameter_mm)

    def to_dict(self) -> dict:
        return {"kind": "circle", "name": self.name, "center_mm": list(self.center_mm), "diameter_mm": self.diameter_mm}


@dataclass(frozen=True)
class SlotHole:
    """An obround slot: overall length ``length_mm`` (end to end), width ``width_mm``,
    axis at ``angle_deg`` from the plane's x axis."""

    name: str
    center_mm: tuple[float, float]
    length_mm: float
    width_mm: float
    angle_deg: float = 0.0
    kind: str = field(default="slot", init=False)

    def __post_init__(self) -> None:
        if self.length_mm <= self.width_mm:
            raise ValueError("a slot must be longer than it is wide")

    def contour(self) -> Contour:
        r = 0.5 * self.width_mm
        h = 0.5 * (self.length_mm - self.width_mm)
        a = math.radians(self.angle_deg)
        R = _rot(a)
        c = np.array(self.center_mm)
        e1 = c + R @ np.array([h, 0.0])
        e0 = c + R @ np.array([-h, 0.0])
        # clockwise in the plane frame (solid on the left): the +y side from e0 to e1,
        # round the e1 end, the -y side back, round the e0 end
        right = Arc(tuple(e1), r, a + math.pi / 2, -math.pi)
        left = Arc(tuple(e0), r, a - math.pi / 2, -math.pi)
        fixed = [Line(tuple(left.end), tuple(right.start)), right, Line(tuple(right.end), tuple(left.start)), left]
        return Contour(tuple(fixed))

    def signed_distance(self, xy: np.ndarray) -> np.ndarray:
        """Distance from the slot's edge, negative inside (distance to its axis − r)."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        a = math.radians(self.angle_deg)
        u = np.array([math.cos(a), math.sin(a)])
        h = 0.5 * (self.length_mm - self.width_mm)
        d = xy - np.array(self.center_mm)
        s = np.clip(d @ u, -h, h)
        return np.hypot(d[:, 0] - s * u[0], d[:, 1] - s * u[1]) - 0.5 * self.width_mm

    def transformed(self, R: np.ndarray, t: np.ndarray) -> "SlotHole":
        ang = self.angle_deg + math.degrees(math.atan2(R[1, 0], R[0, 0]))
        return SlotHole(self.name, tuple(R @ np.array(self.center_mm) + t), self.length_mm, self.width_mm, ang)

    def to_dict(self) -> dict:
        return {
            "kind": "slot",
            "name": self.name,
            "center_mm": list(self.center_mm),
            "length_mm": self.length_mm,
            "width_mm": self.width_mm,
            "angle_deg": self.angle_deg,
        }


Hole = Union[CircleHole, SlotHole]


def _hole_from_dict(d: dict) -> Hole:
    if d["kind"] == "circle":
        return CircleHole(d["name"], tuple(d["center_mm"]), d["diameter_mm"])
    if d["kind"] == "slot":
        return SlotHole(d["name"], tuple(d["center_mm"]), d["length_mm"], d["width_mm"], d.get("angle_deg", 0.0))
    raise ValueError(f"unknown hole kind {d.get('kind')!r}")


@dataclass(frozen=True)
class Dimension:
    """A named dimension: ``kind`` is ``center_distance`` (two holes), ``diameter`` (one
    circle) or ``line_distance`` (two named, parallel lines of the outer contour)."""

    name: str
    kind: str
    refs: tuple[str, ...]

    def to_dict(self) -> dict:
        return {"name": self.name, "kind": self.kind, "refs": list(self.refs)}


@dataclass(frozen=True)
class Part:
    """A sheet part: outer contour, holes, thickness, named lines and dimensions.

    ``lines`` maps a name to the index of a :class:`Line` in ``outer.primitives``.
    """

    name: str
    outer: Contour
    holes: tuple[Hole, ...] = ()
    thickness_mm: float = 0.0
    lines: dict[str, int] = field(default_factory=dict)
    dimensions: tuple[Dimension, ...] = ()

    def __post_init__(self) -> None:
        if self.thickness_mm < 0:
            raise ValueError("thickness must be >= 0")
        object.__setattr__(self, "holes", tuple(self.holes))
        object.__setattr__(self, "dimensions", tuple(self.dimensions))
        if self.outer.signed_area() < 0:
            # keep named line indices valid under reversal
            n = len(self.outer.primitives)
            object.__setattr__(self, "outer", self.outer.reversed())
            object.__setattr__(self, "lines", {k: n - 1 - v for k, v in self.lines.items()})
        for k, v in self.lines.items():
            if not 0 <= v < len(self.outer.primitives) or not isinstance(self.outer.primitives[v], Line):
                raise ValueError(f"named line {k!r} is not a straight segment of the outer contour")
        self._check_holes()

    def _check_holes(self) -> None:
        """Holes must lie inside the outer contour and must not overlap each other."""
        names = [h.name for h in self.holes]
        if len(set(names)) != len(names):
            raise ValueError(f"hole names must be unique, got {names}")
        rims = []
        for h in self.holes:
            c = h.contour()
            rims.append(c.sample(max(c.length / 256, 1e-3), 1e-3))
        if rims:
            inside = self.outer.contains(np.concatenate(rims))
            if not inside.all():
                k = int(np.argmin(inside))
                owner = np.searchsorted(np.cumsum([len(r) for r in rims]), k, side="right")
                raise ValueError(f"hole {self.holes[owner].name!r} reaches outside the outer contour")
        for i, h in enumerate(self.holes):
            for j in range(i + 1, len(self.holes)):
                if np.any(self.holes[j].signed_distance(rims[i]) < 0) or np.any(h.signed_distance(rims[j]) < 0):
                    raise ValueError(f"holes {h.name!r} and {self.holes[j].name!r} overlap")

    # -- geometry -----------------------------------------------------------------
    def contours(self) -> list[tuple[str, str, Contour]]:
        """``(id, kind, contour)`` for the outer contour (CCW) and each hole (CW)."""
        out = [("outer", "outer", self.outer)]
        out += [(h.name, "hole", h.contour()) for h in self.holes]
        return out

    def hole(self, name: str) -> Hole:
        for h in self.holes:
            if h.name == name:
                return h
        raise KeyError(name)

    def line(self, name: str) -> Line:
        return self.outer.primitives[self.lines[name]]  # type: ignore[return-value]

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """Points (N, 2) inside the cross-section (inside outer, outside every hole)."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        inside = self.outer.contains(xy)
        for h in self.holes:
            inside &= ~h.contour().contains(xy)
        return inside

    def with_thickness(self, thickness_mm: float) -> "Part":
        return Part(self.name, self.outer, self.holes, float(thickness_mm), dict(self.lines), self.dimensions)

    def placed(self, offset_mm: Sequence[float] = (0.0, 0.0), rotation_deg: float = 0.0) -> "Part":
        """The part rotated by ``rotation_deg`` about the plane origin, then shifted."""
        R = _rot(math.radians(rotation_deg))
        t = np.asarray(offset_mm, dtype=np.float64)
        return Part(
            self.name,
            self.outer.transformed(R, t),
            tuple(h.transformed(R, t) for h in self.holes),
            self.thickness_mm,
            dict(self.lines),
            self.dimensions,
        )

    # -- truth --------------------------------------------------------------------
    def dimension_value(self, dim: Dimension) -> float:
        if dim.kind == "center_distance":
            a, b = (np.array(self.hole(r).center_mm) for r in dim.refs)
            return float(np.hypot(*(a - b)))
        if dim.kind == "diameter":
            h = self.hole(dim.refs[0])
            if not isinstance(h, CircleHole):
                raise ValueError(f"{dim.refs[0]} is not a circle")
            return float(h.diameter_mm)
        if dim.kind == "line_distance":
            l1, l2 = self.line(dim.refs[0]), self.line(dim.refs[1])
            d1 = (l1.end - l1.start) / l1.length
            n1 = np.array([-d1[1], d1[0]])
            mid2 = 0.5 * (l2.start + l2.end)
            return float(abs(np.dot(mid2 - l1.start, n1)))
        raise ValueError(f"unknown dimension kind {dim.kind!r}")

    def dimension_values(self) -> dict[str, float]:
        return {d.name: self.dimension_value(d) for d in self.dimensions}

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "thickness_mm": self.thickness_mm,
            "outer": self.outer.to_dict(),
            "holes": [h.to_dict() for h in self.holes],
            "lines": dict(self.lines),
            "dimensions": [d.to_dict() for d in self.dimensions],
        }

    @classmethod
    def from_dict(cls, d: dict) -> "Part":
        return cls(
            d["name"],
            Contour.from_dict(d["outer"]),
            tuple(_hole_from_dict(h) for h in d.get("holes", [])),
            float(d.get("thickness_mm", 0.0)),
            {k: int(v) for k, v in d.get("lines", {}).items()},
            tuple(Dimension(x["name"], x["kind"], tuple(x["refs"])) for x in d.get("dimensions", [])),
        )


# -- factories ---------------------------------------------------------------------------


# paper 000, Table 1: "standard values" (mm) of L1..L5 of the 1, 3 and 5 mm parts
PAPER000_TABLE1: dict[float, dict[str, float]] = {
    1.0: {"L1": 39.990, "L2": 70.006, "L3": 129.99, "L4": 219.960, "L5": 499.870},
    3.0: {"L1": 39.968, "L2": 69.942, "L3": 129.98, "L4": 219.951, "L5": 499.86},
    5.0: {"L1": 39.995, "L2": 69.980, "L3": 129.978, "L4": 219.932, "L5": 499.860},
}


def paper_part(thickness_mm: float = 0.0, width_mm: float = 499.86, dims: dict[str, float] | None = None) -> Part:
    """A part like paper 000's Fig. 2: a ~500 x 440 mm plate with straight edges, a
    rounded and a chamfered corner, a notch, eight holes A..H, a centre hole and a slot.

    Named dimensions as in paper 000, Table 1: L1 = |AB| (40 mm), L2 = |CD| (70 mm),
    L3 = |CE| (130 mm), L4 = |FH| (220 mm) hole-centre distances and L5 = the distance
    between the straight edges l1 (left) and l2 (right) (``width_mm``, 499.86 mm); plus
    the diameters dA, dC, dF, dO. Coordinates: part centre at the origin.

    ``dims`` overrides L1..L5 (e.g. ``PAPER000_TABLE1[3.0]``, the paper's standard
    values of its 3 mm part): B, D, E, H move so that the distances are exactly these.
    """
    d = {"L1": 40.0, "L2": 70.0, "L3": 130.0, "L4": 220.0, "L5": width_mm}
    if dims:
        unknown = set(dims) - set(d)
        if unknown:
            raise ValueError(f"paper_part: unknown dimensions {sorted(unknown)}")
        d.update({k: float(v) for k, v in dims.items()})
    width_mm = d["L5"]
    hw, hh = 0.5 * width_mm, 220.0
    # counter-clockwise from the bottom-left corner; notch in the top edge; chamfer top-left
    verts = [
        (-hw, -hh),
        (hw, -hh),  # rounded r = 30
        (hw, hh),
        (140.0, hh),
        (140.0, hh - 40.0),  # notch (concave corners)
        (60.0, hh - 40.0),
        (60.0, hh),
        (-hw + 40.0, hh),  # chamfer
        (-hw, hh - 40.0),
    ]
    radii = [0, 30.0, 0, 0, 0, 0, 0, 0, 0]
    outer = rounded_polygon(verts, radii)
    # named lines: the left edge (from the chamfer down to the bottom-left corner) and
    # the right edge (from the fillet's end up to the top-right corner)
    lines = {}
    for i, p in enumerate(outer.primitives):
        if isinstance(p, Line):
            if abs(p.p0[0] + hw) < 1e-9 and abs(p.p1[0] + hw) < 1e-9:
                lines["l1"] = i
            if abs(p.p0[0] - hw) < 1e-9 and abs(p.p1[0] - hw) < 1e-9:
                lines["l2"] = i
    holes = (
        CircleHole("A", (-190.0, -150.0), 16.0),
        CircleHole("B", (-190.0 + d["L1"], -150.0), 16.0),
        CircleHole("C", (-150.0, 100.0), 25.0),
        CircleHole("D", (-150.0 + d["L2"], 100.0), 25.0),
        CircleHole("E", (-150.0, 100.0 - d["L3"]), 20.0),
        CircleHole("F", (-20.0, -170.0), 12.0),
        CircleHole("G", (90.0, -170.0), 12.0),
        CircleHole("H", (-20.0 + d["L4"], -170.0), 12.0),
        CircleHole("O", (0.0, 0.0), 60.0),
        SlotHole("S1", (150.0, 60.0), 60.0, 20.0, 30.0),
    )
    dims = (
        Dimension("L1", "center_distance", ("A", "B")),
        Dimension("L2", "center_distance", ("C", "D")),
        Dimension("L3", "center_distance", ("C", "E")),
        Dimension("L4", "center_distance", ("F", "H")),
        Dimension("L5", "line_distance", ("l1", "l2")),
        Dimension("dA", "diameter", ("A",)),
        Dimension("dC", "diameter", ("C",)),
        Dimension("dF", "diameter", ("F",)),
        Dimension("dO", "diameter", ("O",)),
    )
    return Part("paper000_fig2", outer, holes, float(thickness_mm), lines, dims)


def small_part(thickness_mm: float = 0.0) -> Part:
    """A 60 x 40 mm plate with rounded corners (r 5), a 12 mm hole at (-12, 0), a
    20 x 8 mm slot and a straight-edged pair l1/l2 (left/right, 60 mm apart)."""
    outer = rounded_polygon([(-30, -20), (30, -20), (30, 20), (-30, 20)], 5.0)
    lines = {}
    for i, p in enumerate(outer.primitives):
        if isinstance(p, Line) and abs(p.p0[0] + 30) < 1e-9 and abs(p.p1[0] + 30) < 1e-9:
            lines["l1"] = i
        if isinstance(p, Line) and abs(p.p0[0] - 30) < 1e-9 and abs(p.p1[0] - 30) < 1e-9:
            lines["l2"] = i
    holes = (CircleHole("A", (-12.0, 0.0), 12.0), SlotHole("S1", (13.0, 5.0), 20.0, 8.0, 0.0))
    dims = (
        Dimension("dA", "diameter", ("A",)),
        Dimension("L5", "line_distance", ("l1", "l2")),
    )
    return Part("small", outer, holes, float(thickness_mm), lines, dims)
