"""One cell of ``bench_independent.py``, taken apart: per-hole errors, the wall share the
measurement pooled against the renderer's, and the same image measured again with the
renderer's wall grey given to the edge fit.  A diagnostic, not a benchmark (``run_all.py``
does not run it; it writes no results section).

Usage::

    python benchmarks/independent_cell.py --T 1 --lighting "wall darker" --backlight flat \\
        [--seed 1] [--no-noise] [--ss 4] [--ss-edge 16]

``--ss-edge 0`` renders as the renderer's first version did (4 x 4 rays a pixel near the
edges, nothing finer; with a flat backlight that is the first version's image exactly).

The wall share and the known-wall run read the measurement from the inside: they wrap
``sheetgauge.core.pipeline``'s ``upper_edges`` and ``fit_edge_profiles`` for the run.
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_independent import LIGHTINGS  # noqa: E402
from reference.raycast import demo_plate, render_plate  # noqa: E402

import sheetgauge.core.pipeline as pipeline  # noqa: E402
from sheetgauge.sim import SimStation  # noqa: E402

BACK = 225.0  # the renderer's backlight grey (its default)
BACKLIGHTS = {"flat": 1.0, "70 % corners": 0.7}


def per_hole(result, holes):
    """Diameter errors, centre errors (mm) per true hole, and the 45 centre-distance errors."""
    circles = result.to_dict()["features"]["circles"]
    d_err, c_err = [], []
    for hx, hy, r in holes:
        best = min(circles, key=lambda c: (c["center"][0] - hx) ** 2 + (c["center"][1] - hy) ** 2)
        d_err.append(best["diameter"] - 2 * r)
        c_err.append((best["center"][0] - hx, best["center"][1] - hy))
    c_err = np.array(c_err)
    dist_err = []
    for i, j in itertools.combinations(range(len(holes)), 2):
        a, b = np.array(holes[i][:2]) + c_err[i], np.array(holes[j][:2]) + c_err[j]
        dist_err.append(np.linalg.norm(a - b) - np.hypot(holes[i][0] - holes[j][0], holes[i][1] - holes[j][1]))
    return np.array(d_err), c_err, np.array(dist_err)


def measure(img, st, T, wall_grey=None):
    """measure_part, recording the pooled wall share; ``wall_grey`` given to the edge fit."""
    seen = {}
    ue, fep = pipeline.upper_edges, pipeline.fit_edge_profiles

    def upper_edges(*a, **k):
        r = ue(*a, **k)
        seen.update(w=r.wall_share, se=r.wall_share_se, sigma=float(np.median(r.sigma)))
        return r

    def fit_edge_profiles(*a, **k):
        if wall_grey is not None and k.get("wall_grey") is None:
            k["wall_grey"] = wall_grey
        return fep(*a, **k)

    pipeline.upper_edges, pipeline.fit_edge_profiles = upper_edges, fit_edge_profiles
    try:
        res = pipeline.measure_part(img, camera=st.camera, plane=st.plane, thickness_mm=float(T))
    finally:
        pipeline.upper_edges, pipeline.fit_edge_profiles = ue, fep
    return res, seen


def report(label, res, holes, seen):
    d, c, dist = per_hole(res, holes)
    w = seen.get("w", float("nan"))
    print(f"{label}: worst Ø {np.abs(d).max():.4f} mm (mean {d.mean():+.4f}), worst centre distance "
          f"{np.abs(dist).max():.4f} mm; pooled wall share {w:+.3f} ± {seen.get('se', 0):.3f}, σ {seen.get('sigma', 0):.4f} px")
    u = [d["u"] for d in res.to_dict().get("dimensions", []) if d.get("kind") == "diameter"]
    if u:
        print(f"  reported u of the diameters {min(u):.4f}-{max(u):.4f} mm")
    print("  Ø error per hole  ", " ".join(f"{v:+.4f}" for v in d))
    print("  centre x error    ", " ".join(f"{v:+.4f}" for v in c[:, 0]))
    print("  centre y error    ", " ".join(f"{v:+.4f}" for v in c[:, 1]))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--T", type=float, default=1.0)
    ap.add_argument("--lighting", choices=list(LIGHTINGS), default="wall darker")
    ap.add_argument("--backlight", choices=list(BACKLIGHTS), default="flat")
    ap.add_argument("--seed", type=int, default=None, help="noise seed (default T, as the benchmark's first)")
    ap.add_argument("--no-noise", action="store_true")
    ap.add_argument("--ss", type=int, default=4)
    ap.add_argument("--ss-edge", type=int, default=16)
    args = ap.parse_args(argv)
    st = SimStation.default()
    outline, holes = demo_plate()
    top, wall = LIGHTINGS[args.lighting]
    noise = {"read_noise_dn": 0.0, "gain_e_per_dn": 1e12} if args.no_noise else {}
    seed = int(args.T) if args.seed is None else args.seed
    t0 = time.perf_counter()
    img = render_plate(st.camera.camera_matrix, st.camera.dist_coeffs, st.plane.rvec, st.plane.tvec,
                       st.camera.image_size, outline=outline, holes=holes, thickness_mm=args.T, top=top, wall=wall,
                       corner_gain=BACKLIGHTS[args.backlight], ss=args.ss, ss_edge=args.ss_edge, seed=seed, **noise)
    print(f"T {args.T:g} mm, {args.lighting}, {args.backlight}, seed {seed}, noise {'off' if args.no_noise else 'on'}, "
          f"rays {args.ss}x{args.ss} / {args.ss_edge}x{args.ss_edge}; rendered in {time.perf_counter() - t0:.1f} s; "
          f"true wall share (flat) {(wall - top) / (BACK - top):+.3f}")
    print("  holes (x, y, Ø) ", " ".join(f"({hx:g},{hy:g},{2 * r:g})" for hx, hy, r in holes))
    res, seen = measure(img, st, args.T)
    report("pooled wall grey", res, holes, seen)
    res, seen = measure(img, st, args.T, wall_grey=wall)
    report("the renderer's wall grey given", res, holes, seen)
    return 0


if __name__ == "__main__":
    sys.exit(main())
