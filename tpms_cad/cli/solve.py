"""The fea command: compression of a STEP body or a built lattice, in scikit-fem or CalculiX."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from ..errors import InputError, ValidationError
from ..io.files import check_outputs
from .options import progress_for, spec_from


# --- fea ----------------------------------------------------------------------------------
def cmd_fea(args: argparse.Namespace) -> int:
    import tempfile

    from ..analysis.fea import compress_step, material
    from ..mesh.tets import check_element_size

    E, nu = material(args.material, args.youngs, args.poisson)
    check_element_size(args.size)  # before a lattice is built for it
    if args.vtu:
        check_outputs(vtu=args.vtu)
    progress = progress_for(args)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="tpms-cad-fea-") as tmp:
        if args.file:
            if not Path(args.file).is_file():
                raise InputError(f"no such file '{args.file}'")
            from ..io.step import read_step_parameters

            step, header = args.file, read_step_parameters(args.file)
            cell_size = args.cell_size or (float(header["cell_size"]) if "cell_size" in header else None)
            design = header
        else:
            from ..api import build_brep
            from ..io.step import export_step

            if args.cell_size is None:
                args.cell_size = 1.0
            spec = spec_from(args)
            result = build_brep(spec, progress=progress)
            failed = result.failures()
            if failed:
                raise ValidationError(f"the B-rep failed its checks ({'; '.join(failed)})")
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

    from ..analysis.fea import _check_strain, calculix, ccx_path, curvature_elements
    from ..io.deck import Compression
    from ..mesh.tets import tet_mesh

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
