"""Benchmark: time, peak memory, faces, STEP size and deviation of B-rep cells and lattices.

    python scripts/bench.py                       # P G D I-WP at porosity 0.7, N = 1 and 2, median of 3
    python scripts/bench.py --cells 1 2 4 --repeat 1

Writes docs/benchmarks.md (the README quotes it). Speed targets live here, not in tests.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import statistics
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tpms_cad import __version__, build_brep, export_step, make_spec  # noqa: E402


def run_case(name: str, porosity: float, cells: int, repeat: int) -> dict:
    times, result, size = [], None, 0
    for _ in range(repeat):
        spec = make_spec(name, porosity=porosity, cells=cells)  # level solve is cached after the first
        t0 = time.perf_counter()
        result = build_brep(spec)
        with tempfile.TemporaryDirectory() as tmp:
            size = export_step(result.shape, os.path.join(tmp, "b.step"), spec.describe())
        times.append(time.perf_counter() - t0)
    assert result is not None
    rep = result.report()
    return {
        "type": name, "porosity": porosity, "cells": cells,
        "seconds": statistics.median(times), "runs": repeat,
        "faces": rep["faces"], "bspline": rep["faces_by_kind"].get("bsplinesurface", 0),
        "planar": rep["faces_by_kind"].get("plane", 0), "step_mb": size / 1e6,
        "deviation": rep["deviation_max_over_cell"], "vf_error": rep["volume_fraction"] - spec.volume_fraction,
        "valid": rep["valid"] and rep["free_edges"] == 0,
        "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--types", nargs="+", default=["primitive", "gyroid", "diamond", "iwp"])
    ap.add_argument("--porosity", type=float, default=0.7)
    ap.add_argument("--cells", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs" / "benchmarks.md"))
    args = ap.parse_args()
    rows = []
    for name in args.types:
        for n in args.cells:
            row = run_case(name, args.porosity, n, args.repeat)
            rows.append(row)
            print(f"{name:10} N={n}  {row['seconds']:7.1f} s  {row['faces']:6d} faces  {row['step_mb']:7.1f} MB  "
                  f"dev {row['deviation']:.1e}  valid {row['valid']}", flush=True)
    lines = [
        "# Benchmarks",
        "",
        f"Made by `python scripts/bench.py {' '.join(sys.argv[1:])}`".rstrip() + f" on {datetime.now(timezone.utc):%Y-%m-%d}, "
        f"tpms-cad {__version__}, {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}.",
        "Time = build (skeleton, fit, assemble, checks) + STEP write, median of the runs; the level solve",
        "(about 4 s per type, cached) is not included. Peak memory is the process maximum so far.",
        "",
        "| type | porosity | cells | time (s) | faces (B-spline + planar) | STEP (MB) | max deviation / L | VF error | valid, 0 free edges | peak RSS (MB) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['type']} | {r['porosity']} | {r['cells']}³ | {r['seconds']:.1f} | {r['faces']} ({r['bspline']} + {r['planar']}) "
            f"| {r['step_mb']:.1f} | {r['deviation']:.1e} | {r['vf_error']:+.1e} | {r['valid']} | {r['peak_mb']:.0f} |"
        )
    Path(args.out).write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
