"""Benchmark the command a user types: wall time, peak memory, faces, STEP size, deviation.

    python scripts/bench.py                  # P G D I-WP at porosity 0.7, N = 1, 2, 4; 6 for G and I-WP;
                                             # and G, D cells at tolerance 1e-2 ... 1e-5 L
    python scripts/bench.py --cells 1 2 --no-tolerances --no-large

Every case is `tpms-cad unitcell|lattice ... --json --quiet -o case.step` in a fresh process,
timed from its start (Python start-up, imports and the level solve included) to its exit; its
peak memory is the largest sum of the proportional set sizes of the command and the processes it
forks (budget.run_measured; one case at a time, in a worker process of its own). Unit cells
run in rounds (every cell case once per round, REPEATS rounds), each round after a fixed probe
of the machine's speed, so that a slow minute shows instead of landing on one row. Writes
docs/benchmarks.md, which the README quotes. Speed and size targets live here, not in tests.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from datetime import datetime, timezone
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tpms_cad import __version__  # noqa: E402
from tpms_cad.budget import run_measured  # noqa: E402

CLI = [sys.executable, "-m", "tpms_cad.cli"]
REPEATS = 5  # unit cells: the median of this many runs (a cell's few seconds vary by +-15 % here)
PROBE = "s = 0\nfor i in range(6_000_000):\n    s += i * i"  # the machine's speed in a minute: see probe_seconds
FILL_HEADING = "## Implant-shaped fills (tpms-cad fill)"

# implant-shaped fills (issue 11): (label, fill arguments)
FILLS = [
    ("cylinder D 10 x H 5, gyroid 0.7, 2 mm cells", ["--cylinder", "10", "5", "--type", "gyroid", "--porosity", "0.7",
                                                     "--cell-size", "2"]),
    ("the same, skin 0.5 mm", ["--cylinder", "10", "5", "--type", "gyroid", "--porosity", "0.7", "--cell-size", "2",
                               "--skin", "0.5"]),
    ("tube D 12 / 6 x H 8, diamond 0.6, 3 mm cells, skin 0.4 mm",
     ["--tube", "12", "6", "8", "--type", "diamond", "--porosity", "0.6", "--cell-size", "3", "--skin", "0.4"]),
]


def run_fill(case: tuple[str, list[str]]) -> dict:
    """One fill command, then gmsh on its STEP (separately timed: the mesh is not part of the fill)."""
    label, fill_args = case
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "case.step")
        t0 = time.perf_counter()
        proc, peak = run_measured(CLI + ["fill", *fill_args, "--json", "-q", "-o", out])
        wall = time.perf_counter() - t0
        peak /= 1e6
        row = {"label": label, "command": "tpms-cad fill " + " ".join(fill_args) + " -o case.step", "wall_s": wall,
               "peak_mb": peak, "ok": proc.returncode == 0}
        if not row["ok"]:
            row["error"] = (proc.stderr.strip().splitlines() or ["?"])[-1]
            return row
        rep = json.loads(proc.stdout)
        row.update(step_mb=os.path.getsize(out) / 1e6, faces=rep["faces"], failures=rep["failures"],
                   porosity=rep["porosity_in_body"], dropped=rep["dropped_pieces"], seconds=rep["seconds"])
        t0 = time.perf_counter()
        mesh = subprocess.run(CLI + ["mesh", out, "-o", os.path.join(tmp, "case.msh"), "--json", "-q"],
                              capture_output=True, text=True)
        row["mesh_s"] = time.perf_counter() - t0
        if mesh.returncode == 0:
            m = json.loads(mesh.stdout)
            row.update(sicn=m["sicn_min"], tets=m["elements"])
        else:
            row["mesh_error"] = (mesh.stderr.strip().splitlines() or ["?"])[-1]
    print(f"{label}: {wall:6.1f} s  {row.get('step_mb', 0):7.2f} MB  peak {peak:6.0f} MB  ok {row['ok']}", flush=True)
    return row


def _fill_table(rows: list[dict]) -> list[str]:
    lines = ["| body and lattice | wall (s) | lattice / booleans / checks (s) | STEP (MB) | faces | porosity in body "
             "| dropped pieces | checks pass | peak memory (MB) | gmsh: tets, min SICN (s) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if not r["ok"]:
            lines.append(f"| {r['label']} | {r['wall_s']:.1f} | failed: {r['error']} |")
            continue
        s = r["seconds"]
        mesh = (f"{r['tets']}, {r['sicn']:.3f} ({r['mesh_s']:.0f})" if "sicn" in r else f"failed: {r['mesh_error']}")
        lines.append(f"| {r['label']} | {r['wall_s']:.1f} | {s['lattice']:.1f} / {s['booleans']:.1f} / {s['verify']:.1f} "
                     f"| {r['step_mb']:.2f} | {r['faces']} | {r['porosity']:.4f} | {r['dropped']} "
                     f"| {not r['failures']} | {r['peak_mb']:.0f} | {mesh} |")
    return lines


def run_once(case: tuple[str, float, int, float | None]) -> dict:
    """One run of a case's command in a child process; its peak memory is
    budget.run_measured's (the PSS of the command and its own children, summed)."""
    name, porosity, cells, tolerance = case
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "case.step")
        cmd = ["unitcell"] if cells == 1 else ["lattice", "--cells", str(cells)]
        cmd += ["--type", name, "--porosity", str(porosity), "--json", "--quiet", "-o", out]
        if tolerance is not None:
            cmd += ["--tolerance", f"{tolerance:g}"]
        t0 = time.perf_counter()
        proc, peak = run_measured(CLI + cmd)
        wall = time.perf_counter() - t0
        size = os.path.getsize(out) if os.path.exists(out) else 0
    row = {"type": name, "porosity": porosity, "cells": cells, "tolerance": tolerance, "wall_s": wall,
           "walls": [wall], "peak_mb": peak / 1e6, "step_mb": size / 1e6, "ok": proc.returncode == 0,
           "command": "tpms-cad " + " ".join(cmd[:-2] + ["-o", "case.step"])}
    if proc.returncode == 0:
        rep = json.loads(proc.stdout)
        row.update(faces=rep["faces"], bspline=rep["faces_by_kind"].get("bsplinesurface", 0),
                   planar=rep["faces_by_kind"].get("plane", 0), deviation=rep["deviation_max_over_cell"],
                   vf_error=rep["volume_fraction"] - rep["volume_fraction_target"],
                   edge_tol=rep["max_edge_tolerance_mm"] / rep["parameters"]["cell_size"],
                   tolerance=rep["parameters"]["tolerance"], valid=not rep["failures"])
    else:
        row["error"] = (proc.stderr.strip().splitlines() or ["?"])[-1]
    return row


def _printed(row: dict) -> dict:
    walls = "/".join(f"{w:.1f}" for w in row["walls"])
    print(f"{row['type']:10} N={row['cells']} tol={row['tolerance']}  {walls} s  {row['step_mb']:7.2f} MB  "
          f"peak {row['peak_mb']:6.0f} MB  {row.get('faces', '-')} faces  ok {row['ok']}", flush=True)
    return row


def probe_seconds() -> float:
    """Seconds of PROBE (pure Python) run on every core at once, one fresh process per core, the
    slowest's: how fast this machine was in that minute, both cores of it, as a command uses
    them. One core's loop has ranged 0.78-1.38 s here within a minute."""
    t0 = time.perf_counter()
    procs = [subprocess.Popen([sys.executable, "-c", PROBE]) for _ in range(os.cpu_count() or 1)]
    if any(proc.wait() != 0 for proc in procs):
        raise RuntimeError("the speed probe failed")
    return time.perf_counter() - t0


def run_cells(pool: ProcessPoolExecutor, cases: list[tuple], repeats: int) -> tuple[list[dict], list[float]]:
    """Unit cells in rounds: each round runs every case once (the probe first), so a slow minute
    falls on one run of many cases instead of on all runs of one. Each case's row is its median
    run, with every run's wall time kept. Returns the rows and the probe's seconds per round."""
    runs: list[list[dict]] = [[] for _ in cases]
    probes = []
    for _ in range(repeats):
        probes.append(probe_seconds())
        for k, row in enumerate(pool.map(run_once, cases)):
            runs[k].append(row)
    rows = []
    for case_runs in runs:
        row = dict(sorted(case_runs, key=lambda r: r["wall_s"])[len(case_runs) // 2])
        row["walls"] = [r["wall_s"] for r in case_runs]
        row["peak_mb"] = max(r["peak_mb"] for r in case_runs)
        rows.append(_printed(row))
    return rows, probes


def _table(rows: list[dict], tolerance_column: bool) -> list[str]:
    head = "| type | cells | " + ("tolerance / L | " if tolerance_column else "") + \
           "wall (s) | STEP (MB) | faces (B-spline + planar) | max deviation / L | max edge tol / L " \
           "| VF error | all checks pass | peak memory (MB) |"
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        tol = f"{r['tolerance']:.0e} | " if tolerance_column else ""
        wall = f"{r['wall_s']:.1f}" + (f" ({min(r['walls']):.1f}-{max(r['walls']):.1f})" if len(r["walls"]) > 1 else "")
        if not r["ok"]:
            lines.append(f"| {r['type']} | {r['cells']}³ | {tol}{wall} | failed: {r['error']} |")
            continue
        lines.append(
            f"| {r['type']} | {r['cells']}³ | {tol}{wall} | {r['step_mb']:.2f} "
            f"| {r['faces']} ({r['bspline']} + {r['planar']}) | {r['deviation']:.1e} | {r['edge_tol']:.1e} "
            f"| {r['vf_error']:+.1e} | {r['valid']} | {r['peak_mb']:.0f} |")
    return lines


def _commit() -> str:
    """The checkout's commit, marked when the work tree differs from it."""
    try:
        head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "an unknown commit"
    return head + (" with changes" if dirty else "")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--types", nargs="+", default=["primitive", "gyroid", "diamond", "iwp"])
    ap.add_argument("--porosity", type=float, default=0.7)
    ap.add_argument("--cells", type=int, nargs="+", default=[1, 2, 4])
    ap.add_argument("--no-large", action="store_true", help="skip the 6x6x6 gyroid and I-WP")
    ap.add_argument("--no-tolerances", action="store_true", help="skip the tolerance table (G, D cells)")
    fills_arg = ap.add_mutually_exclusive_group()
    fills_arg.add_argument("--no-fills", action="store_true",
                           help="skip the implant-shaped fills (the file's fill table and its note are kept)")
    fills_arg.add_argument("--only-fills", action="store_true",
                           help="only the fills: their table and note replace the file's, the rest is kept")
    ap.add_argument("--jobs", type=int, default=1, help="cases at a time (1: times are not shared with another case)")
    ap.add_argument("--out", default=str(ROOT / "docs" / "benchmarks.md"))
    args = ap.parse_args()
    main_cases = [(name, args.porosity, n, None) for name in args.types for n in args.cells]
    if not args.no_large:
        main_cases += [(name, args.porosity, 6, None) for name in ("gyroid", "iwp") if name in args.types]
    tol_cases = [] if args.no_tolerances else [
        (name, args.porosity, 1, t) for name in ("gyroid", "diamond") for t in (1e-2, 1e-3, 1e-4, 1e-5)]
    if args.only_fills:
        main_cases, tol_cases = [], []
    fills = [] if args.no_fills else FILLS
    cases = main_cases + tol_cases
    cell_cases = [case for case in cases if case[2] == 1]
    lattice_cases = [case for case in cases if case[2] != 1]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.jobs, max_tasks_per_child=1) as pool:
        cell_rows, probes = run_cells(pool, cell_cases, REPEATS) if cell_cases else ([], [])
        lattice_rows = [_printed(row) for row in pool.map(run_once, lattice_cases)]
        fill_rows = list(pool.map(run_fill, fills))
    by_case = dict(zip(cell_cases, cell_rows)) | dict(zip(lattice_cases, lattice_rows))
    rows = [by_case[case] for case in cases]
    wall = time.perf_counter() - t0
    lines = [
        "# Benchmarks",
        "",
        f"Made by `{' '.join(['python scripts/bench.py', *sys.argv[1:]])}` on {datetime.now(timezone.utc):%Y-%m-%d}, "
        f"tpms-cad {__version__} at {_commit()}, {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}; {args.jobs} case(s) at a time, {wall / 60:.0f} min in all.",
        "",
        "Each row is one command as a user types it (`tpms-cad unitcell ...` or `tpms-cad lattice --cells N ...`,",
        f"porosity {args.porosity}, 1 mm cells, STEP written), timed from process start to exit: Python start-up,",
        "imports, the level solve, the B-rep build, every check (validity, free edges, volume, deviation) and",
        "the STEP write. Peak memory is the summed PSS of the command and the processes it forks. Deviation and edge tolerance are relative to",
        "the cell size L; the default tolerance is 1e-3 L.",
        "",
    ]
    if cell_cases:
        lines[-2] += (f" Unit-cell rows are the median of {REPEATS} runs, made in rounds (each round runs"
                      " every unit-cell case once, in the order of the tables), with the range of the runs in brackets.")
        lines += [f"The machine's speed: a fixed pure-Python loop (`PROBE` in the script) on every core at once, "
                  f"one process per core, timed before each round, took {min(probes):.2f}-{max(probes):.2f} s (median "
                  f"{sorted(probes)[len(probes) // 2]:.2f} s).", ""]
    if main_cases:
        lines += _table(rows[: len(main_cases)], False)
    if tol_cases:
        lines += ["", "## Size and time against tolerance (unit cells)", ""]
        lines += _table(rows[len(main_cases):], True)
    if args.only_fills and Path(args.out).exists():  # keep the file's other tables, replace the fills'
        kept = Path(args.out).read_text().split(FILL_HEADING)[0].split("\nFills remade by")[0]
        kept = kept.rstrip("\n").splitlines()
        lines = kept + ["", f"Fills remade by `{' '.join(['python scripts/bench.py', *sys.argv[1:]])}` on "
                        f"{datetime.now(timezone.utc):%Y-%m-%d}, {wall / 60:.0f} min."]
    if args.no_fills and Path(args.out).exists():  # keep the file's fill table and the note above it
        old = Path(args.out).read_text()
        start = old.find("\nFills remade by")
        start = old.find(FILL_HEADING) if start < 0 else start + 1
        if start >= 0:
            lines += [""] + old[start:].rstrip("\n").splitlines()
    if fill_rows:
        lines += ["", FILL_HEADING, "",
                  "Each row is `tpms-cad fill ... -o case.step` timed as above (the lattice build, the OCCT "
                  "booleans, the checks and the STEP write), then `tpms-cad mesh case.step` on the result "
                  "(gmsh, default size 0.1 x cell size; its time in brackets).", ""]
        lines += _fill_table(fill_rows)
    Path(args.out).write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
