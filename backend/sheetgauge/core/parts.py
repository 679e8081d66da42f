"""Part programs: the nominal part, its named dimensions and tolerances, and checking a
measurement against it.

JSON schema (``PartProgram.to_dict`` / ``from_dict``; lengths mm, angles degrees, part
frame of the drawing)::

    {
      "schema": "sheetgauge.part/1",
      "name": "bracket 12",
      "thickness_mm": 3.0,                       # or null
      "thickness_tolerance_mm": 0.2,             # a measured T outside nominal ± this fails
      "default_tolerance": {"lower": -0.1, "upper": 0.1},
      "profile_tolerance_mm": 0.2,               # max |deviation| of the outer profile
      "outer": [                                  # closed loop, in order
        {"type": "line", "start": [x, y], "end": [x, y]},
        {"type": "arc", "center": [x, y], "radius": r,
         "start_angle": a0, "end_angle": a1, "ccw": true}
      ],
      "holes": [
        {"name": "A", "type": "circle", "center": [x, y], "diameter": 16.0},
        {"name": "S1", "type": "profile", "entities": [ ...as in outer... ]}
      ],
      "lines": {"l1": 3, "l2": 7},               # named straight edges: index into outer
      "dimensions": [
        {"name": "L1", "kind": "center_distance", "refs": ["A", "B"],
         "nominal": 40.0, "tol_lower": -0.05, "tol_upper": 0.05},
        {"name": "dA", "kind": "diameter", "refs": ["A"]},          # nominal from geometry,
        {"name": "L5", "kind": "line_distance", "refs": ["l1", "l2"]} # default tolerance
      ]
    }

``nominal`` defaults to the value computed from the geometry, tolerances to the default
tolerance. Without ``dimensions`` the program gets the automatic set: every round
hole's diameter, the distances between round-hole centres, and the distance between
every pair of parallel named lines (``part_from_dxf`` names the outer contour's straight
edges ``E1``, ``E2``, ...).

Checking a measurement (:func:`evaluate_part`): the measured round holes are aligned to
the nominal ones by a rigid best fit (hypotheses from pairs of holes with matching
distance and diameters, scored by how many holes they match, then least squares on all
matched centres), or, for a part without two holes, by ICP of the outer profile from
its principal axes (round holes and the centroids of profile holes break the outline's
symmetries); features are matched to the nominal ones within a distance gate;
each dimension is measured from its matched features, a dimension whose feature is
missing is reported ``status: "missing"`` (not a wrong value of another feature); the
outer profile's deviation from the nominal is reported; the verdict is ``"fail"`` when
any dimension fails or is missing.

Handedness (face up / face down). A drawing (DXF or JSON) is y-up, seen from above: the
part lies on the backlight with the drawing's top face up and the camera looks down on
it. The measured plane frame (``core.camera.PlanePose``, from the calibration) is a
right-handed 3-D frame; when its z axis points toward the camera (``up_sign = +1``) its
(x, y) are seen from the camera as the drawing's, and when z points away from the camera
(``up_sign = -1``: the simulator's frame and a calibration whose plane axes follow the
image, x right and y down) the measured (x, y) are the drawing's mirror image. So the
alignment maps ``X_drawing = R·F·x + t`` with ``F = I`` (z toward the camera) or
``F = diag(1, -1)`` (z away) for a part lying face up, and the other ``F`` for a part
turned over (face down): a through-cut sheet part fits its drawing either way, and
operators do lay parts down either way. Both hypotheses are tried and scored by matched
holes (round, then profile-hole centroids and areas), then by the outer profile's fit;
face up wins a tie (a part with no asymmetric feature measures the same either way).
``alignment.face`` ("up" / "down") and ``alignment.mirrored`` (det of R·F < 0) report
the choice. Note: the simulator's parts are defined in its y-down plane frame, so a
drawing written with the same numbers is the part face down.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass, field

import numpy as np

from .decision import DecisionRule, decide_verdict
from .dimensions import (
    Dimension,
    UncertaintyModel,
    _circle_distance,
    _line_distance,
    circle_height_shift,
    g_diameter,
    g_distance,
    g_normal_distance,
    point_noise,
    profile_u_cal,
    wall_u_diameter,
    wall_u_distance,
)

__all__ = ["PartProgramError", "PartProgram", "NominalLine", "NominalArc", "NominalHole", "part_from_dxf", "evaluate_part"]

SCHEMA = "sheetgauge.part/1"
KINDS = ("diameter", "center_distance", "line_distance", "position", "angle", "slot_width", "slot_length",
         "arc_radius", "line_profile")
# refs per dimension kind: round holes (H), named lines (L), slot holes (S), named arcs
# (A), a named line or arc (E)
_REFS = {"diameter": "H", "center_distance": "HH", "line_distance": "LL", "position": "H", "angle": "LL",
         "slot_width": "S", "slot_length": "S", "arc_radius": "A", "line_profile": "E"}
# the associated circle a dimension of round holes is measured with (core.form)
CIRCLE_FIT_KINDS = ("diameter", "center_distance", "position")

# Bounds that keep a program (and every measurement record of it) linear in the part's
# size: the automatic set is 2 dimensions per round hole plus the outline's edges; a
# program beyond these is refused with a clear message, never computed for minutes.
MAX_PROGRAM_DIMENSIONS = 5000
MAX_PROGRAM_HOLES = 2000
MAX_AUTO_LINE_DISTANCES = 50
DEFAULT_ANGLE_TOLERANCE_DEG = 0.5


class PartProgramError(ValueError):
    """A part program (JSON or DXF) that cannot be used; the message says why."""


def _vec2(v, what) -> np.ndarray:
    try:
        a = np.asarray(v, dtype=np.float64).reshape(2)
    except (TypeError, ValueError):
        raise PartProgramError(f"{what} must be [x, y], got {v!r}") from None
    if not np.isfinite(a).all():
        raise PartProgramError(f"{what} must be finite, got {v!r}")
    return a


def _num(v, what, *, positive=False, allow_none=False):
    if v is None and allow_none:
        return None
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise PartProgramError(f"{what} must be a number, got {v!r}") from None
    if not math.isfinite(x) or (positive and x <= 0):
        raise PartProgramError(f"{what} must be a {'positive ' if positive else ''}finite number, got {v!r}")
    return x


@dataclass(frozen=True)
class NominalLine:
    start: np.ndarray
    end: np.ndarray

    def sample(self, step: float) -> np.ndarray:
        L = float(np.hypot(*(self.end - self.start)))
        n = max(2, int(math.ceil(L / step)) + 1)
        t = np.linspace(0, 1, n)[:, None]
        return self.start + t * (self.end - self.start)

    @property
    def direction(self) -> np.ndarray:
        d = self.end - self.start
        return d / max(np.hypot(*d), 1e-12)

    def to_dict(self) -> dict:
        return {"type": "line", "start": self.start.tolist(), "end": self.end.tolist()}


@dataclass(frozen=True)
class NominalArc:
    center: np.ndarray
    radius: float
    start_angle: float
    end_angle: float
    ccw: bool = True

    def sweep(self) -> float:
        s = (self.end_angle - self.start_angle) % 360.0
        if s == 0:
            s = 360.0
        return s if self.ccw else -((self.start_angle - self.end_angle) % 360.0 or 360.0)

    def sample(self, step: float) -> np.ndarray:
        sw = math.radians(self.sweep())
        n = max(2, int(math.ceil(abs(sw) * self.radius / step)) + 1)
        a = math.radians(self.start_angle) + np.linspace(0, sw, n)
        return self.center + self.radius * np.column_stack([np.cos(a), np.sin(a)])

    def endpoints(self):
        p = self.sample(max(self.radius, 1e-3) * 10)
        return p[0], p[-1]

    def to_dict(self) -> dict:
        return {"type": "arc", "center": self.center.tolist(), "radius": self.radius,
                "start_angle": self.start_angle, "end_angle": self.end_angle, "ccw": self.ccw}


def _entity_from_dict(d: dict, what: str):
    if not isinstance(d, dict):
        raise PartProgramError(f"{what} must be an object")
    t = d.get("type")
    if t == "line":
        return NominalLine(_vec2(d.get("start"), f"{what}.start"), _vec2(d.get("end"), f"{what}.end"))
    if t == "arc":
        return NominalArc(
            _vec2(d.get("center"), f"{what}.center"),
            _num(d.get("radius"), f"{what}.radius", positive=True),
            _num(d.get("start_angle"), f"{what}.start_angle"),
            _num(d.get("end_angle"), f"{what}.end_angle"),
            bool(d.get("ccw", True)),
        )
    raise PartProgramError(f"{what}.type must be 'line' or 'arc', got {t!r}")


def _sample_loop(entities, step: float) -> np.ndarray:
    if not entities:
        return np.zeros((0, 2))
    return np.vstack([e.sample(step) for e in entities])


@dataclass(frozen=True)
class NominalHole:
    name: str
    kind: str  # 'circle' | 'profile'
    center: np.ndarray
    diameter: float | None = None
    entities: tuple = ()

    def to_dict(self) -> dict:
        if self.kind == "circle":
            return {"name": self.name, "type": "circle", "center": self.center.tolist(), "diameter": self.diameter}
        return {"name": self.name, "type": "profile", "entities": [e.to_dict() for e in self.entities]}


@dataclass(frozen=True)
class ProgramDimension:
    """One checked dimension: lengths mm, angles degrees; ``tol_lower`` None for a
    one-sided tolerance (a position's zone diameter: nominal 0, tol_upper t)."""

    name: str
    kind: str
    refs: tuple[str, ...]
    nominal: float
    tol_lower: float | None
    tol_upper: float
    fit: str = "ls"  # the circles' association (core.form.CIRCLE_FITS)

    def to_dict(self) -> dict:
        d = {"name": self.name, "kind": self.kind, "refs": list(self.refs), "nominal": self.nominal,
             "tol_lower": self.tol_lower, "tol_upper": self.tol_upper}
        if self.fit != "ls":
            d["fit"] = self.fit
        return d


_PROGRAM_FIELDS = frozenset({
    "schema", "name", "thickness_mm", "thickness_tolerance_mm", "default_tolerance",
    "profile_tolerance_mm", "outer", "holes", "lines", "dimensions", "decision_rule", "material",
    "datums", "position_tolerance_mm", "angle_tolerance_deg", "arcs",
})


@dataclass(frozen=True)
class PartProgram:
    """A nominal part with named dimensions and tolerances (see the module docstring)."""

    name: str
    outer: tuple
    holes: tuple[NominalHole, ...] = ()
    lines: dict = field(default_factory=dict)
    dimensions: tuple[ProgramDimension, ...] = ()
    arcs: dict = field(default_factory=dict)  # named arcs of the outline: name -> index into outer
    thickness_mm: float | None = None
    thickness_tolerance_mm: float = 0.2
    default_tolerance: tuple[float, float] = (-0.1, 0.1)
    profile_tolerance_mm: float | None = 0.2
    decision_rule: DecisionRule = field(default_factory=DecisionRule)
    material: str | None = None
    datums: tuple[str, str] | None = None  # named lines B, C of the frame A|B|C (core.datums)
    position_tolerance_mm: float | None = None  # None: 2 max|default tolerance|
    angle_tolerance_deg: float = DEFAULT_ANGLE_TOLERANCE_DEG

    # -- geometry --------------------------------------------------------------------
    def hole(self, name: str) -> NominalHole:
        for h in self.holes:
            if h.name == name:
                return h
        raise KeyError(name)

    def slot(self, name: str) -> tuple[np.ndarray, np.ndarray, float]:
        """(end centre 1, end centre 2, end radius) of a profile hole that is a slot: two
        straight sides and two half-circle ends of one radius."""
        h = self.hole(name)
        arcs = [e for e in h.entities if isinstance(e, NominalArc)]
        if h.kind != "profile" or len(arcs) != 2 or len(h.entities) != 4 \
                or abs(arcs[0].radius - arcs[1].radius) > 1e-6 * max(arcs[0].radius, 1.0):
            raise PartProgramError(f"hole {name!r} is not a slot (two sides and two ends of one radius)")
        return arcs[0].center, arcs[1].center, float(arcs[0].radius)

    def element(self, name: str):
        """A named line or arc of the outline (its entity)."""
        return self.outer[self.lines[name]] if name in self.lines else self.outer[self.arcs[name]]

    @property
    def circles(self) -> list[NominalHole]:
        return [h for h in self.holes if h.kind == "circle"]

    def outer_points(self, step: float = 0.25) -> np.ndarray:
        return _sample_loop(self.outer, step)

    def nominal_value(self, kind: str, refs) -> float:
        if kind == "diameter":
            h = self.hole(refs[0])
            if h.kind != "circle":
                raise PartProgramError(f"diameter of {refs[0]!r}: not a round hole")
            return float(h.diameter)
        if kind == "center_distance":
            a, b = self.hole(refs[0]), self.hole(refs[1])
            return float(np.hypot(*(a.center - b.center)))
        if kind == "line_distance":
            l1, l2 = (self.outer[self.lines[r]] for r in refs)
            n1 = np.array([-l1.direction[1], l1.direction[0]])
            mid2 = 0.5 * (l2.start + l2.end)
            return float(abs((mid2 - l1.start) @ n1))
        if kind == "position":
            return 0.0
        if kind == "angle":
            l1, l2 = (self.outer[self.lines[r]] for r in refs)
            return _angle_deg(l1.direction, l2.direction)
        if kind in ("slot_width", "slot_length"):
            c1, c2, R = self.slot(refs[0])
            return 2.0 * R if kind == "slot_width" else float(np.hypot(*(c2 - c1))) + 2.0 * R
        if kind == "arc_radius":
            return float(self.outer[self.arcs[refs[0]]].radius)
        if kind == "line_profile":
            return 0.0
        raise PartProgramError(f"unknown dimension kind {kind!r} (one of {KINDS})")

    @property
    def zone_mm(self) -> float:
        """The default position tolerance (zone diameter): the program's, else twice
        the larger default coordinate tolerance (±0.1 -> Ø0.2)."""
        if self.position_tolerance_mm is not None:
            return float(self.position_tolerance_mm)
        return 2.0 * max(abs(self.default_tolerance[0]), abs(self.default_tolerance[1]))

    def auto_dimensions(self) -> list[ProgramDimension]:
        """The default set a programmer starts from: each round hole's diameter and its
        true position in the datum frame A|B|C (``core.datums``), and the distance
        between opposite parallel straight edges of the outline (at most
        :data:`MAX_AUTO_LINE_DISTANCES`, longest edges first). Linear in the number
        of holes: no pair of holes is dimensioned by default."""
        lo, hi = self.default_tolerance
        out = []
        for h in self.circles:
            out.append(ProgramDimension(f"{h.name}.diameter", "diameter", (h.name,), float(h.diameter), lo, hi))
            out.append(ProgramDimension(f"{h.name}.position", "position", (h.name,), 0.0, None, self.zone_mm))
        names = sorted(self.lines, key=lambda n: -_length(self.outer[self.lines[n]]))
        pairs = 0
        for i in range(len(names)):
            for j in range(i + 1, len(names)):
                if pairs >= MAX_AUTO_LINE_DISTANCES:
                    break
                l1, l2 = self.outer[self.lines[names[i]]], self.outer[self.lines[names[j]]]
                if abs(abs(l1.direction @ l2.direction) - 1) < 1e-6:
                    v = self.nominal_value("line_distance", (names[i], names[j]))
                    if v > 1.0:
                        a, b = sorted((names[i], names[j]), key=_natural)
                        out.append(ProgramDimension(f"{a}-{b}.distance", "line_distance", (a, b), v, lo, hi))
                        pairs += 1
        return out

    # -- JSON ------------------------------------------------------------------------
    def to_dict(self) -> dict:
        return {
            "schema": SCHEMA,
            "name": self.name,
            "thickness_mm": self.thickness_mm,
            "thickness_tolerance_mm": self.thickness_tolerance_mm,
            "default_tolerance": {"lower": self.default_tolerance[0], "upper": self.default_tolerance[1]},
            "profile_tolerance_mm": self.profile_tolerance_mm,
            "outer": [e.to_dict() for e in self.outer],
            "holes": [h.to_dict() for h in self.holes],
            "lines": dict(self.lines),
            **({"arcs": dict(self.arcs)} if self.arcs else {}),
            "dimensions": [d.to_dict() for d in self.dimensions],
            "decision_rule": self.decision_rule.to_dict(),
            "material": self.material,
            "datums": None if self.datums is None else {"B": self.datums[0], "C": self.datums[1]},
            "position_tolerance_mm": self.position_tolerance_mm,
            "angle_tolerance_deg": self.angle_tolerance_deg,
        }

    @classmethod
    def from_dict(cls, d: dict) -> "PartProgram":
        if not isinstance(d, dict):
            raise PartProgramError("a part program must be a JSON object")
        unknown = sorted(set(d) - _PROGRAM_FIELDS)
        if unknown:
            raise PartProgramError(
                f"unknown field(s) {', '.join(map(repr, unknown))} in the part program; "
                f"its fields are {', '.join(sorted(_PROGRAM_FIELDS))}"
            )
        for key, typ, what in (("outer", list, "a list of entities"), ("holes", list, "a list of holes"),
                               ("dimensions", list, "a list of dimensions"), ("lines", dict, "an object {name: index}"),
                               ("arcs", dict, "an object {name: index}")):
            if d.get(key) is not None and not isinstance(d[key], typ):
                raise PartProgramError(f"'{key}' must be {what}")
        name = str(d.get("name") or "part")
        outer = tuple(_entity_from_dict(e, f"outer[{i}]") for i, e in enumerate(d.get("outer") or []))
        holes = _holes_from_dicts(d.get("holes") or [])
        seen = {h.name for h in holes}
        if not outer and not holes:
            raise PartProgramError("a part program needs an outer contour ('outer') or at least one hole ('holes')")
        lines = _lines_from_dict(d.get("lines") or {}, outer)
        arcs = _lines_from_dict(d.get("arcs") or {}, outer, NominalArc, "arcs", "an arc")
        both = sorted(set(lines) & set(arcs))
        if both:
            raise PartProgramError(f"name(s) {', '.join(map(repr, both))} used for both a line and an arc")
        tol = d.get("default_tolerance") or {"lower": -0.1, "upper": 0.1}
        if not isinstance(tol, dict):
            raise PartProgramError("default_tolerance must be {'lower': ..., 'upper': ...}")
        lo = _num(tol.get("lower", -0.1), "default_tolerance.lower")
        hi = _num(tol.get("upper", 0.1), "default_tolerance.upper")
        if lo > hi:
            raise PartProgramError("default_tolerance.lower must not exceed upper")
        T = _num(d.get("thickness_mm"), "thickness_mm", allow_none=True)
        if T is not None and T < 0:
            raise PartProgramError("thickness_mm must be >= 0")
        prog = cls(
            name=name,
            outer=outer,
            holes=tuple(holes),
            lines=lines,
            arcs=arcs,
            thickness_mm=T,
            thickness_tolerance_mm=_num(d.get("thickness_tolerance_mm", 0.2), "thickness_tolerance_mm"),
            default_tolerance=(lo, hi),
            profile_tolerance_mm=_num(d.get("profile_tolerance_mm", 0.2), "profile_tolerance_mm", allow_none=True),
            decision_rule=_decision_rule(d.get("decision_rule")),
            material=_material(d.get("material")),
            position_tolerance_mm=_num(d.get("position_tolerance_mm"), "position_tolerance_mm", positive=True,
                                       allow_none=True),
            angle_tolerance_deg=_num(d.get("angle_tolerance_deg", DEFAULT_ANGLE_TOLERANCE_DEG), "angle_tolerance_deg",
                                     positive=True),
        )
        if len(holes) > MAX_PROGRAM_HOLES:
            raise PartProgramError(f"the part has {len(holes)} holes; a program takes at most {MAX_PROGRAM_HOLES}")
        prog = cls(**{**prog.__dict__, "datums": _datums(d.get("datums"), lines, outer)})
        dims = []
        raw_dims = d.get("dimensions")
        if raw_dims is not None and len(raw_dims) > MAX_PROGRAM_DIMENSIONS:
            raise PartProgramError(f"{len(raw_dims)} dimensions; a program takes at most {MAX_PROGRAM_DIMENSIONS}")
        if raw_dims is None:
            dims = prog.auto_dimensions()
        else:
            names: set[str] = set()
            dims = [_dimension_from_dict(prog, x, i, names, seen) for i, x in enumerate(raw_dims)]
        return cls(**{**prog.__dict__, "dimensions": tuple(dims)})


def _holes_from_dicts(raw: list) -> list[NominalHole]:
    holes, seen = [], set()
    for i, h in enumerate(raw):
        if not isinstance(h, dict):
            raise PartProgramError(f"holes[{i}] must be an object")
        hn = str(h.get("name") or f"H{i + 1}")
        if hn in seen:
            raise PartProgramError(f"duplicate hole name {hn!r}")
        seen.add(hn)
        t = h.get("type", "circle")
        if t == "circle":
            holes.append(NominalHole(hn, "circle", _vec2(h.get("center"), f"holes[{i}].center"),
                                     _num(h.get("diameter"), f"holes[{i}].diameter", positive=True)))
        elif t == "profile":
            ents = tuple(_entity_from_dict(e, f"holes[{i}].entities[{k}]") for k, e in enumerate(h.get("entities") or []))
            if not ents:
                raise PartProgramError(f"holes[{i}] ({hn}) has no entities")
            holes.append(NominalHole(hn, "profile", _loop_centroid(ents), None, ents))
        else:
            raise PartProgramError(f"holes[{i}].type must be 'circle' or 'profile', got {t!r}")
    return holes


def _lines_from_dict(raw: dict, outer, typ=None, what: str = "lines", entity: str = "a straight entity") -> dict[str, int]:
    typ = NominalLine if typ is None else typ
    lines = {}
    for k, v in raw.items():
        try:
            idx = int(v)
        except (TypeError, ValueError):
            raise PartProgramError(f"{what}[{k!r}] must be an index into outer") from None
        if not 0 <= idx < len(outer) or not isinstance(outer[idx], typ):
            raise PartProgramError(f"{what}[{k!r}] = {v} is not {entity} of the outer contour")
        lines[str(k)] = idx
    return lines


def _dimension_from_dict(prog: "PartProgram", x, i: int, names: set, holes: set) -> ProgramDimension:
    """One program dimension, checked: its kind, refs (holes / named lines), nominal
    (default: the drawing's) and tolerances (default: the program's for its kind)."""
    if not isinstance(x, dict):
        raise PartProgramError(f"dimensions[{i}] must be an object")
    nm = str(x.get("name") or "")
    if not nm:
        raise PartProgramError(f"dimensions[{i}] needs a name")
    if nm in names:
        raise PartProgramError(f"duplicate dimension name {nm!r}")
    names.add(nm)
    kind = x.get("kind")
    if kind not in KINDS:
        raise PartProgramError(f"dimensions[{i}] ({nm}): kind must be one of {KINDS}, got {kind!r}")
    refs = tuple(str(r) for r in (x.get("refs") or []))
    need = _REFS[kind]
    if len(refs) != len(need):
        raise PartProgramError(f"dimensions[{i}] ({nm}): {kind} needs {len(need)} refs, got {list(refs)}")
    for r in refs:
        if need[0] == "L" and r not in prog.lines:
            raise PartProgramError(f"dimensions[{i}] ({nm}): no named line {r!r}")
        if need[0] in "HS" and r not in holes:
            raise PartProgramError(f"dimensions[{i}] ({nm}): no hole {r!r}")
        if need[0] == "A" and r not in prog.arcs:
            raise PartProgramError(f"dimensions[{i}] ({nm}): no named arc {r!r} (program field 'arcs')")
        if need[0] == "E" and r not in prog.lines and r not in prog.arcs:
            raise PartProgramError(f"dimensions[{i}] ({nm}): no named line or arc {r!r}")
    if kind in ("diameter", "position") and prog.hole(refs[0]).kind != "circle":
        raise PartProgramError(f"dimensions[{i}] ({nm}): {kind} of {refs[0]!r}: not a round hole")
    if need[0] == "S":
        prog.slot(refs[0])  # raises when it is not a slot
    from .form import CIRCLE_FITS

    fit = x.get("fit", "ls")
    if fit not in CIRCLE_FITS:
        raise PartProgramError(f"dimensions[{i}] ({nm}): fit must be one of {CIRCLE_FITS}, got {fit!r}")
    if fit != "ls" and kind not in CIRCLE_FIT_KINDS:
        raise PartProgramError(f"dimensions[{i}] ({nm}): a circle fit applies to {', '.join(CIRCLE_FIT_KINDS)}, not {kind}")
    if kind == "position":  # a zone diameter: one-sided, nominal 0
        tu = _num(x.get("tol_upper", prog.zone_mm), f"dimensions[{i}].tol_upper", positive=True)
        return ProgramDimension(nm, kind, refs, 0.0, None, tu, fit)
    if kind == "line_profile":  # a zone width t: one-sided, nominal 0
        # the outer profile's tolerance is a max |deviation|: its zone is twice that
        dflt = 2.0 * (prog.profile_tolerance_mm if prog.profile_tolerance_mm is not None
                      else max(map(abs, prog.default_tolerance)))
        tu = _num(x.get("tol_upper", dflt), f"dimensions[{i}].tol_upper", positive=True)
        return ProgramDimension(nm, kind, refs, 0.0, None, tu)
    nominal = x.get("nominal")
    nominal = prog.nominal_value(kind, refs) if nominal is None else _num(nominal, f"dimensions[{i}].nominal")
    lo, hi = prog.default_tolerance
    dl, du = (-prog.angle_tolerance_deg, prog.angle_tolerance_deg) if kind == "angle" else (lo, hi)
    tl = _num(x.get("tol_lower", dl), f"dimensions[{i}].tol_lower")
    tu = _num(x.get("tol_upper", du), f"dimensions[{i}].tol_upper")
    if tl > tu:
        raise PartProgramError(f"dimensions[{i}] ({nm}): tol_lower > tol_upper")
    return ProgramDimension(nm, kind, refs, float(nominal), tl, tu, fit)


def _length(e) -> float:
    return float(np.hypot(*(e.end - e.start)))


def _natural(name: str):
    """E2 before E10."""
    head = name.rstrip("0123456789")
    tail = name[len(head):]
    return (head, int(tail) if tail else -1)


def _angle_deg(d1, d2) -> float:
    """The angle between two lines (not directions: parallel lines read 0), in
    [0, 90] degrees."""
    c = abs(float(np.clip(d1 @ d2, -1.0, 1.0)))
    return math.degrees(math.acos(c))


def _datums(v, lines: dict, outer) -> tuple[str, str] | None:
    """Datums B, C: as given ({"B": line, "C": line}), else the default edges."""
    from .datums import choose_datum_edges

    if v is None:
        return choose_datum_edges(lines, outer)
    if not isinstance(v, dict) or set(v) != {"B", "C"}:
        raise PartProgramError("datums must be {'B': <named line>, 'C': <named line>}")
    for k in ("B", "C"):
        if v[k] not in lines:
            raise PartProgramError(f"datums.{k}: no named line {v[k]!r}")
    return str(v["B"]), str(v["C"])


def _decision_rule(v) -> DecisionRule:
    try:
        return DecisionRule.from_dict(v)
    except ValueError as exc:
        raise PartProgramError(str(exc)) from None


def _material(v) -> str | None:
    if v is None or v == "":
        return None
    if not isinstance(v, str) or len(v) > 100:
        raise PartProgramError("material must be a name of at most 100 characters, e.g. 'steel' or 'AlMg3'")
    return v


# -- DXF -----------------------------------------------------------------------------------
def _bulge_arc(p1: np.ndarray, p2: np.ndarray, bulge: float) -> NominalArc:
    """The arc of an LWPOLYLINE segment with ``bulge = tan(θ/4)`` (θ the included angle,
    > 0 counter-clockwise)."""
    c = p2 - p1
    d = float(np.hypot(*c))
    theta = 4.0 * math.atan(bulge)
    nrm = np.array([-c[1], c[0]]) / d
    center = 0.5 * (p1 + p2) + nrm * (0.5 * d / math.tan(0.5 * theta))
    r = abs(0.5 * d / math.sin(0.5 * theta))
    a1 = math.degrees(math.atan2(*(p1 - center)[::-1]))
    a2 = math.degrees(math.atan2(*(p2 - center)[::-1]))
    return NominalArc(center, r, a1, a2, bulge > 0)


def _ends(e):
    if isinstance(e, NominalLine):
        return e.start, e.end
    return e.endpoints()


def _reverse(e):
    if isinstance(e, NominalLine):
        return NominalLine(e.end, e.start)
    return NominalArc(e.center, e.radius, e.end_angle, e.start_angle, not e.ccw)


def _chain(entities, tol: float) -> list[list]:
    """Chain open entities into closed loops by matching end points, in O(n): the
    end points are hashed on a grid of cell ``tol``, so each step looks at the 3x3
    cells around the current end instead of every remaining entity."""
    ends = [_ends(e) for e in entities]
    cell = max(tol, 1e-12)
    grid: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for k, (a, b) in enumerate(ends):
        for side, p in ((0, a), (1, b)):
            grid.setdefault((int(math.floor(p[0] / cell)), int(math.floor(p[1] / cell))), []).append((k, side))
    used = [False] * len(entities)

    def take(p):
        """An unused entity with an end within tol of p: (index, side) or None."""
        cx, cy = int(math.floor(p[0] / cell)), int(math.floor(p[1] / cell))
        for gx in (cx - 1, cx, cx + 1):
            for gy in (cy - 1, cy, cy + 1):
                for k, side in grid.get((gx, gy), ()):
                    if not used[k] and math.hypot(*(ends[k][side] - p)) <= tol:
                        return k, side
        return None

    loops = []
    for k0 in range(len(entities)):
        if used[k0]:
            continue
        used[k0] = True
        loop = [entities[k0]]
        start, end = ends[k0]
        while math.hypot(*(end - start)) > tol:
            nxt = take(end)
            if nxt is None:
                raise PartProgramError(
                    f"the DXF contour starting at ({start[0]:.3f}, {start[1]:.3f}) is not closed "
                    f"(gap at ({end[0]:.3f}, {end[1]:.3f}))"
                )
            k, side = nxt
            used[k] = True
            e = entities[k] if side == 0 else _reverse(entities[k])
            loop.append(e)
            end = ends[k][1 - side]
        loops.append(loop)
    return loops


def _loop_area(loop) -> float:
    """Signed area of a closed loop of lines and arcs (> 0 counter-clockwise), exact:
    the shoelace sum over the chords plus each arc's circular segment
    ``r²/2 (θ - sin θ)`` (θ the signed sweep)."""
    area = 0.0
    for e in loop:
        a, b = _ends(e)
        area += 0.5 * float(a[0] * b[1] - b[0] * a[1])
        if isinstance(e, NominalArc):
            th = math.radians(e.sweep())
            area += 0.5 * e.radius**2 * (th - math.sin(th))
    return area


# DXF import bounds, checked before any geometry is built: a drawing for this station
# is at most a few metres across (the field of view is under one) and a part program
# of a few thousand entities; anything beyond is refused with a clear 422, so a small
# hostile file cannot make the server sample a 10 km line or chain a million segments.
MAX_DXF_ENTITIES = 20000
MAX_DXF_EXTENT_MM = 5000.0
DXF_ENTITY_TYPES = ("LINE", "ARC", "CIRCLE", "LWPOLYLINE")


def _finite_xy(x, y, what: str) -> np.ndarray:
    p = np.array((x, y), float)
    if not np.isfinite(p).all():
        raise PartProgramError(f"the DXF has a {what} with a non-finite coordinate ({x!r}, {y!r})")
    if np.abs(p).max() > MAX_DXF_EXTENT_MM:
        raise PartProgramError(
            f"the DXF has a {what} at ({x:.6g}, {y:.6g}) mm, outside +-{MAX_DXF_EXTENT_MM:.0f} mm: "
            "not a drawing of a part this station measures (units other than mm?)"
        )
    return p


def _dxf_entities(msp):
    """(open entities, circles) of model space, each coordinate checked."""
    open_ents, circles = [], []
    n = 0
    for e in msp:
        t = e.dxftype()
        if t not in DXF_ENTITY_TYPES:
            continue
        n += 1
        if n > MAX_DXF_ENTITIES:
            raise PartProgramError(f"the DXF has more than {MAX_DXF_ENTITIES} LINE/ARC/CIRCLE/LWPOLYLINE entities")
        if t == "LINE":
            a = _finite_xy(e.dxf.start.x, e.dxf.start.y, "LINE")
            b = _finite_xy(e.dxf.end.x, e.dxf.end.y, "LINE")
            if np.hypot(*(b - a)) > 1e-9:
                open_ents.append(NominalLine(a, b))
        elif t in ("ARC", "CIRCLE"):
            c = _finite_xy(e.dxf.center.x, e.dxf.center.y, t)
            r = float(e.dxf.radius)
            if not (math.isfinite(r) and 0 < r <= MAX_DXF_EXTENT_MM):
                raise PartProgramError(f"the DXF has a {t} of radius {r!r} (must be in (0, {MAX_DXF_EXTENT_MM:.0f}] mm)")
            if t == "CIRCLE":
                circles.append((c, 2.0 * r))
            else:
                a0, a1 = float(e.dxf.start_angle), float(e.dxf.end_angle)
                if not (math.isfinite(a0) and math.isfinite(a1)):
                    raise PartProgramError("the DXF has an ARC with a non-finite angle")
                open_ents.append(NominalArc(c, r, a0, a1, True))
        else:
            pts = e.get_points("xyb")
            if len(pts) + n > MAX_DXF_ENTITIES:
                raise PartProgramError(f"the DXF has more than {MAX_DXF_ENTITIES} LINE/ARC/CIRCLE/LWPOLYLINE segments")
            P = [_finite_xy(p[0], p[1], "LWPOLYLINE vertex") for p in pts]
            bul = [float(p[2]) for p in pts]
            m = len(P)
            for i in range(m if e.closed else m - 1):
                p1, p2 = P[i], P[(i + 1) % m]
                if np.hypot(*(p2 - p1)) < 1e-9:
                    continue
                b = bul[i]
                if not math.isfinite(b):
                    raise PartProgramError("the DXF has an LWPOLYLINE with a non-finite bulge")
                open_ents.append(NominalLine(p1, p2) if abs(b) < 1e-12 else _bulge_arc(p1, p2, b))
    return open_ents, circles


def part_from_dxf(data: bytes | str, *, name: str = "part", thickness_mm: float | None = None) -> PartProgram:
    """A nominal part from a DXF drawing (model space, units as drawn, taken as mm).

    LINE, ARC and LWPOLYLINE (with bulges) entities are chained into closed loops,
    CIRCLEs are loops of their own; the loop enclosing the largest area is the outer
    contour, every other loop a hole (CIRCLEs round holes ``H1, H2, ...`` in reading
    order, others profile holes ``P1, ...``). The outer contour's straight edges are
    named ``E1, E2, ...`` in order; datums B and C are its longest edge and the longest
    across it; the automatic dimension set (:meth:`PartProgram.auto_dimensions`) is
    attached. Linear in the number of entities, bounded by :data:`MAX_DXF_ENTITIES`
    and :data:`MAX_DXF_EXTENT_MM` (a :class:`PartProgramError` beyond).
    """
    from ezdxf import recover

    try:
        if isinstance(data, str):
            data = data.encode("utf-8")
        doc, auditor = recover.read(io.BytesIO(data))
        msp = doc.modelspace()
    except Exception as e:  # ezdxf raises several types for garbage input
        raise PartProgramError(f"not a readable DXF file: {e}") from None
    try:
        open_ents, circles = _dxf_entities(msp)
    except PartProgramError:
        raise
    except Exception as e:  # a malformed entity (missing attribute, wrong type)
        raise PartProgramError(f"the DXF has an entity that cannot be read: {type(e).__name__}: {e}") from None
    if not open_ents and not circles:
        raise PartProgramError("the DXF has no LINE, ARC, CIRCLE or LWPOLYLINE entities in model space")
    if len(circles) > MAX_PROGRAM_HOLES + 1:
        raise PartProgramError(f"the DXF has {len(circles)} circles; a program takes at most {MAX_PROGRAM_HOLES} holes")
    pts = [np.array([p for e in open_ents for p in _ends(e)]).reshape(-1, 2)]
    pts += [np.array([c for c, _ in circles]).reshape(-1, 2)]
    P = np.vstack(pts)
    ext = float(np.ptp(P, axis=0).max()) if len(P) > 1 else 1.0
    loops = _chain(open_ents, max(1e-6 * ext, 1e-4)) if open_ents else []
    cands = [("loop", lp, abs(_loop_area(lp))) for lp in loops]
    cands += [("circle", c, math.pi * (c[1] / 2) ** 2) for c in circles]
    if not cands:
        raise PartProgramError("the DXF has no closed contour")
    cands.sort(key=lambda x: -x[2])
    kind0, outer0, _ = cands[0]
    if kind0 == "circle":
        c, dia = outer0
        outer = (NominalArc(c, dia / 2, 0.0, 360.0, True),)
    else:
        outer = tuple(outer0)
        if _loop_area(list(outer)) < 0:  # counter-clockwise
            outer = tuple(_reverse(e) for e in reversed(outer))
    holes_c = sorted([x[1] for x in cands[1:] if x[0] == "circle"], key=lambda cd: (round(-cd[0][1], 3), cd[0][0]))
    holes_p = [x[1] for x in cands[1:] if x[0] == "loop"]
    if len(holes_c) + len(holes_p) > MAX_PROGRAM_HOLES:
        raise PartProgramError(f"the DXF has {len(holes_c) + len(holes_p)} holes; a program takes at most {MAX_PROGRAM_HOLES}")
    holes = [NominalHole(f"H{i + 1}", "circle", c, d) for i, (c, d) in enumerate(holes_c)]
    holes += [NominalHole(f"P{i + 1}", "profile", _loop_centroid(lp), None, tuple(lp)) for i, lp in enumerate(holes_p)]
    lines = {}
    k = 0
    for i, e in enumerate(outer):
        if isinstance(e, NominalLine):
            k += 1
            lines[f"E{k}"] = i
    from .datums import choose_datum_edges

    prog = PartProgram(name=name, outer=outer, holes=tuple(holes), lines=lines, thickness_mm=thickness_mm,
                       datums=choose_datum_edges(lines, outer))
    return PartProgram(**{**prog.__dict__, "dimensions": tuple(prog.auto_dimensions())})


def _loop_centroid(loop) -> np.ndarray:
    """Mean of the loop's points sampled at 1/64 of its extent (at most ~256 points a
    side, whatever its size)."""
    ends = np.array([p for e in loop for p in _ends(e)])
    step = max(float(np.ptp(ends, axis=0).max()) / 64.0, 1e-3)
    return _sample_loop(loop, step).mean(axis=0)


# -- checking a measurement ------------------------------------------------------------------
@dataclass(frozen=True)
class PartEvaluation:
    """A measurement checked against its part program: the dimensions, the verdict
    (``core.decision.Verdict``), the alignment and the outer profile's deviation."""

    dimensions: list
    verdict: str
    alignment: dict
    profile: dict | None
    warnings: list
    verdict_reasons: tuple = ()
    decision_rule: DecisionRule = field(default_factory=DecisionRule)

    def to_dict(self) -> dict:
        return {
            "verdict": self.verdict,
            "verdict_reasons": list(self.verdict_reasons),
            "decision_rule": self.decision_rule.to_dict(),
            "alignment": self.alignment,
            "profile": self.profile,
        }


def _kabsch(A: np.ndarray, B: np.ndarray):
    """Rigid (R, t) minimising |R A + t - B|² (no reflection)."""
    ma, mb = A.mean(axis=0), B.mean(axis=0)
    H = (A - ma).T @ (B - mb)
    U, _, Vt = np.linalg.svd(H)
    dsign = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0
    R = Vt.T @ np.diag([1.0, dsign]) @ U.T
    return R, mb - R @ ma


def _two_point(p1, p2, q1, q2):
    """The rotation (about the midpoints) taking the segment p1 p2 onto q1 q2: (R, t)."""
    u, v = p2 - p1, q2 - q1
    a = math.atan2(v[1], v[0]) - math.atan2(u[1], u[0])
    c, s = math.cos(a), math.sin(a)
    R = np.array([[c, -s], [s, c]])
    return R, 0.5 * (q1 + q2) - R @ (0.5 * (p1 + p2))


def _dia_ok(dm, dn):
    """Measured diameters ``dm`` compatible with nominal ``dn`` (broadcast): within
    max(0.5 mm, 5 %)."""
    return np.abs(dm - dn) < np.maximum(0.5, 0.05 * dn)


def _nearest_compatible(P: np.ndarray, md: np.ndarray, tree, nd: np.ndarray, gate: float, k: int = 4):
    """For every point of ``P`` (drawing frame) the nearest nominal hole of a compatible
    diameter within ``gate`` (k-d tree, its ``k`` nearest): (found (N,) bool, index (N,),
    distance (N,))."""
    k = max(1, min(k, len(nd)))
    d, j = tree.query(P, k=k, distance_upper_bound=gate)
    d, j = d.reshape(len(P), k), j.reshape(len(P), k)
    valid = np.isfinite(d)
    jj = np.where(valid, j, 0)
    d = np.where(valid & _dia_ok(md[:, None], nd[jj]), d, np.inf)
    c = d.argmin(axis=1)
    rows = np.arange(len(P))
    best = d[rows, c]
    return np.isfinite(best), jj[rows, c], best


def _refine_holes(mc, md, nc, nd, tree, gate, R, t, iters: int = 12):
    """From a hypothesis (R, t): match every measured hole to its nearest compatible
    nominal hole within the gate, refit (R, t) by least squares (Kabsch) to all the
    matches, repeat until the matches stop growing (a hypothesis from two neighbouring
    holes grows outward to the whole pattern).  (count, squared residual, R, t) or None."""
    prev = -1
    for _ in range(iters):
        m, j, _ = _nearest_compatible(mc @ R.T + t, md, tree, nd, gate)
        n = int(m.sum())
        if n < 2 or n <= prev:
            break
        R, t = _kabsch(mc[m], nc[j[m]])
        prev = n
    m, _, d = _nearest_compatible(mc @ R.T + t, md, tree, nd, gate)
    n = int(m.sum())
    if n < 2:
        return None
    return n, float(np.sum(d[m] ** 2)), R, t


HOLE_DESCRIPTOR_K = 3
"""Neighbours in a hole's local descriptor (the sorted distances to its nearest holes):
rotation- and mirror-invariant, rare at the corners and edges of a regular pattern."""

HOLE_HYPOTHESES_MAX = 4000
"""Most two-hole hypotheses tried (each checked on the base hole's neighbours first, in
O(1)); the descriptor pass needs a few dozen even on a 400-hole grid."""

HOLE_BASES_MAX = 8
"""Most base holes whose hypotheses are all tried, per pass, once a hypothesis matches
half the holes: the true one is among them unless the descriptors of all of them were
changed by missing or extra holes next to them."""


def _align_holes(mc: np.ndarray, md: np.ndarray, nc: np.ndarray, nd: np.ndarray, gate: float):
    """Rigid (R, t) taking the measured hole centres ``mc`` onto the nominal ``nc``
    (diameters ``md``, ``nd``), or None.

    RANSAC on a few candidate pairs, then least squares, O(n log n) in the holes: every
    hole gets a descriptor, the sorted distances to its ``HOLE_DESCRIPTOR_K`` nearest
    holes (k-d trees); base holes are the measured ones whose descriptor matches the
    fewest nominal holes (on a perforated grid: the corners).  A hypothesis maps a base
    hole and its nearest neighbour onto a candidate nominal hole and a nominal hole at the
    same distance from it; it is checked on the base hole's other neighbours, then grown
    to every hole (:func:`_refine_holes`) and scored by the number of holes matched within
    the gate (then the squared residual).  When no descriptor hypothesis matches half the
    holes (many holes missing or extra, so the descriptors changed), every diameter-
    compatible nominal hole is a candidate for the base holes."""
    from scipy.spatial import cKDTree

    nm, nn = len(mc), len(nc)
    if nm < 2 or nn < 2:
        return None
    search = _HoleSearch(mc, md, nc, nd, gate, cKDTree(nc), cKDTree(mc))
    far = search.far
    rare = [int(a) for a in np.lexsort((-far, search.n_desc)) if search.n_desc[a]]  # fewest candidates, then outermost
    search.base_pass(rare, search.descriptor_candidates, search.n_desc)
    if not search.enough():
        every = np.arange(nn)
        search.base_pass(list(np.argsort(-far)), lambda a: every[_dia_ok(md[a], nd)])
    if search.best is None:
        return None
    return search.best[2], search.best[3]


def _same_hypothesis(r1, r2) -> bool:
    return r1[0] == r2[0] and np.allclose(r1[2], r2[2], atol=1e-6) and np.allclose(r1[3], r2[3], atol=1e-3)


def _better(r1, r2) -> bool:
    """``r1`` matches more holes than ``r2`` (or as many with a smaller residual)."""
    return r2 is None or (r1[0], -r1[1]) > (r2[0], -r2[1])


# a fixed spread subsample of this many measured holes screens each hypothesis
_PROBE_HOLES = 32
# a hypothesis that matches fewer probe holes than this share of the best is not grown
_PROBE_SHARE = 0.7


class _HoleSearch:
    """The state of :func:`_align_holes`' search: the descriptors, the best hypothesis
    so far ``(n matched, residual, R, t)`` and how many were tried."""

    def __init__(self, mc, md, nc, nd, gate, tn, tm):
        self.mc, self.md, self.nc, self.nd, self.gate, self.tn = mc, md, nc, nd, gate, tn
        nm, nn = len(mc), len(nc)
        self.k = k = min(HOLE_DESCRIPTOR_K, nm - 1, nn - 1)
        dmk, jm = tm.query(mc, k=k + 1)
        self.dmk, self.jm = dmk[:, 1:].reshape(nm, k), jm[:, 1:].reshape(nm, k)
        dnk = tn.query(nc, k=k + 1)[0][:, 1:].reshape(nn, k)
        self.tol = np.maximum(gate, 0.01 * self.dmk[:, -1])
        from scipy.spatial import cKDTree

        self.dtree = cKDTree(dnk)
        self.n_desc = np.asarray(self.dtree.query_ball_point(self.dmk, r=self.tol, p=np.inf, return_length=True))
        self.far = np.hypot(*(mc - mc.mean(axis=0)).T)
        self.goal = min(nm, nn)
        self.best = None
        self.tried = 0
        # a short base fixes the rotation to ~ 2 x centre noise / pitch: far holes land
        # well within the gate, so the probe holes screen a hypothesis cheaply
        self.probe = np.argsort(self.far)[np.linspace(0, nm - 1, min(nm, _PROBE_HOLES)).astype(int)]
        self.probe_best = 0

    def enough(self) -> bool:
        """The best hypothesis matches at least half the holes."""
        return self.best is not None and self.best[0] >= max(2, self.goal // 2)

    def descriptor_candidates(self, a):
        """The nominal holes whose descriptor and diameter match measured hole ``a``'s."""
        c = np.asarray(self.dtree.query_ball_point(self.dmk[a], r=self.tol[a], p=np.inf), dtype=int)
        return c[_dia_ok(self.md[a], self.nd[c])]

    def base_pass(self, order, candidates, n_cand=None) -> None:
        """Try the base holes ``order`` in turn, each with its ``candidates``."""
        bases = 0
        for a in order:
            if n_cand is not None and self.enough() and n_cand[a] > max(16, 4 * n_cand[order[0]]):
                return  # the rare (distinctive) base holes are done: the common ones cannot do better
            here = self._best_for_base(a, candidates)
            if self.tried > HOLE_HYPOTHESES_MAX:
                return
            if here is None:
                continue
            # every candidate of this base hole tried: done when it is all the holes, or
            # when a second base hole finds the same best (a base hole whose descriptor
            # was changed by a missing neighbour cannot hold the true hypothesis, but two
            # agreeing ones do)
            agreed = self.best is not None and _same_hypothesis(here, self.best)
            if _better(here, self.best):
                self.best = here
            bases += 1
            if self.best[0] >= self.goal or (self.enough() and (agreed or bases >= HOLE_BASES_MAX)):
                return

    def _best_for_base(self, a, candidates):
        """The best grown hypothesis that maps base hole ``a`` and its partner onto a
        candidate nominal pair, or None (``tried`` past the cap stops it)."""
        mc, md, nc, nd, gate, tn, dmk, jm = self.mc, self.md, self.nc, self.nd, self.gate, self.tn, self.dmk, self.jm
        # the partner: the nearest neighbour far enough to fix the rotation
        nb = [q for q in range(self.k) if dmk[a, q] >= 2 * gate]
        if not nb:
            return None
        b = int(jm[a, nb[0]])
        D = float(dmk[a, nb[0]])
        tl = max(gate, 0.01 * D)
        others = [int(jm[a, q]) for q in range(self.k) if q != nb[0]]
        here = None
        for i in candidates(a):
            for j in (j for j in tn.query_ball_point(nc[i], D + tl) if j != i):
                dij = float(np.hypot(*(nc[j] - nc[i])))
                if abs(dij - D) >= tl or not _dia_ok(md[b], nd[j]):
                    continue
                self.tried += 1
                if self.tried > HOLE_HYPOTHESES_MAX:
                    return None
                R, t = _two_point(mc[a], mc[b], nc[i], nc[j])
                if others:
                    ok = _nearest_compatible(mc[others] @ R.T + t, md[others], tn, nd, gate)[0]
                    if ok.sum() < (len(others) + 1) // 2:
                        continue
                n_probe = int(_nearest_compatible(mc[self.probe] @ R.T + t, md[self.probe], tn, nd, gate)[0].sum())
                if n_probe < _PROBE_SHARE * self.probe_best:
                    continue
                self.probe_best = max(self.probe_best, n_probe)
                r_ = _refine_holes(mc, md, nc, nd, tn, gate, R, t)
                if r_ is not None and _better(r_, here):
                    here = r_
        return here


def _icp(P: np.ndarray, Q: np.ndarray, R, t, iters: int = 30, tree=None):
    from scipy.spatial import cKDTree

    tree = cKDTree(Q) if tree is None else tree
    for _ in range(iters):
        X = P @ R.T + t
        d, j = tree.query(X)
        keep = d < max(3 * np.median(d), 1e-6)
        R2, t2 = _kabsch(P[keep], Q[j[keep]])
        if np.abs(R2 - R).max() < 1e-10 and np.abs(t2 - t).max() < 1e-8:
            R, t = R2, t2
            break
        R, t = R2, t2
    X = P @ R.T + t
    d, _ = tree.query(X)
    return R, t, float(np.sqrt(np.mean(d**2)))


def _align_profile(P: np.ndarray, Q: np.ndarray, holes=None, gate: float = 2.0, tree=None):
    """Outer-profile alignment from principal axes (4 candidate turns), then ICP.

    A symmetric outline fits equally well turned by 180°: ``holes`` = (measured
    centres, diameters, nominal centres, diameters, their k-d tree) breaks the tie by the number of
    holes each candidate matches."""
    mp, mq = P.mean(axis=0), Q.mean(axis=0)

    def axis(X):
        _, _, Vt = np.linalg.svd(X - X.mean(axis=0), full_matrices=False)
        return math.atan2(Vt[0, 1], Vt[0, 0])

    base = axis(Q) - axis(P)
    best = None
    sub = P[:: max(1, len(P) // 1500)]
    for k in range(4):
        a = base + k * math.pi / 2
        R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        t = mq - R @ mp
        R, t, rms = _icp(sub, Q, R, t, tree=tree)
        score = 0
        if holes is not None and len(holes[0]) and len(holes[2]):
            mc, md, nc, nd, ntree = holes
            score = int(_nearest_compatible(mc @ R.T + t, md, ntree, nd, gate)[0].sum())
        # more matched holes first; among equals the profile fit (a clearly better
        # profile fit wins over a hole that may be missing)
        key = (-score, round(rms / max(gate * 0.05, 1e-9)))
        if best is None or key < best[3]:
            best = (R, t, rms, key)
    return best[0], best[1]


def _end_samples(e, step: float) -> np.ndarray:
    """The first two and last two points of ``e.sample(step)`` (a line's four from the
    same formula at the same parameters, not its thousands: 0.05 mm over a 100 mm side)."""
    if isinstance(e, NominalLine):
        L = float(np.hypot(*(e.end - e.start)))
        n = max(2, int(math.ceil(L / step)) + 1)
        t = np.linspace(0, 1, n)[[0, 1, n - 2, n - 1]][:, None]
        return e.start + t * (e.end - e.start)
    p = e.sample(step)
    return p[[0, 1, -2, -1]]


def _sharp_corners(entities, min_turn_deg: float = 10.0) -> np.ndarray:
    """Junctions of the loop where the tangent turns by more than ``min_turn_deg``."""
    out = []
    n = len(entities)
    ends = [_end_samples(e, 0.05) for e in entities]
    for i in range(n):
        pa, pb = ends[i], ends[(i + 1) % n]
        ta = pa[-1] - pa[-2]
        tb = pb[1] - pb[0]
        c = float(ta @ tb / max(np.linalg.norm(ta) * np.linalg.norm(tb), 1e-12))
        if math.degrees(math.acos(max(-1.0, min(1.0, c)))) > min_turn_deg:
            out.append(pa[-1])
    return np.array(out).reshape(-1, 2)


def _datum_frames(part: PartProgram, lines, line_match, A, t):
    """(measured, nominal) datum frames A|B|C in drawing coordinates, or the best fit
    (both frames the drawing's own) when datums B and C are not both measured."""
    from .datums import DatumFrame, frame_from_lines

    best = DatumFrame(np.zeros(2), np.array([1.0, 0.0]), "best_fit")
    if part.datums is None or any(d not in line_match for d in part.datums):
        return best, best, None
    nb, nc = (part.outer[part.lines[d]] for d in part.datums)
    nom = frame_from_lines(nb.start, nb.direction, nc.start, nc.direction)
    mb, mc = (lines[line_match[d]][1] for d in part.datums)
    dirs = []
    for m, n in ((mb, nb), (mc, nc)):
        d = A @ m.direction
        dirs.append(d if d @ n.direction >= 0 else -d)
    meas = frame_from_lines(A @ mb.point + t, dirs[0], A @ mc.point + t, dirs[1])
    if nom is None or meas is None:
        return best, best, None
    return meas, nom, (mb, mc)


def _position_dimension(pd, part, fs, feats, circles, match, frames, A, t, model, height, extra, rule) -> Dimension:
    """A true position (ISO 1101) of the matched hole ``fs[0]`` in the datum frame
    ``frames`` (measured, nominal, datum lines), with the zone's and each axis's ``u``."""
    from .datums import position_sensitivity, true_position

    meas_f, nom_f, datum_lines = frames
    c = A @ fs[0].center + t
    value, dq = true_position(c, part.hole(pd.refs[0]).center, meas_f, nom_f, scale=model.scale_factor)
    # per axis: the centre's own error and, with datum edges, theirs where the
    # hole projects onto them; 2|Δq| has the standard uncertainty 2 u_axis (the
    # zone diameter of a centre whose 2-D error is normal with σ = u_axis)
    u2 = float(np.mean(np.square(fs[0].center_se)))
    if datum_lines is not None:
        for lf in datum_lines:
            u2 += lf.position_se(float((fs[0].center - lf.point) @ lf.direction)) ** 2 / 2.0
    u_axis = math.sqrt(u2)
    # the calibration's and thickness's share per axis, propagated through the
    # centre and its datums (core.datums.position_sensitivity); without a
    # covariance the bound: a scale error moves the centre by its distance from
    # the origin
    hs = circle_height_shift(height, feats[0])
    gp = position_sensitivity(model, fs[0].center, datum_lines, [circles[i][1].center for i in match.values()],
                              None if hs is None else hs[0])
    r_o = float(np.hypot(*meas_f.coords(c)))
    if gp is None:
        u_zone = 2.0 * model.length(r_o, u_axis)
        u_dxy = (0.5 * u_zone, 0.5 * u_zone)
    else:
        u_zone = 2.0 * model.total(r_o, u_axis, gp / math.sqrt(2.0))  # the mean of the axes' variances
        # each axis's own: the calibration moves a centre more along one axis of
        # its frame than the other (the zone's u is their RMS); the edge noise
        # taken alike on both, the temperature's scale by the coordinate
        q = meas_f.coords(c)
        u_dxy = tuple(model.total(abs(float(q[i])), u_axis, gp[i:i + 1]) for i in (0, 1))
    extra = {**extra, "frame": meas_f.kind, "datums": list(part.datums) if meas_f.kind == "datums" else [],
             "dx": float(dq[0]), "dy": float(dq[1]), "u_dx": float(u_dxy[0]), "u_dy": float(u_dxy[1])}
    return Dimension(pd.name, value, pd.kind, feats, pd.nominal, pd.tol_lower, pd.tol_upper, uncertainty=u_zone,
                     u_fit=2.0 * u_axis, extra=extra, rule=rule)


def _check_dimension(pd, part, circles, lines, match, ids, line_match, frames, A, t, model, wall, rule,
                     height=None, more=None) -> Dimension:
    """One program dimension measured from its matched features (``missing`` when a
    feature it needs was not found, never a value of another feature)."""
    extra: dict = {}
    value = u = None
    status = "ok"
    feats: tuple[str, ...] = ()
    if pd.kind in ("slot_width", "slot_length", "arc_radius", "line_profile"):
        from .form_checks import check_form_dimension

        return check_form_dimension(pd, part, A, t, model, rule, more or {})
    holes = pd.kind in ("diameter", "center_distance", "position")
    miss = [r for r in pd.refs if r not in (match if holes else line_match)]
    if miss:
        return Dimension(pd.name, None, pd.kind, (), pd.nominal, pd.tol_lower, pd.tol_upper, status="missing",
                         extra={"missing": miss}, rule=rule)
    if holes:
        fs = [circles[match[r]][1] for r in pd.refs]
        feats = tuple(ids[r] for r in pd.refs)
        if pd.fit != "ls":
            from .form_checks import refit_circles

            fs = refit_circles(pd.fit, fs, feats, (more or {}).get("rims") or {})
            extra["fit"] = pd.fit
    else:
        fl = [lines[line_match[r]][1] for r in pd.refs]
        feats = tuple(lines[line_match[r]][0] for r in pd.refs)
    g = None
    if pd.kind == "diameter":
        value, u = model.corrected(2 * fs[0].radius), 2 * fs[0].radius_se
        u = float(np.hypot(u, wall_u_diameter(wall, feats[0])))
        g = g_diameter(model, fs[0].center, fs[0].radius, circle_height_shift(height, feats[0]))
    elif pd.kind == "center_distance":
        value, u = _circle_distance(fs[0], fs[1])
        e = (fs[1].center - fs[0].center) / max(value, 1e-12)
        u = float(np.hypot(u, wall_u_distance(wall, feats[0], feats[1], e)))
        value = model.corrected(value)
        hs = [circle_height_shift(height, f) for f in feats]
        g = g_distance(model, fs[0].center, fs[1].center, *(None if h is None else h[0] for h in hs))
    elif pd.kind == "position":
        return _position_dimension(pd, part, fs, feats, circles, match, frames, A, t, model, height, extra, rule)
    elif pd.kind == "line_distance":
        r_ = _line_distance(fl[0], fl[1])
        if r_ is None:
            return Dimension(pd.name, None, pd.kind, feats, pd.nominal, pd.tol_lower, pd.tol_upper, status="missing",
                             extra={"missing": list(pd.refs)}, rule=rule)
        value, u = model.corrected(r_[0]), r_[1]
        g = g_normal_distance(model, r_[2], r_[3], r_[4])
    else:  # angle, degrees: the lines' direction errors; no scale error
        value = _angle_deg(fl[0].direction, fl[1].direction)
        u = math.degrees(math.hypot(fl[0].angle_se, fl[1].angle_se))
        return Dimension(pd.name, value, pd.kind, feats, pd.nominal, pd.tol_lower, pd.tol_upper, uncertainty=u,
                         u_fit=u, extra={"unit": "deg"}, rule=rule)
    return Dimension(pd.name, value, pd.kind, feats, pd.nominal, pd.tol_lower, pd.tol_upper,
                     uncertainty=model.total(value, u, g), u_fit=u, status=status, extra=extra,
                     rule=rule)


@dataclass(frozen=True)
class _AlignInputs:
    """What the alignment compares: measured round holes (centres ``mc``, diameters
    ``md``), profile holes (centroids ``mp``, areas ``mpa``) and outer points, against
    the program's (``nc``, ``nd``, ``npc``, ``npa``, the sampled outline ``Q`` and its
    k-d tree)."""

    part: PartProgram
    mc: np.ndarray
    md: np.ndarray
    mp: np.ndarray
    mpa: np.ndarray
    outer: np.ndarray | None
    nc: np.ndarray
    nd: np.ndarray
    npc: np.ndarray
    npa: np.ndarray
    Q: np.ndarray
    qtree: object
    ntree: object
    circle_index: dict
    gate_mm: float

    @classmethod
    def build(cls, part: PartProgram, circles, outer_xy, profile_holes, gate_mm: float) -> "_AlignInputs":
        from scipy.spatial import cKDTree

        nom = part.circles
        Q = part.outer_points(0.25) if part.outer else np.zeros((0, 2))
        qtree = cKDTree(Q) if len(Q) else None
        nprof = [h for h in part.holes if h.kind == "profile"]
        nc = np.array([h.center for h in nom]).reshape(-1, 2)
        return cls(
            part=part,
            mc=np.array([c.center for _, c in circles]).reshape(-1, 2),
            md=np.array([2 * c.radius for _, c in circles], dtype=float),
            mp=np.array([c for _, c, _ in (profile_holes or [])], dtype=float).reshape(-1, 2),
            mpa=np.array([a for _, _, a in (profile_holes or [])], dtype=float),
            outer=None if outer_xy is None else np.asarray(outer_xy, dtype=float),
            nc=nc,
            nd=np.array([h.diameter for h in nom], dtype=float),
            npc=np.array([h.center for h in nprof]).reshape(-1, 2),
            npa=np.array([abs(_loop_area(list(h.entities))) for h in nprof], dtype=float),
            Q=Q,
            qtree=qtree,
            ntree=cKDTree(nc) if len(nc) else None,
            circle_index={h.name: i for i, h in enumerate(nom)},
            gate_mm=gate_mm,
        )


def _match_holes(inp: _AlignInputs, mc: np.ndarray, R, t) -> dict[str, int]:
    """Program round hole name -> measured circle index, nearest first within the gate
    (diameters within max(0.5 mm, 5 %))."""
    out: dict[str, int] = {}
    nom = inp.part.circles
    if len(mc) and len(inp.nc):
        # candidate pairs from the k-d tree (each measured hole's few nearest nominal
        # holes within the gate), then taken nearest first, each hole once
        k = min(4, len(inp.nc))
        d, j = inp.ntree.query(mc @ R.T + t, k=k, distance_upper_bound=inp.gate_mm)
        d, j = d.reshape(len(mc), k), j.reshape(len(mc), k)
        valid = np.isfinite(d)
        jj = np.where(valid, j, 0)
        d = np.where(valid & _dia_ok(inp.md[:, None], inp.nd[jj]), d, np.inf)
        used: set[int] = set()
        for f in np.argsort(d, axis=None, kind="stable"):
            a, c = np.unravel_index(f, d.shape)
            if not np.isfinite(d[a, c]):
                break
            b = int(jj[a, c])
            if nom[b].name in out or a in used:
                continue
            out[nom[b].name] = int(a)
            used.add(int(a))
    return out


def _align_hypothesis(inp: _AlignInputs, F: np.ndarray):
    """Rigid alignment of the measurement mirrored by ``F`` (det ±1): (R, t, method,
    hole match, profile holes matched, outline RMS) or None."""
    mc = inp.mc @ F.T
    outer = None if inp.outer is None else inp.outer @ F.T
    Q, qtree, gate_mm = inp.Q, inp.qtree, inp.gate_mm
    method, tr = "none", None
    if len(mc) >= 2 and len(inp.nc) >= 2:
        tr = _align_holes(mc, inp.md, inp.nc, inp.nd, gate_mm)
        method = "holes"
    if tr is None and outer is not None and len(outer) > 10 and len(Q):
        tr = _align_profile(outer, Q, holes=(mc, inp.md, inp.nc, inp.nd, inp.ntree), gate=gate_mm, tree=qtree)
        method = "profile"
    if tr is None:
        return None
    R, t = tr
    match = _match_holes(inp, mc, R, t)
    if method == "holes" and len(match) >= 2:
        A = np.array([mc[i] for i in match.values()])
        B = inp.nc[[inp.circle_index[n] for n in match]]
        R, t = _kabsch(A, B)
        match = _match_holes(inp, mc, R, t)
    rms = np.inf
    if outer is not None and len(outer) > 10 and len(Q):
        sub = outer[:: max(1, len(outer) // 3000)]
        if len(match) < 2:
            R, t, rms = _icp(sub, Q, R, t, tree=qtree)
            method = method + "+profile"
            match = _match_holes(inp, mc, R, t)
        else:
            rms = float(np.sqrt(np.mean(qtree.query(sub[:: max(1, len(sub) // 1000)] @ R.T + t)[0] ** 2)))
    # profile holes (slots, cut-outs): matched by centroid and area; they decide the
    # face (and the turn) of a part whose round holes lie on a symmetry axis
    n_prof = 0
    if len(inp.mp) and len(inp.npc):
        X = (inp.mp @ F.T) @ R.T + t
        d = np.hypot(*(X[:, None] - inp.npc[None]).transpose(2, 0, 1))
        ok = np.abs(inp.mpa[:, None] - inp.npa[None]) < np.maximum(1.0, 0.1 * inp.npa[None])
        n_prof = int((np.where(ok, d, np.inf).min(axis=1) < gate_mm).sum())
    return R, t, method, match, n_prof, rms


def _best_alignment(inp: _AlignInputs, up_sign: float | None):
    """(R, t, method, face, F, hole match) of the better handedness hypothesis; method
    "none" when neither aligns.

    Handedness. A drawing is y-up seen from above; the part lies on the backlight with
    the drawing's top face up and the camera looks down on it. The measured plane frame
    is right-handed in 3-D: if its z axis points toward the camera the (x, y) it reports
    are seen as in the drawing; if z points away from the camera (the simulator's and
    an image-aligned calibration's frame: x right, y down in the image) they are the
    mirror image of the drawing. ``up_sign`` says which; F_up maps the measurement to
    the drawing's handedness for a part lying face up, F_up·diag(1, -1) for a part
    turned over (face down), which a through-cut sheet part allows. Both are tried;
    the one matching more holes (round and profile), then with the better profile
    fit, wins; face up on a tie (the same dimensions either way)."""
    flip = np.diag([1.0, -1.0])
    if up_sign is None:
        hyps = [("unknown", np.eye(2)), ("unknown-mirrored", flip)]
    else:
        F_up = np.eye(2) if up_sign > 0 else flip
        hyps = [("up", F_up), ("down", flip @ F_up)]
    n_features = len(inp.nc) + len(inp.npc)
    results = []
    for face, F in hyps:
        r_ = _align_hypothesis(inp, F)
        if r_ is not None:
            _, _, _, match_, np_, rms_ = r_
            key = (-(len(match_) + np_), round(rms_ / max(inp.gate_mm * 0.05, 1e-9)) if np.isfinite(rms_) else np.inf)
            results.append((key, len(results), face, F, r_))
            # face up with every hole matched and the outline on the drawing: the mirror
            # cannot do better (a fully symmetric part measures the same either way)
            if len(match_) + np_ == n_features and np.isfinite(rms_) and rms_ < 0.1:
                break
    if not results:
        return np.eye(2), np.zeros(2), "none", None, np.eye(2), {}
    results.sort(key=lambda x: (x[0], x[1]))
    _, _, face, F, (R, t, method, match, _, _) = results[0]
    return R, t, method, face, F, match


def _match_lines(part: PartProgram, lines, A, t, gate_mm: float) -> dict[str, int]:
    """Named program line -> measured line index: parallel within 2°, within the gate
    across, overlapping at least 20 % of the nominal edge (the longest overlap wins)."""
    line_match: dict[str, int] = {}
    if not (lines and part.lines):
        return line_match
    for lname, idx in part.lines.items():
        nl = part.outer[idx]
        best = None
        for k, (_, lf) in enumerate(lines):
            p1 = A @ lf.p1 + t
            p2 = A @ lf.p2 + t
            dvec = (p2 - p1) / max(np.hypot(*(p2 - p1)), 1e-12)
            if abs(abs(dvec @ nl.direction) - 1) > 1 - math.cos(math.radians(2.0)):
                continue
            n = np.array([-nl.direction[1], nl.direction[0]])
            off = abs(((p1 + p2) / 2 - nl.start) @ n)
            if off > gate_mm:
                continue
            s = np.sort([(p1 - nl.start) @ nl.direction, (p2 - nl.start) @ nl.direction])
            L = np.hypot(*(nl.end - nl.start))
            overlap = min(s[1], L) - max(s[0], 0)
            if overlap < 0.2 * L:
                continue
            if best is None or overlap > best[0]:
                best = (overlap, k)
        if best is not None:
            line_match[lname] = best[1]
    return line_match


def _profile_deviation(part: PartProgram, outer_xy, Q, A, t, model: UncertaintyModel, corner_gap_mm: float,
                       tree=None) -> dict:
    """The outer upper edge's normal deviation from the nominal outline (> 0: material
    outside), points within ``corner_gap_mm`` of a sharp nominal corner left out (a
    blurred corner is rounded off by about the blur).  ``tree``: a k-d tree of ``Q``
    (the alignment's)."""
    from scipy.spatial import cKDTree

    from .form_checks import scaled_about_centroid

    # referred to 20 °C (core.temperature) before the comparison with the drawing
    X = scaled_about_centroid(outer_xy, model.scale_factor) @ A.T + t
    # outward normals of the nominal (counter-clockwise) outer loop at its samples
    tang = np.roll(Q, -1, axis=0) - np.roll(Q, 1, axis=0)
    tang /= np.maximum(np.linalg.norm(tang, axis=1, keepdims=True), 1e-12)
    if _loop_area(list(part.outer)) < 0:
        tang = -tang
    nrm = np.column_stack([tang[:, 1], -tang[:, 0]])
    _, j = (cKDTree(Q) if tree is None else tree).query(X)
    dev = np.einsum("ij,ij->i", X - Q[j], nrm[j])
    corners = _sharp_corners(part.outer)
    keep = np.ones(len(X), bool)
    if len(corners):
        dc, _ = cKDTree(corners).query(X)
        keep = dc > corner_gap_mm
    dv = dev[keep] if keep.any() else dev
    # a profile deviation is one edge point against the nominal: its noise, plus the
    # calibration's and thickness's propagated share after the alignment
    # (core.dimensions.profile_u_cal; without a covariance their bound over the
    # part's half extent)
    half = 0.5 * float(np.ptp(Q, axis=0).max())
    u_pt = point_noise(np.asarray(outer_xy, dtype=float))
    u_cal = profile_u_cal(model, outer_xy)
    u_prof = model.length(half, u_pt) if u_cal is None else float(np.hypot(u_pt, u_cal))
    return {
        "u_mm": u_prof,
        "max_mm": float(dv.max()),
        "min_mm": float(dv.min()),
        "rms_mm": float(np.sqrt(np.mean(dv**2))),
        "max_abs_mm": float(np.abs(dv).max()),
        "n_points": int(keep.sum()),
        "corner_points_excluded": int((~keep).sum()),
        "corner_gap_mm": corner_gap_mm,
        "scale_factor": float(model.scale_factor),
    }


def evaluate_part(
    part: PartProgram,
    circles: list,
    lines: list,
    outer_xy: np.ndarray | None,
    *,
    model: UncertaintyModel,
    thickness_mm: float | None = None,
    gate_mm: float = 2.0,
    corner_gap_mm: float = 1.0,
    wall=None,
    up_sign: float | None = None,
    profile_holes: list | None = None,
    height: dict | None = None,
    rims: dict | None = None,
    slots: list | None = None,
    arcs: list | None = None,
) -> PartEvaluation:
    """Align a measurement to ``part``, match features, check every dimension.

    ``circles``: [(id, CircleFit)], ``lines``: [(id, LineFit)] in plane mm; ``outer_xy``
    the outer upper-edge points (mm). ``up_sign``: the plane frame's
    :attr:`~sheetgauge.core.camera.PlanePose.up_sign` (+1: its z points toward the
    camera), which fixes which of the two handedness hypotheses is "face up" (None: both
    tried, no preference). ``height``: {circle id: (centre shift, radius shift) per
    mm of thickness error} (``core.pipeline``); ``rims``: {circle id: its inlier rim
    points (mm)} for the minimax circle fits; ``slots``: the measured slot dicts;
    ``arcs``: [(id, CircleFit)] of the measured arcs (``core.form_checks``). ``profile_holes``: [(contour id, centroid (2,), area mm²)] of
    the measured holes that are not round (they break the symmetry of a part whose round
    holes do not). The transform is ``X_drawing = A x + t`` with ``A = R·F``, ``F`` the
    identity or a mirror (``alignment.mirrored``, ``alignment.face``).
    """
    warnings: list[str] = []
    rule = part.decision_rule
    inp = _AlignInputs.build(part, circles, outer_xy, profile_holes, gate_mm)
    R, t, method, face, F, match = _best_alignment(inp, up_sign)
    if method == "none":
        warnings.append("the measurement could not be aligned to the part program")
    A = R @ F  # measurement (plane mm) -> drawing: X_nom = A x + t
    missing = [h.name for h in part.circles if h.name not in match]
    ids = {h: circles[i][0] for h, i in match.items()}
    line_match = _match_lines(part, lines, A, t, gate_mm)

    frames = _datum_frames(part, lines, line_match, A, t)
    more = {"rims": rims or {}, "slots": slots or [], "arcs": arcs or [], "outer": outer_xy, "gate_mm": gate_mm,
            "corner_gap_mm": corner_gap_mm, "wall_share_se": wall[1] if wall else 0.0}
    dims = [_check_dimension(pd, part, circles, lines, match, ids, line_match, frames, A, t, model, wall, rule, height,
                             more)
            for pd in part.dimensions]
    if part.thickness_mm is not None and thickness_mm is not None and abs(thickness_mm - part.thickness_mm) > 1e-9:
        tol = part.thickness_tolerance_mm
        d = Dimension("thickness", float(thickness_mm), "thickness", (), float(part.thickness_mm), -tol, tol,
                      uncertainty=float(model.thickness_sigma_mm), rule=rule)
        dims.append(d)
        if d.state == "fail":
            warnings.append(
                f"the part is {thickness_mm:.3f} mm thick but its program says {part.thickness_mm:.3f} mm"
            )
    profile = None
    if outer_xy is not None and len(outer_xy) and len(inp.Q) and method != "none":
        profile = _profile_deviation(part, outer_xy, inp.Q, A, t, model, corner_gap_mm, tree=inp.qtree)
        if part.profile_tolerance_mm is not None:
            dims.append(Dimension("outer_profile", profile["max_abs_mm"], "profile", (), 0.0, None,
                                  float(part.profile_tolerance_mm), uncertainty=profile["u_mm"],
                                  u_fit=profile["u_mm"], rule=rule,
                                  extra={"max_mm": profile["max_mm"], "min_mm": profile["min_mm"]}))
    # no thickness (given, in the program or from the laser): every length on the
    # upper face is off by up to L T / H, so nothing is proven (``core.decision``)
    decision = decide_verdict(dims, rule, thickness_known=thickness_mm is not None, aligned=method != "none",
                              missing_features=missing)
    alignment = {
        "method": method,
        "face": face,
        "mirrored": bool(np.linalg.det(A) < 0),
        "rotation_deg": math.degrees(math.atan2(R[1, 0], R[0, 0])),
        "translation_mm": [float(t[0]), float(t[1])],
        "matched": {k: ids[k] for k in sorted(ids)},
        "missing": missing,
        "lines": {k: lines[v][0] for k, v in line_match.items()},
    }
    if missing:
        warnings.append(f"feature(s) of the part program not found in the image: {', '.join(missing)}")
    return PartEvaluation(dims, decision.state, alignment, profile, warnings, decision.reasons, rule)
