"""Shared by the benchmark scripts: print a section and store it for RESULTS.md.

Each benchmark writes its own ``benchmarks/results/<name>.md``; ``run_all.py`` joins
them into ``benchmarks/RESULTS.md`` so that benchmarks can run one at a time.
"""

from __future__ import annotations

import datetime as _dt
import os
import platform
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS_DIR = HERE / "results"


def machine_line() -> str:
    import cv2
    import numpy as np

    return (
        f"{_dt.datetime.now(_dt.timezone.utc):%Y-%m-%d %H:%M UTC}, {platform.machine()}, "
        f"{os.cpu_count()} cores, Python {platform.python_version()}, numpy {np.__version__}, "
        f"OpenCV {cv2.__version__} ({cv2.getNumThreads()} threads)"
    )


def write_section(name: str, title: str, body: str) -> Path:
    """Print ``body`` and save it as ``results/<name>.md`` under a heading."""
    text = f"## {title}\n\n_Run: {machine_line()}; reproduce with `python benchmarks/bench_{name}.py`._\n\n{body.rstrip()}\n"
    print(text)
    RESULTS_DIR.mkdir(exist_ok=True)
    path = RESULTS_DIR / f"{name}.md"
    path.write_text(text, encoding="utf-8")
    return path


def md_table(header: list[str], rows: list[list]) -> str:
    """A GitHub-markdown table; floats are printed as given (format them first)."""
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)
