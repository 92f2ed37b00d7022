"""Argument declarations shared by the commands: the structure options, and a parser whose usage
errors are one line (exit 2)."""

from __future__ import annotations

import argparse
import re

from ..field.surfaces import SURFACE_NAMES

DEFAULT_TYPE = "gyroid"
DEFAULT_POROSITY = 0.7


class Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line and exit status 2, and a negative number in
    exponent form (--tolerance -1e-09) is a value, not an unknown option."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|nan)$", re.I)

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def add_spec_arguments(p: argparse.ArgumentParser, cells: bool = True) -> None:
    """The structure options. cells=False: --cells is left out of the help (the command sizes
    the lattice itself, and refuses it with its own message)."""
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
                   help="cells per axis: N or NX NY NZ (default 1)" if cells else argparse.SUPPRESS)


def add_walls_arguments(p: argparse.ArgumentParser) -> None:
    """--walls and --thickness: the sheet's kind of wall (commands that build or check a sheet)."""
    g = p.add_argument_group("walls (sheets)")
    g.add_argument("--walls", choices=["levelset", "constant"], default=None,
                   help="levelset: the band -c <= F <= c, whose wall varies (default); constant: every point "
                   "within T/2 of F = 0 (the chapter's bilayer), T solved from --porosity or given by --thickness")
    g.add_argument("--thickness", type=float, default=None, metavar="T",
                   help="constant wall thickness in mm (implies --walls constant; instead of --porosity)")


def describe_walls(spec) -> str:
    """The sheet's wall as a summary line says it: its level, or its constant thickness."""
    if spec.walls == "constant":
        return f"constant walls {spec.thickness:.6g} mm (levels +-{spec.level:.6g} mm of the distance to F = 0)"
    return f"level c = {spec.level:.6f}"


def progress_for(args: argparse.Namespace):
    """A progress display unless --quiet (and none when stderr is not a terminal)."""
    from ..progress import Progress

    return Progress(False if args.quiet else None)


def add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quiet", "-q", action="store_true", help="no progress output")


def spec_from(args: argparse.Namespace, default_cells: int = 1):
    from ..spec import make_spec

    kind = args.type if args.type is not None or args.equation is not None else DEFAULT_TYPE
    thickness = getattr(args, "thickness", None)
    given = args.porosity is not None or args.level is not None or thickness is not None
    porosity = args.porosity if given else DEFAULT_POROSITY
    return make_spec(
        kind, equation=args.equation, network=args.network, porosity=porosity,
        level=args.level, cell_size=args.cell_size,
        cells=tuple(args.cells) if args.cells else default_cells,
        tolerance=getattr(args, "tolerance", None), plates=getattr(args, "plates", None) or 0.0,
        walls=getattr(args, "walls", None), thickness=thickness,
    )
