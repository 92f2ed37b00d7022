"""The chapter's grid through the whole FEA hand-off: B-rep, STEP, gmsh tetrahedra, quality.

    python scripts/mesh_grid.py                   # D G I-WP P x porosity 0.5..0.9 x 2x2x2, 2 jobs
    python scripts/mesh_grid.py --cells 1 --jobs 1

For every case: build the B-rep (and its own checks), write the STEP, let gmsh import that
file with its own OpenCASCADE reader, mesh it with tetrahedra at the default size (0.1 x
cell size) and record min / mean SICN and gamma. Writes docs/meshing.md.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from datetime import datetime, timezone
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tpms_cad import __version__, build_brep, export_step, make_spec  # noqa: E402
from tpms_cad.mesh.tets import MIN_SICN, tet_mesh  # noqa: E402


def run_case(case: tuple[str, float, int]) -> dict:
    name, porosity, cells = case
    row: dict = {"type": name, "porosity": porosity, "cells": cells}
    try:
        spec = make_spec(name, porosity=porosity, cells=cells)
        t0 = time.perf_counter()
        result = build_brep(spec)
        row["brep_failures"] = result.failures()
        row["faces"] = result.check.faces
        row["brep_seconds"] = time.perf_counter() - t0
        with tempfile.TemporaryDirectory() as tmp:
            step = os.path.join(tmp, "lattice.step")
            row["step_mb"] = export_step(result.occ, step, spec.describe()) / 1e6
            mesh = tet_mesh(step, os.path.join(tmp, "lattice.inp"), cell_size=spec.cell_size, force=True)
        row.update(mesh.as_dict())
        row["volume_error"] = mesh.mesh_volume / result.check.volume - 1.0
    except Exception as exc:  # a failed case goes in the table; the rest still run
        row["error"] = f"{type(exc).__name__}: {exc}"
    print(f"{name:10} {porosity:.1f} {cells}^3  " + (row.get("error") or
          f"SICN min {row['sicn_min']:.3f} mean {row['sicn_mean']:.3f}  {row['elements']} tets"), flush=True)
    return row


def faceted_case(name: str = "gyroid", porosity: float = 0.7, resolution: int = 24) -> dict:
    """The same cell as a faceted STEP (our capped STL's triangles as planar faces), meshed the
    same way: what users get from tools that export facets."""
    from build123d import Solid

    from tpms_cad.mesh.faceted import faceted_solid
    from tpms_cad.io.stl import write_stl
    from tpms_cad.mesh.capped import capped_mesh

    spec = make_spec(name, porosity=porosity)
    with tempfile.TemporaryDirectory() as tmp:
        stl, step = os.path.join(tmp, "cell.stl"), os.path.join(tmp, "cell.step")
        write_stl(capped_mesh(spec, resolution).mesh, stl)
        solid = Solid(faceted_solid(stl))
        faces = len(solid.faces())
        export_step(solid, step)
        mesh = tet_mesh(step, os.path.join(tmp, "cell.inp"), cell_size=spec.cell_size, force=True)
    return {"type": name, "porosity": porosity, "resolution": resolution, "faces": faces, **mesh.as_dict()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--types", nargs="+", default=["diamond", "gyroid", "iwp", "primitive"])
    ap.add_argument("--porosity", type=float, nargs="+", default=[0.5, 0.6, 0.7, 0.8, 0.9])
    ap.add_argument("--cells", type=int, default=2)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs" / "meshing.md"))
    args = ap.parse_args()
    cases = [(t, p, args.cells) for t in args.types for p in args.porosity]
    t0 = time.perf_counter()
    facets = faceted_case()
    ours = run_case(("gyroid", 0.7, 1))
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        rows = list(pool.map(run_case, cases))
    ok = [r for r in rows if "error" not in r]
    worst = min((r["sicn_min"] for r in ok), default=float("nan"))
    lines = [
        "# Volume meshes of the grid of *Mathematical Modeling and Design of TPMS Porous Structures* (gmsh)",
        "",
        f"Made by `python scripts/mesh_grid.py {' '.join(sys.argv[1:])}`".rstrip() + f" on "
        f"{datetime.now(timezone.utc):%Y-%m-%d}, tpms-cad {__version__}, gmsh (Python wheel), "
        f"{os.cpu_count()} cores, Python {platform.python_version()}; {time.perf_counter() - t0:.0f} s in all.",
        "",
        "Each case: the B-rep built and checked by tpms-cad, written as STEP, imported by gmsh's own",
        "OpenCASCADE reader (no healing), tetrahedra at the default size 0.1 × cell size, quality from",
        "gmsh (SICN: signed inverse condition number, 1 = regular tetrahedron, ≤ 0 = inverted; gamma:",
        "inscribed/circumscribed radius ratio). Mesh volume vs B-rep volume shows the facets' chord error.",
        f"Worst minimum SICN over the grid: **{worst:.3f}** (the bar is {MIN_SICN}).",
        "",
        "| type | porosity | cells | B-rep checks | faces | STEP (MB) | tets | nodes | SICN min | SICN mean "
        "| gamma min | gamma mean | mesh vol. vs B-rep | top / bottom nodes | mesh time (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        head = f"| {r['type']} | {r['porosity']:.1f} | {r['cells']}³ "
        if "error" in r:
            lines.append(head + f"| **failed**: {r['error']} |" + " |" * 11)
            continue
        checks = "pass" if not r["brep_failures"] else "; ".join(r["brep_failures"])
        lines.append(
            head + f"| {checks} | {r['faces']} | {r['step_mb']:.0f} | {r['elements']} | {r['nodes']} "
            f"| {r['sicn_min']:.3f} | {r['sicn_mean']:.3f} | {r['gamma_min']:.3f} | {r['gamma_mean']:.3f} "
            f"| {100 * r['volume_error']:+.2f} % | {r['groups'].get('top', 0)} / {r['groups'].get('bottom', 0)} "
            f"| {r['seconds']['import'] + r['seconds']['mesh']:.1f} |"
        )
    lines += [
        "",
        "## For comparison: the same cell as facets",
        "",
        f"The {facets['type']} cell at porosity {facets['porosity']} as a faceted STEP ({facets['faces']} planar",
        f"triangles from our own capped STL at resolution {facets['resolution']}, sewn into one solid, as other",
        "tools export it), meshed with the same defaults, against our B-spline STEP of the same cell:",
        "",
        "| STEP | faces | tets | SICN min | SICN mean | gamma min | elements with SICN < 0.1 |",
        "|---|---|---|---|---|---|---|",
        f"| faceted | {facets['faces']} | {facets['elements']} | {facets['sicn_min']:.4f} | {facets['sicn_mean']:.3f} "
        f"| {facets['gamma_min']:.4f} | {facets['poor_elements']} |",
        f"| tpms-cad B-spline | {ours.get('faces', '?')} | {ours.get('elements', '?')} | {ours.get('sicn_min', float('nan')):.4f} "
        f"| {ours.get('sicn_mean', float('nan')):.3f} | {ours.get('gamma_min', float('nan')):.4f} | {ours.get('poor_elements', '?')} |",
    ]
    Path(args.out).write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
