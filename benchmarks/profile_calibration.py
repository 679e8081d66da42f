"""Where one calibration's time goes: the calibration of ``bench_uncertainty`` (4 fresh
poses of the 7x7 grid and a plane image on the 8 MP station, rendered, detected,
calibrated), each step timed in wall and CPU time (process time, all threads: on a
shared machine the wall time is mostly waiting), and ``detect_calibration_targets``
and ``calibrate`` profiled in CPU time.

Run: ``python benchmarks/profile_calibration.py [--top=N] [--dump=PREFIX]`` (not part
of ``run_all.py``; ``--dump`` keeps the ``.prof`` files for ``pstats``/snakeviz).
"""

from __future__ import annotations

import cProfile
import pstats
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "backend"))

from bench_calibration import _poses  # noqa: E402

from sheetgauge.core.calibration import calibrate, detect_calibration_targets  # noqa: E402
from sheetgauge.sim.sensor import Sensor  # noqa: E402
from sheetgauge.sim.station import default_camera, default_plane  # noqa: E402
from sheetgauge.sim.targets import circle_grid_target, render_target, target_pose  # noqa: E402

TOP = int(next((a.split("=")[1] for a in sys.argv if a.startswith("--top=")), "25"))
DUMP = next((a.split("=", 1)[1] for a in sys.argv if a.startswith("--dump=")), None)


def _timed(fn):
    t, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - t, time.process_time() - c


def main() -> None:
    k = 0  # bench_uncertainty's first calibration
    cam, plane = default_camera(), default_plane()
    tgt = circle_grid_target(7, 7, 40.0, 20.0, plate_thickness_mm=3.0)
    rng = np.random.default_rng(500 + k)
    sensor = Sensor(read_noise_dn=1.0)

    def render():
        imgs = [(f"pose{i:02d}", render_target(cam, tgt, p, sensor=sensor, seed=20_000 + 100 * k + i)[0])
                for i, p in enumerate(_poses(plane, tgt, 4, rng))]
        flat = target_pose(plane, tgt, center_xy_mm=tuple(rng.uniform(-20, 20, 2)), rotation_deg=float(rng.uniform(-5, 5)))
        return imgs, render_target(cam, tgt, flat, sensor=sensor, seed=30_000 + k)[0]

    (imgs, pim), w_r, c_r = _timed(render)
    profs = {}

    def profiled(name, fn):
        pr = cProfile.Profile(time.process_time)
        pr.enable()
        try:
            return fn()
        finally:
            pr.disable()
            profs[name] = pr

    det, w_d, c_d = _timed(lambda: profiled("detect", lambda: detect_calibration_targets(imgs, tgt.to_dict(), pim)))
    res, w_c, c_c = _timed(lambda: profiled("calibrate", lambda: calibrate(None, None, None, detections=det)))
    h, w = imgs[0][1].shape[:2]
    print(f"{len(imgs)} poses + plane image, {w}x{h}; mean reprojection {res.mean_reprojection_px:.4f} px")
    print(f"render     {w_r:7.1f} s wall {c_r:7.1f} s CPU")
    print(f"detect     {w_d:7.1f} s wall {c_d:7.1f} s CPU ({c_d / (len(imgs) + 1):.2f} s CPU an image)")
    print(f"calibrate  {w_c:7.1f} s wall {c_c:7.1f} s CPU")
    for name, pr in profs.items():
        print(f"\n===== {name} (CPU time, cumulative)")
        st = pstats.Stats(pr)
        st.sort_stats("cumulative").print_stats(TOP)
        if DUMP:
            st.dump_stats(f"{DUMP}-{name}.prof")


if __name__ == "__main__":
    main()
