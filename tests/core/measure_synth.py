"""Helpers for the measurement tests and benchmark: a small simulated station whose
thick parts show crescents of a few px in 640x480 images, a test plate, and a part
program (``core.parts`` JSON) built from a ``sheetgauge.sim`` part.

(A first, point-sampled renderer lived here; it aliased straight edges by up to 1/8 px
and was replaced by the simulator's exact-coverage rasteriser.)
"""

from __future__ import annotations

from sheetgauge.core.camera import CameraModel


def program_from_sim(part, *, tol=(-0.05, 0.05), thickness_mm=None, profile_tol=0.2):
    """A core.parts.PartProgram dict from a sheetgauge.sim Part (its named dimensions,
    lines and holes; slots become profile holes)."""
    import math

    from sheetgauge.sim.geometry import Arc, CircleHole, Line

    def ent(p):
        if isinstance(p, Line):
            return {"type": "line", "start": list(p.p0), "end": list(p.p1)}
        assert isinstance(p, Arc)
        a0 = math.degrees(p.start_rad)
        a1 = math.degrees(p.start_rad + p.sweep_rad)
        return {"type": "arc", "center": list(p.center), "radius": p.radius, "start_angle": a0, "end_angle": a1,
                "ccw": p.sweep_rad > 0}

    holes = []
    for h in part.holes:
        if isinstance(h, CircleHole):
            holes.append({"name": h.name, "type": "circle", "center": list(h.center_mm), "diameter": h.diameter_mm})
        else:
            holes.append({"name": h.name, "type": "profile", "entities": [ent(p) for p in h.contour().primitives]})
    dims = [{"name": d.name, "kind": d.kind, "refs": list(d.refs), "tol_lower": tol[0], "tol_upper": tol[1]} for d in part.dimensions]
    return {
        "name": part.name,
        "thickness_mm": part.thickness_mm if thickness_mm is None else thickness_mm,
        "default_tolerance": {"lower": tol[0], "upper": tol[1]},
        "profile_tolerance_mm": profile_tol,
        "outer": [ent(p) for p in part.outer.primitives],
        "holes": holes,
        "lines": dict(part.lines),
        "dimensions": dims,
    }


def near_station(height_mm=300.0, mm_per_px=0.15, size=(640, 480), noise=True):
    """A small simulated station with a low camera, so that a thick part's walls show
    crescents of a few px in a 640x480 image (the default station's geometry scaled
    down: same lens ratios, mild distortion, slight tilt)."""
    import dataclasses

    from sheetgauge.sim import Sensor, SimStation
    from sheetgauge.sim.station import default_plane

    f_px = height_mm / mm_per_px
    cam = CameraModel.from_focal(f_px * 0.0055, 0.0055, size, (-0.02, 0.0, 0.0, 0.0, 0.0), ((size[0] - 1) / 2 + 3.5, (size[1] - 1) / 2 - 2.0))
    plane = default_plane(height_mm, (0.004, -0.003, 0.01))
    st = SimStation(camera=cam, plane=plane)
    sensor = Sensor(bits=8, blur_sigma_px=0.85, read_noise_dn=0.8 if noise else 0.0, full_well_e=12000.0 if noise else None)
    return dataclasses.replace(st, sensor=sensor)


def plate_part(thickness_mm=0.0, holes=True):
    """A 70 x 50 mm plate with r 4 rounded corners and four 10 mm holes at (±22, ±12),
    named H1..H4; l1/l2 its left/right edges; dimensions L1 = |H1 H2|, L2 = |H1 H3|,
    L5 = l1..l2 (70 mm), d1 = diameter of H1."""
    from sheetgauge.sim import CircleHole, Dimension, Part, rounded_polygon
    from sheetgauge.sim.geometry import Line

    outer = rounded_polygon([(-35, -25), (35, -25), (35, 25), (-35, 25)], 4.0)
    lines = {}
    for i, p in enumerate(outer.primitives):
        if isinstance(p, Line) and abs(p.p0[0] + 35) < 1e-9 and abs(p.p1[0] + 35) < 1e-9:
            lines["l1"] = i
        if isinstance(p, Line) and abs(p.p0[0] - 35) < 1e-9 and abs(p.p1[0] - 35) < 1e-9:
            lines["l2"] = i
    hs = ()
    dims = (Dimension("L5", "line_distance", ("l1", "l2")),)
    if holes:
        hs = (
            CircleHole("H1", (-22.0, -12.0), 10.0),
            CircleHole("H2", (22.0, -12.0), 10.0),
            CircleHole("H3", (-22.0, 12.0), 10.0),
            CircleHole("H4", (22.0, 12.0), 8.0),
        )
        dims = (
            Dimension("L1", "center_distance", ("H1", "H2")),
            Dimension("L2", "center_distance", ("H1", "H3")),
            Dimension("d1", "diameter", ("H1",)),
        ) + dims
    return Part("plate", outer, hs, float(thickness_mm), lines, dims)
