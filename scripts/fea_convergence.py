"""Mesh convergence of the compression modulus: is the default element size fine enough?

    nice -n 10 python scripts/fea_convergence.py                         # gyroid 0.7, 2x2x2, 4 sizes
    nice -n 10 python scripts/fea_convergence.py --cells 1 --out /tmp/c.md

Builds the lattice once (`tpms-cad lattice ... -o lattice.step`), then runs
`tpms-cad fea lattice.step [--size h]` for each size, coarse to fine; the default size is run
*without* --size, so the row is what a user gets. Writes a table to docs/fea_convergence.md
(linked from docs/fea.md) and fails loudly (exit 1, after writing the table) unless E_eff
changes by less than 2 % between the two finest sizes and the default is one of them.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from fea_runs import ROOT, TITLE, edges, machine, provenance, run, write

from tpms_cad.mesh.tets import DEFAULT_SIZE_PER_CELL

TOLERANCE = 0.02  # relative change of E_eff between the two finest sizes (issue 12)


def convergence(name: str, porosity: float, cells: int, sizes: list[float], order: int = 2,
                cache: Path | None = None) -> dict:
    """Rows (one per size, coarse to fine) and the verdict; sizes in units of the cell size."""
    default = DEFAULT_SIZE_PER_CELL
    sizes = sorted(set(sizes) | {default}, reverse=True)
    with tempfile.TemporaryDirectory(prefix="tpms-conv-") as tmp:
        step = str(Path(tmp) / "lattice.step")
        kind = ["unitcell"] if cells == 1 else ["lattice", "--cells", str(cells)]
        build = run(kind + ["--type", name, "--porosity", str(porosity), "-o", step])
        if not build["ok"]:
            raise SystemExit(f"could not build the lattice: {build['error']}")
        build["command"] = build["command"].replace(step, "lattice.step")
        rows = []
        for h in sizes:
            record = cache / f"{name}_{porosity:g}_{cells}_{order}_{h:g}.json" if cache else None
            if record and record.is_file():
                row = json.loads(record.read_text())
            else:
                args = ["fea", step, "--order", str(order)] + ([] if h == default else ["--size", f"{h:g}"])
                row = run(args)
                row.update(size=h, default=h == default, command=row["command"].replace(step, "lattice.step"))
                if record:
                    write(record, json.dumps(row, default=str))
            rows.append(row)
            print(f"size {h:g}: " + (f"E/Es {row['e_ratio']:.5f}, {row['elements']} tets, {row['wall_s']:.0f} s, "
                                      f"{row['peak_mb']:.0f} MB" if row["ok"] else row["error"]), flush=True)
    ok = [r for r in rows if r["ok"]]
    for coarse, fine in zip(ok, ok[1:]):
        fine["change"] = abs(coarse["e_ratio"] - fine["e_ratio"]) / fine["e_ratio"]
    finest = rows[-2:]  # the two finest sizes asked for: both must have run
    change = finest[-1].get("change") if all(r["ok"] for r in finest) else None
    passed = len(ok) >= 3 and change is not None and change < TOLERANCE and any(r["default"] for r in finest)
    return {"rows": rows, "build": build, "change": change, "passed": passed, "name": name,
            "porosity": porosity, "cells": cells, "order": order}


def why_failed(result: dict) -> list[str]:
    rows, change = result["rows"], result["change"]
    why = []
    if sum(r["ok"] for r in rows) < 3:
        why.append(f"only {sum(r['ok'] for r in rows)} sizes ran (three are needed)")
    if change is None:
        why.append("one of the two finest sizes did not run")
    elif change >= TOLERANCE:
        why.append(f"E_eff changes by {100 * change:.2f} % between the two finest sizes")
    if not any(r["default"] for r in rows[-2:]):
        why.append("the default size is not one of the two finest")
    return why


def page(result: dict, header: list[str]) -> str:
    n = result["cells"]
    lines = [f"# Mesh convergence of the compression modulus ({result['name']} {result['porosity']}, {n}×{n}×{n})", "",
             *header, "",
             f"The lattice of the chapter \"{TITLE}\" (sections 3.8–3.9): {result['name']} sheet at porosity "
             f"{result['porosity']}, {n}×{n}×{n} cells of 1 mm, built once by `{result['build']['command']}` "
             f"({result['build']['wall_s']:.0f} s), then compressed by 1 % between frictionless plates "
             f"(Ti-6Al-4V, order-{result['order']} tetrahedra) at each element size. The default size "
             f"({DEFAULT_SIZE_PER_CELL:g} × cell size) is run without `--size`; another size scales gmsh's curvature "
             "sizing with it (`fea.curvature_elements`), so each row refines the whole mesh. Change: relative to the "
             "next coarser row that ran. *edges*: quadratic tets curved onto the geometry, or straight where gmsh's "
             "curved ones fail SICN 0.1 (`fea`'s fallback: every mid-edge node on its straight edge).",
             "",
             "| size (mm) | curvature (elements / 2π) | command | tets | edges | SICN min | unknowns | solver | E_eff / E_s "
             "| change | relative density | von Mises max / p99 (MPa) | wall (s) | peak memory (GB) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in result["rows"]:
        mark = " (default)" if r["default"] else ""
        if not r["ok"]:
            lines.append(f"| {r['size']:g}{mark} | | `{r['command']}` | **failed**: {r['error']} |" + " |" * 10)
            continue
        change = f"{100 * r['change']:.2f} %" if "change" in r else "—"
        solver = r["solver"] + (f", {r['iterations']} it." if r.get("iterations") else "")
        lines.append(f"| {r['size']:g}{mark} | {r['curvature_elements']} | `{r['command']}` | {r['elements']} | {edges(r)} "
                     f"| {r['sicn_min']:.3f} | {r['dofs']} | {solver} "
                     f"| {r['e_ratio']:.5f} | {change} | {r['relative_density']:.4f} "
                     f"| {r['von_mises_max']:.0f} / {r['von_mises_p99']:.0f} | {r['wall_s']:.0f} "
                     f"| {r['peak_mb'] / 1024:.2f} |")
    verdict = (f"**Passed**: E_eff changes by {100 * result['change']:.2f} % between the two finest sizes "
               f"(< {100 * TOLERANCE:g} %), and the default size is one of them." if result["passed"] else
               "**Failed**: " + "; ".join(why_failed(result)) + ".")
    lines += ["", verdict, ""]
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--type", default="gyroid")
    ap.add_argument("--porosity", type=float, default=0.7)
    ap.add_argument("--cells", type=int, default=2)
    ap.add_argument("--sizes", type=float, nargs="+", default=[0.2, 0.14, 0.1, 0.07],
                    help="element sizes in units of the cell size (the default size is always added)")
    ap.add_argument("--out", default=str(ROOT / "docs" / "fea_convergence.md"))
    ap.add_argument("--cache", help="folder for each size's record (a re-run skips recorded sizes)")
    args = ap.parse_args()
    if any(not (0 < h <= 1) for h in args.sizes) or args.cells < 1:
        print("error: sizes must be in (0, 1] (units of the cell size) and --cells >= 1", file=sys.stderr)
        return 2
    state, t0 = machine(), time.perf_counter()
    cache = Path(args.cache) if args.cache else None
    if cache:
        cache.mkdir(parents=True, exist_ok=True)
    result = convergence(args.type, args.porosity, args.cells, args.sizes, cache=cache)
    write(Path(args.out), page(result, provenance("fea_convergence.py", sys.argv[1:], state, time.perf_counter() - t0)))
    print(f"wrote {args.out}")
    if not result["passed"]:
        print("error: mesh convergence failed: see " + args.out, file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
