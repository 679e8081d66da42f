"""Part programs from DXF drawings: how long a drawing takes to become a program, and
how large the program's dimension set is, up to a 1936-hole perforated plate.

Issue 12's figure: a 1000-hole DXF becomes a program in under 5 s with a bounded
dimension set (it was every pair of holes: ~500 000 dimensions, 49 s, 113 MB a record).
Measured twice: ``core.parts.part_from_dxf`` alone (median of 5 runs, 3 for the largest
plate), and ``POST /api/v1/parts`` on the real server (upload, parse, store, answer;
median of 3). The baseline timed in the same run is reading the same DXF with ezdxf
alone (what any DXF program needs), so the ratio holds on a loaded machine.

Run: ``python benchmarks/bench_programs.py``.
"""

from __future__ import annotations

import io
import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "backend"))

from _results import md_table, write_section  # noqa: E402
from _server import live_server  # noqa: E402

from sheetgauge.core.parts import MAX_AUTO_LINE_DISTANCES, part_from_dxf  # noqa: E402

GOAL_S = 5.0
SIDES = (10, 20, 32, 44)  # 100, 400, 1024, 1936 holes (a program takes at most MAX_PROGRAM_HOLES = 2000)


def plate_dxf(n_side: int, pitch_mm: float = 10.0, pieces: int = 40) -> bytes:
    """A square plate of ``n_side`` x ``n_side`` round holes (Ø 4 mm) at ``pitch_mm``,
    its outline as LINE entities in ``pieces`` per side, shuffled and half reversed (the
    chaining must not depend on the order a CAD system wrote them in)."""
    import ezdxf

    doc = ezdxf.new()
    msp = doc.modelspace()
    L = pitch_mm * (n_side + 1)
    corners = [(0, 0), (L, 0), (L, L), (0, L), (0, 0)]
    segs = []
    for a, b in zip(corners, corners[1:]):
        a, b = np.array(a, float), np.array(b, float)
        segs += [(tuple(a + (b - a) * i / pieces), tuple(a + (b - a) * (i + 1) / pieces)) for i in range(pieces)]
    rng = np.random.default_rng(0)
    rng.shuffle(segs)
    for j, (p, q) in enumerate(segs):
        msp.add_line(*((q, p) if j % 2 else (p, q)))
    for i in range(n_side):
        for j in range(n_side):
            msp.add_circle((pitch_mm * (i + 1), pitch_mm * (j + 1)), 2.0)
    s = io.StringIO()
    doc.write(s)
    return s.getvalue().encode()


def _median_s(fn, n: int) -> float:
    ts = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def core_rows() -> tuple[list, dict]:
    import ezdxf

    rows, figs = [], {}
    for n_side in SIDES:
        data = plate_dxf(n_side)
        n = 3 if n_side >= 44 else 5
        t_read = _median_s(lambda: ezdxf.read(io.StringIO(data.decode())), n)
        t_prog = _median_s(lambda: part_from_dxf(data), n)
        p = part_from_dxf(data)
        kinds = [d.kind for d in p.dimensions]
        size = len(json.dumps(p.to_dict()))
        bound = 2 * len(p.holes) + MAX_AUTO_LINE_DISTANCES
        figs[n_side] = {"holes": len(p.holes), "dims": len(p.dimensions), "s": t_prog, "read_s": t_read}
        rows.append([str(len(p.holes)), f"{len(data) / 1e6:.2f}", str(len(p.dimensions)),
                     f"{kinds.count('diameter')} / {kinds.count('position')} / {kinds.count('line_distance')}",
                     f"{bound}", f"{size / 1e3:.0f}", f"{t_read * 1e3:.0f}", f"{t_prog * 1e3:.0f}",
                     f"{t_prog / t_read:.1f}"])
    return rows, figs


def http_rows(n_side: int = 32, runs: int = 3) -> tuple[list, dict]:
    import httpx

    data = plate_dxf(n_side)
    rows, ts = [], []
    with live_server() as (base, key):
        with httpx.Client(base_url=base, headers={"Authorization": f"Bearer {key}"}, timeout=300.0) as c:
            for k in range(runs + 1):  # the first warms the server up, not counted
                t = time.perf_counter()
                r = c.post("/parts", data={"name": f"perforated-{k}", "thickness_mm": "1.5"},
                           files={"dxf": ("plate.dxf", data, "application/dxf")})
                dt = time.perf_counter() - t
                if r.status_code != 201:
                    raise RuntimeError(f"POST /parts: {r.status_code} {r.text[:300]}")
                prog = r.json()["program"]
                t = time.perf_counter()
                offset, seen = 0, 0
                while offset is not None:
                    page = c.get(f"/parts/{r.json()['id']}/dimensions", params={"offset": offset, "limit": 1000}).json()
                    seen += len(page["items"])
                    offset = page["next_offset"]
                dt_pages = time.perf_counter() - t
                if k == 0:
                    continue
                ts.append(dt)
                rows.append([str(k), str(len(prog["holes"])), str(len(prog["dimensions"])), str(seen),
                             f"{len(r.content) / 1e3:.0f}", f"{dt * 1e3:.0f}", f"{dt_pages * 1e3:.0f}"])
    return rows, {"median_s": float(np.median(ts))}


def main() -> None:
    t0 = time.time()
    crow, cf = core_rows()
    hrow, hf = http_rows()
    n1k = cf[32]
    met = hf["median_s"] < GOAL_S and n1k["dims"] <= 2 * n1k["holes"] + MAX_AUTO_LINE_DISTANCES
    body = (
        "Square plates of n × n round holes at 10 mm pitch, the outline as 160 shuffled LINE pieces "
        "(`plate_dxf`); the default dimension set: each hole's diameter and its position in the outline's "
        f"datum frame, and at most {MAX_AUTO_LINE_DISTANCES} outline line distances.\n\n"
        "`core.parts.part_from_dxf` (median of 5 runs, 3 for 1936 holes; 'ezdxf read' = reading the same "
        "file with ezdxf alone, the baseline of the ratio):\n\n"
        + md_table(["holes", "DXF MB", "dimensions", "diameter / position / line", "bound 2n + lines",
                    "program JSON kB", "ezdxf read ms", "program ms", "ratio"], crow)
        + "\n\n`POST /api/v1/parts` with the 1024-hole DXF on the real server (SQLite; median of 3 after one "
        "warm-up), then its dimensions read back a page of 1000 at a time:\n\n"
        + md_table(["run", "holes", "dimensions", "dimensions paged", "answer kB", "POST ms", "pages ms"], hrow)
        + f"\n\nGoal (issue 12): a 1000-hole DXF becomes a program in under {GOAL_S:g} s with a bounded dimension "
        f"set: POST median **{hf['median_s'] * 1e3:.0f} ms**, {n1k['dims']} dimensions for {n1k['holes']} holes "
        f"(**{'met' if met else 'not met'}**). The cost grows linearly with the holes: "
        + ", ".join(f"{f['holes']} holes {f['s'] * 1e3:.0f} ms" for f in cf.values())
        + f".\n\nTotal {time.time() - t0:.0f} s."
    )
    write_section("programs", "Part programs from DXF: time and dimension set", body)


if __name__ == "__main__":
    main()
