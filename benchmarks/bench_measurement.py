"""Measurement benchmark: paper 000's experiment (sec. 5) reproduced on simulated images.

Station (``sheetgauge.sim.SimStation.default()``): 3296 x 2472 px, 5.5 um pixels, 28 mm
lens, ~1.55 m above the backlight (1.0 x 0.75 m field, 0.303 mm/px), mild barrel
distortion, slightly tilted plane, blur sigma 0.85 px, read + shot noise, 8 bit.
Part: ``sheetgauge.sim.paper_part`` (like paper 000's Fig. 2: a 499.86 x 440 mm plate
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

Run: ``python benchmarks/bench_measurement.py`` (``--quick``: fewer placements, 6 poses;
``--api-only``: only the API round trip).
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
from measure_synth import program_from_sim  # noqa: E402

from sheetgauge.core.parts import PartProgram  # noqa: E402
from sheetgauge.core.pipeline import measure_part  # noqa: E402
from sheetgauge.sim import SimStation, paper_part  # noqa: E402

QUICK = "--quick" in sys.argv
THICK = (1.0, 3.0, 5.0, 10.0)
PLACEMENTS = [((0.0, 0.0), 0.0), ((6.0, -4.0), 0.8), ((-8.0, 5.0), -1.1)]
if QUICK:
    PLACEMENTS = PLACEMENTS[:1]
NAMES = ("L1", "L2", "L3", "L4", "L5")

# paper 000: Table 1 (errors, mm), Table 2 (5 mm, before / after compensation), Table 3 (L5)
PAPER_T1 = {1.0: (0.008, 0.014, 0.024, 0.020, 0.038), 3.0: (0.013, 0.012, 0.020, 0.026, 0.045), 5.0: (0.028, 0.039, 0.026, 0.013, 0.047)}
PAPER_T2_BEFORE = (0.173, 0.311, 0.632, 1.118, 2.619)
PAPER_T2_AFTER = (0.028, 0.039, 0.026, 0.013, 0.047)
PAPER_T3_L5 = {1.0: 0.038, 3.0: 0.045, 5.0: 0.047, 10.0: 0.470}


def calibrate_station(st: SimStation):
    """Calibrate the simulated station from circle-grid images (CALIBRATION's calibrate)."""
    from sheetgauge.core.calibration import calibrate
    from sheetgauge.sim.targets import CircleGridTarget, render_target, target_pose

    tgt = CircleGridTarget(7, 7, 40.0, 20.0, plate_thickness_mm=3.0)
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


def measure(img, cam, plane, T, prog, **opt):
    r = measure_part(img, camera=cam, plane=plane, thickness_mm=T, part=prog, options=opt or None)
    return {d.name: d for d in r.dimensions}, r


def err(dims, nominal, name, where=""):
    """measured - true, NaN (and noted) when the feature was not found."""
    v = dims[name].value
    if v is None:
        MISSING.append(f"{name} {where}".strip())
        return float("nan")
    return v - nominal[name]


def _free_port() -> int:
    import socket

    with socket.socket() as so:
        so.bind(("127.0.0.1", 0))
        return so.getsockname()[1]


def api_round_trip(img: np.ndarray, n: int = 6) -> tuple[str, dict]:
    """Start the real server, upload ``img`` as PNG ``n`` times (pixel mode), time each
    round trip. Returns (markdown, figures)."""
    import os
    import subprocess
    import tempfile

    import cv2
    import httpx

    ok, png = cv2.imencode(".png", img)
    assert ok
    png = png.tobytes()
    t = time.perf_counter()
    for _ in range(3):
        cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
    decode_ms = (time.perf_counter() - t) / 3 * 1e3
    port = _free_port()
    key = "bench-admin-key-" + os.urandom(6).hex()
    with tempfile.TemporaryDirectory(prefix="sg-bench-") as d:
        env = dict(os.environ, SHEETGAUGE_DATA_DIR=d, SHEETGAUGE_ADMIN_KEY=key, SHEETGAUGE_PORT=str(port),
                   SHEETGAUGE_HOST="127.0.0.1")
        proc = subprocess.Popen([sys.executable, "-m", "sheetgauge", "run"], env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True)
        base = f"http://127.0.0.1:{port}/api/v1"
        try:
            t0 = time.monotonic()
            while True:
                if proc.poll() is not None:
                    raise RuntimeError(f"server exited: {proc.stdout.read()[-2000:]}")
                try:
                    if httpx.get(base + "/health", timeout=1.0).status_code == 200:
                        break
                except httpx.HTTPError:
                    pass
                if time.monotonic() - t0 > 60:
                    raise RuntimeError("server did not answer /health within 60 s")
                time.sleep(0.1)
            rows, rts, posts, stages = [], [], [], []
            with httpx.Client(base_url=base, headers={"Authorization": f"Bearer {key}"}, timeout=120.0) as c:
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
        finally:
            proc.terminate()
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
    keys = [k for k in stages[0] if all(k in s for s in stages)]
    med = {k: float(np.median([s[k] for s in stages])) for k in keys}
    figs = {"round_trip_ms": float(np.median(rts)), "post_ms": float(np.median(posts)), "decode_ms": decode_ms,
            "stages": med, "n": len(rts), "png_mb": len(png) / 1e6}
    goal = "met" if figs["round_trip_ms"] < 1000 else "not met"
    md = (
        f"\n### API round trip (real server, SQLite, pixel mode)\n\n"
        f"`python -m sheetgauge run` on a free port (temporary data dir); the 8-bit 3296 × 2472 PNG "
        f"({figs['png_mb']:.1f} MB) posted to `POST /api/v1/measurements` with `calibration_id=none`, the record "
        f"polled (10 ms) until done; {len(rts)} runs after one warm-up. Median round trip (upload, decode, "
        f"store, job, result) **{figs['round_trip_ms']:.0f} ms** (min {np.min(rts):.0f}); the POST alone answers in "
        f"{figs['post_ms']:.0f} ms median; decoding the PNG (cv2.imdecode, here) takes {decode_ms:.0f} ms. "
        f"Goal < 1 s: **{goal}**. Median `timings_ms` of the records: "
        + ", ".join(f"{k} {v:.0f}" for k, v in med.items()) + ".\n\n"
        + md_table(["run", "POST ms", "round trip ms", "record total ms"], rows)
    )
    return md, figs


def main() -> None:
    t_start = time.time()
    if "--api-only" in sys.argv:
        part = paper_part(3.0)
        img, _ = SimStation.default().render_part(part, seed=3)
        md, figs = api_round_trip(img)
        print(md)
        return
    st = SimStation.default()
    cal_note = ""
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
        have_cal = True
    except Exception as e:  # report, and fall back to the true camera
        cal_note = f"**Calibration failed ({type(e).__name__}: {e}); only the true camera is used.**"
        cam_c = plane_c = None
        have_cal = False
    print(cal_note)
    from sheetgauge.core.dimensions import calibration_uncertainty

    unc = calibration_uncertainty(cal.to_dict()) if have_cal else None

    rows_main, rows_cmp, worst = [], [], {}
    t2 = None
    images = {}
    for T in THICK:
        part = paper_part(T)
        prog = PartProgram.from_dict(program_from_sim(part, tol=(-0.05, 0.05)))
        errs_c, errs_t, errs_dm, errs_d = [], [], [], []
        for k, (off, rot) in enumerate(PLACEMENTS):
            img, truth = st.render_part(part, offset_mm=off, rotation_deg=rot, seed=10 * k + int(T))
            if k == 0:
                images[T] = (img, truth)
            nominal = truth.dimensions
            dt, _ = measure(img, truth.camera(), truth.plane(), T, prog)
            where = f"(T={T:g}, placement {k})"
            errs_t.append([err(dt, nominal, n, where) for n in NAMES])
            errs_d.append([err(dt, nominal, n, where) for n in ("dA", "dC", "dF", "dO")])
            if have_cal:
                dc, rc = measure(img, cam_c, plane_c, T, prog, uncertainty=unc)
                errs_c.append([err(dc, nominal, n, where + " calibrated") for n in NAMES])
                if k == 0:
                    unc_row = [dc[n].uncertainty for n in NAMES]
            ddm, _ = measure(img, truth.camera(), truth.plane(), T, prog, method="distance_mean")
            errs_dm.append([(ddm[n].value - nominal[n]) if ddm[n].value is not None else np.nan for n in NAMES + ("dA", "dC", "dF", "dO")])
            if T == 5.0 and k == 0:
                before, _ = measure(img, truth.camera(), truth.plane(), T, prog, thickness_correction=False)
                t2 = (nominal, before, dt)
        et = np.abs(np.array(errs_t))
        ec = np.abs(np.array(errs_c)) if errs_c else None
        ed = np.abs(np.array(errs_d))
        edm = np.abs(np.array(errs_dm))
        paper = PAPER_T1.get(T)
        for j, n in enumerate(NAMES):
            rows_main.append([
                f"{T:g}", n,
                f"{nominal[n]:.3f}",
                f"{np.nanmax(ec[:, j]):.4f}" if ec is not None else "n/a",
                f"{np.nanmax(et[:, j]):.4f}",
                f"{unc_row[j]:.4f}" if have_cal else "n/a",
                f"{paper[j]:.3f}" if paper else (f"{PAPER_T3_L5[T]:.3f}" if n == "L5" else "–"),
            ])
        worst[T] = dict(cal=float(np.nanmax(ec)) if ec is not None else None, true=float(np.nanmax(et)), diam=float(np.nanmax(ed)))
        rows_cmp.append([
            f"{T:g}",
            f"{np.nanmax(et):.4f}", f"{np.nanmax(ed):.4f}",
            f"{np.nanmax(edm[:, :5]):.4f}", f"{np.nanmax(edm[:, 5:]):.4f}",
        ])
        print(f"T={T}: max |error| L1-L5 calibrated {worst[T]['cal']}, true camera {worst[T]['true']:.4f}, diameters {worst[T]['diam']:.4f}")

    # paper 000, Table 2: 5 mm part before and after the thickness correction
    nominal, before, after = t2
    rows_t2 = []
    for j, n in enumerate(NAMES):
        rows_t2.append([
            n, f"{nominal[n]:.3f}",
            f"{before[n].value:.3f}", f"{before[n].value - nominal[n]:+.3f}", f"{PAPER_T2_BEFORE[j]:.3f}",
            f"{after[n].value:.4f}", f"{after[n].value - nominal[n]:+.4f}", f"{PAPER_T2_AFTER[j]:.3f}",
        ])

    # threshold sweep (paper 000, sec. 5.2.4), T = 3 mm
    img3, truth3 = images[3.0]
    prog3 = PartProgram.from_dict(program_from_sim(paper_part(3.0)))
    sweep = []
    for tc in range(130, 201, 10):
        a, _ = measure(img3, truth3.camera(), truth3.plane(), 3.0, prog3, level=float(tc))
        b, _ = measure(img3, truth3.camera(), truth3.plane(), 3.0, prog3, level=float(tc), method="distance_mean")
        sweep.append((tc, a["L5"].value, b["L5"].value, a["L4"].value))
    s_pp = np.array([s[1] for s in sweep])
    s_dm = np.array([s[2] for s in sweep])
    s_l4 = np.array([s[3] for s in sweep])
    rows_sweep = [[str(tc), f"{v:.4f}", f"{w:.4f}", f"{u:.4f}"] for tc, v, w, u in sweep]

    # speed: a whole measurement of a 3296 x 2472 image (decoded), median of 5
    times, stages, cpu = [], [], []
    for _ in range(3 if QUICK else 5):
        t = time.perf_counter()
        c = time.process_time()
        _, r = measure(img3, truth3.camera(), truth3.plane(), 3.0, prog3)
        times.append((time.perf_counter() - t) * 1e3)
        cpu.append((time.process_time() - c) * 1e3)
        stages.append(r.timings_ms)
    med = {k: float(np.median([s[k] for s in stages])) for k in stages[0]}
    times_px = []
    for _ in range(3):
        t = time.perf_counter()
        measure_part(img3)
        times_px.append((time.perf_counter() - t) * 1e3)

    body = []
    body.append(cal_note + (" Placements per thickness: " + ", ".join(f"offset {o} mm, rotation {r}°" for o, r in PLACEMENTS) + "."))
    body.append(
        "\n### L1–L5 errors (max |measured − true| over the placements, mm) beside paper 000's Tables 1 and 3\n\n"
        "Default method (`per_point` upper edges, exact crescent widths, thickness correction at T). "
        "'calibrated' uses the camera and plane from `calibrate()`; 'true camera' the simulator's. "
        "'u' is the reported standard uncertainty (calibrated). Paper: Table 1 (1–5 mm), Table 3 (L5 at 10 mm).\n"
    )
    body.append(md_table(["T mm", "length", "nominal", "error calibrated", "error true camera", "u", "paper error"], rows_main))
    goal_ok = all((w["cal"] if w["cal"] is not None else w["true"]) <= (0.01 if T <= 5 else 0.03) for T, w in worst.items())
    body.append(
        "\nGoal ≤ 0.01 mm up to 5 mm and ≤ 0.03 mm at 10 mm: "
        + ("**met**" if goal_ok else "**not met**")
        + " (" + "; ".join(f"{T:g} mm: {w['cal'] if w['cal'] is not None else w['true']:.4f}" for T, w in worst.items()) + ")."
    )
    body.append("\n### Paper 000, Table 2: the 5 mm part before and after the thickness correction (true camera, first placement)\n")
    body.append(md_table(["", "true", "before", "error", "paper error", "after", "error", "paper error"], rows_t2))
    body.append(
        "\n'Before' projects the upper edges onto the measurement plane (z = 0); lengths grow by H/(H − T) "
        "(0.32 % here), as in the paper's Table 2."
    )
    body.append(
        "\n### Upper-edge methods: max |error| (true camera, mm)\n\n"
        "`per_point` (default) vs paper 000's distance-mean method (sec. 4.1) on the same images.\n"
    )
    body.append(md_table(["T mm", "per_point L1–L5", "per_point diameters", "distance_mean L1–L5", "distance_mean diameters"], rows_cmp))
    body.append(
        "\nThe distance-mean contour follows the lower edge across each hole's wall crescent "
        "(NOTES.md), so its hole centres and diameters are off by a fraction of the crescent; "
        "`per_point` is kept as the default."
    )
    body.append("\n### Threshold sweep (paper 000, sec. 5.2.4), 3 mm part, true camera\n")
    body.append(md_table(["Tc", "L5 per_point", "L5 distance_mean", "L4 per_point"], rows_sweep))
    body.append(
        f"\nL5 range over Tc = 130…200: per_point {np.ptp(s_pp) * 1e3:.2f} µm, distance_mean {np.ptp(s_dm) * 1e3:.2f} µm "
        f"(goal < 5 µm); L4 per_point {np.ptp(s_l4) * 1e3:.2f} µm."
    )
    stage_line = "Median stage times (wall, ms): " + ", ".join(f"{k} {v:.0f}" for k, v in med.items()) + "."
    goal = "met" if np.median(times) <= 200 else "not met"
    body.append(
        f"\n### Speed (3296 × 2472, decoded image, 2 shared cores)\n\nFull mm measurement with a part program "
        f"(edges, upper edges, thickness, features, dimensions, check): median {np.median(times):.0f} ms wall of "
        f"{len(times)} (min {np.min(times):.0f}), {np.median(cpu):.0f} ms CPU (process time, all threads; the wall "
        f"time on this shared machine varies with the other jobs); pixel mode median {np.median(times_px):.0f} ms. "
        f"{stage_line} Goal ≤ 200 ms median: **{goal}**."
    )
    try:
        md_api, figs_api = api_round_trip(img3)
        print(md_api)
        body.append(md_api)
    except Exception as e:  # reported, not hidden
        body.append(f"\n### API round trip\n\n**Not measured: {type(e).__name__}: {e}**")
        print("API round trip failed:", e)
    body.append("\nFeatures not found: " + (", ".join(MISSING) if MISSING else "none") + ".")
    body.append(f"\nTotal benchmark time {time.time() - t_start:.0f} s{' (quick mode)' if QUICK else ''}.")
    write_section("measurement", "Measurement: paper 000's experiment on simulated images", "\n".join(body))


if __name__ == "__main__":
    main()
