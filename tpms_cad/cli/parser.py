"""The tpms-cad argument parser: every command, its options and help."""

from __future__ import annotations

import argparse
import os

from .. import __version__
from .explore import cmd_calibrate, cmd_report, cmd_study, cmd_types
from .fill import add_fill_arguments, cmd_fill
from .make import cmd_brep, cmd_check, cmd_mesh, cmd_stl
from .options import Parser, add_common, add_spec_arguments, add_walls_arguments
from .solve import cmd_fea




def finish(p, func, json: str | None = None) -> None:
    """The end of every command's options: --json (with its help) where it prints a report,
    the common options (--quiet ...), and the function that runs it."""
    if json is not None:
        p.add_argument("--json", action="store_true", help=json)
    add_common(p)
    p.set_defaults(func=func)

def add_body_outputs(p, output: str, preview: str, force: str) -> None:
    """The outputs of a command that builds a body: the file, its report, mesh and preview."""
    p.add_argument("--report", help="write the measurements as JSON")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--force", action="store_true", help=force)
    p.add_argument("-o", "--output", required=True, help=output)
    p.add_argument("--mesh", help="also tet-mesh the written STEP with gmsh: out.inp, out.msh or out.vtu")
    p.add_argument("--preview", help=preview)

def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="tpms-cad", description="TPMS lattices as solid CAD (STEP) and watertight STL. "
                     "Lengths are in millimetres.")
    parser.add_argument("--version", action="version", version=f"tpms-cad {__version__}")
    sub = parser.add_subparsers(dest="command", parser_class=Parser, metavar="COMMAND")

    p = sub.add_parser("stl", help="capped, watertight STL for printing (marching cubes)",
                       description="Capped, watertight STL of a TPMS cell or lattice (the chapter's 3.4.5 path).")
    add_spec_arguments(p)
    add_walls_arguments(p)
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
    add_common(p)
    p.set_defaults(func=cmd_stl, tolerance=None)

    for name, what in (("unitcell", "one cell"), ("lattice", "an N x N x N lattice (default 2)")):
        p = sub.add_parser(name, help=f"solid STEP of {what}: B-spline faces, planar caps",
                           description=f"A closed, valid solid STEP of {what}: B-spline faces fitted to the "
                           "level surfaces, planar caps on the box, shared edges (no free edges).")
        add_spec_arguments(p)
        add_walls_arguments(p)
        p.add_argument("--tolerance", type=float, default=None,
                       help="max deviation from the level surfaces in mm: 1e-5 to 0.05 x cell size, at least "
                       "1e-6 mm (default 0.001 x cell size)")
        p.add_argument("--keep-fragments", action="store_true",
                       help="keep tiny corner pieces as extra solids (default: drop and report)")
        if name == "lattice":
            p.add_argument("--plates", type=float, default=0.0, metavar="T",
                           help="fuse solid plates T mm thick onto the bottom and top faces (the compression "
                           "set-up; the mesh's bottom/top sets are their outer faces); 10 x tolerance to 100 x "
                           "cell size (default 0: none)")
        add_body_outputs(p, output="output .step file", preview="also write a shaded PNG render of the B-rep",
                         force="write even if the checks fail (flagged in the file); run even if the memory "
                         "estimate exceeds the memory available")
        finish(p, cmd_brep)

    p = sub.add_parser("fill", help="a body (box, cylinder, tube or STEP solid) filled with a lattice, with a skin",
                       description="The lattice of whole cells over the body's bounding box, cut to the body by "
                       "OCCT booleans (lattice and body), with an optional solid skin inside the body's surface: "
                       "one valid solid STEP, checked like a lattice (validity, free edges, deviation of the "
                       "lattice faces, cut faces on the body's surface). Floating pieces are dropped and reported.")
    add_fill_arguments(p)
    add_spec_arguments(p, cells=False)
    p.add_argument("--tolerance", type=float, default=None,
                   help="max deviation from the level surfaces in mm (default 0.001 x cell size)")
    add_body_outputs(p, output="output .step (B-rep, booleans) or .stl (from the implicit field, for printing)",
                     preview="also write a shaded PNG render",
                     force="write even if the checks fail (flagged in the file); run even if the memory estimate "
                     "exceeds the memory available")
    finish(p, cmd_fill)

    p = sub.add_parser("check", help="check any STEP: validity, free edges, porosity, deviation",
                       description="Read a STEP file (ours or another tool's) and check it against the lattice "
                       "it should be: BRepCheck validity, solids, shells, free edges, faces by kind, volume "
                       "fraction vs target, max/RMS deviation of the non-cap faces from the level surfaces, "
                       "smallest face, largest tolerances, bounding box. Exit 1 with what failed. Parameters not "
                       "given are taken from a tpms-cad file's header. The file's origin must be the lattice's "
                       "corner (x = 2 pi X / L).")
    p.add_argument("file", help="STEP file to check")
    add_spec_arguments(p)
    add_walls_arguments(p)
    p.set_defaults(network=None, cell_size=None)
    p.add_argument("--tolerance", type=float, default=None,
                   help="allowed deviation in mm (default: the header's, else 0.001 x cell size)")
    p.add_argument("--plates", type=float, default=None, metavar="T",
                   help="the file is a lattice with plates T mm thick on its bottom and top (default: "
                   "from a tpms-cad header, else none)")
    p.add_argument("--max-fraction-error", type=float, default=0.002,
                   help="allowed |volume fraction - target| (default 0.002)")
    finish(p, cmd_check, json="print the report as JSON")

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
    p.add_argument("--strain", type=float, default=None, help="deck compressive strain (default 0.01)")
    p.add_argument("--force", action="store_true", help="write even if the quality check fails; run even if "
                   "the memory estimate exceeds the memory available")
    finish(p, cmd_mesh, json="print the report as JSON")

    p = sub.add_parser("fea", help="compression FEA: effective modulus and von Mises stress (scikit-fem)",
                       description="Linear-elastic compression along z of a STEP body, or of a lattice built "
                       "from the structure options: bottom face held in z, top face moved by strain x height, "
                       "rigid-body motion removed without over-constraint (the chapter's 3.9 set-up). Prints "
                       "E_eff = reaction / (box area x strain), E_eff / E_s, relative density and von Mises "
                       "stress. Units mm, N, MPa.")
    p.add_argument("file", nargs="?", help="STEP file (else the lattice of the structure options)")
    add_spec_arguments(p)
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
    finish(p, cmd_fea)

    p = sub.add_parser("report", help="morphology: porosity, surface area, walls, pores, curvature, verdict",
                       description="Porosity, solid volume, surface area and S/V, wall thickness, pore size "
                       "(largest inscribed sphere and mean along the void's medial axis), interconnectivity, "
                       "mean and Gaussian curvature, and a verdict against the chapter's bone-ingrowth window "
                       "(pores 100-700 um, porosity > 50 %) for the cell size.")
    add_spec_arguments(p)
    finish(p, cmd_report, json="print as JSON")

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
                   help="run the cases on this Dask cluster, tcp://host:port (e.g. tcp://host:8786), instead of local "
                   "processes; refused if it does not answer within 5 s")
    p.add_argument("--out", required=True, help="output folder")
    finish(p, cmd_study)

    p = sub.add_parser("calibrate", help="level constant vs volume fraction table, fit and plot",
                       description="The chapter's Table 3.2 for 10-90 % volume fraction, a polynomial fit c(VF) "
                       "with its max error, a CSV and a PNG plot of VF against c (Fig. 3.9).")
    p.add_argument("--type", "-t", nargs="+", help="types (default: iwp diamond primitive gyroid)")
    p.add_argument("--network", default="sheet", choices=["sheet", "solid"])
    p.add_argument("--csv", help="write the table as CSV")
    p.add_argument("--plot", help="write VF against c as PNG")
    finish(p, cmd_calibrate, json="print as JSON")

    p = sub.add_parser("types", help="the surface types, their equations and valid ranges")
    p.set_defaults(func=cmd_types)
    return parser
