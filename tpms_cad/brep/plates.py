"""Compression plates: solid slabs on the lattice's bottom and top faces, fused into one solid.

The chapter's compression set-up (section 3.9) loads a lattice between two rigid plates; with
the plates in the model, the loads and supports go on two flat faces and the lattice's cut
cells are tied to them. Each plate is a box as wide as the lattice, `thickness` deep, whose
inner face lies in the lattice's bottom (z = 0) or top (z = H) plane: it touches the lattice
only through the lattice's planar caps there, which the fuse merges into the plate. No curved
face meets a plate face anywhere else, so the fuse has no tangent or coincident curved faces
to resolve (what made a first trial of booleans on a lattice lose volume; see docs/fill.md).
"""

from __future__ import annotations

from OCP.BRepAlgoAPI import BRepAlgoAPI_Fuse
from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox
from OCP.gp import gp_Pnt
from OCP.TopoDS import TopoDS_Shape

from ..errors import ValidationError
from ..occtools import run_boolean, solids


def plate_boxes(size: tuple[float, float, float], thickness: float) -> list[TopoDS_Shape]:
    """The bottom plate [0, X] x [0, Y] x [-t, 0] and the top one [0, X] x [0, Y] x [H, H + t]."""
    x, y, h = size
    return [BRepPrimAPI_MakeBox(gp_Pnt(0.0, 0.0, z0), gp_Pnt(x, y, z0 + thickness)).Shape()
            for z0 in (-thickness, h)]


def add_plates(lattice: TopoDS_Shape, size: tuple[float, float, float], thickness: float) -> TopoDS_Shape:
    """The lattice fused with its two plates: one solid, or ValidationError saying why not."""
    fused = run_boolean(BRepAlgoAPI_Fuse(), [lattice], plate_boxes(size, thickness), "fusing the plates")
    pieces = solids(fused)
    if len(pieces) != 1:
        raise ValidationError(f"fusing the plates to the lattice gave {len(pieces)} solids, not one "
                              "(a lattice that does not reach its top and bottom faces?)")
    return pieces[0]
