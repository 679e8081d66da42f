"""Uncertainty benchmark: is the reported standard uncertainty ``u`` of each dimension
the spread the measurement really has?

Station: ``sheetgauge.sim.SimStation.default()`` (3296 x 2472 px, 8 MP, the product's
geometry). Each draw is one capture measured as the service measures it
(``jobs.tasks.run_measurement``): the calibration record's camera, plane and
uncertainty model together (``core.records.CalibrationRecord.model``), a laser
thickness of sigma ``LASER_SIGMA_MM`` (the true thickness plus a draw of that noise,
resolved by ``core.records.resolve_thickness``), and the part program of the simulated
part (``sheetgauge.sim.paper_part``, 3 mm thick, its named dimensions plus each round
hole's true position in the datum frame and the outer profile). Every draw has fresh
image noise and a fresh placement across the field (offset up to +-150 x +-100 mm,
rotation up to +-8 degrees). Calibrations: ``N_CAL`` calibrations, each from its own
freshly rendered target images (7x7 circle grid, ``N_POSES`` poses + the plane image,
fresh noise; the same station and target, fewer poses than a shop calibration so that
more calibrations fit the budget: each costs ~2-4 min here, 95% of it rendering and
detecting), each reused for ``DRAWS_PER_CAL`` consecutive draws; so the calibration's
share of the spread is sampled ``N_CAL`` times.

Per dimension: the error ``e = value - truth`` over the draws, its standard
deviation (observed), its mean (bias) and the median reported ``u``. The goal: observed
sd within a factor 1.5 of ``u`` and |bias| below ``u``. True position: the per-axis
deviations ``dx, dy`` of the centre in the datum frame against the per-axis u the
product reports with them (``u_dx, u_dy``: the calibration moves a centre more along one
axis than the other; the zone diameter's u is twice their RMS). Outer profile: the RMS of the per-point
deviations against the reported per-point ``u``.

Run: ``python benchmarks/bench_uncertainty.py`` (``--quick``: 2 calibrations x 3 draws;
``--cache DIR`` keeps each calibration's target detections for a rerun). The table's
``u_fit``: the median edge-noise share of ``u`` (the rest is calibration and thickness).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(ROOT / "tests" / "core"))
from _results import md_table, write_section  # noqa: E402
from measure_synth import program_from_sim  # noqa: E402

from sheetgauge.core.calibration import calibrate  # noqa: E402
from sheetgauge.core.parts import PartProgram  # noqa: E402
from sheetgauge.core.pipeline import MeasureOptions, measure_part  # noqa: E402
from sheetgauge.core.records import CalibrationRecord, resolve_thickness  # noqa: E402
from sheetgauge.sim import SimStation, paper_part  # noqa: E402
from sheetgauge.sim.sensor import Sensor  # noqa: E402
from sheetgauge.sim.station import default_camera, default_plane  # noqa: E402
from sheetgauge.sim.targets import circle_grid_target, render_target, target_pose  # noqa: E402

QUICK = "--quick" in sys.argv
N_CAL = 2 if QUICK else 10
DRAWS_PER_CAL = 3
N_POSES = 4
# the target detections of each calibration are kept here (``--cache DIR``; rendering
# and detecting a calibration's images is ~95% of its cost), so a rerun after a change
# of the measurement or of the uncertainty model costs only the calibrations' solve
CACHE = Path(sys.argv[sys.argv.index("--cache") + 1]) if "--cache" in sys.argv else None
THICKNESS_MM = 3.0
LASER_SIGMA_MM = 0.02
GOAL_RATIO = 1.5


def _calibration(k: int) -> dict:
    """A calibration from freshly rendered target images (seeded by k)."""
    import pickle

    from bench_calibration import _poses

    from sheetgauge.core.calibration import detect_calibration_targets

    f = None if CACHE is None else CACHE / f"detections-{k}-{N_POSES}.pkl"
    if f is not None and f.exists():
        return calibrate(None, None, None, detections=pickle.loads(f.read_bytes())).to_dict()
    cam, plane = default_camera(), default_plane()
    tgt = circle_grid_target(7, 7, 40.0, 20.0, plate_thickness_mm=3.0)
    rng = np.random.default_rng(500 + k)
    sensor = Sensor(read_noise_dn=1.0)
    imgs = [(f"pose{i:02d}", render_target(cam, tgt, p, sensor=sensor, seed=20_000 + 100 * k + i)[0])
            for i, p in enumerate(_poses(plane, tgt, N_POSES, rng))]
    flat = target_pose(plane, tgt, center_xy_mm=tuple(rng.uniform(-20, 20, 2)), rotation_deg=float(rng.uniform(-5, 5)))
    pim = render_target(cam, tgt, flat, sensor=sensor, seed=30_000 + k)[0]
    det = detect_calibration_targets(imgs, tgt.to_dict(), pim)
    if f is not None:
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_bytes(pickle.dumps(det))
    return calibrate(None, None, None, detections=det).to_dict()


def _program(part) -> tuple[PartProgram, dict]:
    """The part's program (its named dimensions, each round hole's true position, the
    slot's width and length, the outline's arc radius, two minimax diameters) and the
    true values of the dimensions the simulated part does not name."""
    from sheetgauge.sim.geometry import Arc, SlotHole

    prog = program_from_sim(part, tol=(-0.5, 0.5), thickness_mm=None)
    circles = [h["name"] for h in prog["holes"] if h["type"] == "circle"]
    prog["lines"] = {**prog["lines"], **{f"E{i}": i for i, e in enumerate(prog["outer"]) if e["type"] == "line"
                                          and i not in prog["lines"].values()}}
    prog["dimensions"] += [{"name": f"{h}.position", "kind": "position", "refs": [h], "tol_upper": 1.0} for h in circles]
    truth = {}
    arc_i = next(i for i, p in enumerate(part.outer.primitives) if isinstance(p, Arc))
    prog["arcs"] = {"R1": arc_i}
    prog["dimensions"].append({"name": "R1.radius", "kind": "arc_radius", "refs": ["R1"]})
    truth["R1.radius"] = part.outer.primitives[arc_i].radius
    for h in part.holes:
        if isinstance(h, SlotHole):
            prog["dimensions"] += [{"name": f"{h.name}.width", "kind": "slot_width", "refs": [h.name]},
                                   {"name": f"{h.name}.length", "kind": "slot_length", "refs": [h.name]}]
            truth[f"{h.name}.width"], truth[f"{h.name}.length"] = h.width_mm, h.length_mm
    for h, fit in (("A", "mcc"), ("O", "mic")):
        hole = next(x for x in part.holes if x.name == h)
        prog["dimensions"].append({"name": f"d{h}.{fit}", "kind": "diameter", "refs": [h], "fit": fit})
        truth[f"d{h}.{fit}"] = hole.diameter_mm
    return PartProgram.from_dict(prog), truth


def main() -> None:
    t_start = time.time()
    st = SimStation.default()
    part = paper_part(THICKNESS_MM)
    prog, more_truth = _program(part)
    rng = np.random.default_rng(1)
    rows: dict[str, dict] = {}
    prof = []
    t_cal = t_meas = 0.0
    n = 0
    for k in range(N_CAL):
        t0 = time.time()
        rec = CalibrationRecord.from_dict(_calibration(k))
        t_cal += time.time() - t0
        for _ in range(DRAWS_PER_CAL):
            off = (float(rng.uniform(-150, 150)), float(rng.uniform(-100, 100)))
            rot = float(rng.uniform(-8, 8))
            img, truth = st.render_part(part, offset_mm=off, rotation_deg=rot, seed=int(rng.integers(1 << 30)))
            spec = resolve_thickness(None, None, (THICKNESS_MM + float(rng.normal(0, LASER_SIGMA_MM)), LASER_SIGMA_MM))
            camera, plane, model = rec.model(spec.sigma_mm)
            t0 = time.time()
            res = measure_part(img, camera=camera, plane=plane, thickness_mm=spec.value_mm, part=prog,
                               options=MeasureOptions(uncertainty=model), thickness_source=spec.source)
            r = res.to_dict()
            u_fit = {d.name: d.u_fit for d in res.dimensions}
            t_meas += time.time() - t0
            n += 1
            for d in r["dimensions"]:
                kind = d["kind"] + (f" ({d['fit']})" if d.get("fit") else "")
                row = rows.setdefault(d["name"], {"kind": kind, "e": [], "u": [], "dx": [], "dy": [], "uf": [],
                                                  "ux": [], "uy": []})
                if d["value"] is None:
                    continue
                if d["kind"] == "position":
                    row["dx"].append(d["dx"])
                    row["dy"].append(d["dy"])
                    row["u"].append(d["u"] / 2.0)
                    row["ux"].append(d.get("u_dx", d["u"] / 2.0))
                    row["uy"].append(d.get("u_dy", d["u"] / 2.0))
                    row["uf"].append((u_fit[d["name"]] or 0.0) / 2.0)
                elif d["name"] in truth.dimensions or d["name"] in more_truth:
                    row["e"].append(d["value"] - truth.dimensions.get(d["name"], more_truth.get(d["name"])))
                    row["u"].append(d["u"])
                    row["uf"].append(u_fit[d["name"]] or 0.0)
            if r.get("profile"):
                prof.append((r["profile"]["rms_mm"], r["profile"]["u_mm"]))
            print(f"draw {n}: verdict {r['verdict']}, {len(r['dimensions'])} dimensions", flush=True)
        # written after every calibration block: a run cut short still reports what it saw
        _report(rows, prof, n, k + 1, t_cal, t_meas, t_start)


def _report(rows, prof, n, n_cal, t_cal, t_meas, t_start) -> None:
    table, by_kind = [], {}
    for name, row in sorted(rows.items(), key=lambda it: (it[1]["kind"], it[0])):
        if row["kind"] == "position":
            errs = [("x", np.array(row["dx"]), row["ux"]), ("y", np.array(row["dy"]), row["uy"])]
        else:
            errs = [("", np.array(row["e"]), row["u"])]
        for axis, e, us in errs:
            if len(e) < 3:
                continue
            u = float(np.median(us))
            sd, bias = float(np.std(e, ddof=1)), float(np.mean(e))
            ratio = sd / u if u > 0 else float("inf")
            ok = (1 / GOAL_RATIO <= ratio <= GOAL_RATIO) and abs(bias) < u
            label = name + (f" ({axis})" if axis else "")
            table.append([label, row["kind"], len(e), f"{u * 1e3:.2f}", f"{np.median(row['uf']) * 1e3:.2f}",
                          f"{sd * 1e3:.2f}", f"{ratio:.2f}",
                          f"{bias * 1e3:+.2f}", "yes" if ok else "**no**"])
            by_kind.setdefault(row["kind"], []).append((ratio, abs(bias) < u, ok))
    if prof:
        pr = np.array(prof)
        ratio = float(np.median(pr[:, 0] / pr[:, 1]))
        ok = 1 / GOAL_RATIO <= ratio <= GOAL_RATIO
        table.append(["outer profile (per point RMS)", "profile", len(pr), f"{np.median(pr[:, 1]) * 1e3:.2f}", "",
                      f"{np.median(pr[:, 0]) * 1e3:.2f}", f"{ratio:.2f}", "n/a", "yes" if ok else "**no**"])
        by_kind.setdefault("profile", []).append((ratio, True, ok))
    summary = [[k, len(v), f"{np.median([x[0] for x in v]):.2f}", f"{min(x[0] for x in v):.2f}-{max(x[0] for x in v):.2f}",
                f"{sum(x[1] for x in v)}/{len(v)}", f"{sum(x[2] for x in v)}/{len(v)}"] for k, v in sorted(by_kind.items())]
    body = (
        f"{n} captures of `paper_part({THICKNESS_MM})` on the 8 MP station, {n_cal} calibrations (each from fresh "
        f"7x7 grid images, {N_POSES} poses) x {DRAWS_PER_CAL} draws (fresh noise and placement each), laser thickness "
        f"sigma {LASER_SIGMA_MM} mm. u: median reported standard uncertainty; sd: observed standard deviation of "
        f"value - truth; bias: mean of value - truth (µm). Goal: sd/u in [1/{GOAL_RATIO}, {GOAL_RATIO}] and |bias| < u.\n\n"
        "Per kind:\n\n"
        + md_table(["kind", "dimensions", "median sd/u", "range sd/u", "|bias| < u", "goal met"], summary)
        + "\n\nPer dimension:\n\n"
        + md_table(["dimension", "kind", "n", "u µm", "u_fit µm", "sd µm", "sd/u", "bias µm", "goal"], table)
        + f"\n\nTime: calibrations {t_cal:.0f} s, measurements {t_meas:.0f} s ({t_meas / max(n, 1):.2f} s each), "
        f"total {time.time() - t_start:.0f} s{' (quick mode)' if QUICK else ''}"
        f"{'' if n_cal == N_CAL else f' (partial: {n_cal} of {N_CAL} calibrations done)'}. With {n_cal} calibrations the "
        "calibration's share of the spread is sampled only that often: a dimension whose u is mostly calibration "
        "has a rough sd."
    )
    write_section("uncertainty", "Uncertainty: reported u against the observed spread", body)


if __name__ == "__main__":
    main()
