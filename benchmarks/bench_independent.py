"""Measurement on images of an independent renderer (``benchmarks/reference/raycast.py``,
which shares no code with ``sheetgauge.sim``): the 500 x 400 mm demo plate with 10 holes,
T = 1, 3, 5, 10 mm, walls darker than / equal to / brighter than the top face, a black top
and black walls (a backlight alone), flat and 70 %-vignetted backlight, measured through
``measure_part`` with the station's true camera and plane (so the numbers are the method's,
not the calibration's).

Per cell: holes found (of 10), the worst hole-diameter error and the worst error of the 45
hole-centre distances, against the renderer's exact geometry. Goal (issue "Real parts, real
light"): <= 0.01 mm at T <= 5 and <= 0.03 mm at T = 10 in every cell.

Every cell is rendered with ``--seeds`` noise seeds (default 2; the first is T, as in
the first version of this benchmark): the table gives the worst over the seeds and each
seed's worst, because at T = 1 mm one seed's verdict can differ from the next one's.

``--quick``: T = 3 only, flat backlight, one seed.
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import md_table, write_section  # noqa: E402
from reference.raycast import demo_plate, render_plate  # noqa: E402

from sheetgauge.core.pipeline import measure_part  # noqa: E402
from sheetgauge.sim import SimStation  # noqa: E402

TOP = 45.0  # a dark steel top face under room light (8-bit grey)
LIGHTINGS = {  # name: (top grey, wall grey)
    "wall darker": (TOP, 15.0),
    "wall equal": (TOP, TOP),
    "wall brighter": (TOP, 110.0),
    "all black": (12.0, 12.0),
}
GOAL_MM = {1: 0.01, 3: 0.01, 5: 0.01, 10: 0.03}
MATCH_MM = 2.0  # a measured circle belongs to the nearest true hole within this distance


def score(result, holes):
    circles = result.to_dict()["features"]["circles"]
    found, d_err, centres = 0, [], []
    for hx, hy, r in holes:
        best = min(circles, key=lambda c: (c["center"][0] - hx) ** 2 + (c["center"][1] - hy) ** 2, default=None)
        if best is None or np.hypot(best["center"][0] - hx, best["center"][1] - hy) > MATCH_MM:
            centres.append(None)
            continue
        found += 1
        d_err.append(best["diameter"] - 2 * r)
        centres.append(np.array(best["center"]))
    dist_err = []
    for (i, a), (j, b) in itertools.combinations(enumerate(centres), 2):
        if a is None or b is None:
            continue
        true = np.hypot(holes[i][0] - holes[j][0], holes[i][1] - holes[j][1])
        dist_err.append(float(np.linalg.norm(a - b) - true))
    worst = lambda v: float(np.max(np.abs(v))) if v else float("nan")  # noqa: E731
    return found, worst(d_err), worst(dist_err), len(dist_err)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--seeds", type=int, default=2, help="noise seeds per cell (T, T + 1000, ...)")
    args = ap.parse_args(argv)
    nseeds = 1 if args.quick else max(1, args.seeds)
    st = SimStation.default()
    K, dist, size = st.camera.camera_matrix, st.camera.dist_coeffs, st.camera.image_size
    outline, holes = demo_plate()
    thicknesses = [3] if args.quick else [1, 3, 5, 10]
    backlights = {"flat": 1.0} if args.quick else {"flat": 1.0, "70 % corners": 0.7}
    rows, fails, render_s, measure_s = [], 0, [], []
    for T, (lname, (top, wall)), (bname, gain) in itertools.product(thicknesses, LIGHTINGS.items(), backlights.items()):
        per_seed, warns = [], set()
        for k in range(nseeds):
            t0 = time.perf_counter()
            img = render_plate(K, dist, st.plane.rvec, st.plane.tvec, size, outline=outline, holes=holes,
                               thickness_mm=T, top=top, wall=wall, corner_gain=gain, seed=T + 1000 * k)
            t1 = time.perf_counter()
            res = measure_part(img, camera=st.camera, plane=st.plane, thickness_mm=float(T))
            t2 = time.perf_counter()
            render_s.append(t1 - t0)
            measure_s.append(t2 - t1)
            per_seed.append(score(res, holes))
            warns.update(res.to_dict().get("warnings") or [])
        found = min(p[0] for p in per_seed)
        dmax = max(p[1] for p in per_seed)
        cmax = max(p[2] for p in per_seed)
        npairs = min(p[3] for p in per_seed)
        ok = found == len(holes) and dmax <= GOAL_MM[T] and cmax <= GOAL_MM[T]
        fails += not ok
        each = lambda i: ", ".join(f"{p[i]:.4f}" for p in per_seed)  # noqa: E731
        warn = "; ".join(sorted(warns))[:90]
        rows.append([f"{T}", lname, bname, f"{found}/{len(holes)}", f"{dmax:.4f} ({each(1)})",
                     f"{cmax:.4f} ({each(2)})", f"{npairs}", f"{GOAL_MM[T]:.2f}", "met" if ok else "**missed**",
                     warn or "—"])
        print(rows[-1], flush=True)
    body = (
        "Independent ray-casting renderer (`benchmarks/reference/raycast.py`, no code shared with `sim/`), "
        "3296 × 2472, the station's camera, demo plate 500 × 400 mm with 10 holes (Ø 8–60 mm), 4 × 4 rays a pixel "
        "near the edges and 16 × 16 in the pixels an edge crosses, the backlight alone falling off, 8-bit, "
        f"blur σ 0.85 px, shot + read noise, {nseeds} noise seed(s) a cell; measured with the true camera and plane. "
        "Errors: the worst over the seeds, then each seed's worst in brackets.\n\n"
        + md_table(["T mm", "lighting", "backlight", "holes", "worst Ø error mm (per seed)",
                    "worst centre-distance error mm (per seed)", "pairs", "goal mm", "goal", "warnings"], rows)
        + f"\n\nCells missing the goal: {fails} of {len(rows)}. Median render {np.median(render_s):.1f} s, "
        f"median measurement {np.median(measure_s) * 1000:.0f} ms (wall clock, loaded machine).\n"
    )
    write_section("independent", "Measurement on an independent renderer (walls darker / equal / brighter)", body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
