"""The public functions: a cell, a lattice, a filled body, and the steps they are made of.

    import tpms_cad
    cell = tpms_cad.unit_cell("diamond", porosity=0.6)           # build123d Solid
    grid = tpms_cad.lattice("gyroid", porosity=0.7, cells=2)     # 2x2x2
    tpms_cad.export_step(grid, "lattice.step")

build_brep and build_stl (build.py) return a result that knows its own failures and report
(results.py); write_outputs (outputs.py) writes a result's files all together or none. The
CLI and the study parse, call these, print.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .build import build_brep, build_covering_lattice, build_stl
from .errors import InputError, ValidationError
from .outputs import describe_title, write_outputs
from .results import BrepResult, StlResult, printable_failures
from .spec import make_spec

if TYPE_CHECKING:
    from build123d import Compound, Solid

    from .field.protocol import Field

__all__ = ["unit_cell", "lattice", "fill", "build_brep", "build_stl", "build_covering_lattice", "write_outputs",
           "describe_title", "BrepResult", "StlResult", "printable_failures", "InputError", "ValidationError"]


def _build(type: str | None, cells, **kw) -> Solid | Compound:
    keep = kw.pop("keep_fragments", False)
    force = kw.pop("force", False)
    spec = make_spec(None if kw.get("field") is not None else type, cells=cells, **kw)
    result = build_brep(spec, keep_fragments=keep)
    failed = result.failures()
    if failed and not force:
        raise ValidationError("; ".join(failed))
    return result.shape


def unit_cell(type: str | None = "gyroid", *, porosity: float | None = None, level: float | None = None,
              network: str = "sheet", cell_size: float | None = None, tolerance: float | None = None,
              equation: str | None = None, field: Field | None = None, walls: str | None = None,
              thickness: float | None = None, keep_fragments: bool = False, force: bool = False) -> Solid | Compound:
    """One TPMS cell as a closed B-rep solid of B-spline faces and planar caps (mm).

    Args: as make_spec (type, porosity or level, network, cell_size, tolerance, equation, or
        field: your own periodic field object in mm, which takes the type's place; walls
        "constant" or a thickness in mm: the chapter's constant-thickness bilayer);
        keep_fragments as build_brep; force: return a body that failed its checks.
    Returns:
        build123d Solid (a Compound when fragments are kept).
    Raises:
        InputError: bad input. ValidationError: the body failed its checks and force is False.
    """
    return _build(type, 1, porosity=porosity, level=level, network=network, cell_size=cell_size,
                  tolerance=tolerance, equation=equation, field=field, walls=walls, thickness=thickness,
                  keep_fragments=keep_fragments, force=force)


def lattice(type: str | None = "gyroid", *, cells: int | tuple[int, int, int] = 2, porosity: float | None = None,
            level: float | None = None, network: str = "sheet", cell_size: float | None = None,
            tolerance: float | None = None, equation: str | None = None, field: Field | None = None,
            walls: str | None = None, thickness: float | None = None, keep_fragments: bool = False,
            force: bool = False, plates: float = 0.0) -> Solid | Compound:
    """An N x N x N (or NX x NY x NZ) lattice; the cell's fitted geometry is reused by translation.

    Args: cells, then as unit_cell; plates: thickness in mm of solid plates fused on the bottom
        (z < 0) and top (z > NZ L) faces, the chapter's compression set-up (0: none).
    Returns:
        build123d Solid (a Compound when fragments are kept).
    Raises:
        InputError: bad input. ValidationError: the body failed its checks and force is False.
    """
    return _build(type, cells, porosity=porosity, level=level, network=network, cell_size=cell_size,
                  tolerance=tolerance, equation=equation, field=field, walls=walls, thickness=thickness,
                  keep_fragments=keep_fragments, force=force, plates=plates)


def fill(body, type: str | None = "gyroid", *, porosity: float | None = None, level: float | None = None,
         network: str = "sheet", cell_size: float | None = None, tolerance: float | None = None,
         equation: str | None = None, field: Field | None = None, skin: float = 0.0,
         origin: tuple[float, float, float] | None = None, force: bool = False) -> Solid:
    """A body filled with a TPMS lattice: lattice of whole cells over the body's bounding box,
    cut to the body (OCCT booleans), with a solid skin of thickness `skin` inside its surface.

    Args:
        body: a build123d Solid (or any OCC solid), a STEP path, a small STL path (up to
            2000 triangles, no skin), or a built-in body (tpms_cad.implant.bodies.box /
            cylinder / tube).
        type ... equation, field: the lattice, as make_spec (a field takes the type's place);
            cell_size in mm (default 1, or the field's period).
        skin: wall thickness in mm inside the body's surface (0: the lattice is open at the cut).
        origin: where a cell corner sits (default: the lattice is centred on the body's box).
        force: return a body that failed its checks, and run past the memory estimate.
    Returns:
        build123d Solid.
    Raises:
        InputError: bad input (the message names it), or a memory estimate above what is
        available (unless force). ValidationError: the result failed its checks and force is False.
    """
    from build123d import Solid

    from .implant.bodies import from_any
    from .implant.fill import build_fill, plan_fill

    plan = plan_fill(from_any(body), None if field is not None else type, porosity=porosity, level=level,
                     network=network, cell_size=cell_size, tolerance=tolerance, equation=equation, field=field,
                     skin=skin, origin=origin, memory_force=force)
    result = build_fill(plan, force=force)
    failed = result.failures()
    if failed and not force:
        raise ValidationError("; ".join(failed))
    return Solid(result.occ)

