"""Commands that make and check files: stl, unitcell, lattice, check, mesh."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..errors import InputError
from ..io.files import check_outputs
from .options import describe_walls, progress_for, spec_from


# --- stl ------------------------------------------------------------------------------------
def cmd_stl(args: argparse.Namespace) -> int:
    from ..api import build_stl, write_outputs
    from ..budget import check_memory, stl_memory
    from ..mesh.capped import check_resolution

    check_outputs(stl=args.output, preview=args.preview)
    check_resolution(args.resolution)  # before the memory estimate, which samples at it
    progress = progress_for(args)
    spec = spec_from(args)
    check_memory(stl_memory(spec, args.resolution), f"an STL of {spec.cells_label} cells at "
                 f"resolution {args.resolution}", args.force)
    result = build_stl(spec, args.resolution, optimize=args.optimize, keep_fragments=args.keep_fragments,
                       progress=progress)
    report = write_outputs(result, stl=args.output, ascii=args.ascii, preview=args.preview, force=args.force,
                           progress=progress)
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    failed = report.get("flagged")
    print(f"wrote {args.output}: {report['triangles']} triangles, "
          f"{'watertight' if report['watertight'] else 'NOT watertight'}, {report['bodies']} body(ies)")
    print(f"  {spec.network} {spec.surface.name}, {describe_walls(spec)}, porosity {spec.porosity:.4f}")
    print(f"  volume {report['volume']:.6g} mm^3 (target {report['target_volume']:.6g}, "
          f"{100 * report['volume_error']:+.3f} %)")
    q = report["quality_before"]
    print(f"  triangles: min angle {q['min_angle']:.2f} deg, max aspect {q['max_aspect']:.3g}"
          + ("" if not args.optimize else
             f" -> after --optimize: min angle {report['quality_after']['min_angle']:.2f} deg, "
             f"max aspect {report['quality_after']['max_aspect']:.3g}"))
    for note in report["notes"]:
        print(f"  note: {note}")
    if failed:
        print(f"  FLAGGED: written with --force although it failed: {', '.join(failed)}")
    return 0


# --- unitcell / lattice ------------------------------------------------------------------------
def cmd_brep(args: argparse.Namespace) -> int:
    from ..api import build_brep, write_outputs
    from ..budget import brep_memory, check_memory

    check_outputs(step=args.output, report=args.report, mesh=args.mesh, preview=args.preview)
    progress = progress_for(args)
    spec = spec_from(args, default_cells=2 if args.command == "lattice" else 1)
    if args.command == "unitcell" and spec.cells != (1, 1, 1):
        raise InputError("unitcell builds one cell; use 'tpms-cad lattice --cells N' for more")
    check_memory(brep_memory(spec), f"a B-rep of {spec.cells_label} cells", args.force)
    result = build_brep(spec, keep_fragments=args.keep_fragments, progress=progress,
                        prepare_step=args.output is not None)
    report = write_outputs(result, step=args.output, preview=args.preview, mesh=args.mesh, report=args.report,
                           force=args.force, progress=progress)
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    failed = report["failures"]
    kinds = ", ".join(f"{v} {k}" for k, v in report["faces_by_kind"].items())
    print(f"wrote {args.output}: {report['solids']} solid(s), {report['faces']} faces ({kinds}), "
          f"{report['step_bytes'] / 1e6:.2f} MB")
    print(f"  {spec.network} {spec.surface.name}, {spec.cells_label} cells of {spec.cell_size:g} mm, "
          f"{describe_walls(spec)}")
    print(f"  valid: {report['valid']}, free edges: {report['free_edges']}, volume fraction "
          f"{report['volume_fraction']:.5f} (target {spec.volume_fraction:.5f})")
    if spec.plates:
        print(f"  plates: {spec.plates:g} mm on the bottom (z < 0) and the top (z > {spec.box_size[2]:g} mm), "
              f"fused: volume {report['fuse_volume_error']:+.1e} from lattice + plates")
    print(f"  max deviation {report['deviation_max_mm']:.2e} mm (tolerance {spec.tolerance:.2e}), "
          f"rms {report['deviation_rms_mm']:.2e} mm over {report['deviation_points']} points")
    if report["dropped_fragments"]:
        print(f"  note: dropped {report['dropped_fragments']} corner fragment(s) of together "
              f"{report['dropped_fragment_volume_mm3']:.3g} mm^3 (--keep-fragments keeps them)")
    print(f"  time {report['seconds']['total']:.1f} s")
    if failed:
        print(f"  FLAGGED: written with --force although it failed: {'; '.join(failed)}")
    if args.mesh:
        print_mesh(report["mesh"])
    return 0


# --- check ----------------------------------------------------------------------------------
def cmd_check(args: argparse.Namespace) -> int:
    from ..analysis.stepcheck import check_step, spec_for_file

    if not 0 < args.max_fraction_error < 1:
        raise InputError(f"--max-fraction-error must be between 0 and 1, got {args.max_fraction_error:g}")
    progress = progress_for(args)
    spec = spec_for_file(args.file, type=args.type, equation=args.equation, network=args.network,
                         porosity=args.porosity, level=args.level, cell_size=args.cell_size,
                         cells=tuple(args.cells) if args.cells else None, tolerance=args.tolerance,
                         plates=args.plates, walls=args.walls, thickness=args.thickness)
    progress.step(f"reading {args.file} and checking it against a {spec.network} {spec.surface.name}")
    result = check_step(args.file, spec, args.max_fraction_error)
    rep = result.report()
    if args.json:
        print(json.dumps(rep, indent=2))
    else:
        c = result.check
        kinds = ", ".join(f"{v} {k}" for k, v in c.faces_by_kind.items())
        print(f"{args.file}: {'PASSED' if rep['passed'] else 'FAILED'}")
        print(f"  expected: {spec.network} {spec.surface.name}, {describe_walls(spec)}, porosity "
              f"{spec.porosity:.4f}, {spec.cells_label} cells of {spec.cell_size:g} mm"
              + (f", plates {spec.plates:g} mm" if spec.plates else ""))
        print(f"  valid: {c.valid}, solids: {c.solids}, shells: {c.shells}, free edges: {c.free_edges}")
        print(f"  faces: {c.faces} ({kinds}); smallest face {c.smallest_face_area:.3g} mm^2")
        plates = f" less the plates' {spec.plates_volume:.6g}" if spec.plates else ""
        print(f"  volume {c.volume:.6g} mm^3{plates}: volume fraction {result.volume_fraction:.5f} "
              f"(target {spec.volume_fraction:.5f}), porosity {1 - result.volume_fraction:.5f}")
        if c.deviation_max is not None:
            print(f"  deviation from the {'parallel' if spec.walls == 'constant' else 'level'} surfaces: max {c.deviation_max:.3g} mm, rms {c.deviation_rms:.3g} mm "
                  f"over {c.deviation_points} points (tolerance {spec.tolerance:.3g} mm)")
        print(f"  largest tolerance: edge {c.max_edge_tolerance:.3g} mm, vertex {c.max_vertex_tolerance:.3g} mm")
        lo, hi = result.box
        print("  bounding box: " + ", ".join(f"{n} {a:.6g}..{b:.6g}" for n, a, b in zip("xyz", lo, hi)) + " mm")
        for f in result.failures:
            print(f"  failed: {f}")
    if result.failures:
        print(f"tpms-cad check: failed: {'; '.join(result.failures)}", file=sys.stderr)
        return 1
    return 0


# --- mesh -----------------------------------------------------------------------------------
def print_mesh(m: dict) -> None:
    groups = ", ".join(f"{k} {v}" for k, v in m["groups"].items())
    print(f"wrote {m['output']}: {m['elements']} tetrahedra (order {m['order']}), {m['nodes']} nodes, "
          f"size {m['size']:.3g} mm")
    print(f"  quality: SICN min {m['sicn_min']:.3f} mean {m['sicn_mean']:.3f}, gamma min {m['gamma_min']:.3f} "
          f"mean {m['gamma_mean']:.3f}; {m['poor_elements']} elements below SICN 0.1")
    print(f"  node groups: {groups}; mesh volume {m['mesh_volume']:.6g} mm^3")
    for note in m["notes"]:
        print(f"  note: {note}")


def cmd_mesh(args: argparse.Namespace) -> int:
    from ..io.files import require_file
    from ..io.step import read_step_parameters
    from ..mesh.tets import tet_mesh
    from ..spec import check_cell_size

    check_outputs(mesh=args.output)
    require_file(args.file)
    if not 0 <= args.curvature <= 100:
        raise InputError(f"--curvature must be from 0 (off) to 100 elements per 2 pi, got {args.curvature}")
    cell_size = args.cell_size
    if cell_size is not None:
        cell_size = check_cell_size(cell_size)
    elif "cell_size" in (header := read_step_parameters(args.file)):
        try:
            cell_size = check_cell_size(float(header["cell_size"]))
        except (ValueError, InputError):
            raise InputError(f"the header of '{args.file}' has a bad cell_size={header['cell_size']!r}; "
                             "give --cell-size or --size") from None
    progress = progress_for(args)
    load = None
    if not args.deck:
        given = [flag for flag in ("material", "youngs", "poisson", "strain") if getattr(args, flag) is not None]
        if given:
            raise InputError(f"--{given[0]} is for the compression deck (--deck compression -o job.inp); a mesh "
                             "without a deck carries no material or load")
    else:
        from ..analysis.fea import _check_strain, material
        from ..io.deck import Compression

        if Path(args.output).suffix.lower() != ".inp":
            raise InputError("--deck compression writes an Abaqus .inp; give -o job.inp")
        strain = 0.01 if args.strain is None else args.strain
        _check_strain(strain)
        load = Compression(*material(args.material, args.youngs, args.poisson), strain,
                           name=(args.material or "solid").upper())
    result = tet_mesh(args.file, args.output, size=args.size, order=args.order, cell_size=cell_size,
                      curvature=args.curvature, force=args.force, memory_force=args.force, progress=progress,
                      load=load)
    if args.json:
        print(json.dumps(result.as_dict(), indent=2))
    else:
        print_mesh(result.as_dict())
    return 0
