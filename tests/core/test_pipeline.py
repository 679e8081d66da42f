"""The stages of core.pipeline, one by one, on a small simulated thick plate (T = 5 mm,
640 x 480, walls seen as crescents of a few px), and the results pinned so that a
speed-up cannot change them."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from measure_synth import near_station, plate_part, program_from_sim  # noqa: E402

from sheetgauge.core.parts import PartProgram  # noqa: E402
from sheetgauge.core.pipeline import (  # noqa: E402
    Geometry,
    MeasureOptions,
    _prepare,
    edge_points,
    measure_part,
    part_features,
    plane_points,
    upper_edges,
)
from sheetgauge.core.regions import find_parts  # noqa: E402

T_MM = 5.0

# measured by the code before the speed work (commit 9793b9b) on this very image: a
# faster pipeline must give the same numbers (to 1e-6 mm; the record rounds to 1e-6)
PINNED_DIAMETERS = (9.999623, 9.999551, 9.999956, 8.001077)
PINNED_CENTRES = ((-22.000527, -11.999752), (22.000186, -11.999957), (-21.999753, 12.000094), (22.000025, 12.000602))
PINNED_DIMS = {"L1": 44.000713, "L2": 23.999847, "d1": 9.999623, "L5": 69.999797, "outer_profile": 0.010571}
PIN_TOL = 1.01e-6


@pytest.fixture(scope="module")
def scene():
    part = plate_part(T_MM)
    img, truth = near_station().render_part(part, seed=3)
    return img, truth, part


@pytest.fixture(scope="module")
def stages(scene):
    """Every stage run by hand, as measure_part runs them."""
    img, truth, _ = scene
    cam, plane = truth.camera(), truth.plane()
    opt = MeasureOptions()
    geo = Geometry(cam, plane, T_MM, T_MM)
    g, levels = _prepare(img, cam, opt, [])
    cs = find_parts(g, levels, min_part_area_px=opt.min_part_area_px, min_hole_area_px=opt.min_hole_area_px)
    pts = edge_points(g, cs, geo, opt)
    ue = upper_edges(g, pts, geo, levels, opt)
    pp = plane_points(pts, ue, geo, (g.shape[1], g.shape[0]))
    return dict(g=g, levels=levels, cs=cs, pts=pts, ue=ue, pp=pp, geo=geo, opt=opt)


def test_edge_points_are_the_contours_in_order_with_unit_normals_into_the_part(stages):
    pts, cs, g = stages["pts"], stages["cs"], stages["g"]
    assert len(cs.points) == 5  # the outline and four holes
    assert np.all(np.diff(pts.label) >= 0)  # concatenated in contour order
    for i, P in enumerate(cs.points):
        sl = pts.span(i)
        assert sl.stop - sl.start == len(P)  # short contours keep every boundary pixel
        np.testing.assert_array_equal(pts.q[sl], np.asarray(P, dtype=np.float64))
    np.testing.assert_allclose(np.hypot(*pts.m.T), 1.0, atol=1e-9)
    np.testing.assert_allclose(np.einsum("ij,ij->i", pts.m, pts.t), 0.0, atol=1e-9)
    # 2 px along the normal is darker (the material) than 2 px against it
    inner = g[np.rint(pts.q[:, 1] + 2 * pts.m[:, 1]).astype(int), np.rint(pts.q[:, 0] + 2 * pts.m[:, 0]).astype(int)]
    outer = g[np.rint(pts.q[:, 1] - 2 * pts.m[:, 1]).astype(int), np.rint(pts.q[:, 0] - 2 * pts.m[:, 0]).astype(int)]
    assert np.mean(inner.astype(int) < outer.astype(int)) > 0.98
    assert not pts.border.any()
    assert pts.xy0.shape == pts.q.shape and np.isfinite(pts.xy0).all()


def test_upper_edges_see_the_far_walls_of_the_holes_and_hide_the_near_ones(stages):
    pts, ue, cs = stages["pts"], stages["ue"], stages["cs"]
    assert ue.ok.mean() > 0.95
    for i, kind in enumerate(cs.kinds):
        sl = pts.span(i)
        vis = ue.visible[sl]
        if kind == "hole":
            # the camera looks into every hole from the side of the nadir: part of the
            # wall faces it, part is hidden
            assert 0.2 < vis.mean() < 0.8
    # where the wall is seen, the upper edge lies inside the material from the lower one
    v = ue.visible & ue.ok
    d = np.einsum("ij,ij->i", ue.upper_px[v] - ue.lower_px[v], pts.m[v])
    np.testing.assert_allclose(d, ue.delta[v], atol=1e-9)
    assert np.all(np.isnan(ue.lower_px[~ue.visible]))
    assert 0.5 < float(np.median(ue.sigma)) < 1.3  # the simulator blurs by 0.85 px


def test_plane_points_put_every_hole_point_on_its_circle(stages, scene):
    _, truth, _ = scene
    pts, pp, cs = stages["pts"], stages["pp"], stages["cs"]
    assert 0.1 < pp.scale < 0.2  # mm per px (0.15 at the station's centre)
    tc = list(truth.circles)
    holes = [i for i, k in enumerate(cs.kinds) if k == "hole"]
    assert len(holes) == len(tc) == 4
    for i in holes:
        sl = pts.span(i)
        xy = pp.xy[sl][pp.ok[sl]]
        c = min(tc, key=lambda t: np.hypot(*(np.array(t.center_mm) - xy.mean(axis=0))))
        r = np.hypot(*(xy - np.array(c.center_mm)).T)
        assert abs(np.median(r) - c.diameter_mm / 2) < 0.01
        assert np.percentile(np.abs(r - c.diameter_mm / 2), 95) < 0.03


def test_part_features_find_four_circles_four_lines_four_corner_arcs(stages):
    s = stages
    (region,) = s["cs"].parts
    pf = part_features(region, s["cs"], s["pts"], s["ue"], s["pp"], s["geo"], s["opt"])
    assert len(pf.circles) == 4 and len(pf.lines) == 4 and len(pf.arcs) == 4
    assert {c["kind"] for c in pf.circles} == {"hole"}
    assert len(pf.circle_fits) == 4 and set(pf.rims) == {c["id"] for c in pf.circles}
    assert set(pf.height_sens) == set(pf.wall_sens) == set(pf.rims)
    assert pf.outer_xy is not None and len(pf.outer_xy) > 500


def test_measure_part_results_are_pinned(scene):
    img, truth, part = scene
    prog = PartProgram.from_dict(program_from_sim(part))
    r = measure_part(img, camera=truth.camera(), plane=truth.plane(), thickness_mm=T_MM, part=prog)
    assert len(r.circles) == len(PINNED_DIAMETERS)
    for c, d, ctr in zip(r.circles, PINNED_DIAMETERS, PINNED_CENTRES):
        assert abs(c["diameter"] - d) <= PIN_TOL
        np.testing.assert_allclose(c["center"], ctr, atol=PIN_TOL, rtol=0)
    dims = {d.name: d.value for d in r.dimensions}
    assert set(dims) == set(PINNED_DIMS)
    for k, v in PINNED_DIMS.items():
        assert abs(dims[k] - v) <= PIN_TOL, k
    # and the pins are right, not only the same: within 2 µm of the truth
    for k, v in truth.dimensions.items():
        assert abs(dims[k] - v) < 0.002, k
    assert len(r.lines) == 4 and len(r.arcs) == 4


def test_upper_edges_in_row_chunks_on_threads_equal_one_batch(stages, monkeypatch):
    """The edge fits run in row chunks on one thread per core: bit for bit the result
    of a single batch (every profile is its own fit)."""
    from sheetgauge.core import upper_edge as ue_mod

    s = stages
    n = len(s["pts"].q)
    monkeypatch.setattr(ue_mod, "_cores", lambda: 2)
    monkeypatch.setattr(ue_mod, "PARALLEL_MIN_ROWS", 10**9)
    one = upper_edges(s["g"], s["pts"], s["geo"], s["levels"], s["opt"])
    monkeypatch.setattr(ue_mod, "PARALLEL_MIN_ROWS", 100)
    monkeypatch.setattr(ue_mod, "CHUNK_ROWS", 300)
    assert len(ue_mod._row_chunks(n)) >= 4  # the points are split several ways
    many = upper_edges(s["g"], s["pts"], s["geo"], s["levels"], s["opt"])
    for name in ("upper_px", "lower_px", "visible", "delta", "sigma", "ok"):
        np.testing.assert_array_equal(getattr(one, name), getattr(many, name), err_msg=name)
    assert one.wall_share == many.wall_share and one.thickness_check == many.thickness_check
