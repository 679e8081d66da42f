"""Per-stage CPU time of the 8 MP measurement, and its results for bit-identity checks.

The four parts of ``bench_measurement.py``'s speed subsection (paper part T=3, slots +
rectangles T=3, demo 500x400 T=3, perforated 400 holes T=2; SimStation.default(),
seed 5, mm mode with each part's program), rendered once and cached as pickles.

    python benchmarks/profile_pipeline.py time [parts] [runs]    per-stage CPU ms, Canny ratio
    python benchmarks/profile_pipeline.py dump TAG [parts]       results -> CACHE/res_<part>_<TAG>.pkl
    python benchmarks/profile_pipeline.py compare TAG1 TAG2      bit-identity of two dumps
    python benchmarks/profile_pipeline.py profile PART [STAGE_FN] cProfile (of one stage function)

``parts``: comma-separated from paper, slots, demo, perf (default: all).  Stage times are
CPU (``time.process_time``, every thread), not wall: on a shared machine wall time is
noise; a bare ``cv2.Canny(img, 50, 150)`` timed in the same loop gives the ratio to quote.
A dump is ``measure_part(...).to_dict()`` without ``timings_ms``; ``compare`` walks two
dumps and lists every value that differs (floats compared exactly) with the largest
absolute difference.  Cache: ``$SHEETGAUGE_PROFILE_CACHE`` or ``/tmp/sheetgauge_profile``.
"""

from __future__ import annotations

import math
import os
import pickle
import sys
import time
import types
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tests" / "core"))
from measure_synth import program_from_sim  # noqa: E402

import sheetgauge.core.pipeline as pipeline  # noqa: E402
from sheetgauge.core.parts import PartProgram  # noqa: E402
from sheetgauge.sim import SimStation, paper_part  # noqa: E402
from sheetgauge.sim.geometry import demo_part, perforated_plate, slotted_part  # noqa: E402

CACHE = Path(os.environ.get("SHEETGAUGE_PROFILE_CACHE", "/tmp/sheetgauge_profile"))
PARTS = {"paper": lambda: paper_part(3.0), "slots": lambda: slotted_part(3.0), "demo": lambda: demo_part(3.0),
         "perf": lambda: perforated_plate(2.0)}


def scene(name: str) -> dict:
    """The rendered image, true camera and plane, thickness and program of a part."""
    f = CACHE / f"{name}.pkl"
    if f.exists():
        return pickle.loads(f.read_bytes())
    part = PARTS[name]()
    img, truth = SimStation.default().render_part(part, seed=5)
    d = dict(img=img, cam=truth.camera(), plane=truth.plane(), T=part.thickness_mm, prog=program_from_sim(part))
    CACHE.mkdir(parents=True, exist_ok=True)
    f.write_bytes(pickle.dumps(d))
    return d


def run(d: dict):
    return pipeline.measure_part(d["img"], camera=d["cam"], plane=d["plane"], thickness_mm=d["T"],
                                 part=PartProgram.from_dict(d["prog"]))


def stage_cpu(names: list[str], runs: int) -> None:
    """Median per-stage CPU (the pipeline's own stage timer on process_time)."""
    import cv2

    pipeline.time = types.SimpleNamespace(perf_counter=time.process_time)
    try:
        for n in names:
            d = scene(n)
            run(d)
            cpu, canny, stages = [], [], []
            for _ in range(runs):
                c = time.process_time()
                cv2.Canny(d["img"], 50, 150)
                canny.append((time.process_time() - c) * 1e3)
                c = time.process_time()
                r = run(d)
                cpu.append((time.process_time() - c) * 1e3)
                stages.append(r.timings_ms)
            cm = float(np.median(canny))
            med = {k: float(np.median([s[k] for s in stages])) for k in stages[0]}
            print(f"{n}: CPU {np.median(cpu):.0f} ms = {np.median(cpu) / cm:.1f} Canny (Canny {cm:.1f} ms, median of {runs}) | "
                  + ", ".join(f"{k} {v:.1f}" for k, v in med.items()), flush=True)
    finally:
        pipeline.time = time


def dump(tag: str, names: list[str]) -> None:
    for n in names:
        x = run(scene(n)).to_dict()
        x.pop("timings_ms", None)
        (CACHE / f"res_{n}_{tag}.pkl").write_bytes(pickle.dumps(x))
        print(f"{n}: dumped", flush=True)


def _walk(a, b, path: str, out: list) -> None:
    if isinstance(a, dict):
        if not isinstance(b, dict) or set(a) != set(b):
            out.append((path, "keys", None))
            return
        for k in a:
            _walk(a[k], b[k], f"{path}.{k}", out)
    elif isinstance(a, (list, tuple)):
        if not isinstance(b, (list, tuple)) or len(a) != len(b):
            out.append((path, "length", None))
            return
        for i, (x, y) in enumerate(zip(a, b)):
            _walk(x, y, f"{path}[{i}]", out)
    elif isinstance(a, float):
        if not (a == b or (math.isnan(a) and isinstance(b, float) and math.isnan(b))):
            out.append((path, "float", abs(a - b) if isinstance(b, (int, float)) else None))
    elif type(a) is not type(b) or a != b:
        out.append((path, "value", None))


def compare(tag1: str, tag2: str, names: list[str]) -> bool:
    same = True
    for n in names:
        a = pickle.loads((CACHE / f"res_{n}_{tag1}.pkl").read_bytes())
        b = pickle.loads((CACHE / f"res_{n}_{tag2}.pkl").read_bytes())
        out: list = []
        _walk(a, b, n, out)
        if out:
            same = False
            worst = max((d for *_, d in out if d is not None), default=None)
            print(f"{n}: {len(out)} values differ (largest absolute difference {worst}); first: {out[:5]}")
        else:
            print(f"{n}: bit-identical")
    return same


def profile(name: str, fn: str | None) -> None:
    import cProfile
    import pstats

    d = scene(name)
    run(d)
    pr = cProfile.Profile()
    if fn:
        orig = getattr(pipeline, fn)

        def wrapped(*a, **k):
            pr.enable()
            try:
                return orig(*a, **k)
            finally:
                pr.disable()

        setattr(pipeline, fn, wrapped)
        run(d)
        setattr(pipeline, fn, orig)
    else:
        pr.enable()
        run(d)
        pr.disable()
    pstats.Stats(pr).sort_stats("tottime").print_stats(30)


def main(argv: list[str]) -> None:
    mode = argv[1] if len(argv) > 1 else "time"
    if mode == "time":
        stage_cpu(argv[2].split(",") if len(argv) > 2 else list(PARTS), int(argv[3]) if len(argv) > 3 else 5)
    elif mode == "dump":
        dump(argv[2], argv[3].split(",") if len(argv) > 3 else list(PARTS))
    elif mode == "compare":
        sys.exit(0 if compare(argv[2], argv[3], argv[4].split(",") if len(argv) > 4 else list(PARTS)) else 1)
    elif mode == "profile":
        profile(argv[2], argv[3] if len(argv) > 3 else None)
    else:
        raise SystemExit(__doc__)


if __name__ == "__main__":
    main(sys.argv)
