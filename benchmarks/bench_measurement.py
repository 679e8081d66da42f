"""Measurement benchmark: [Geng2016]'s experiment (sec. 5) reproduced on simulated images,
over a grid of thicknesses and lightings, and the speed of the whole pipeline.

Station (``sheetgauge.sim.SimStation.default()``): 3296 x 2472 px, 5.5 um pixels, 28 mm
lens, ~1.55 m above the backlight (1.0 x 0.75 m field, 0.303 mm/px), mild barrel
distortion, slightly tilted plane, blur sigma 0.85 px, read + shot noise, 8 bit.
Part: ``sheetgauge.sim.paper_part`` (like [Geng2016]'s Fig. 2: a 499.86 x 440 mm plate
with straight edges l1/l2, a fillet, a chamfer, a notch, holes A..H and O, a slot), at
T = 1, 3, 5 and 10 mm, placed at a few offsets/rotations (one image each).
L1 = |AB|, L2 = |CD|, L3 = |CE|, L4 = |FH| (hole-centre distances), L5 = l1..l2.

The camera and plane come from ``core.calibration.calibrate`` on simulated images of a
7 x 7 circle grid (pitch 40 mm, dots 20 mm, 3 mm glass plate): 12 tilted poses and one
flat on the plane; the true camera is also used, to separate calibration error from
measurement error.  Every length is measured by ``core.pipeline.measure_part`` with a
part program built from the part (so the features are matched by name).

The API round trip: the real server (``python -m sheetgauge run``, temporary data dir,
SQLite) is started on a free port, the 8-bit 3296 x 2472 PNG is uploaded to
``POST /api/v1/measurements`` with ``calibration_id=none`` and the record polled until
done; the client's round trip (upload, decode, job, result) and the record's
``timings_ms`` are reported.

The grid (issue "real parts, real light"): T = 1, 3, 5, 10 mm x the wall lightings
darker / equal / brighter than the top face (``sheetgauge.sim.lighting``) x a flat and a
vignetted (70 % at the corners) backlight; each cell reports the worst |error| of L1-L5,
of every round-hole diameter and of every centre distance between them (36 pairs), against the goal
0.01 mm (T <= 5) / 0.03 mm (T = 10).  The lengths come from a part program with every
hole's diameter and every centre distance, so features are matched by the program's
alignment (the calibrated plane has its own frame).

Speed: the 8 MP pipeline on three parts (the T = 3 paper part, a part with slots and
rectangular cut-outs, the 500 x 400 demo part) and a 400-hole perforated plate, each the
median of several runs with a bare ``cv2.Canny`` on the same image timed in the same loop
(the ratio is what to compare on a loaded machine); the API round trip on the paper part
and on the perforated plate.

Run: ``python benchmarks/bench_measurement.py`` (``--quick``: one placement, 6 poses,
T = 3 and 10 only, fewer speed runs; ``--speed-only``: only the speed subsection, a few
minutes, written over the one in ``results/measurement.md``; ``--api-only``: only the API
round trip; ``--api-only --perforated``: that of the 400-hole plate).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tests" / "core"))
from _results import md_table, write_section  # noqa: E402
from _server import live_server  # noqa: E402
from measure_synth import program_from_sim  # noqa: E402

from reference.distance_mean import distance_mean_edges  # noqa: E402

from sheetgauge.core.parts import PartProgram  # noqa: E402
from sheetgauge.core.pipeline import measure_part, measure_part_with  # noqa: E402
from sheetgauge.sim import SimStation, paper_part  # noqa: E402
from sheetgauge.sim.geometry import demo_part, perforated_plate, slotted_part  # noqa: E402

QUICK = "--quick" in sys.argv
THICK = (3.0, 10.0) if QUICK else (1.0, 3.0, 5.0, 10.0)
PLACEMENTS = [((0.0, 0.0), 0.0), ((6.0, -4.0), 0.8), ((-8.0, 5.0), -1.1)]
ALL_PLACEMENTS = tuple(PLACEMENTS)
GRID_PLACEMENTS = PLACEMENTS[:1]  # one per cell (24 cells; the table below has more placements)
PLACEMENTS = PLACEMENTS[:1] if QUICK else PLACEMENTS[:2]
NAMES = ("L1", "L2", "L3", "L4", "L5")
WALLS = ("darker", "equal", "brighter")
BACKLIGHTS = ("flat", "vignetted")
SPEED_RUNS = 3 if QUICK else 5


def goal_mm(T: float) -> float:
    return 0.01 if T <= 5 else 0.03

# [Geng2016]: Table 1 (errors, mm), Table 2 (5 mm, before / after compensation), Table 3 (L5)
PAPER_T1 = {1.0: (0.008, 0.014, 0.024, 0.020, 0.038), 3.0: (0.013, 0.012, 0.020, 0.026, 0.045), 5.0: (0.028, 0.039, 0.026, 0.013, 0.047)}
PAPER_T2_BEFORE = (0.173, 0.311, 0.632, 1.118, 2.619)
PAPER_T2_AFTER = (0.028, 0.039, 0.026, 0.013, 0.047)
PAPER_T3_L5 = {1.0: 0.038, 3.0: 0.045, 5.0: 0.047, 10.0: 0.470}


def calibrate_station(st: SimStation):
    """Calibrate the simulated station from circle-grid images (CALIBRATION's calibrate)."""
    from sheetgauge.core.calibration import calibrate
    from sheetgauge.sim.targets import circle_grid_target, render_target, target_pose

    tgt = circle_grid_target(7, 7, 40.0, 20.0, plate_thickness_mm=3.0)
    rng = np.random.default_rng(7)
    n = 6 if QUICK else 12
    xs = np.linspace(-330, 330, 4)
    ys = np.linspace(-230, 230, 3)
    tilts = [25, 40, 50, 35, 45, 30, 55, 20, 42, 33, 48, 38]
    imgs = []
    for k in range(n):
        cx = xs[k % 4] + rng.uniform(-20, 20)
        cy = ys[(k // 4) % 3] + rng.uniform(-20, 20)
        axis = float(np.degrees(np.arctan2(cx, -cy))) + rng.uniform(-25, 25)
        pose = target_pose(st.plane, tgt, center_xy_mm=(cx, cy), rotation_deg=float(rng.uniform(-30, 30)),
                           tilt_deg=float(tilts[k % len(tilts)]), tilt_axis_deg=axis, lift_mm=float(rng.uniform(20, 120)))
        im, _ = render_target(st.camera, tgt, pose, sensor=st.sensor, seed=1000 + k)
        imgs.append((f"pose{k:02d}", im))
    flat = target_pose(st.plane, tgt, center_xy_mm=(15.0, -10.0), rotation_deg=4.0)
    pim, _ = render_target(st.camera, tgt, flat, sensor=st.sensor, seed=999)
    res = calibrate(imgs, tgt.to_dict(), pim)
    return res


MISSING: list[str] = []


def measure(img, cam, plane, T, prog, edge_model=None, **opt):
    if edge_model is None:
        r = measure_part(img, camera=cam, plane=plane, thickness_mm=T, part=prog, options=opt or None)
    else:
        r = measure_part_with(edge_model, img, camera=cam, plane=plane, thickness_mm=T, part=prog, options=opt or None)
    return {d.name: d for d in r.dimensions}, r


def full_program(part, tol=(-0.05, 0.05)) -> tuple[PartProgram, dict]:
    """The part's program with every hole's diameter (D:<hole>) and every pair's
    centre distance (C:<a>-<b>) added; returns it and the true values of the added
    dimensions."""
    from sheetgauge.sim.geometry import CircleHole

    prog = program_from_sim(part, tol=tol)
    holes = [h for h in part.holes if isinstance(h, CircleHole)]
    truth = {}
    for h in holes:
        prog["dimensions"].append({"name": f"D:{h.name}", "kind": "diameter", "refs": [h.name], "tol_lower": tol[0], "tol_upper": tol[1]})
        truth[f"D:{h.name}"] = h.diameter_mm
    for i, a in enumerate(holes):
        for b in holes[i + 1:]:
            n = f"C:{a.name}-{b.name}"
            prog["dimensions"].append({"name": n, "kind": "center_distance", "refs": [a.name, b.name], "tol_lower": tol[0], "tol_upper": tol[1]})
            truth[n] = float(np.hypot(a.center_mm[0] - b.center_mm[0], a.center_mm[1] - b.center_mm[1]))
    return PartProgram.from_dict(prog), truth


def cell_errors(dims: dict, nominal: dict, extra: dict, where: str) -> tuple[float, float, float]:
    """Worst |error| of L1-L5, of the diameters and of the centre distances (mm)."""
    el = [abs(err(dims, nominal, n, where)) for n in NAMES]
    ed = [abs(err(dims, extra, n, where)) for n in extra if n.startswith("D:")]
    ec = [abs(err(dims, extra, n, where)) for n in extra if n.startswith("C:")]
    return float(np.max(el)), float(np.max(ed)), float(np.max(ec))


def err(dims, nominal, name, where=""):
    """measured - true, NaN (and noted) when the feature was not found."""
    v = dims[name].value if name in dims else None
    if v is None:
        MISSING.append(f"{name} {where}".strip())
        return float("nan")
    return v - nominal[name]


def api_round_trip(img: np.ndarray, n: int = 6, timeout_s: float = 600.0) -> tuple[str, dict]:
    """Start the real server, upload ``img`` as PNG ``n`` times (pixel mode), time each
    round trip. Returns (markdown, figures)."""
    import cv2
    import httpx

    ok, png = cv2.imencode(".png", img)
    assert ok
    png = png.tobytes()
    t = time.perf_counter()
    for _ in range(3):
        cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
    decode_ms = (time.perf_counter() - t) / 3 * 1e3
    with live_server() as (base, key):
        rows, rts, posts, stages = [], [], [], []
        with httpx.Client(base_url=base, headers={"Authorization": f"Bearer {key}"}, timeout=timeout_s) as c:
            for k in range(n + 1):  # the first warms the worker up (imports), not counted
                t = time.perf_counter()
                r = c.post("/measurements", files={"image": ("part.png", png, "image/png")},
                           data={"calibration_id": "none", "serial_number": f"BENCH-{k}"})
                t_post = (time.perf_counter() - t) * 1e3
                if r.status_code not in (201, 202):
                    raise RuntimeError(f"POST /measurements: {r.status_code} {r.text[:300]}")
                rec = r.json()
                while rec["status"] not in ("done", "failed"):
                    time.sleep(0.01)
                    rec = c.get(f"/measurements/{rec['id']}").json()
                rt = (time.perf_counter() - t) * 1e3
                if rec["status"] != "done":
                    raise RuntimeError(f"measurement failed: {rec.get('error')}")
                if k == 0:
                    continue
                rts.append(rt)
                posts.append(t_post)
                stages.append(rec.get("timings_ms") or {})
                rows.append([str(k), f"{t_post:.0f}", f"{rt:.0f}", f"{(rec.get('timings_ms') or {}).get('total', float('nan')):.0f}"])
    keys = [k for k in stages[0] if all(k in s for s in stages)]
    med = {k: float(np.median([s[k] for s in stages])) for k in keys}
    over = [rt - (st_.get("total") or np.nan) for rt, st_ in zip(rts, stages)]
    figs = {"round_trip_ms": float(np.median(rts)), "post_ms": float(np.median(posts)), "decode_ms": decode_ms,
            "stages": med, "n": len(rts), "png_mb": len(png) / 1e6, "overhead_ms": float(np.median(over))}
    goal = "met" if figs["overhead_ms"] <= 150 else "not met"
    md = (
        f"\n### API round trip (real server, SQLite, pixel mode)\n\n"
        f"`python -m sheetgauge run` on a free port (temporary data dir, 2 workers); the 8-bit 3296 × 2472 PNG "
        f"({figs['png_mb']:.1f} MB) posted to `POST /api/v1/measurements` with `calibration_id=none` (the POST waits "
        f"for the job, `sync_wait_s`), the record polled (10 ms) if it answered 202; {len(rts)} runs after one "
        f"warm-up. Median round trip (upload, decode, store, job, result) **{figs['round_trip_ms']:.0f} ms** (min "
        f"{np.min(rts):.0f}); the pipeline inside it (the record's `timings_ms.total`) {med.get('total', float('nan')):.0f} ms; "
        f"round trip − pipeline, per run, median **{figs['overhead_ms']:.0f} ms** (goal ≤ 150 ms: **{goal}**). "
        f"Decoding the PNG (cv2.imdecode, in this process) takes {decode_ms:.0f} ms. Median `timings_ms` of the "
        f"records: " + ", ".join(f"{k} {v:.0f}" for k, v in med.items()) + ".\n\n"
        + md_table(["run", "POST ms", "round trip ms", "record total ms", "round trip − pipeline ms"],
                   [r + [f"{o:.0f}"] for r, o in zip(rows, over)])
    )
    return md, figs


def run_grid(st: SimStation, cam_c, plane_c, unc) -> tuple[list, list, dict]:
    """The grid: every (T, wall, backlight) cell, calibrated and true camera."""
    rows, worst = [], {}
    for T in THICK:
        part = paper_part(T)
        prog, extra = full_program(part)
        for wall in WALLS:
            for bl in BACKLIGHTS:
                stl = st.lit(wall=wall, backlight=bl)
                cal, tru = [], []
                for k, (off, rot) in enumerate(GRID_PLACEMENTS):
                    img, truth = stl.render_part(part, offset_mm=off, rotation_deg=rot, seed=100 + 10 * k + int(T))
                    where = f"(T={T:g}, {wall} wall, {bl}, placement {k})"
                    dt, _ = measure(img, truth.camera(), truth.plane(), T, prog)
                    tru.append(cell_errors(dt, truth.dimensions, extra, where))
                    if cam_c is not None:
                        dc, _ = measure(img, cam_c, plane_c, T, prog, uncertainty=unc)
                        cal.append(cell_errors(dc, truth.dimensions, extra, where + " calibrated"))
                t = np.max(np.array(tru), axis=0)
                c = np.max(np.array(cal), axis=0) if cal else None
                judged = c if c is not None else t
                ok = bool(np.all(judged <= goal_mm(T)))
                worst[(T, wall, bl)] = (judged, ok)
                fmt = lambda v: f"{v:.4f}"  # noqa: E731
                rows.append([f"{T:g}", wall, bl,
                             *(fmt(v) for v in (c if c is not None else [np.nan] * 3)), *(fmt(v) for v in t),
                             f"{goal_mm(T):.2f}", "yes" if ok else "**NO**"])
                print(f"grid T={T:g} {wall:8s} {bl:9s} calibrated {c} true {t} goal {'met' if ok else 'NOT met'}", flush=True)
    return rows, worst


EXTRAS = [
    # (label, T, lighting keywords, defocus sigma px or None)
    ("black part (top 0, walls as dark)", 5.0, dict(wall="equal", top=0.0), None),
    ("top 0.25, walls darker", 5.0, dict(wall="darker", top=0.25), None),
    ("top 0.50 (mid-grey), walls darker", 5.0, dict(wall="darker", top=0.5), None),
    ("top 0.50, walls brighter", 5.0, dict(wall="brighter", top=0.5), None),
    ("front light (bright part, dark table)", 3.0, dict(front=True), None),
    ("defocus σ 2 px, walls darker", 5.0, dict(wall="darker"), 2.0),
]


def run_extras(st: SimStation, cam_c, plane_c, unc) -> list:
    """A lit top face from black to mid-grey, the front light and defocus (one
    placement each)."""
    rows = []
    for label, T, kw, defocus in EXTRAS:
        stl = st.lit(**kw)
        if defocus is not None:
            stl = stl.defocused(defocus)
        part = paper_part(T)
        prog, extra = full_program(part)
        img, truth = stl.render_part(part, seed=300 + int(T))
        where = f"({label}, T={T:g})"
        dt, rt = measure(img, truth.camera(), truth.plane(), T, prog)
        t = cell_errors(dt, truth.dimensions, extra, where)
        c = cell_errors(measure(img, cam_c, plane_c, T, prog, uncertainty=unc)[0], truth.dimensions, extra, where + " calibrated") \
            if cam_c is not None else (np.nan,) * 3
        judged = c if cam_c is not None else t
        chk = rt.thickness_check
        chk_s = "–" if chk is None else ("not checkable" if chk.get("consistent") is None else f"{chk['estimated_mm']:.2f} mm")
        rows.append([label, f"{T:g}", rt.polarity, *(f"{v:.4f}" for v in c), *(f"{v:.4f}" for v in t), chk_s,
                     "yes" if all(v <= goal_mm(T) for v in judged) else "**NO**"])
        print(f"extra {label}: calibrated {c} true {t} check {chk_s}", flush=True)
    return rows


def speed(parts: dict, st: SimStation) -> tuple[list, dict]:
    """Median pipeline time (mm mode, with the part's program) and a bare cv2.Canny on
    the same image, timed alternately in the same loop."""
    import cv2

    rows, figs = [], {}
    for name, part in parts.items():
        img, truth = st.render_part(part, seed=5)
        prog = PartProgram.from_dict(program_from_sim(part))
        cam, plane, T = truth.camera(), truth.plane(), part.thickness_mm
        measure_part(img, camera=cam, plane=plane, thickness_mm=T, part=prog)  # warm-up
        times, cpu, canny, stages = [], [], [], []
        n_circ = n_matched = 0
        for _ in range(SPEED_RUNS):
            t = time.perf_counter()
            cv2.Canny(img, 50, 150)
            canny.append((time.perf_counter() - t) * 1e3)
            t, c = time.perf_counter(), time.process_time()
            r = measure_part(img, camera=cam, plane=plane, thickness_mm=T, part=prog)
            times.append((time.perf_counter() - t) * 1e3)
            cpu.append((time.process_time() - c) * 1e3)
            stages.append(r.timings_ms)
            n_circ = len(r.circles)
            n_matched = len((r.alignment or {}).get("matched", {}))
        med = {k: float(np.median([s[k] for s in stages])) for k in stages[0]}
        figs[name] = {"wall_ms": float(np.median(times)), "canny_ms": float(np.median(canny)), "stages": med,
                      "n_holes": len(part.holes), "n_circles": n_circ, "img": img}
        rows.append([name, str(len(part.holes)), str(n_circ), str(n_matched), f"{np.median(times):.0f}", f"{np.median(cpu):.0f}",
                     f"{np.median(canny):.1f}", f"{np.median(times) / np.median(canny):.0f}",
                     ", ".join(f"{k} {v:.0f}" for k, v in med.items() if k != "total")])
        print(f"speed {name}: {np.median(times):.0f} ms (Canny {np.median(canny):.1f} ms)", flush=True)
    return rows, figs


SPEED_HEADER = ["part", "holes", "circles found", "holes matched to the program", "wall ms", "CPU ms", "Canny ms",
                "ratio", "stages (median ms)"]
SPEED_HEADING = "### Speed (3296 × 2472"


def speed_section(st: SimStation) -> list[str]:
    """The speed subsection: the 8 MP pipeline on three parts and the perforated plate
    (mm mode, each with its program), then the API round trips (markdown pieces)."""
    speed_parts = {"paper part T=3": paper_part(3.0), "slots + rectangles T=3": slotted_part(3.0),
                   "demo 500x400 T=3": demo_part(3.0), "perforated 400 holes T=2": perforated_plate(2.0)}
    rows_speed, figs_speed = speed(speed_parts, st)
    out = [
        f"\n{SPEED_HEADING}, decoded 8-bit image, mm mode with the part's program, 2 shared cores)\n\n"
        f"Median of {SPEED_RUNS} runs after a warm-up; a bare `cv2.Canny(img, 50, 150)` on the same image is timed in "
        f"the same loop (ratio = pipeline / Canny: what to compare on a loaded machine; on a quiet machine Canny takes "
        f"about 5 ms here, so the goal ≤ 150 ms is ≤ 30× Canny). The perforated plate is measured with its program "
        f"(every hole matched by `core.parts`' alignment).\n",
        md_table(SPEED_HEADER, rows_speed),
        "\nGoal ≤ 150 ms median on 2 cores, read as ≤ 30× Canny: "
        + ", ".join(f"{n} {f['wall_ms'] / f['canny_ms']:.0f}× ({'met' if f['wall_ms'] / f['canny_ms'] <= 30 else 'not met'})"
                    for n, f in figs_speed.items()) + ".",
    ]
    for name, n in (("paper part T=3", 6), ("perforated 400 holes T=2", 3)):
        try:
            md_api, _ = api_round_trip(figs_speed[name]["img"], n=n)
            out.append(md_api.replace("### API round trip (real server, SQLite, pixel mode)",
                                      f"### API round trip: {name} (real server, SQLite, pixel mode)"))
        except Exception as e:  # reported, not hidden
            out.append(f"\n### API round trip: {name}\n\n**Not measured: {type(e).__name__}: {e}**")
    return out


def speed_only() -> None:
    """``--speed-only``: the speed subsection alone (minutes), written over the one in
    ``results/measurement.md`` (the grid and the other tables there are kept)."""
    from _results import RESULTS_DIR, machine_line

    t0 = time.time()
    body = "\n".join(speed_section(SimStation.default()))
    print(body)
    path = RESULTS_DIR / "measurement.md"
    old = path.read_text(encoding="utf-8") if path.exists() else ""
    cut = old.find("\n" + SPEED_HEADING)
    if cut < 0:
        print("no speed subsection in results/measurement.md: nothing written (run the whole benchmark)")
        return
    tail = old[cut + 1:]
    nxt = tail.find("\nFeatures not found: ")
    rest = tail[nxt:] if nxt >= 0 else "\n"
    note = (f"\n_Speed subsection rerun alone: {machine_line()}, `python benchmarks/bench_measurement.py --speed-only` "
            f"({time.time() - t0:.0f} s); the sections above are from the run named at the top._\n")
    path.write_text(old[:cut] + note + body + rest, encoding="utf-8")
    print(f"written: {path}")


def _arg(name: str):
    return sys.argv[sys.argv.index(name) + 1] if name in sys.argv[:-1] else None


def paper_tables(st, placements):
    """[Geng2016]'s Tables 1 and 3 layout on the default lighting (true camera): per T, the
    worst |error| of L1-L5 over ``placements``, the distance-mean baseline beside the
    product's per-point upper edge, the 5 mm part before/after the thickness correction
    (for Table 2) and the first placement's images (for the threshold sweep)."""
    rows_main, rows_cmp = [], []
    t2 = None
    images = {}
    for T in THICK:
        part = paper_part(T)
        prog = PartProgram.from_dict(program_from_sim(part, tol=(-0.05, 0.05)))
        errs_t, errs_d, errs_dm = [], [], []
        for k, (off, rot) in enumerate(placements):
            img, truth = st.render_part(part, offset_mm=off, rotation_deg=rot, seed=10 * k + int(T))
            if k == 0:
                images[T] = (img, truth)
            nominal = truth.dimensions
            dt, _ = measure(img, truth.camera(), truth.plane(), T, prog)
            where = f"(T={T:g}, placement {k})"
            errs_t.append([err(dt, nominal, n, where) for n in NAMES])
            errs_d.append([err(dt, nominal, n, where) for n in ("dA", "dC", "dF", "dO")])
            ddm, _ = measure(img, truth.camera(), truth.plane(), T, prog, edge_model=distance_mean_edges)
            errs_dm.append([(ddm[n].value - nominal[n]) if ddm[n].value is not None else np.nan for n in NAMES + ("dA", "dC", "dF", "dO")])
            if T == 5.0 and k == 0:
                before, _ = measure(img, truth.camera(), truth.plane(), T, prog, thickness_correction=False)
                t2 = (nominal, before, dt)
        et, ed, edm = np.abs(np.array(errs_t)), np.abs(np.array(errs_d)), np.abs(np.array(errs_dm))
        paper = PAPER_T1.get(T)
        for j, n in enumerate(NAMES):
            rows_main.append([f"{T:g}", n, f"{nominal[n]:.3f}", f"{np.nanmax(et[:, j]):.4f}",
                              f"{paper[j]:.3f}" if paper else (f"{PAPER_T3_L5[T]:.3f}" if n == "L5" else "–")])
        rows_cmp.append([f"{T:g}", f"{np.nanmax(et):.4f}", f"{np.nanmax(ed):.4f}", f"{np.nanmax(edm[:, :5]):.4f}",
                         f"{np.nanmax(edm[:, 5:]):.4f}"])

    return rows_main, rows_cmp, t2, images


def main() -> None:
    t_start = time.time()
    if "--grid-only" in sys.argv:
        # ``--grid-only [--thick 1,3]``: the grid rows only, true camera, nothing written
        global THICK
        if _arg("--thick"):
            THICK = tuple(float(v) for v in _arg("--thick").split(","))
        rows, worst = run_grid(SimStation.default(), None, None, None)
        print(md_table(["T mm", "wall", "backlight", "L cal", "diam cal", "ctr cal", "L true", "diam true", "ctr true",
                        "goal", "met"], rows))
        return
    if "--paper-only" in sys.argv:
        # ``--paper-only``: the Tables 1/3 rows and the distance-mean comparison alone, over
        # the three placements, printed, nothing written (the same renders and seeds as the
        # full run: what a before/after comparison of the measurement reads)
        rows_main, rows_cmp, _, _ = paper_tables(SimStation.default(), ALL_PLACEMENTS)
        print(md_table(["T mm", "length", "nominal", "error", "paper error"], rows_main))
        print(md_table(["T mm", "per_point L1–L5", "per_point diameters", "distance_mean L1–L5", "distance_mean diameters"], rows_cmp))
        return
    if "--speed-only" in sys.argv:
        speed_only()
        return
    if "--api-only" in sys.argv:
        # ``--api-only [--perforated]``: the API round trip alone (the paper part, or the
        # 400-hole plate, 3 runs), printed, nothing written
        perf = "--perforated" in sys.argv
        part = perforated_plate(2.0) if perf else paper_part(3.0)
        img, _ = SimStation.default().render_part(part, seed=5 if perf else 3)
        md, figs = api_round_trip(img, n=3 if perf else 6)
        print(md)
        return
    st = SimStation.default()
    t0 = time.time()
    try:
        cal = calibrate_station(st)
        cam_c, plane_c = cal.camera, cal.plane
        cal_note = (
            f"Calibration: {len(cal.per_image)} poses + plane image, mean reprojection "
            f"{cal.mean_reprojection_px:.4f} px; focal error {100 * (cam_c.fx / st.camera.fx - 1):+.5f} %, "
            f"camera height error {plane_c.camera_height_mm - st.plane.camera_height_mm:+.4f} mm "
            f"({time.time() - t0:.0f} s)."
        )
        from sheetgauge.core.dimensions import calibration_uncertainty

        unc = calibration_uncertainty(cal.to_dict())
    except Exception as e:  # report, and fall back to the true camera
        cal_note = f"**Calibration failed ({type(e).__name__}: {e}); only the true camera is used.**"
        cam_c = plane_c = unc = None
    print(cal_note, flush=True)

    grid_rows, worst = run_grid(st, cam_c, plane_c, unc)
    extra_rows = run_extras(st, cam_c, plane_c, unc)

    # [Geng2016] Table 1 / 3 layout on the default lighting, and the distance-mean baseline
    rows_main, rows_cmp, t2, images = paper_tables(st, PLACEMENTS)

    rows_t2 = []
    if t2 is not None:
        nominal, before, after = t2
        for j, n in enumerate(NAMES):
            rows_t2.append([n, f"{nominal[n]:.3f}", f"{before[n].value:.3f}", f"{before[n].value - nominal[n]:+.3f}",
                            f"{PAPER_T2_BEFORE[j]:.3f}", f"{after[n].value:.4f}", f"{after[n].value - nominal[n]:+.4f}",
                            f"{PAPER_T2_AFTER[j]:.3f}"])

    # threshold sweep ([Geng2016] sec. 5.2.4), T = 3 mm
    img3, truth3 = images[3.0]
    prog3 = PartProgram.from_dict(program_from_sim(paper_part(3.0)))
    sweep = []
    for tc in range(130, 201, 10):
        a, _ = measure(img3, truth3.camera(), truth3.plane(), 3.0, prog3, level=float(tc))
        b, _ = measure(img3, truth3.camera(), truth3.plane(), 3.0, prog3, edge_model=distance_mean_edges, level=float(tc))
        sweep.append((tc, a["L5"].value, b["L5"].value, a["L4"].value))
    s_pp, s_dm, s_l4 = (np.array([s[i] for s in sweep]) for i in (1, 2, 3))
    rows_sweep = [[str(tc), f"{v:.4f}", f"{w:.4f}", f"{u:.4f}"] for tc, v, w, u in sweep]

    body = [cal_note + " Grid placements per cell: " + ", ".join(f"offset {o} mm, rotation {r}°" for o, r in GRID_PLACEMENTS) + "."]
    n_ok = sum(ok for _, ok in worst.values())
    body.append(
        "\n### The grid: T × wall lighting × backlight (max |measured − true| over the placements, mm)\n\n"
        "Paper part, default station (8 MP, 0.303 mm/px, blur σ 0.85 px, noise, 8 bit). Walls `darker` (a quarter of "
        "the top's grey), `equal` (as dark as the top: the far side's upper edge leaves no trace), `brighter` (top + "
        "0.22 of full scale); backlight `flat` or `vignetted` (70 % at the corners). 'L' = worst of L1–L5, 'diam' = "
        "worst of the 9 round-hole diameters, 'ctr' = worst of their 36 centre distances. 'cal' uses the camera and "
        "plane from `calibrate()`, 'true' the simulator's; the goal is judged on 'cal'.\n"
    )
    body.append(md_table(["T mm", "wall", "backlight", "L cal", "diam cal", "ctr cal", "L true", "diam true", "ctr true",
                          "goal", "met"], grid_rows))
    body.append(f"\nGoal (≤ 0.01 mm at T ≤ 5, ≤ 0.03 mm at T = 10, every number of a cell): **{n_ok} of {len(worst)} cells met**.")
    body.append("\n### Other lightings: a lit top face from black to mid-grey, the front light, defocus (one placement, mm)\n")
    body.append(md_table(["lighting", "T mm", "polarity", "L cal", "diam cal", "ctr cal", "L true", "diam true", "ctr true",
                          "thickness check", "goal met"], extra_rows))
    body.append(
        "\nBefore this change (upper edge assuming the wall grey between the top's and the backlight's), on the same "
        "station at T = 3: walls darker than the top gave hole diameters off by up to 0.34 mm and L4 by 0.24 mm; a lit "
        "top (0.40) with a wall of 0.15 gave 0.43 mm and 0.29 mm; walls as dark as the top drew the warning \"walls fit "
        "1.6 mm, not 3\" on an exact 3 mm part (measured with `/tmp` scripts on commit 6596a24 at the start of the work)."
    )
    body.append("\n### L1–L5 on the default lighting beside [Geng2016]'s Tables 1 and 3 (true camera, mm)\n")
    body.append(md_table(["T mm", "length", "nominal", "error", "paper error"], rows_main))
    if rows_t2:
        body.append("\n### [Geng2016] Table 2: the 5 mm part before and after the thickness correction (true camera)\n")
        body.append(md_table(["", "true", "before", "error", "paper error", "after", "error", "paper error"], rows_t2))
        body.append("\n'Before' projects the upper edges onto the measurement plane (z = 0); lengths grow by H/(H − T).")
    body.append(
        "\n### Upper-edge methods: max |error| (true camera, default lighting, mm)\n\n"
        "The product's geometric per-point upper edge vs [Geng2016]'s distance-mean method "
        "(`benchmarks/reference/distance_mean.py`, plugged into the same pipeline with `measure_part_with`).\n"
    )
    body.append(md_table(["T mm", "per_point L1–L5", "per_point diameters", "distance_mean L1–L5", "distance_mean diameters"], rows_cmp))
    body.append("\n### Threshold sweep ([Geng2016] sec. 5.2.4), 3 mm part, true camera\n")
    body.append(md_table(["Tc", "L5 per_point", "L5 distance_mean", "L4 per_point"], rows_sweep))
    body.append(f"\nL5 range over Tc = 130…200: per_point {np.ptp(s_pp) * 1e3:.2f} µm, distance_mean {np.ptp(s_dm) * 1e3:.2f} µm; "
                f"L4 per_point {np.ptp(s_l4) * 1e3:.2f} µm.")
    body.extend(speed_section(st))
    body.append("\nFeatures not found: " + (", ".join(sorted(set(MISSING))) if MISSING else "none") + ".")
    body.append(f"\nTotal benchmark time {time.time() - t_start:.0f} s{' (quick mode)' if QUICK else ''}.")
    write_section("measurement", "Measurement: [Geng2016]'s experiment on simulated images, lightings grid, speed", "\n".join(body))


if __name__ == "__main__":
    main()
