"""OCCT booleans that shape a lattice like a body: lattice ∩ body, and the solid skin.

The trap (DESIGN.md, "Implant-shaped lattices"): cutting the lattice with the skin's inner
surface and then fusing the skin makes the cut faces coincide with the skin's inner faces,
and OCCT's fuse then returned a body with free edges and part of its volume missing. So the
lattice is cut with the skin's inner body grown by an overlap (a quarter of the skin), and
the skin is fused over it: the operands overlap in volume and share no face.
"""

from __future__ import annotations

from OCP.BRepAlgoAPI import BRepAlgoAPI_BooleanOperation, BRepAlgoAPI_Common, BRepAlgoAPI_Cut, BRepAlgoAPI_Fuse
from OCP.collections import List_TopoDS_Shape
from OCP.TopoDS import TopoDS_Shape

from ..errors import ValidationError

SKIN_OVERLAP = 0.25  # share of the skin the lattice reaches into it (no coincident faces)
# OCCT's fuzzy value, as a share of the tolerance: geometry this close counts as touching. A
# cylinder D 4 mm tangent to the gyroid's cut planes (x = 1 mm in 2 mm cells) met the level
# curves in those planes tangentially; with no fuzzy value (or 1e-5 mm) the common was empty,
# from 1e-4 mm (0.05 of the 2e-3 mm tolerance) one valid solid.
FUZZY_SHARE = 0.05


def _run(op: BRepAlgoAPI_BooleanOperation, a: TopoDS_Shape, b: TopoDS_Shape, what: str,
         fuzzy: float) -> TopoDS_Shape:
    args, tools = List_TopoDS_Shape(), List_TopoDS_Shape()
    args.Append(a)
    tools.Append(b)
    op.SetArguments(args)
    op.SetTools(tools)
    op.SetRunParallel(True)
    op.SetFuzzyValue(fuzzy)
    op.Build()
    if not op.IsDone():
        raise ValidationError(f"OCCT's boolean failed while {what}")
    return op.Shape()


def common(a: TopoDS_Shape, b: TopoDS_Shape, what: str, fuzzy: float) -> TopoDS_Shape:
    return _run(BRepAlgoAPI_Common(), a, b, what, fuzzy)


def fuse(a: TopoDS_Shape, b: TopoDS_Shape, what: str, fuzzy: float) -> TopoDS_Shape:
    return _run(BRepAlgoAPI_Fuse(), a, b, what, fuzzy)


def cut(a: TopoDS_Shape, b: TopoDS_Shape, what: str, fuzzy: float) -> TopoDS_Shape:
    return _run(BRepAlgoAPI_Cut(), a, b, what, fuzzy)
