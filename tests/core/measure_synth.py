"""A tiny ray-cast renderer of thick backlit parts for the measurement tests.

Independent of ``sheetgauge.sim`` on purpose (a second, simple implementation to check
the measurement against): a rectangle with optional circular holes, thickness T,
vertical walls, seen through ``core.camera``.  A ray is dark where it meets the top
face, grey (``wall``) where it meets a wall, bright where it reaches the backlight.
The image is rendered at ``ss``x supersampling, blurred with a Gaussian of
``sigma_px`` (in output pixels) and box-averaged, so the pixel integration is real.
"""

from __future__ import annotations

import cv2
import numpy as np

from sheetgauge.core.camera import CameraModel, PlanePose, backproject_to_plane


def default_camera(width=640, height=480, f_px=1500.0, height_mm=470.0, tilt_deg=0.0, offset_xy=(0.0, 0.0)):
    cam = CameraModel.from_focal(f_px * 0.005, 0.005, (width, height))
    R = cv2.Rodrigues(np.array([np.radians(tilt_deg), 0.0, 0.0]))[0]
    # plane frame: x right, y down (as seen), z away from camera; camera above origin
    t = np.array([-offset_xy[0], -offset_xy[1], height_mm])
    plane = PlanePose.from_matrix(R, R @ np.zeros(3) + t)
    return cam, plane


def render_part(
    cam: CameraModel,
    plane: PlanePose,
    *,
    rect=(-70.0, -50.0, 70.0, 50.0),
    holes=((30.0, 10.0, 8.0), (-35.0, -15.0, 5.0)),
    thickness_mm=0.0,
    bright=220.0,
    dark=25.0,
    wall=110.0,
    sigma_px=0.9,
    noise=0.0,
    ss=4,
    seed=0,
):
    """Render; returns a uint8 image. ``holes`` are (x, y, r) in mm on the plane."""
    w, h = cam.image_size
    # supersample centres in output pixel coordinates
    o = (np.arange(ss) + 0.5) / ss - 0.5
    xs = (np.arange(w)[:, None] + o[None, :]).ravel()
    ys = (np.arange(h)[:, None] + o[None, :]).ravel()
    X, Y = np.meshgrid(xs, ys)
    px = np.column_stack([X.ravel(), Y.ravel()])
    top = backproject_to_plane(cam, plane, px, thickness_mm)
    bot = backproject_to_plane(cam, plane, px, 0.0)

    def material(p):
        x, y = p[:, 0], p[:, 1]
        inside = (x >= rect[0]) & (x <= rect[2]) & (y >= rect[1]) & (y <= rect[3])
        for cx, cy, r in holes:
            inside &= (x - cx) ** 2 + (y - cy) ** 2 > r * r
        return inside

    mt = material(top)
    mb = material(bot)
    val = np.where(mt, dark, np.where(mb, wall, bright)).reshape(len(ys), len(xs))
    if sigma_px > 0:
        val = cv2.GaussianBlur(val, (0, 0), sigma_px * ss)
    img = val.reshape(h, ss, w, ss).mean(axis=(1, 3))
    if noise > 0:
        img = img + np.random.default_rng(seed).normal(0, noise, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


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
