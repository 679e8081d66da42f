"""measure_part end to end on small simulated images, against the simulator's truth."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from measure_synth import near_station, plate_part  # noqa: E402

from sheetgauge.core.camera import backproject_to_plane  # noqa: E402
from sheetgauge.core.pipeline import MeasurementError, NoPartError, measure_part  # noqa: E402

API_TOP = {"units", "thickness_mm", "thickness_source", "image_size", "features", "contours", "dimensions", "verdict", "timings_ms"}


@pytest.fixture(scope="module")
def station():
    return near_station()


@pytest.fixture(scope="module")
def thick(station):
    img, truth = station.render_part(plate_part(5.0), seed=3)
    return img, truth


def _match(circles, truth):
    tc = {c.name: c for c in truth.circles}
    out = {}
    for c in circles:
        b = min(tc.values(), key=lambda t: np.hypot(*(np.array(t.center_mm) - c["center"])))
        out[b.name] = c
    return out


def test_pixel_mode_fields_are_api_v1(station):
    img, truth = station.render_part(plate_part(0.0), seed=1)
    d = measure_part(img, thickness_source="none").to_dict()
    assert API_TOP <= set(d)
    assert d["units"] == "px" and d["image_size"] == [640, 480] and d["verdict"] is None
    assert {"circles", "arcs", "lines"} <= set(d["features"]) <= {"circles", "arcs", "lines", "slots", "rects"}
    c = d["features"]["circles"][0]
    assert {"id", "contour_id", "center", "diameter", "center_px", "roundness", "n_points"} <= set(c)
    ln = d["features"]["lines"][0]
    assert {"id", "p1", "p2", "straightness", "n_points"} <= set(ln)
    a = d["features"]["arcs"][0]
    assert {"start_angle", "end_angle", "center", "diameter"} <= set(a)
    for ct in d["contours"]:
        assert {"id", "kind", "upper", "upper_px"} <= set(ct) and ct["kind"] in ("outer", "hole")
    for dim in d["dimensions"]:
        assert {"name", "value", "nominal", "tol_lower", "tol_upper", "pass"} <= set(dim)
        assert dim["nominal"] is None and dim["pass"] is None
    assert {"contours", "upper_edge", "features", "dimensions", "total"} <= set(d["timings_ms"])
    # 4 holes, 4 straight edges, 4 corner arcs
    assert len(d["features"]["circles"]) == 4 and len(d["features"]["lines"]) == 4 and len(d["features"]["arcs"]) == 4
    # in px the hole centre is where the truth ellipse centre projects (thin part)
    m = {}
    for c in d["features"]["circles"]:
        b = min(truth.circles, key=lambda t: np.hypot(*(np.array(t.center_top_px) - c["center_px"])))
        m[b.name] = np.hypot(*(np.array(b.center_top_px) - c["center_px"]))
    assert max(m.values()) < 0.02  # px


def test_thin_part_mm_dimensions_match_truth(station):
    img, truth = station.render_part(plate_part(0.0), seed=2)
    r = measure_part(img, camera=truth.camera(), plane=truth.plane(), thickness_mm=0.0)
    m = _match(r.circles, truth)
    tc = {c.name: c for c in truth.circles}
    for name, c in m.items():
        assert np.hypot(*(np.array(c["center"]) - tc[name].center_mm)) < 0.005
        assert abs(c["diameter"] - tc[name].diameter_mm) < 0.008
    l5 = [d for d in r.dimensions if d.kind == "line_distance" and abs(d.value - 70) < 1]
    assert len(l5) >= 1 and abs(l5[0].value - 70.0) < 0.01
    # every automatic dimension has a standard uncertainty: above the edge fit's alone
    # (calibration and wall terms add to it) and far below the tolerances it decides
    us = [(d.name, d.uncertainty, d.u_fit) for d in r.dimensions if d.kind != "extent"]
    assert us and all(u is not None and uf is not None and uf <= u < 0.01 for _, u, uf in us), us


def test_thick_part_hole_uses_far_wall_upper_edge(thick):
    """T = 5 mm, holes off the nadir: the threshold contour follows the lower edge on
    each hole's far side; the per-point method takes the upper edge there (and reports
    the lower edge where seen), so centres and diameters are right at z = T."""
    img, truth = thick
    cam, plane = truth.camera(), truth.plane()
    r = measure_part(img, camera=cam, plane=plane, thickness_mm=5.0)
    m = _match(r.circles, truth)
    assert set(m) == {"H1", "H2", "H3", "H4"}
    tc = {c.name: c for c in truth.circles}
    for name, c in m.items():
        assert np.hypot(*(np.array(c["center"]) - tc[name].center_mm)) < 0.006, name
        assert abs(c["diameter"] - tc[name].diameter_mm) < 0.01, name
    # the wall is visible on the far side only: lower-edge points exist and lie on the
    # side of the hole away from the nadir
    nadir = plane.nadir_plane_xy()
    d = r.to_dict()
    for c in d["features"]["circles"]:
        ct = d["contours"][c["contour_id"]]
        assert "lower_px" in ct
        low_xy = backproject_to_plane(cam, plane, np.array(ct["lower_px"]), 0.0)
        away = (low_xy - c["center"]) @ (np.array(c["center"]) - nadir)
        # (the crescent tapers to nothing at the two tangency points: the points there,
        # within a few degrees of them, count either way)
        assert np.mean(away > 0) > 0.85
    # (the distance-mean baseline misses by far more: tests/reference/test_distance_mean.py)


def test_thickness_correction_off_inflates_lengths(thick):
    img, truth = thick
    on = measure_part(img, camera=truth.camera(), plane=truth.plane(), thickness_mm=5.0)
    off = measure_part(img, camera=truth.camera(), plane=truth.plane(), thickness_mm=5.0, options={"thickness_correction": False})
    a = max(d.value for d in on.dimensions if d.kind == "center_distance")
    b = max(d.value for d in off.dimensions if d.kind == "center_distance")
    H = truth.camera_height_mm
    # the upper face is T closer to the camera: lengths read H / (H - T) too long
    assert b / a == pytest.approx(H / (H - 5.0), rel=2e-4)


def test_no_part_in_image_is_a_clear_error(station):
    img, _ = station.render_part(plate_part(0.0).placed((500.0, 0.0)), seed=1)  # off the field
    with pytest.raises(NoPartError, match="no part"):
        measure_part(img)
    with pytest.raises(NoPartError):
        measure_part(np.full((100, 120), 200, np.uint8))
    with pytest.raises(MeasurementError):
        measure_part(np.zeros((5, 5), np.uint8))


def test_calibration_size_mismatch_is_rejected(station):
    img, truth = station.render_part(plate_part(0.0), seed=1)
    with pytest.raises(MeasurementError, match="calibration"):
        measure_part(img[:400], camera=truth.camera(), plane=truth.plane())


def test_part_touching_the_border_keeps_its_visible_edges(station):
    # shift the plate so its right part leaves the field
    img, truth = station.render_part(plate_part(0.0), offset_mm=(30.0, 0.0), seed=4)
    r = measure_part(img, camera=truth.camera(), plane=truth.plane(), thickness_mm=0.0)
    assert any("border" in w for w in r.warnings)
    outer = [c for c in r.to_dict()["contours"] if c["kind"] == "outer"][0]
    assert outer["touches_border"]
    # the left edge l1 is still measured straight and in place (x = -35 + 30)
    left = [ln for ln in r.lines if abs(ln["p1"][0] + 5.0) < 0.5 and abs(ln["p2"][0] + 5.0) < 0.5]
    assert left and abs(np.mean([left[0]["p1"][0], left[0]["p2"][0]]) + 5.0) < 0.01
    # no line is fitted along the image border
    w = truth.image_size[0]
    for ln in r.lines:
        px = [ln["p1"], ln["p2"]]
        assert all(abs(p[0]) < 60 for p in px)
    assert len(r.circles) >= 2


def test_part_without_holes(station):
    img, truth = station.render_part(plate_part(0.0, holes=False), seed=5)
    r = measure_part(img, camera=truth.camera(), plane=truth.plane(), thickness_mm=0.0)
    assert r.circles == []
    ext = {d.name: d.value for d in r.dimensions if d.kind == "extent"}
    assert ext["overall_length"] == pytest.approx(70.0, abs=0.02)
    assert ext["overall_width"] == pytest.approx(50.0, abs=0.02)


def test_contours_are_thinned(station):
    img, truth = station.render_part(plate_part(0.0), seed=1)
    d = measure_part(img, options={"max_contour_points": 100}).to_dict()
    assert all(len(c["upper"]) <= 100 and len(c["upper_px"]) <= 100 for c in d["contours"])


def test_bad_options_are_rejected(station):
    img, _ = station.render_part(plate_part(0.0), seed=1)
    with pytest.raises(MeasurementError, match="method"):
        measure_part(img, options={"method": "magic"})
    with pytest.raises(MeasurementError, match="unknown"):
        measure_part(img, options={"nope": 1})


@pytest.mark.slow
def test_full_size_paper_part_5mm_meets_the_goal():
    """Paper 000's experiment at full size (3296 x 2472, 5 mm): L1-L5 within 0.01 mm."""
    from measure_synth import program_from_sim

    from sheetgauge.core.parts import PartProgram
    from sheetgauge.sim import SimStation, paper_part

    part = paper_part(5.0)
    img, truth = SimStation.default().render_part(part, offset_mm=(3.0, -2.0), rotation_deg=0.5, seed=21)
    prog = PartProgram.from_dict(program_from_sim(part))
    r = measure_part(img, camera=truth.camera(), plane=truth.plane(), thickness_mm=5.0, part=prog)
    by = {d.name: d for d in r.dimensions}
    for n in ("L1", "L2", "L3", "L4", "L5"):
        assert abs(by[n].value - truth.dimensions[n]) < 0.01, n
    for n in ("dA", "dC", "dF", "dO"):
        assert abs(by[n].value - truth.dimensions[n]) < 0.015, n
    assert r.verdict == "pass"


def test_reported_uncertainty_covers_the_errors(thick):
    """Each hole diameter and centre distance lies within 3 standard uncertainties (+1 µm)
    of the truth (edge noise and wall-grey terms; no calibration error here)."""
    img, truth = thick
    r = measure_part(img, camera=truth.camera(), plane=truth.plane(), thickness_mm=5.0)
    m = {c["id"]: c for c in r.circles}
    name_of = {cid: n for n, c in _match(r.circles, truth).items() for cid in [c["id"]]}
    tc = {c.name: c for c in truth.circles}
    checked = 0
    for d in r.dimensions:
        if d.kind == "diameter":
            t = tc[name_of[d.features[0]]].diameter_mm
        elif d.kind == "center_distance":
            a, b = (np.array(tc[name_of[f]].center_mm) for f in d.features)
            t = float(np.hypot(*(a - b)))
        else:
            continue
        assert d.uncertainty > 0
        assert abs(d.value - t) <= 3 * d.uncertainty + 0.001, (d.name, d.value - t, d.uncertainty)
        checked += 1
    assert checked == 4 + 6 and len(m) == 4
