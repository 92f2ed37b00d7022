"""Benchmark: time, peak memory, faces, STEP size and deviation of B-rep cells and lattices.

    python scripts/bench.py                       # P G D I-WP at porosity 0.7, N = 1..4, 2 jobs
    python scripts/bench.py --cells 1 2 --repeat 3 --jobs 1

Every case runs in a fresh process, so its peak memory is its own. The biggest cases start
first (they set the wall time and the memory high-water mark). Writes docs/benchmarks.md (the
README quotes it). Speed targets live here, not in tests.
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
from concurrent.futures import ProcessPoolExecutor
from datetime import datetime, timezone
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tpms_cad import __version__, build_brep, export_step, make_spec  # noqa: E402


def run_case(case: tuple[str, float, int, int]) -> dict:
    name, porosity, cells, repeat = case
    build, write, result, size = [], [], None, 0
    for _ in range(repeat):
        spec = make_spec(name, porosity=porosity, cells=cells)  # level solve is cached after the first
        t0 = time.perf_counter()
        result = build_brep(spec)
        t1 = time.perf_counter()
        with tempfile.TemporaryDirectory() as tmp:
            size = export_step(result.shape, os.path.join(tmp, "b.step"), spec.describe())
        build.append(t1 - t0)
        write.append(time.perf_counter() - t1)
    assert result is not None
    rep = result.report()
    row = {
        "type": name, "porosity": porosity, "cells": cells, "runs": repeat,
        "build_s": statistics.median(build), "write_s": statistics.median(write),
        "faces": rep["faces"], "bspline": rep["faces_by_kind"].get("bsplinesurface", 0),
        "planar": rep["faces_by_kind"].get("plane", 0), "step_mb": size / 1e6,
        "deviation": rep["deviation_max_over_cell"], "vf_error": rep["volume_fraction"] - spec.volume_fraction,
        "valid": rep["valid"] and rep["free_edges"] == 0 and not rep["failures"],
        "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }
    print(f"{name:10} N={cells}  build {row['build_s']:7.1f} s  write {row['write_s']:6.1f} s  {row['faces']:6d} faces  "
          f"{row['step_mb']:7.1f} MB  peak {row['peak_mb']:6.0f} MB  valid {row['valid']}", flush=True)
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--types", nargs="+", default=["primitive", "gyroid", "diamond", "iwp"])
    ap.add_argument("--porosity", type=float, default=0.7)
    ap.add_argument("--cells", type=int, nargs="+", default=[1, 2, 3, 4])
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs" / "benchmarks.md"))
    args = ap.parse_args()
    cases = [(name, args.porosity, n, args.repeat) for name in args.types for n in args.cells]
    by_size = sorted(cases, key=lambda c: (-c[2], c[0] != "iwp"))  # largest first: shortest wall time
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.jobs, max_tasks_per_child=1) as pool:
        done = dict(zip(by_size, pool.map(run_case, by_size)))
    wall = time.perf_counter() - t0
    rows = [done[c] for c in cases]
    lines = [
        "# Benchmarks",
        "",
        f"Made by `{' '.join(['python scripts/bench.py', *sys.argv[1:]])}` on {datetime.now(timezone.utc):%Y-%m-%d}, "
        f"tpms-cad {__version__}, {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}.",
        f"{args.jobs} cases at a time, each in its own process; {wall / 60:.0f} min in all. Build = skeleton,",
        "fit, assemble and every check (validity, free edges, volume, deviation); write = STEP export;",
        f"median of {args.repeat} run(s). The level solve (about 4 s per type, cached) is not included.",
        "Peak RSS is the case's own process.",
        "",
        "| type | porosity | cells | build (s) | STEP write (s) | faces (B-spline + planar) | STEP (MB) "
        "| max deviation / L | VF error | all checks pass | peak RSS (MB) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['type']} | {r['porosity']} | {r['cells']}³ | {r['build_s']:.1f} | {r['write_s']:.1f} "
            f"| {r['faces']} ({r['bspline']} + {r['planar']}) | {r['step_mb']:.1f} | {r['deviation']:.1e} "
            f"| {r['vf_error']:+.1e} | {r['valid']} | {r['peak_mb']:.0f} |"
        )
    Path(args.out).write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
