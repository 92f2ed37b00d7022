"""tpms-cad fill: a body (built-in or STEP) filled with a lattice, with an optional skin."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from ..errors import InputError
from ..io.files import SUFFIXES, check_outputs
from .make import print_mesh
from .options import DEFAULT_POROSITY, DEFAULT_TYPE, progress_for

DEFAULT_RESOLUTION = 48  # an STL fill's samples per cell edge


def add_fill_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("body (one of)")
    b = g.add_mutually_exclusive_group(required=True)
    b.add_argument("--body", metavar="FILE", help="a solid from a STEP file (.step, .stp), or a closed mesh "
                   "from an STL file (to STEP output only up to 2000 triangles, and without --skin)")
    b.add_argument("--box", type=float, nargs=3, metavar=("X", "Y", "Z"), help="a box X x Y x Z mm")
    b.add_argument("--cylinder", type=float, nargs=2, metavar=("D", "H"), help="a cylinder along z, D x H mm")
    b.add_argument("--tube", type=float, nargs=3, metavar=("D_OUT", "D_IN", "H"),
                   help="a tube along z (a spinal cage's shape), outer and inner diameter, height in mm")
    p.add_argument("--skin", type=float, default=0.0, metavar="T",
                   help="a solid wall T mm thick inside the body's surface (default 0: the lattice is open at the cut)")
    p.add_argument("--origin", type=float, nargs=3, metavar=("X", "Y", "Z"),
                   help="where a cell corner of the lattice sits, to shift its phase against the body "
                   "(default: the lattice centred on the body's bounding box)")
    p.add_argument("--resolution", type=int, default=None,
                   help=f"STL output (-o part.stl): samples per cell edge, 8..400 (default {DEFAULT_RESOLUTION})")
    p.add_argument("--max-faces", type=int, default=None, metavar="N",
                   help="refuse a fill whose estimated B-rep faces exceed N (default 60000: booleans on more "
                   "take minutes and gigabytes)")


def _fill_stl(args: argparse.Namespace, plan, progress) -> int:
    """The filled body as STL, from the implicit field (any body: built-in, STEP or STL)."""
    from ..api import write_outputs
    from ..implant.implicit import fill_mesh

    result = fill_mesh(plan.body, plan.spec, plan.corner, plan.skin, args.resolution, progress)
    report = write_outputs(result, stl=args.output, preview=args.preview, report=args.report, force=args.force,
                           progress=progress)
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print(f"wrote {args.output}: {report['triangles']} triangles, "
          f"{'watertight' if report['watertight'] else 'NOT watertight'}, {report['bodies']} body(ies)")
    print(f"  {plan.body.name} ({report['body_volume_mm3']:.6g} mm^3) filled with {plan.spec.network} "
          f"{plan.spec.surface.name}, porosity {plan.spec.porosity:.4f}, cells of {plan.spec.cell_size:g} mm"
          + (f", skin {plan.skin:g} mm" if plan.skin else ""))
    print(f"  volume {report['volume_mm3']:.6g} mm^3: porosity inside the body {report['porosity_in_body']:.4f}")
    if report["dropped_pieces"]:
        print(f"  note: dropped {report['dropped_pieces']} floating piece(s) of together "
              f"{report['dropped_piece_volume_mm3']:.3g} mm^3")
    if report.get("flagged"):
        print(f"  FLAGGED: written with --force although it failed: {', '.join(report['flagged'])}")
    print(f"  time {report['seconds']['total']:.1f} s")
    return 0


def _not_the_body(body: str, outputs: list) -> None:
    """Refuse an output that would replace the body it is filled from (the same file, also
    through a link)."""
    src = Path(body)
    for out in outputs:
        if out is not None and src.exists() and Path(out).exists() and os.path.samefile(src, out):
            raise InputError(f"output '{out}' is the body --body '{body}': it would be overwritten by its own "
                             "fill; give another output name")


def _body(args: argparse.Namespace):
    from ..implant import bodies

    if args.body:
        return bodies.from_any(args.body)
    if args.box:
        return bodies.box(*args.box)
    if args.cylinder:
        return bodies.cylinder(*args.cylinder)
    return bodies.tube(*args.tube)


def cmd_fill(args: argparse.Namespace) -> int:
    from ..api import write_outputs
    from ..implant.fill import build_fill, plan_fill

    suffix = Path(args.output).suffix.lower()
    if suffix not in SUFFIXES["step"] + SUFFIXES["stl"]:
        raise InputError(f"output '{args.output}' must end in {', '.join(SUFFIXES['step'])} or {SUFFIXES['stl'][0]} "
                         "(STEP: a B-rep, by booleans; STL: a mesh, from the implicit field)")
    as_stl = suffix in SUFFIXES["stl"]
    if as_stl:
        if args.mesh:
            raise InputError("--mesh tet-meshes a STEP output; give -o part.step")
        check_outputs(stl=args.output, report=args.report, preview=args.preview)
        if args.resolution is None:
            args.resolution = DEFAULT_RESOLUTION
    else:
        if args.resolution is not None:
            raise InputError("--resolution is for STL output (-o part.stl); a STEP fill is a B-rep, sized by "
                             "--tolerance")
        check_outputs(step=args.output, report=args.report, mesh=args.mesh, preview=args.preview)
    if args.body:
        _not_the_body(args.body, [args.output, args.report, args.mesh, args.preview])
    if args.cells:
        raise InputError("fill sizes the lattice to the body; --cells is not used (give --cell-size)")
    progress = progress_for(args)
    kind = args.type if args.type is not None or args.equation is not None else DEFAULT_TYPE
    porosity = DEFAULT_POROSITY if args.porosity is None and args.level is None else args.porosity
    progress.step("reading the body")
    plan = plan_fill(_body(args), kind, porosity=porosity, level=args.level, network=args.network,
                     cell_size=args.cell_size, tolerance=args.tolerance, equation=args.equation, skin=args.skin,
                     origin=args.origin, stl_resolution=args.resolution if as_stl else None, memory_force=args.force,
                     **({} if args.max_faces is None else {"max_faces": args.max_faces}))
    if as_stl:
        return _fill_stl(args, plan, progress)
    result = build_fill(plan, progress=progress, force=args.force)
    report = write_outputs(result, step=args.output, preview=args.preview, mesh=args.mesh, report=args.report,
                           force=args.force, progress=progress)
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    plan = result.plan  # where the lattice ended up (shifted if a boolean lost it first)
    spec = plan.spec
    kinds = ", ".join(f"{v} {k}" for k, v in report["faces_by_kind"].items())
    print(f"wrote {args.output}: {report['solids']} solid(s), {report['faces']} faces ({kinds}), "
          f"{report['step_bytes'] / 1e6:.2f} MB")
    print(f"  {plan.body.name} ({report['body_volume_mm3']:.6g} mm^3) filled with {spec.network} "
          f"{spec.surface.name}, porosity {spec.porosity:.4f}, {spec.cells_label} cells of {spec.cell_size:g} mm"
          + (f", skin {plan.skin:g} mm" if plan.skin else ""))
    print(f"  volume {report['volume_mm3']:.6g} mm^3: porosity inside the body {report['porosity_in_body']:.4f}"
          + (f" (lattice alone {report['lattice_porosity_in_body']:.4f})" if plan.skin else ""))
    deviation = report["deviation_max_mm"]
    print(f"  valid: {report['valid']}, free edges: {report['free_edges']}; max deviation "
          + ("- (no lattice face)" if deviation is None else f"{deviation:.2e} mm") +
          f" (tolerance {spec.tolerance:.2e}); {report['cut_faces']} cut faces, "
          f"{report['cut_faces_off_surface']} off the body's surface")
    if report["dropped_pieces"]:
        print(f"  note: dropped {report['dropped_pieces']} floating piece(s) of together "
              f"{report['dropped_piece_volume_mm3']:.3g} mm^3")
    for note in result.check.notes:
        print(f"  note: {note}")
    if report["failures"]:
        print(f"  FLAGGED: written with --force although it failed: {'; '.join(report['failures'])}")
    if "mesh" in report:
        print_mesh(report["mesh"])
    seconds = report["seconds"]
    print(f"  time {seconds['total']:.1f} s (lattice {seconds['lattice']:.1f}, booleans {seconds['booleans']:.1f}, "
          f"checks {seconds['verify']:.1f})")
    return 0
