"""Part programs: JSON schema, DXF import (arcs, bulges), alignment, checks, verdict."""

from __future__ import annotations

import io
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from measure_synth import near_station, plate_part, program_from_sim  # noqa: E402

from sheetgauge.core.parts import PartProgram, PartProgramError, part_from_dxf  # noqa: E402
from sheetgauge.core.pipeline import measure_part  # noqa: E402


@pytest.fixture(scope="module")
def station():
    return near_station()


def _dxf_bytes() -> bytes:
    import ezdxf

    doc = ezdxf.new()
    msp = doc.modelspace()
    # outer: 100 x 60 rectangle whose right end is a half circle (LWPOLYLINE bulge = 1)
    # and whose top-left corner is an ARC fillet r = 5 built from LINE + ARC entities
    msp.add_lwpolyline([(5, 0, 0, 0, 0), (100, 0, 0, 0, 1.0), (100, 60, 0, 0, 0), (5, 60)], format="xyseb")
    msp.add_line((0, 5), (0, 55))
    msp.add_arc((5, 55), 5, 90, 180)
    msp.add_arc((5, 5), 5, 180, 270)
    msp.add_line((0, 55), (0, 55))  # degenerate, ignored
    msp.add_circle((30, 30), 8)
    msp.add_circle((70, 30), 6)
    # a slot as a closed polyline with two bulges
    msp.add_lwpolyline([(40, 10, 0, 0, 1.0), (40, 16, 0, 0, 0), (20, 16, 0, 0, 1.0), (20, 10)], format="xyseb", close=True)
    s = io.StringIO()
    doc.write(s)
    return s.getvalue().encode()


def test_dxf_with_arcs_and_bulges():
    p = part_from_dxf(_dxf_bytes(), name="dxf part", thickness_mm=2.0)
    assert p.name == "dxf part" and p.thickness_mm == 2.0
    kinds = [type(e).__name__ for e in p.outer]
    assert kinds.count("NominalArc") == 3 and kinds.count("NominalLine") == 3
    # the bulge arc: half circle of radius 30 about (100, 30)
    big = [e for e in p.outer if type(e).__name__ == "NominalArc" and abs(e.radius - 30) < 1e-9]
    assert len(big) == 1 and np.allclose(big[0].center, (100, 30))
    circles = {h.name: h for h in p.holes if h.kind == "circle"}
    assert sorted(h.diameter for h in circles.values()) == [12.0, 16.0]
    slots = [h for h in p.holes if h.kind == "profile"]
    assert len(slots) == 1 and np.allclose(slots[0].center, (30, 13), atol=0.3)
    pts = p.outer_points(0.05)
    assert pts[:, 0].max() == pytest.approx(130.0, abs=1e-3)  # 100 + r 30
    # automatic dimensions: each round hole's diameter and true position in the datum
    # frame of the outline's longest edge and the longest edge across it; no hole pairs
    dims = {d.name: d for d in p.dimensions}
    for h in circles:
        assert dims[f"{h}.diameter"].nominal == circles[h].diameter
        pos = dims[f"{h}.position"]
        assert pos.kind == "position" and pos.nominal == 0 and pos.tol_lower is None and pos.tol_upper == pytest.approx(0.2)
    assert not any(d.kind == "center_distance" for d in dims.values())
    b, c = (p.outer[p.lines[n]] for n in p.datums)
    assert _len(b) == pytest.approx(95.0) and abs(b.direction @ c.direction) < 1e-9
    # round trip through JSON
    again = PartProgram.from_dict(json.loads(json.dumps(p.to_dict())))
    assert again.to_dict() == p.to_dict()


def _len(e):
    return float(np.hypot(*(e.end - e.start)))


def _perforated_plate_dxf(n_side: int, *, shuffle_outline=False) -> bytes:
    """A square plate of n_side x n_side round holes at 10 mm pitch, its outline as
    LINE entities (shuffled and reversed when asked: chaining must not care)."""
    import ezdxf

    doc = ezdxf.new()
    msp = doc.modelspace()
    L = 10.0 * (n_side + 1)
    segs = []
    k = 40  # each side in k pieces
    for (a, b) in [((0, 0), (L, 0)), ((L, 0), (L, L)), ((L, L), (0, L)), ((0, L), (0, 0))]:
        for i in range(k):
            p = np.array(a) + (np.array(b) - np.array(a)) * i / k
            q = np.array(a) + (np.array(b) - np.array(a)) * (i + 1) / k
            segs.append((tuple(p), tuple(q)))
    if shuffle_outline:
        rng = np.random.default_rng(0)
        rng.shuffle(segs)
        segs = [(q, p) if j % 2 else (p, q) for j, (p, q) in enumerate(segs)]
    for p, q in segs:
        msp.add_line(p, q)
    for i in range(n_side):
        for j in range(n_side):
            msp.add_circle((10.0 * (i + 1), 10.0 * (j + 1)), 2.0)
    s = io.StringIO()
    doc.write(s)
    return s.getvalue().encode()


def test_thousand_hole_dxf_gives_a_bounded_linear_program():
    """About 500 000 hole pairs once; now 2 dimensions per hole and the outline's
    opposite edges, and a JSON of a few hundred kB."""
    from sheetgauge.core.parts import MAX_AUTO_LINE_DISTANCES

    p = part_from_dxf(_perforated_plate_dxf(32, shuffle_outline=True))  # 1024 holes
    assert len(p.holes) == 1024 and all(h.kind == "circle" for h in p.holes)
    kinds = [d.kind for d in p.dimensions]
    assert kinds.count("diameter") == 1024 and kinds.count("position") == 1024
    assert kinds.count("line_distance") <= MAX_AUTO_LINE_DISTANCES
    assert len(p.dimensions) <= 2 * 1024 + MAX_AUTO_LINE_DISTANCES
    assert len(json.dumps(p.to_dict())) < 1_000_000
    # 160 collinear LINE pieces chained (shuffled, half reversed) into one outline
    assert len(p.outer) == 160 and p.outer_points(1.0)[:, 0].max() == pytest.approx(330.0)


@pytest.mark.parametrize("make,match", [
    (lambda msp: msp.add_line((0, 0), (1e7, 0)), "outside"),
    (lambda msp: msp.add_line((0, 0), (float("inf"), 0)), "non-finite"),
    (lambda msp: msp.add_circle((float("nan"), 0), 2), "non-finite"),
    (lambda msp: msp.add_circle((0, 0), 1e9), "radius"),
])
def test_dxf_with_absurd_geometry_is_refused_before_any_work(make, match):
    import ezdxf

    doc = ezdxf.new()
    msp = doc.modelspace()
    msp.add_circle((0, 0), 20)
    make(msp)
    s = io.StringIO()
    doc.write(s)
    with pytest.raises(PartProgramError, match=match):
        part_from_dxf(s.getvalue().encode())


def test_dxf_with_too_many_entities_is_refused(monkeypatch):
    from sheetgauge.core import parts

    monkeypatch.setattr(parts, "MAX_DXF_ENTITIES", 100)
    with pytest.raises(PartProgramError, match="more than 100"):
        part_from_dxf(_perforated_plate_dxf(10))


def test_position_finds_a_shifted_hole_in_the_datum_frame(station):
    """The plate's hole A moved 0.15 mm along x in the part: its diameter passes, its
    true position (2 x 0.15 = 0.3 mm) fails a 0.2 mm zone; the other holes pass."""
    part = plate_part(0.0)
    prog = program_from_sim(part, tol=(-0.05, 0.05))
    prog.pop("dimensions")  # the default set: diameters and positions
    prog["position_tolerance_mm"] = 0.2
    prog["lines"] = {f"E{i}": i for i, e in enumerate(prog["outer"]) if e["type"] == "line"}
    hole = next(h for h in prog["holes"] if h["type"] == "circle")
    hole["center"] = [hole["center"][0] - 0.15, hole["center"][1]]
    prog = PartProgram.from_dict(prog)
    assert prog.datums is not None
    img, truth = station.render_part(part, seed=9)
    d = measure_part(img, camera=truth.camera(), plane=truth.plane(), thickness_mm=0.0, part=prog).to_dict()
    by = {x["name"]: x for x in d["dimensions"]}
    name = hole["name"]
    pos = by[f"{name}.position"]
    assert pos["frame"] == "datums" and pos["value"] == pytest.approx(0.3, abs=0.02), pos
    assert pos["state"] == "fail" and by[f"{name}.diameter"]["state"] == "pass"
    # the per-axis u of dx, dy: without a calibration covariance, both the zone's u / 2
    assert pos["u_dx"] == pytest.approx(pos["u"] / 2, rel=1e-3) and pos["u_dy"] == pytest.approx(pos["u"] / 2, rel=1e-3)
    others = [x for n, x in by.items() if x["kind"] == "position" and n != f"{name}.position"]
    assert len(others) >= 2 and all(x["value"] < 0.02 and x["state"] == "pass" for x in others)


def test_angle_between_lines(station):
    part = plate_part(0.0)
    prog = program_from_sim(part, tol=(-0.05, 0.05))
    l1, l2 = list(prog["lines"])[:2]
    prog["dimensions"] = [{"name": "ang", "kind": "angle", "refs": [l1, l2], "tol_lower": -0.2, "tol_upper": 0.2}]
    pp = PartProgram.from_dict(prog)
    nominal = pp.dimensions[0].nominal
    img, truth = station.render_part(part, seed=10)
    d = measure_part(img, camera=truth.camera(), plane=truth.plane(), thickness_mm=0.0, part=pp).to_dict()
    (a,) = [x for x in d["dimensions"] if x["name"] == "ang"]
    assert a["value"] == pytest.approx(nominal, abs=0.05) and 0 < a["u"] < 0.05 and a["state"] == "pass"


def test_bad_programs_are_rejected_clearly():
    with pytest.raises(PartProgramError, match="not a readable DXF"):
        part_from_dxf(b"garbage that is not dxf")
    with pytest.raises(PartProgramError, match="kind"):
        PartProgram.from_dict({"name": "x", "holes": [{"name": "A", "center": [0, 0], "diameter": 5}],
                               "dimensions": [{"name": "d", "kind": "volume", "refs": ["A"]}]})
    with pytest.raises(PartProgramError, match="no hole"):
        PartProgram.from_dict({"name": "x", "holes": [{"name": "A", "center": [0, 0], "diameter": 5}],
                               "dimensions": [{"name": "d", "kind": "diameter", "refs": ["Z"]}]})
    with pytest.raises(PartProgramError, match="needs an outer contour"):
        PartProgram.from_dict({"name": "x", "dimensions": [{"name": "d", "kind": "diameter", "refs": ["Z"]}]})
    with pytest.raises(PartProgramError, match="unknown field.*'tolerance'"):
        PartProgram.from_dict({"name": "x", "holes": [{"name": "A", "center": [0, 0], "diameter": 5}],
                               "tolerance": 0.1})
    with pytest.raises(PartProgramError, match="diameter"):
        PartProgram.from_dict({"name": "x", "holes": [{"name": "A", "center": [0, 0], "diameter": -1}]})
    with pytest.raises(ValueError):
        PartProgram.from_dict([1, 2])


def test_program_check_passes_a_good_part_and_reports_each_dimension(station):
    part = plate_part(3.0)
    img, truth = station.render_part(part, offset_mm=(2.0, -1.5), rotation_deg=4.0, seed=7)
    prog = PartProgram.from_dict(program_from_sim(part, tol=(-0.02, 0.02)))
    r = measure_part(img, camera=truth.camera(), plane=truth.plane(), thickness_mm=3.0, part=prog)
    d = r.to_dict()
    assert d["verdict"] == "pass", [x for x in d["dimensions"] if not x["pass"]]
    by = {x["name"]: x for x in d["dimensions"]}
    for name, nominal in truth.dimensions.items():
        assert by[name]["nominal"] == pytest.approx(nominal)
        assert abs(by[name]["value"] - nominal) < 0.01
        assert by[name]["pass"] is True and by[name]["state"] == "pass" and by[name]["u"] > 0
        assert by[name]["U"] == pytest.approx(2 * by[name]["u"], abs=2e-6)
    # the alignment maps the measurement onto the drawing: the inverse of the placement
    assert d["alignment"]["rotation_deg"] == pytest.approx(-4.0, abs=0.01)
    a = math.radians(4.0)
    Rp = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    assert np.allclose(d["alignment"]["translation_mm"], -Rp.T @ np.array([2.0, -1.5]), atol=0.01)
    assert d["profile"]["max_abs_mm"] < 0.05


def test_out_of_tolerance_fails_and_missing_feature_is_missing(station):
    part = plate_part(0.0)
    img, truth = station.render_part(part, seed=8)
    prog = program_from_sim(part, tol=(-0.02, 0.02))
    # nominal of L1 off by 0.1 mm -> fail; an extra nominal hole that is not there -> missing
    prog["dimensions"][0]["nominal"] = 44.1
    prog["holes"].append({"name": "X9", "type": "circle", "center": [0.0, 0.0], "diameter": 6.0})
    prog["dimensions"].append({"name": "dX9", "kind": "diameter", "refs": ["X9"]})
    r = measure_part(img, camera=truth.camera(), plane=truth.plane(), thickness_mm=0.0, part=PartProgram.from_dict(prog))
    d = r.to_dict()
    by = {x["name"]: x for x in d["dimensions"]}
    assert by["L1"]["pass"] is False and by["L1"]["state"] == "fail" and by["L1"]["status"] == "ok"
    # a feature that is not there is missing, never a failed value
    assert by["dX9"]["state"] == "missing" and by["dX9"]["value"] is None and by["dX9"]["pass"] is None
    # the other features are not affected by the missing one
    assert by["L2"]["state"] == "pass" and by["d1"]["state"] == "pass"
    assert d["alignment"]["missing"] == ["X9"]
    assert d["verdict"] == "fail"  # L1 is proven out of tolerance, whatever is missing


def test_missing_feature_alone_makes_the_result_incomplete(station):
    part = plate_part(0.0)
    img, truth = station.render_part(part, seed=8)
    prog = program_from_sim(part, tol=(-0.05, 0.05))
    prog["holes"].append({"name": "X9", "type": "circle", "center": [0.0, 0.0], "diameter": 6.0})
    prog["dimensions"].append({"name": "dX9", "kind": "diameter", "refs": ["X9"]})
    ev = measure_part(img, camera=truth.camera(), plane=truth.plane(), thickness_mm=0.0,
                      part=PartProgram.from_dict(prog)).to_dict()
    states = {x["name"]: x["state"] for x in ev["dimensions"]}
    assert states.pop("dX9") == "missing"
    assert len(states) == len(prog["dimensions"]) and set(states.values()) == {"pass"}, states
    assert ev["verdict"] == "incomplete"


def test_part_thicker_than_its_program_says(station):
    part = plate_part(5.0)
    img, truth = station.render_part(part, seed=9)
    prog = PartProgram.from_dict(program_from_sim(part, thickness_mm=3.0))
    # the laser (or the operator) says 5 mm: the geometry uses 5, the check flags the thickness
    r = measure_part(img, camera=truth.camera(), plane=truth.plane(), thickness_mm=5.0, part=prog)
    by = {x.name: x for x in r.dimensions}
    assert by["thickness"].passed is False and by["thickness"].nominal == 3.0
    assert abs(by["L1"].value - truth.dimensions["L1"]) < 0.01
    assert r.verdict == "fail" and any("thick" in w for w in r.warnings)
    # trusting the program's 3 mm instead puts the upper face at the wrong height:
    # lengths come out (H - 3) / (H - 5) too long, which the check catches
    r3 = measure_part(img, camera=truth.camera(), plane=truth.plane(), part=prog)
    assert r3.thickness_mm == 3.0
    # ... and the wall crescents in the image tell that the part is about 5 mm thick
    assert r3.thickness_check is not None and not r3.thickness_check["consistent"]
    assert r3.thickness_check["estimated_mm"] == pytest.approx(5.0, abs=0.3)
    assert any("walls seen in the image" in w for w in r3.warnings)
    assert r.thickness_check["consistent"]
    b3 = {x.name: x for x in r3.dimensions}
    H = truth.camera_height_mm
    assert b3["L5"].value / by["L5"].value == pytest.approx((H - 3) / (H - 5), rel=3e-4)


def test_symmetric_outline_with_one_hole_is_aligned_by_the_hole(station):
    """A 180°-symmetric outline fits the drawing either way round; the single round
    hole decides (alignment by the outer profile, tie broken by matched holes)."""
    from sheetgauge.sim import small_part

    part = small_part(0.0)
    img, truth = station.render_part(part, rotation_deg=180.0, offset_mm=(1.0, 2.0), seed=12)
    prog = PartProgram.from_dict(program_from_sim(part))
    r = measure_part(img, camera=truth.camera(), plane=truth.plane(), thickness_mm=0.0, part=prog)
    d = r.to_dict()
    assert d["alignment"]["method"].startswith("profile")
    assert abs(abs(d["alignment"]["rotation_deg"]) - 180.0) < 0.05
    assert d["alignment"]["missing"] == []
    assert d["verdict"] == "pass", [x for x in d["dimensions"] if not x["pass"]]


def _drawing_dxf(hole_xy, slot_xy) -> bytes:
    """A 60 x 40 mm plate drawing (y up), r5 corners, a 12 mm hole and a 20 x 8 slot."""
    import ezdxf

    doc = ezdxf.new()
    msp = doc.modelspace()
    b = math.tan(math.radians(90) / 4)
    msp.add_lwpolyline(
        [(-25, -20, 0, 0, 0), (25, -20, 0, 0, b), (30, -15, 0, 0, 0), (30, 15, 0, 0, b), (25, 20, 0, 0, 0),
         (-25, 20, 0, 0, b), (-30, 15, 0, 0, 0), (-30, -15, 0, 0, b)],
        format="xyseb", close=True,
    )
    msp.add_circle(hole_xy, 6)
    sx, sy = slot_xy
    msp.add_lwpolyline([(sx - 6, sy - 4, 0, 0, 0), (sx + 6, sy - 4, 0, 0, 1), (sx + 6, sy + 4, 0, 0, 0),
                        (sx - 6, sy + 4, 0, 0, 1)], format="xyseb", close=True)
    s = io.StringIO()
    doc.write(s)
    return s.getvalue().encode()


@pytest.mark.parametrize("face", ["up", "down"])
def test_drawing_is_matched_face_up_and_face_down(station, face):
    """A y-up drawing and a part on the backlight seen by a camera whose plane frame has
    z away from it (y down in the image): lying face up, the part is the drawing's mirror
    image in the plane frame; turned over, it is not. With its one round hole off the
    outline's symmetry axes, the hole is found either way (it was reported missing face
    up: alignment tried rotations only), and the slot tells the face."""
    from sheetgauge.sim import CircleHole, Part, SlotHole, rounded_polygon

    prog = part_from_dxf(_drawing_dxf((-12.0, 6.0), (13.0, -5.0)))
    s = -1.0 if face == "up" else 1.0  # drawing y -> plane y
    outer = rounded_polygon([(-30, -20), (30, -20), (30, 20), (-30, 20)], 5.0)
    holes = (CircleHole("A", (-12.0, 6.0 * s), 12.0), SlotHole("S1", (13.0, -5.0 * s), 20.0, 8.0, 0.0))
    part = Part("p", outer, holes, 0.0, {}, ())
    assert station.plane.up_sign < 0
    for off, rot, seed in [((0.0, 0.0), 0.0, 3), ((1.5, -1.0), 2.0, 4)]:
        img, truth = station.render_part(part, offset_mm=off, rotation_deg=rot, seed=seed)
        d = measure_part(img, camera=truth.camera(), plane=truth.plane(), thickness_mm=0.0, part=prog).to_dict()
        al = d["alignment"]
        assert al["missing"] == [] and "H1" in al["matched"], al
        assert al["face"] == face and al["mirrored"] is (face == "up"), al
        by = {x["name"]: x for x in d["dimensions"]}
        assert abs(by["H1.diameter"]["value"] - 12.0) < 0.02
        assert d["verdict"] == "pass", [x for x in d["dimensions"] if not x["pass"]]


def _slot_plate():
    """A 70 x 50 mm plate with r 6 corners, a 10 mm hole H1 and a 24 x 8 mm slot S1."""
    from sheetgauge.sim import CircleHole, Part, rounded_polygon
    from sheetgauge.sim.geometry import Arc, Line, SlotHole

    outer = rounded_polygon([(-35, -25), (35, -25), (35, 25), (-35, 25)], 6.0)
    lines = {}
    for i, p in enumerate(outer.primitives):
        if isinstance(p, Line) and abs(p.p0[0] + 35) < 1e-9 and abs(p.p1[0] + 35) < 1e-9:
            lines["l1"] = i
    holes = (CircleHole("H1", (-18.0, -8.0), 10.0), SlotHole("S1", (12.0, 8.0), 24.0, 8.0, 0.0))
    part = Part("slot plate", outer, holes, 0.0, lines, ())
    prog = program_from_sim(part, tol=(-0.05, 0.05))
    arc_i = next(i for i, p in enumerate(outer.primitives) if isinstance(p, Arc))
    prog["arcs"] = {"r1": arc_i}
    prog["dimensions"] = [
        {"name": "w", "kind": "slot_width", "refs": ["S1"]},
        {"name": "len", "kind": "slot_length", "refs": ["S1"]},
        {"name": "w_bad", "kind": "slot_width", "refs": ["S1"], "nominal": 8.3},
        {"name": "r", "kind": "arc_radius", "refs": ["r1"]},
        {"name": "prof_l1", "kind": "line_profile", "refs": ["l1"], "tol_upper": 0.1},
        {"name": "prof_r1", "kind": "line_profile", "refs": ["r1"], "tol_upper": 0.1},
        {"name": "d_ls", "kind": "diameter", "refs": ["H1"]},
        {"name": "d_mcc", "kind": "diameter", "refs": ["H1"], "fit": "mcc"},
        {"name": "d_mic", "kind": "diameter", "refs": ["H1"], "fit": "mic"},
    ]
    return part, prog


def test_slot_arc_line_profile_and_circle_fits_through_the_program(station):
    part, raw = _slot_plate()
    prog = PartProgram.from_dict(raw)
    assert PartProgram.from_dict(prog.to_dict()).to_dict() == prog.to_dict()  # round trip, arcs and fit kept
    assert {d.name: d.nominal for d in prog.dimensions}["len"] == pytest.approx(24.0)
    img, truth = station.render_part(part, seed=4)
    d = measure_part(img, camera=truth.camera(), plane=truth.plane(), thickness_mm=0.0, part=prog).to_dict()
    by = {x["name"]: x for x in d["dimensions"]}
    assert by["w"]["value"] == pytest.approx(8.0, abs=0.03) and by["w"]["state"] == "pass", by["w"]
    assert by["len"]["value"] == pytest.approx(24.0, abs=0.03) and by["len"]["state"] == "pass", by["len"]
    assert by["w_bad"]["state"] == "fail"
    assert by["r"]["value"] == pytest.approx(6.0, abs=0.05) and by["r"]["u"] > 0, by["r"]
    for n in ("prof_l1", "prof_r1"):
        p = by[n]
        # a zone: 2 max|deviation| of the edge points along the element, one-sided
        assert p["tol_lower"] is None and 0 < p["value"] < 0.05 and p["state"] == "pass", p
        assert p["value"] == pytest.approx(2 * max(abs(p["max_mm"]), abs(p["min_mm"])), abs=1e-6)
        assert p["n_points"] > 20
    ls, mcc, mic = (by[n]["value"] for n in ("d_ls", "d_mcc", "d_mic"))
    assert all(abs(v - 10.0) < 0.04 for v in (ls, mcc, mic))
    # a round hole: its minimax diameters, less their filtered noise's bias (the raw
    # ones read mic < ls < mcc by construction), agree with the least-squares one
    assert abs(mcc - ls) < 3 * by["d_mcc"]["u"] and abs(mic - ls) < 3 * by["d_mic"]["u"]
    assert by["d_mcc"]["fit"] == "mcc" and "fit" not in by["d_ls"]
    assert all(by[n]["u"] > 0 for n in by)


def test_new_dimension_kinds_are_checked_when_the_program_is_read():
    _, raw = _slot_plate()
    for bad, match in (({"kind": "slot_width", "refs": ["H1"]}, "not a slot"),
                       ({"kind": "arc_radius", "refs": ["l1"]}, "no named arc"),
                       ({"kind": "line_profile", "refs": ["nope"]}, "no named line or arc"),
                       ({"kind": "diameter", "refs": ["H1"], "fit": "gauss"}, "fit must be one of"),
                       ({"kind": "slot_length", "refs": ["S1"], "fit": "mcc"}, "circle fit applies")):
        r = dict(raw, dimensions=[{"name": "x", **bad}])
        with pytest.raises(PartProgramError, match=match):
            PartProgram.from_dict(r)
    with pytest.raises(PartProgramError, match="not an arc"):
        PartProgram.from_dict(dict(raw, arcs={"r1": raw["lines"]["l1"]}))


def test_profiles_are_referred_to_20_c_with_the_thermal_factor(station):
    """The profiles compare the points scaled by the thermal factor about their centroid:
    a perfect 70 x 50 plate read with a factor of 1.001 is 0.07 mm too long, its short
    ends 0.035 mm outside the drawing; the record states the factor. (The factor stands
    in for a warm part: the simulated part is at 20 °C.)"""
    from sheetgauge.core.dimensions import UncertaintyModel
    from sheetgauge.core.pipeline import MeasureOptions

    part, raw = _slot_plate()
    prog = PartProgram.from_dict(raw)
    img, truth = station.render_part(part, seed=4)
    out = {}
    for f in (1.0, 1.001):
        opt = MeasureOptions(uncertainty=UncertaintyModel(scale_factor=f))
        out[f] = measure_part(img, camera=truth.camera(), plane=truth.plane(), thickness_mm=0.0, part=prog,
                              options=opt).to_dict()
    p0, p1 = out[1.0]["profile"], out[1.001]["profile"]
    assert p0["scale_factor"] == 1.0 and p1["scale_factor"] == 1.001
    # the outline's points lie 25 to 43 mm from the centroid (the corners' arcs farthest):
    # 0.025 to 0.043 mm outside, on top of the edge's own deviations
    assert p0["max_abs_mm"] < 0.025 and 0.035 < p1["max_abs_mm"] < 0.043 + p0["max_abs_mm"]
    by0, by1 = ({d["name"]: d for d in o["dimensions"]} for o in out.values())
    # l1 (a short end, 35 mm from the centre) moves out by 0.035 mm as a whole: the zone
    # of its profile barely changes, its deviations shift
    assert by1["prof_l1"]["scale_factor"] == 1.001 and "scale_factor" not in by0["prof_l1"]
    shift = 0.5 * (by1["prof_l1"]["max_mm"] + by1["prof_l1"]["min_mm"]) - 0.5 * (by0["prof_l1"]["max_mm"] + by0["prof_l1"]["min_mm"])
    assert abs(shift) == pytest.approx(0.035, abs=0.008)
    assert by1["w"]["value"] == pytest.approx(by0["w"]["value"] * 1.001, abs=1e-6)
    assert by1["r"]["value"] == pytest.approx(by0["r"]["value"] * 1.001, abs=1e-6)


def _circle(center, diameter):
    from sheetgauge.core.fitting import CircleFit

    return CircleFit(np.asarray(center, float), 0.5 * diameter, 0.001, 0.003, np.full(2, 1e-4), 1e-4, 100,
                     np.ones(100, bool), np.eye(3) * 1e-8)


@pytest.mark.parametrize("mirrored", [False, True])
def test_several_hundred_hole_plate_is_aligned_with_every_hole_matched(mirrored):
    """A 24 x 18 perforated plate with two holes left out at one corner (430 holes; a
    regular grid: every inner hole looks like every other, only the pattern's edges tell
    them apart), measured turned by 37°, shifted, with centre noise, 3 holes not found
    and 2 dust specks of a hole's size beside the pattern: every found hole is matched to
    its own program hole, the 3 are reported missing (the alignment is k-d tree RANSAC +
    least squares: it used to be quartic in the holes and never finished on 400)."""
    import time

    from sheetgauge.core.dimensions import UncertaintyModel
    from sheetgauge.core.parts import evaluate_part
    from sheetgauge.sim.geometry import perforated_plate

    part = perforated_plate(2.0, rows=18, cols=24, pitch_mm=12.0, hole_mm=6.0, margin_mm=8.0)
    d = program_from_sim(part)
    d["holes"] = [h for h in d["holes"] if h["name"] not in ("P0_0", "P0_1")]
    d["dimensions"] = [{"name": "DX", "kind": "center_distance", "refs": ["P1_0", "P1_23"]},
                       {"name": "DY", "kind": "center_distance", "refs": ["P1_0", "P17_0"]},
                       {"name": "dQ", "kind": "diameter", "refs": ["P9_13"]}]
    prog = PartProgram.from_dict(d)
    holes = {h["name"]: np.asarray(h["center"], float) for h in d["holes"]}
    rng = np.random.default_rng(4)
    a = math.radians(37.0)
    R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    F = np.diag([1.0, -1.0]) if mirrored else np.eye(2)
    lost = {"P0_2", "P9_13", "P17_23"}  # beside the left-out pair, an inner hole, the far corner
    circles, truth = [], {}
    for name, c0 in holes.items():
        if name in lost:
            continue
        c = F @ (R @ c0 + (41.0, -17.5)) + rng.normal(0, 0.005, 2)
        truth[f"c{len(circles)}"] = name
        circles.append((f"c{len(circles)}", _circle(c, 6.0 + rng.normal(0, 0.003))))
    for k, xy in enumerate(((400.0, 10.0), (-300.0, 50.0))):  # specks outside the plate
        circles.append((f"dust{k}", _circle(xy, 6.0)))
    order = rng.permutation(len(circles))
    circles = [circles[i] for i in order]
    t0 = time.perf_counter()
    ev = evaluate_part(prog, circles, [], None, model=UncertaintyModel(), thickness_mm=2.0,
                       up_sign=-1.0 if mirrored else 1.0)
    took = time.perf_counter() - t0
    al = ev.alignment
    assert al["method"] == "holes"
    assert al["mirrored"] is mirrored
    assert sorted(al["missing"]) == sorted(lost)
    assert len(al["matched"]) == len(holes) - len(lost) == 427
    assert all(truth[cid] == name for name, cid in al["matched"].items()), "a hole matched to another's name"
    assert abs(al["rotation_deg"] + 37.0) < 0.01  # measurement -> drawing: the turn undone
    dims = {x.name: x for x in ev.dimensions}
    assert abs(dims["DX"].value - 23 * 12.0) < 0.01 and abs(dims["DY"].value - 16 * 12.0) < 0.01
    assert dims["dQ"].status == "missing"
    print(f"aligned in {took * 1e3:.0f} ms")
