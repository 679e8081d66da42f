"""Run every benchmark (``bench_*.py``) and join their sections into RESULTS.md.

Usage: ``python benchmarks/run_all.py [name ...]`` (names without ``bench_``/``.py``
run only those; the other sections are kept from their last run);
``python benchmarks/run_all.py --join`` only rebuilds RESULTS.md from the stored sections.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main(argv: list[str]) -> int:
    scripts = sorted(HERE.glob("bench_*.py"))
    if argv == ["--join"]:
        scripts = []
    elif argv:
        scripts = [s for s in scripts if s.stem.removeprefix("bench_") in argv]
    failed = []
    for script in scripts:
        print(f"=== {script.name}", flush=True)
        if subprocess.call([sys.executable, str(script)], cwd=HERE.parent) != 0:
            failed.append(script.name)
    sections = sorted((HERE / "results").glob("*.md"))
    head = "# SheetGauge benchmark results\n\nWritten by `make bench` (`benchmarks/run_all.py`); each section says when it ran and how to rerun it alone.\n\n"
    (HERE / "RESULTS.md").write_text(head + "\n".join(p.read_text(encoding="utf-8") for p in sections), encoding="utf-8")
    if failed:
        print("failed:", ", ".join(failed), file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
