"""Check any STEP file against the lattice it should be: `tpms-cad check`.

The file may be ours or another tool's (a faceted export, a hand-made CAD model): the same
independent checks run on whatever OCCT reads, and the deviation is measured on every face
that is not a cap on the lattice box, planar facets included.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

from OCP.IFSelect import IFSelect_RetDone
from OCP.STEPControl import STEPControl_Reader

from ..errors import InputError
from ..field.surfaces import SURFACE_NAMES
from ..io.files import require_file
from ..io.step import read_step_parameters
from ..quiet import c_stdout_silenced
from ..spec import LatticeSpec, make_spec
from .verify import Box, BrepCheck, bounding_box, check_brep, judge, wall_failures


@dataclass
class StepCheck:
    """A file's measurements and what failed against its spec."""

    path: str
    spec: LatticeSpec
    check: BrepCheck
    box: Box
    failures: list[str] = field(default_factory=list)

    @property
    def volume_fraction(self) -> float:
        """Of the lattice: the plates' volume is taken off first."""
        return (self.check.volume - self.spec.plates_volume) / self.spec.box_volume

    def report(self) -> dict:
        c, s = self.check, self.spec
        return {
            "file": self.path, "parameters": s.describe(), "passed": not self.failures,
            "valid": c.valid, "solids": c.solids, "shells": c.shells, "faces": c.faces,
            "faces_by_kind": c.faces_by_kind, "free_edges": c.free_edges,
            "volume_mm3": c.volume, "volume_fraction": self.volume_fraction,
            "volume_fraction_target": s.volume_fraction, "porosity": 1 - self.volume_fraction,
            "deviation_max_mm": c.deviation_max, "deviation_rms_mm": c.deviation_rms,
            "deviation_points": c.deviation_points, "tolerance_mm": s.tolerance,
            **({} if c.wall_min is None else {"wall_min_mm": c.wall_min, "wall_max_mm": c.wall_max}),
            "smallest_face_area_mm2": c.smallest_face_area,
            "max_edge_tolerance_mm": c.max_edge_tolerance, "max_vertex_tolerance_mm": c.max_vertex_tolerance,
            "bounding_box_mm": [list(self.box[0]), list(self.box[1])],
            "failures": self.failures,
        }


def read_step(path: str | os.PathLike):
    """The shape in a STEP file (TopoDS_Shape); a one-line InputError if it cannot be read."""
    p = require_file(path)
    reader = STEPControl_Reader()
    with c_stdout_silenced():  # OCCT prints a bad file's syntax errors; ours is the one line
        status = reader.ReadFile(str(p))
    if status != IFSelect_RetDone:
        raise InputError(f"'{p}' is not a readable STEP file")
    reader.TransferRoots()
    shape = reader.OneShape()
    if shape is None or shape.IsNull():
        raise InputError(f"'{p}' holds no geometry")
    return shape


def _header_number(path, header: dict, key: str, convert=float):
    try:
        return convert(header[key])
    except (TypeError, ValueError):
        raise InputError(f"'{path}' has a tpms-cad header with a bad {key}={header[key]!r}; "
                         f"give the {key.replace('_', ' ')} yourself") from None


def header_spec_arguments(path: str | os.PathLike) -> dict:
    """make_spec arguments recorded in a tpms-cad STEP header (empty for other files).

    A header is the file's claim, not the user's input: a tampered value gets a message that
    names the file, and the equation goes through the same bounded parser as --equation."""
    h = read_step_parameters(path)
    if "surface" not in h or "level" not in h:
        return {}
    if "body" in h:
        raise InputError(f"'{path}' is a lattice cut to a body ({h['body']}), not a box of cells: check measures "
                         "box lattices; the fill's own checks ran when it was written (its --report)")
    cells = _header_number(path, {"cells": h.get("cells", "[1, 1, 1]").strip("[] ")}, "cells",
                           lambda v: tuple(int(c) for c in v.split(",")))
    if h["surface"] == "field":
        name = h.get("equation", "field:").split(":", 1)[-1]
        given = [f"level={h['level']}", f"network={h.get('network', 'sheet')!r}", f"cells={h.get('cells', '[1, 1, 1]')}"]
        given += [f"{k}={h[k]}" for k in ("tolerance", "plates") if k in h]
        raise InputError(f"'{path}' was made from the Python field {name}: check it in Python with "
                         f"tpms_cad.check_step(path, make_spec(field=..., {', '.join(given)}))")
    if h["surface"] == "custom":
        if "equation" not in h:
            raise InputError(f"'{path}' has a tpms-cad header for a custom surface without its equation=")
        shape = {"equation": h["equation"]}
    elif h["surface"].lower() in SURFACE_NAMES:
        shape = {"type": h["surface"]}
    else:
        raise InputError(f"'{path}' has a tpms-cad header naming an unknown surface type {h['surface']!r}; "
                         f"give the type ({', '.join(SURFACE_NAMES)}) or an equation")
    if h.get("walls", "levelset") == "constant":  # the level is half the wall: the thickness says it
        walls = {"walls": "constant", "thickness": _header_number(path, h, "thickness")}
    else:
        walls = {"level": _header_number(path, h, "level")}
    return {
        **shape, "network": h.get("network", "sheet"), **walls,
        "cell_size": _header_number(path, h, "cell_size") if "cell_size" in h else 1.0, "cells": cells,
        "tolerance": _header_number(path, h, "tolerance") if "tolerance" in h else None,
        "plates": _header_number(path, h, "plates") if "plates" in h else 0.0,
    }


STEP_MAGIC = b"ISO-10303-21;"
HEADER_FRACTION_ERROR = 1e-3  # a header's porosity against its level's: 10-digit values agree far closer


def _looks_like_step(path) -> bool:
    """Whether the file opens as ISO 10303-21 does (its magic line; a byte-order mark or white
    space before it allowed). Only asked where no header says what the file is: OCCT's
    reader, which reads the whole file, has the last word."""
    with open(path, "rb") as fh:
        head = fh.read(256).lstrip(b"\xef\xbb\xbf \t\r\n")
    return head.startswith(STEP_MAGIC)


def _contradictions(path, h: dict, spec: LatticeSpec, from_level: bool, from_type: bool) -> None:
    """Refuse a header whose claims disagree with what the spec was made from (the level, the
    surface): a porosity or volume fraction that is not the level's, or not a number; an
    equation beside a built-in surface that is not its expression."""
    said = f"'{path}' has a tpms-cad header that contradicts itself"
    if from_type and spec.surface.name != "custom" and "equation" in h:
        if "".join(h["equation"].split()) != "".join(spec.surface.expression.split()):
            raise InputError(f"{said}: equation={h['equation']} is not the {spec.surface.name}'s "
                             f"({spec.surface.expression}) beside surface={h['surface']}")
    if not from_level:
        return
    for key, level_says in (("porosity", spec.porosity), ("volume_fraction", spec.volume_fraction)):
        if key not in h:
            continue
        claim = _header_number(path, h, key)
        if not (math.isfinite(claim) and 0.0 <= claim <= 1.0):
            raise InputError(f"'{path}' has a tpms-cad header with a bad {key}={h[key]!r} (a number from 0 to 1); "
                             "give the porosity or level yourself")
        if abs(claim - level_says) > HEADER_FRACTION_ERROR:
            made_of = f"thickness={h['thickness']}" if h.get("walls") == "constant" else f"level={h['level']}"
            raise InputError(f"{said}: {key}={h[key]} but its {made_of} gives "
                             f"{key.replace('_', ' ')} {level_says:.4g} (give the porosity or level yourself)")


def spec_for_file(path: str | os.PathLike, **given) -> LatticeSpec:
    """The spec to check against: what the user gave, the rest from the file's header (which
    must agree with itself where it is used)."""
    require_file(path)
    args = {k: v for k, v in given.items() if v is not None}
    header = header_spec_arguments(path)
    if "porosity" in args or "level" in args or "thickness" in args:
        header.pop("level", None)
        header.pop("thickness", None)
    if args.get("walls") == "levelset" or "level" in args:  # the user says the file is a level-set sheet
        header.pop("thickness", None)
        header.pop("walls", None)
    if args.get("walls") == "constant":  # the user says constant walls: the header's level is not theirs
        header.pop("level", None)
    if "type" in args or "equation" in args:
        header.pop("type", None)
        header.pop("equation", None)
    merged = {**header, **args}
    if "type" not in merged and "equation" not in merged:
        if not _looks_like_step(path):  # an empty or text file: not "a STEP file without our header"
            raise InputError(f"'{path}' is not a readable STEP file")
        raise InputError(f"'{path}' has no tpms-cad header; say what it should be: the type (or an "
                         "equation) and the porosity or level (and the cell size and cells)")
    if "porosity" not in merged and "level" not in merged and "thickness" not in merged:
        raise InputError("say what the file should be: its porosity or level (or its wall thickness)")
    try:
        spec = make_spec(merged.pop("type", None), **merged)
    except InputError as exc:
        if exc.param in args or exc.param not in header:
            raise
        raise InputError(f"the header of '{path}' is not a valid lattice: {exc}") from None
    if header:
        _contradictions(path, read_step_parameters(path), spec,
                        from_level=not {"porosity", "level", "thickness"} & set(args),
                        from_type="type" not in args and "equation" not in args)
    return spec


def box_mismatch(box: Box, spec: LatticeSpec) -> str | None:
    """Why the file's box is not the spec's [0, N L]^3 box, grown in z by its plates (a wrong
    cell size, count, offset or plate thickness)."""
    tol = max(spec.tolerance, 1e-6 * spec.cell_size)
    want = spec.body_box
    for axis, name in enumerate("xyz"):
        lo, hi = box[0][axis], box[1][axis]
        if abs(lo - want[0][axis]) > tol or abs(hi - want[1][axis]) > tol:
            what = "lattice box" if not spec.plates else "lattice box with its plates"
            return (f"bounding box {name} {lo:.6g}..{hi:.6g} mm is not the {what} "
                    f"{want[0][axis]:.6g}..{want[1][axis]:.6g} mm (check --cell-size and --cells"
                    f"{' and --plates' if axis == 2 else ''})")
    return None


def check_step(path: str | os.PathLike, spec: LatticeSpec, max_fraction_error: float = 0.002) -> StepCheck:
    """Read any STEP file and measure it against the lattice it should be.

    Args:
        path: the STEP file (ours or another tool's); its origin must be the lattice's corner.
        spec: what it should be (make_spec, or spec_for_file to take it from our header).
        max_fraction_error: allowed |volume fraction - target|.
    Returns:
        StepCheck: validity, solids, shells, free edges, faces by kind, volume fraction,
        deviation from the level surfaces, tolerances, bounding box; .failures lists what
        failed (empty: passed).
    Raises:
        InputError: the file is missing or not a readable STEP solid.
    """
    shape = read_step(path)
    check = check_brep(shape, spec.boundaries, caps=spec.cap_planes, walls=spec.walls_measure)
    box = bounding_box(shape, 0.02 * spec.cell_size)
    failures = judge(check, spec.tolerance, spec.box_volume, spec.volume_fraction, max_fraction_error,
                     extra_volume=spec.plates_volume) + wall_failures(check, spec)
    if check.solids > 1:  # a lattice is one solid; more (a copy, a stray body) also mislead the volume
        failures.append(f"{check.solids} solids, not 1")
    mismatch = box_mismatch(box, spec)
    if mismatch:
        failures.append(mismatch)
    if check.deviation_points == 0:
        failures.append("no face other than the box caps to measure the deviation on")
    return StepCheck(str(path), spec, check, box, failures)
