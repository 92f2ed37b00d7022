"""The tpms-cad command line: a thin layer over the Python API.

Exit status: 0 success, 2 bad input (one line naming the valid range), 1 a result that
failed its own checks (not written unless --force). No output file is ever half-written.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import signal
import sys
import time
import warnings
from pathlib import Path
from typing import Callable, Sequence

from . import __version__
from .errors import InputError, ValidationError
from .io.files import check_writable, staged_outputs
from .progress import Progress
from .field.surfaces import BUILTIN_SURFACES, SURFACE_NAMES


DEFAULT_TYPE = "gyroid"
DEFAULT_POROSITY = 0.7


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line and exit status 2, and a negative number in
    exponent form (--tolerance -1e-09) is a value, not an unknown option."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|nan)$", re.I)

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def _add_spec_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("structure")
    g.add_argument("--type", "-t", help=f"surface type: {', '.join(SURFACE_NAMES)} "
                   f"(or P, G, D, I-WP, F-RD, L; case-insensitive; default {DEFAULT_TYPE})")
    g.add_argument("--equation", help="your own level-set function of X, Y, Z (X = 2*pi*x/L), "
                   "2*pi-periodic, e.g. 'cos(X)+cos(Y)+cos(Z)'")
    g.add_argument("--network", default="sheet", choices=["sheet", "solid"],
                   help="sheet: -c <= F <= c (default); solid: F <= c")
    lv = g.add_mutually_exclusive_group()
    lv.add_argument("--porosity", type=float,
                    help=f"void fraction, 0..1; the level c is solved for it (default {DEFAULT_POROSITY})")
    lv.add_argument("--level", type=float, help="level constant c instead of --porosity")
    g.add_argument("--cell-size", type=float, default=1.0, help="cell edge length in mm, 0.001 to 10000 (default 1)")
    g.add_argument("--cells", type=int, nargs="+", default=None, metavar="N",
                   help="cells per axis: N or NX NY NZ (default 1)")


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quiet", "-q", action="store_true", help="no progress output")


def _spec_from(args: argparse.Namespace, default_cells: int = 1):
    from .spec import make_spec

    kind = args.type if args.type is not None or args.equation is not None else DEFAULT_TYPE
    porosity = DEFAULT_POROSITY if args.porosity is None and args.level is None else args.porosity
    return make_spec(
        kind, equation=args.equation, network=args.network, porosity=porosity,
        level=args.level, cell_size=args.cell_size,
        cells=tuple(args.cells) if args.cells else default_cells,
        tolerance=getattr(args, "tolerance", None),
    )


# --- stl ------------------------------------------------------------------------------------
def _cmd_stl(args: argparse.Namespace) -> int:
    from .api import build_stl, write_outputs
    from .budget import check_memory, stl_memory

    check_writable(args.output, (".stl",))
    if args.preview:
        check_writable(args.preview, (".png",))
    if not 8 <= args.resolution <= 400:
        raise InputError(f"--resolution must be from 8 to 400 samples per cell, got {args.resolution}")
    progress = Progress(False if args.quiet else None)
    spec = _spec_from(args)
    check_memory(stl_memory(spec, args.resolution), f"an STL of {'x'.join(map(str, spec.cells))} cells at "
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
    print(f"  {spec.network} {spec.surface.name}, level c = {spec.level:.6f}, porosity {spec.porosity:.4f}")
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
def _cmd_brep(args: argparse.Namespace) -> int:
    from .api import build_brep, write_outputs
    from .budget import brep_memory, check_memory
    from .mesh.tets import MESH_SUFFIXES

    check_writable(args.output, (".step", ".stp"))
    if args.report:
        check_writable(args.report, (".json",))
    if args.mesh:
        check_writable(args.mesh, MESH_SUFFIXES)
    if args.preview:
        check_writable(args.preview, (".png",))
    progress = Progress(False if args.quiet else None)
    spec = _spec_from(args, default_cells=2 if args.command == "lattice" else 1)
    if args.command == "unitcell" and spec.cells != (1, 1, 1):
        raise InputError("unitcell builds one cell; use 'tpms-cad lattice --cells N' for more")
    check_memory(brep_memory(spec), f"a B-rep of {'x'.join(map(str, spec.cells))} cells", args.force)
    result = build_brep(spec, keep_fragments=args.keep_fragments, progress=progress)
    report = write_outputs(result, step=args.output, preview=args.preview, mesh=args.mesh, report=args.report,
                           force=args.force, progress=progress)
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    failed = report["failures"]
    kinds = ", ".join(f"{v} {k}" for k, v in report["faces_by_kind"].items())
    print(f"wrote {args.output}: {report['solids']} solid(s), {report['faces']} faces ({kinds}), "
          f"{report['step_bytes'] / 1e6:.2f} MB")
    print(f"  {spec.network} {spec.surface.name}, {'x'.join(map(str, spec.cells))} cells of {spec.cell_size:g} mm, "
          f"level c = {spec.level:.6f}")
    print(f"  valid: {report['valid']}, free edges: {report['free_edges']}, volume fraction "
          f"{report['volume_fraction']:.5f} (target {spec.volume_fraction:.5f})")
    print(f"  max deviation {report['deviation_max_mm']:.2e} mm (tolerance {spec.tolerance:.2e}), "
          f"rms {report['deviation_rms_mm']:.2e} mm over {report['deviation_points']} points")
    if report["dropped_fragments"]:
        print(f"  note: dropped {report['dropped_fragments']} corner fragment(s) of together "
              f"{report['dropped_fragment_volume_mm3']:.3g} mm^3 (--keep-fragments keeps them)")
    print(f"  time {report['seconds']['total']:.1f} s")
    if failed:
        print(f"  FLAGGED: written with --force although it failed: {'; '.join(failed)}")
    if args.mesh:
        _print_mesh(report["mesh"])
    return 0


# --- check ----------------------------------------------------------------------------------
def _cmd_check(args: argparse.Namespace) -> int:
    from .analysis.stepcheck import check_step, spec_for_file

    if not 0 < args.max_fraction_error < 1:
        raise InputError(f"--max-fraction-error must be between 0 and 1, got {args.max_fraction_error:g}")
    progress = Progress(False if args.quiet else None)
    spec = spec_for_file(args.file, type=args.type, equation=args.equation, network=args.network,
                         porosity=args.porosity, level=args.level, cell_size=args.cell_size,
                         cells=tuple(args.cells) if args.cells else None, tolerance=args.tolerance)
    progress.step(f"reading {args.file} and checking it against a {spec.network} {spec.surface.name}")
    result = check_step(args.file, spec, args.max_fraction_error)
    rep = result.report()
    if args.json:
        print(json.dumps(rep, indent=2))
    else:
        c = result.check
        kinds = ", ".join(f"{v} {k}" for k, v in c.faces_by_kind.items())
        print(f"{args.file}: {'PASSED' if rep['passed'] else 'FAILED'}")
        print(f"  expected: {spec.network} {spec.surface.name}, level c = {spec.level:.6f}, porosity "
              f"{spec.porosity:.4f}, {'x'.join(map(str, spec.cells))} cells of {spec.cell_size:g} mm")
        print(f"  valid: {c.valid}, solids: {c.solids}, shells: {c.shells}, free edges: {c.free_edges}")
        print(f"  faces: {c.faces} ({kinds}); smallest face {c.smallest_face_area:.3g} mm^2")
        print(f"  volume {c.volume:.6g} mm^3: volume fraction {result.volume_fraction:.5f} "
              f"(target {spec.volume_fraction:.5f}), porosity {1 - result.volume_fraction:.5f}")
        if c.deviation_max is not None:
            print(f"  deviation from the level surfaces: max {c.deviation_max:.3g} mm, rms {c.deviation_rms:.3g} mm "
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
def _print_mesh(m: dict) -> None:
    groups = ", ".join(f"{k} {v}" for k, v in m["groups"].items())
    print(f"wrote {m['output']}: {m['elements']} tetrahedra (order {m['order']}), {m['nodes']} nodes, "
          f"size {m['size']:.3g} mm")
    print(f"  quality: SICN min {m['sicn_min']:.3f} mean {m['sicn_mean']:.3f}, gamma min {m['gamma_min']:.3f} "
          f"mean {m['gamma_mean']:.3f}; {m['poor_elements']} elements below SICN 0.1")
    print(f"  node groups: {groups}; mesh volume {m['mesh_volume']:.6g} mm^3")
    for note in m["notes"]:
        print(f"  note: {note}")


def _cmd_mesh(args: argparse.Namespace) -> int:
    from .io.step import read_step_parameters
    from .mesh.tets import MESH_SUFFIXES, tet_mesh
    from .io.files import require_file
    from .spec import check_cell_size

    check_writable(args.output, MESH_SUFFIXES)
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
    progress = Progress(False if args.quiet else None)
    load = None
    if args.deck:
        from .io.deck import Compression
        from .analysis.fea import _check_strain, material

        if Path(args.output).suffix.lower() != ".inp":
            raise InputError("--deck compression writes an Abaqus .inp; give -o job.inp")
        _check_strain(args.strain)
        load = Compression(*material(args.material, args.youngs, args.poisson), args.strain,
                           name=(args.material or "solid").upper())
    result = tet_mesh(args.file, args.output, size=args.size, order=args.order, cell_size=cell_size,
                      curvature=args.curvature, force=args.force, memory_force=args.force, progress=progress,
                      load=load)
    if args.json:
        print(json.dumps(result.as_dict(), indent=2))
    else:
        _print_mesh(result.as_dict())
    return 0


# --- fea ----------------------------------------------------------------------------------
def _cmd_fea(args: argparse.Namespace) -> int:
    import tempfile

    from .analysis.fea import compress_step, material

    E, nu = material(args.material, args.youngs, args.poisson)
    if args.vtu:
        check_writable(args.vtu, (".vtu",))
    progress = Progress(False if args.quiet else None)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="tpms-cad-fea-") as tmp:
        if args.file:
            if not Path(args.file).is_file():
                raise InputError(f"no such file '{args.file}'")
            from .io.step import read_step_parameters

            step, header = args.file, read_step_parameters(args.file)
            cell_size = args.cell_size or (float(header["cell_size"]) if "cell_size" in header else None)
            design = header
        else:
            from .api import build_brep
            from .io.step import export_step

            if args.cell_size is None:
                args.cell_size = 1.0
            spec = _spec_from(args)
            result = build_brep(spec, progress=progress)
            if result.failures():
                raise ValidationError(f"the B-rep failed its checks ({'; '.join(result.failures())})")
            step = str(Path(tmp) / "body.step")
            export_step(result.occ, step, spec.describe())
            cell_size, design = spec.cell_size, spec.describe()
        if args.solver == "calculix":
            return _fea_in_calculix(args, step, Path(tmp), design, E, nu, cell_size, progress, t0)
        fea = compress_step(step, E, nu, strain=args.strain, size=args.size, order=args.order,
                            cell_size=cell_size, solver=args.solver, vtu=args.vtu, progress=progress,
                            force=args.force)
    out = {"design": design, **fea.as_dict(), "wall_seconds": time.perf_counter() - t0}
    if args.json:
        print(json.dumps(out, indent=2, default=str))
        return 0
    print(f"compression along z, strain {fea.strain:g}, E_s {fea.youngs:g} MPa, nu {fea.poisson:g}")
    print(f"  E_eff {fea.e_eff:.6g} MPa   E_eff / E_s {fea.e_ratio:.4f}   relative density {fea.relative_density:.4f}")
    print(f"  reaction {fea.reaction:.6g} N on {fea.box_area:.6g} mm^2   von Mises max {fea.von_mises_max:.4g} MPa, "
          f"99th percentile {fea.von_mises_p99:.4g} MPa")
    iterations = f", {fea.iterations} iterations" if fea.iterations else ""
    print(f"  {fea.elements} tetrahedra (order {fea.order}), {fea.dofs} unknowns, {fea.solver}{iterations}; "
          f"{out['wall_seconds']:.1f} s")
    if args.vtu:
        print(f"  wrote {args.vtu} (displacement, von Mises)")
    return 0


def _fea_in_calculix(args, step, folder: Path, design, E: float, nu: float, cell_size, progress, t0: float) -> int:
    """The same test as a compression deck run by CalculiX (a cross-check on the built-in solver)."""
    from dataclasses import asdict

    from .io.deck import Compression
    from .analysis.fea import _check_strain, calculix, ccx_path, curvature_elements
    from .mesh.tets import tet_mesh

    ccx_path()
    if args.vtu:
        raise InputError("--vtu needs the built-in solver (CalculiX writes its own .frd)")
    _check_strain(args.strain)
    deck = folder / "job.inp"
    mesh = tet_mesh(step, deck, size=args.size, order=args.order, cell_size=cell_size, progress=progress,
                    curvature=curvature_elements(args.size, cell_size), force=args.force, memory_force=args.force,
                    load=Compression(E, nu, args.strain), straighten=True)
    progress.step(f"CalculiX: {mesh.elements} tetrahedra")
    r = calculix(deck, E, args.strain)
    out = {"design": design, "solver": "calculix", "youngs": E, "poisson": nu, "strain": args.strain,
           "elements": mesh.elements, "nodes": mesh.nodes, "order": mesh.order, **asdict(r),
           "wall_seconds": time.perf_counter() - t0}
    if args.json:
        print(json.dumps(out, indent=2, default=str))
        return 0
    print(f"compression along z in CalculiX, strain {args.strain:g}, E_s {E:g} MPa, nu {nu:g}")
    print(f"  E_eff {r.e_eff:.6g} MPa   E_eff / E_s {r.e_ratio:.4f}")
    print(f"  reaction {r.reaction:.6g} N on {r.box_area:.6g} mm^2")
    print(f"  {mesh.elements} tetrahedra (order {mesh.order}); ccx {r.seconds:.1f} s, {out['wall_seconds']:.1f} s in all")
    return 0


# --- report -------------------------------------------------------------------------------
def _cmd_report(args: argparse.Namespace) -> int:
    from .analysis.morphology import morphology

    progress = Progress(False if args.quiet else None)
    spec = _spec_from(args)
    progress.step("measuring areas, curvatures, walls and pores")
    m = morphology(spec)
    if args.json:
        print(json.dumps({"parameters": spec.describe(), **m.as_dict()}, indent=2))
        return 0
    um = 1000.0
    print(f"{spec.network} {spec.surface.name}, level c = {spec.level:.6f}, {'x'.join(map(str, spec.cells))} "
          f"cells of {spec.cell_size:g} mm")
    print(f"  porosity            {m.porosity:.4f}   solid volume {m.solid_volume_mm3:.6g} mm^3")
    print(f"  surface area        {m.surface_area_mm2:.6g} mm^2 (level surfaces, no box caps); "
          f"S/V {m.surface_to_volume_per_mm:.4g} 1/mm")
    print(f"  wall thickness      min {um * m.wall_thickness_min_mm:.0f} um, mean {um * m.wall_thickness_mean_mm:.0f} um, "
          f"max {um * m.wall_thickness_max_mm:.0f} um")
    print(f"  pore size           largest sphere {um * m.pore_size_max_mm:.0f} um, mean {um * m.pore_size_mean_mm:.0f} um")
    print(f"  interconnectivity   {m.void_networks} void network(s), "
          f"{'all open through x, y, z' if m.void_interconnected else 'NOT all open'}")
    print(f"  mean curvature      mean {m.mean_curvature_mean:.3g} 1/mm, rms {m.mean_curvature_rms:.3g} 1/mm")
    print(f"  Gaussian curvature  mean {m.gaussian_curvature_mean:.3g}, min {m.gaussian_curvature_min:.3g}, "
          f"max {m.gaussian_curvature_max:.3g} 1/mm^2")
    lo, hi = m.cell_size_for_window_mm
    print(f"  biomedical          {m.biomedical_verdict}; cell sizes {lo:.3g}-{hi:.3g} mm give mean pores "
          "of 100-700 um")
    return 0


# --- study --------------------------------------------------------------------------------
MAX_STUDY_CASES = 1000  # each case is a build of seconds to minutes; more is a typo, not a study


def _porosities(text: list[str]) -> list[float]:
    """'0.5:0.9:0.1' (start:stop:step, stop included) or a list of values; the count is
    checked before any list is made (0.1:0.9:1e-9 would be 8e8 values)."""
    values: list[float] = []
    for item in text:
        if ":" in item:
            parts = item.split(":")
            if len(parts) not in (2, 3):
                raise InputError(f"--porosity range must be start:stop or start:stop:step, got '{item}'")
            try:
                start, stop, step = (float(x) for x in parts) if len(parts) == 3 else (float(parts[0]), float(parts[1]), 0.1)
            except ValueError:
                raise InputError(f"--porosity range must be start:stop:step, got '{item}'") from None
            if not (step > 0 and stop >= start and math.isfinite(stop - start) and math.isfinite(step)):
                raise InputError(f"--porosity range needs step > 0 and stop >= start, got '{item}'")
            count = int(round((stop - start) / step)) + 1
            if len(values) + count > MAX_STUDY_CASES:
                raise InputError(f"--porosity '{item}' gives {count:g} values; a study takes at most "
                                 f"{MAX_STUDY_CASES} cases")
            values += [round(start + k * step, 10) for k in range(count)]
        else:
            try:
                values.append(float(item))
            except ValueError:
                raise InputError(f"--porosity must be numbers or start:stop:step, got '{item}'") from None
    bad = [v for v in values if not 0 < v < 1]
    if bad:
        raise InputError(f"--porosity values must be between 0 and 1, got {bad[0]:g}")
    return values


def _cmd_study(args: argparse.Namespace) -> int:
    import shlex

    from .spec import check_cell_size
    from .study import Case, run_study
    from .field.surfaces import get_surface

    names = [get_surface(t).name for t in args.types]
    porosities = _porosities(args.porosity)
    if not 1 <= args.cells <= 4:
        raise InputError(f"--cells must be from 1 to 4 for a study, got {args.cells}")
    if not 1 <= args.jobs <= 64:
        raise InputError(f"--jobs must be from 1 to 64, got {args.jobs}")
    check_cell_size(args.cell_size)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out '{out}' is a file; give a folder")
    check_writable((out if out.exists() else (out.parent if str(out.parent) else Path("."))) / "study.csv")
    if len(names) * len(porosities) > MAX_STUDY_CASES:
        raise InputError(f"{len(names)} types x {len(porosities)} porosities is {len(names) * len(porosities)} "
                         f"cases; a study takes at most {MAX_STUDY_CASES}")
    cases = [Case(t, p, args.cells, args.cell_size, args.network, args.stl, args.fea) for t in names for p in porosities]
    progress = Progress(False if args.quiet else None)
    command = "tpms-cad " + " ".join(shlex.quote(a) for a in args.argv)
    if args.scheduler:
        from importlib.util import find_spec

        if find_spec("distributed") is None:
            raise InputError("--scheduler needs Dask: pip install distributed")
    rows = run_study(cases, out, jobs=args.jobs, progress=progress, command=command, scheduler=args.scheduler)
    failed = [r for r in rows if r.get("status") != "ok"]
    for r in rows:
        state = "skipped (complete)" if r.get("skipped") else r.get("status")
        extra = r.get("error") or (f"pore {1000 * r['pore_size_mean_mm']:.0f} um, S/V {r['surface_to_volume_per_mm']:.3g} 1/mm"
                                   if r.get("status") == "ok" else "")
        print(f"  {r['type']:10} {r['porosity']:.2f}  {state:18} {extra}")
    print(f"wrote {out}/study.csv, study.md, study.png, montage.png: {len(rows) - len(failed)} of {len(rows)} cases ok")
    return 1 if failed else 0


# --- calibrate ------------------------------------------------------------------------------
def _cmd_calibrate(args: argparse.Namespace) -> int:
    from .analysis.calibrate import calibrate, plot_curves, table_csv, table_text
    from .io.files import atomic_output
    from .field.surfaces import get_surface

    for out, suffix in ((args.csv, ".csv"), (args.plot, ".png")):
        if out:
            check_writable(out, (suffix,))
    surfaces = [get_surface(t) for t in (args.type or ["iwp", "diamond", "primitive", "gyroid"])]
    progress = Progress(False if args.quiet else None)
    cals = []
    with progress.bar("calibrating", total=len(surfaces)) as bar:
        for s in surfaces:
            cals.append(calibrate(s, args.network))
            bar.update()
    with staged_outputs():  # the table and the plot appear together or not at all
        if args.csv:
            with atomic_output(args.csv, "w") as fh:
                fh.write(table_csv(cals))
        if args.plot:
            plot_curves(cals, args.plot)
    if args.json:
        print(json.dumps([{
            "type": c.surface.name, "network": c.network,
            "table": [{"volume_fraction": vf, "level": lv} for vf, lv in zip(c.fractions, c.levels)],
            "polynomial_c_of_vf": c.coefficients, "fit_max_error": c.fit_max_error,
            "valid_volume_fraction": list(c.fraction_range), "valid_level": list(c.level_range),
        } for c in cals], indent=2))
    else:
        print(f"{args.network} network: level constant c per volume fraction (— = outside the valid range)")
        print(table_text(cals))
        for out in (args.csv, args.plot):
            if out:
                print(f"wrote {out}")
    return 0


# --- types ----------------------------------------------------------------------------------
def _cmd_types(args: argparse.Namespace) -> int:
    from .spec import level_range, porosity_range

    for s in BUILTIN_SURFACES.values():
        print(f"{s.name:10} {s.label:5} F = {s.expression}")
        for net in ("sheet", "solid"):
            lo, hi = porosity_range(s, net)
            r = level_range(s, net)
            print(f"{'':17}{net:6}: {r.low:.4f} < c < {r.high:.4f},  {lo:.4f} < porosity < {hi:.4f}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="tpms-cad", description="TPMS lattices as solid CAD (STEP) and watertight STL. "
                     "Lengths are in millimetres.")
    parser.add_argument("--version", action="version", version=f"tpms-cad {__version__}")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser, metavar="COMMAND")

    p = sub.add_parser("stl", help="capped, watertight STL for printing (marching cubes)",
                       description="Capped, watertight STL of a TPMS cell or lattice (the chapter's 3.4.5 path).")
    _add_spec_arguments(p)
    p.add_argument("--resolution", type=int, default=48, help="samples per cell edge (8..400, default 48)")
    p.add_argument("--ascii", action="store_true", help="ASCII STL (default binary)")
    p.add_argument("--optimize", action="store_true",
                   help="repair and isotropic remeshing with pymeshlab (the chapter's section 3.6); reports triangle quality")
    p.add_argument("--keep-fragments", action="store_true", help="keep tiny pieces cut off at the cell corners")
    p.add_argument("--force", action="store_true", help="write even if the mesh fails its checks (flagged); "
                   "run even if the memory estimate exceeds the memory available")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("-o", "--output", required=True, help="output .stl file")
    p.add_argument("--preview", help="also write a shaded PNG render of the result")
    _add_common(p)
    p.set_defaults(func=_cmd_stl, tolerance=None)

    for name, what in (("unitcell", "one cell"), ("lattice", "an N x N x N lattice (default 2)")):
        p = sub.add_parser(name, help=f"solid STEP of {what}: B-spline faces, planar caps",
                           description=f"A closed, valid solid STEP of {what}: B-spline faces fitted to the "
                           "level surfaces, planar caps on the box, shared edges (no free edges).")
        _add_spec_arguments(p)
        p.add_argument("--tolerance", type=float, default=None,
                       help="max deviation from the level surfaces in mm: 1e-5 to 0.05 x cell size, at least "
                       "1e-6 mm (default 0.001 x cell size)")
        p.add_argument("--keep-fragments", action="store_true",
                       help="keep tiny corner pieces as extra solids (default: drop and report)")
        p.add_argument("--report", help="write the measurements as JSON")
        p.add_argument("--json", action="store_true", help="print the report as JSON")
        p.add_argument("--force", action="store_true", help="write even if the checks fail (flagged in the file); "
                       "run even if the memory estimate exceeds the memory available")
        p.add_argument("-o", "--output", required=True, help="output .step file")
        p.add_argument("--mesh", help="also tet-mesh the written STEP with gmsh: out.inp, out.msh or out.vtu")
        p.add_argument("--preview", help="also write a shaded PNG render of the B-rep")
        _add_common(p)
        p.set_defaults(func=_cmd_brep)

    p = sub.add_parser("check", help="check any STEP: validity, free edges, porosity, deviation",
                       description="Read a STEP file (ours or another tool's) and check it against the lattice "
                       "it should be: BRepCheck validity, solids, shells, free edges, faces by kind, volume "
                       "fraction vs target, max/RMS deviation of the non-cap faces from the level surfaces, "
                       "smallest face, largest tolerances, bounding box. Exit 1 with what failed. Parameters not "
                       "given are taken from a tpms-cad file's header. The file's origin must be the lattice's "
                       "corner (x = 2 pi X / L).")
    p.add_argument("file", help="STEP file to check")
    _add_spec_arguments(p)
    p.set_defaults(network=None, cell_size=None)
    p.add_argument("--tolerance", type=float, default=None,
                   help="allowed deviation in mm (default: the header's, else 0.001 x cell size)")
    p.add_argument("--max-fraction-error", type=float, default=0.002,
                   help="allowed |volume fraction - target| (default 0.002)")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    _add_common(p)
    p.set_defaults(func=_cmd_check)

    p = sub.add_parser("mesh", help="tetrahedral volume mesh for FEA with gmsh (.inp, .msh, .vtu)",
                       description="Tetrahedral mesh of a STEP solid with gmsh (its own OpenCASCADE import): "
                       "Abaqus .inp (C3D4/C3D10, ELSET lattice, NSETs top, bottom, lattice), gmsh .msh or .vtu with per-element "
                       "quality. Reports SICN and gamma; refuses (exit 1, nothing written) a mesh with "
                       "min SICN < 0.1 unless --force.")
    p.add_argument("file", help="STEP file to mesh")
    p.add_argument("-o", "--output", required=True, help="out.inp, out.msh or out.vtu")
    p.add_argument("--size", type=float, default=None,
                   help="largest element size in mm (default 0.1 x cell size, from the header or the box)")
    p.add_argument("--order", type=int, default=1, choices=[1, 2], help="1: linear tets, 2: quadratic")
    p.add_argument("--curvature", type=int, default=12,
                   help="refine to this many elements per 2 pi of curvature radius (0 = off; default 12)")
    p.add_argument("--cell-size", type=float, default=None, help="cell size in mm, for the default element size")
    p.add_argument("--deck", choices=["compression"],
                   help="with -o job.inp: a runnable Abaqus/CalculiX deck of the chapter's compression test "
                   "(material, section, bottom held, top pressed, reaction output)")
    p.add_argument("--material", help="deck material: ti6al4v (110 GPa, 0.3; default) or 316l (193 GPa, 0.3)")
    p.add_argument("--youngs", type=float, help="deck Young's modulus in MPa (with --poisson)")
    p.add_argument("--poisson", type=float, help="deck Poisson's ratio (with --youngs)")
    p.add_argument("--strain", type=float, default=0.01, help="deck compressive strain (default 0.01)")
    p.add_argument("--force", action="store_true", help="write even if the quality check fails; run even if "
                   "the memory estimate exceeds the memory available")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    _add_common(p)
    p.set_defaults(func=_cmd_mesh)

    p = sub.add_parser("fea", help="compression FEA: effective modulus and von Mises stress (scikit-fem)",
                       description="Linear-elastic compression along z of a STEP body, or of a lattice built "
                       "from the structure options: bottom face held in z, top face moved by strain x height, "
                       "rigid-body motion removed without over-constraint (the chapter's 3.9 set-up). Prints "
                       "E_eff = reaction / (box area x strain), E_eff / E_s, relative density and von Mises "
                       "stress. Units mm, N, MPa.")
    p.add_argument("file", nargs="?", help="STEP file (else the lattice of the structure options)")
    _add_spec_arguments(p)
    p.set_defaults(cell_size=None)
    mat = p.add_argument_group("material")
    mat.add_argument("--material", help="ti6al4v (110 GPa, 0.3; default) or 316l (193 GPa, 0.3)")
    mat.add_argument("--youngs", type=float, help="Young's modulus E_s in MPa (with --poisson)")
    mat.add_argument("--poisson", type=float, help="Poisson's ratio (with --youngs)")
    p.add_argument("--strain", type=float, default=0.01, help="compressive strain (default 0.01)")
    p.add_argument("--size", type=float, default=None, help="element size in mm (default 0.1 x cell size)")
    p.add_argument("--order", type=int, default=2, choices=[1, 2], help="tetrahedra: 2 quadratic (default), 1 linear")
    p.add_argument("--solver", default="auto", choices=["auto", "direct", "amg", "calculix"],
                   help="auto (default): sparse LU up to 60k unknowns, else AMG + CG; calculix: run the "
                   "compression deck in CalculiX's ccx instead (a cross-check)")
    p.add_argument("--vtu", help="write displacement and von Mises stress for ParaView")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument("--force", action="store_true", help="solve even on a mesh below the quality bar (SICN 0.1) "
                   "or past the memory estimate")
    _add_common(p)
    p.set_defaults(func=_cmd_fea)

    p = sub.add_parser("report", help="morphology: porosity, surface area, walls, pores, curvature, verdict",
                       description="Porosity, solid volume, surface area and S/V, wall thickness, pore size "
                       "(largest inscribed sphere and mean along the void's medial axis), interconnectivity, "
                       "mean and Gaussian curvature, and a verdict against the chapter's bone-ingrowth window "
                       "(pores 100-700 um, porosity > 50 %) for the cell size.")
    _add_spec_arguments(p)
    p.add_argument("--json", action="store_true", help="print as JSON")
    _add_common(p)
    p.set_defaults(func=_cmd_report)

    p = sub.add_parser("study", help="the chapter's parametric study: types x porosities -> STEP, table, plots",
                       description="Every type at every porosity: STEP (and STL with --stl), a preview, the "
                       "morphology; one CSV and Markdown table, PNG plots of each property against porosity and a "
                       "montage of the cells. Cases run in parallel; a failed case is reported and the rest go on; "
                       "a re-run skips cases whose outputs are complete.")
    p.add_argument("--types", nargs="+", default=["diamond", "gyroid", "iwp", "primitive"])
    p.add_argument("--porosity", nargs="+", default=["0.5:0.9:0.1"],
                   help="start:stop:step (stop included) or values (default 0.5:0.9:0.1)")
    p.add_argument("--cells", type=int, default=1, help="cells per axis, 1..4 (default 1)")
    p.add_argument("--cell-size", type=float, default=1.0, help="cell size in mm (default 1)")
    p.add_argument("--network", default="sheet", choices=["sheet", "solid"])
    p.add_argument("--stl", action="store_true", help="also write each case's STL")
    p.add_argument("--fea", action="store_true",
                   help="also compress each case between plates (Ti-6Al-4V, 1 %% strain): E_eff, E_eff / E_s, "
                   "von Mises; plots modulus against relative density with Gibson-Ashby fits (modulus.png)")
    p.add_argument("--jobs", type=int, default=max(1, os.cpu_count() or 1), help="parallel cases (default: all cores)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run the cases on this Dask cluster (e.g. tcp://host:8786) instead of local processes")
    p.add_argument("--out", required=True, help="output folder")
    _add_common(p)
    p.set_defaults(func=_cmd_study)

    p = sub.add_parser("calibrate", help="level constant vs volume fraction table, fit and plot",
                       description="The chapter's Table 3.2 for 10-90 % volume fraction, a polynomial fit c(VF) "
                       "with its max error, a CSV and a PNG plot of VF against c (Fig. 3.9).")
    p.add_argument("--type", "-t", nargs="+", help="types (default: iwp diamond primitive gyroid)")
    p.add_argument("--network", default="sheet", choices=["sheet", "solid"])
    p.add_argument("--csv", help="write the table as CSV")
    p.add_argument("--plot", help="write VF against c as PNG")
    p.add_argument("--json", action="store_true", help="print as JSON")
    _add_common(p)
    p.set_defaults(func=_cmd_calibrate)

    p = sub.add_parser("types", help="the surface types, their equations and valid ranges")
    p.set_defaults(func=_cmd_types)
    return parser


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C so the same clean-up runs (no temp file left behind)."""


def _on_sigterm(signum, frame) -> None:
    raise Terminated()


def _message(exc: InputError) -> str:
    """The API's message with its parameter shown as this command's flag (cell_size -> --cell-size)."""
    text = str(exc)
    if exc.param:
        text = re.sub(rf"(?<![\w-]){re.escape(exc.param)}\b", "--" + exc.param.replace("_", "-"), text, count=1)
    return text


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv:
        parser.print_help(sys.stderr)
        return 2
    args = parser.parse_args(argv)
    args.argv = argv  # as typed (study writes it into its table), also when called in-process
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return 2
    func: Callable[[argparse.Namespace], int] = args.func
    previous = signal.signal(signal.SIGTERM, _on_sigterm) if threading_main() else None
    try:
        with warnings.catch_warnings():  # numpy's RuntimeWarnings are not messages for the user
            warnings.simplefilter("ignore", RuntimeWarning)
            return func(args)
    except InputError as exc:
        print(f"tpms-cad {args.command}: error: {_message(exc)}", file=sys.stderr)
        return 2
    except ValidationError as exc:
        print(f"tpms-cad {args.command}: failed: {exc}", file=sys.stderr)
        return 1
    except BrokenPipeError:  # `tpms-cad types | head`: the reader left; say nothing more
        _silence_stdout()
        return 141  # as a shell reports a process ended by SIGPIPE
    except MemoryError:
        print(f"tpms-cad {args.command}: failed: out of memory; nothing written (a smaller case, or "
              "see the memory estimate without --force)", file=sys.stderr)
        return 1
    except KeyboardInterrupt as exc:
        what = "terminated" if isinstance(exc, Terminated) else "interrupted"
        done = ("; finished cases are kept and a re-run resumes" if args.command == "study" else
                "; nothing written")
        print(f"tpms-cad {args.command}: {what}{done}", file=sys.stderr)
        return 143 if isinstance(exc, Terminated) else 130
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _silence_stdout() -> None:
    """Point stdout at /dev/null so the interpreter's own flush at exit cannot raise again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # stdout is not a file (tests, embedding)
        pass


def threading_main() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


if __name__ == "__main__":
    sys.exit(main())
