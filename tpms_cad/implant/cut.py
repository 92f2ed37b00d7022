"""OCCT booleans that shape a lattice like a body: lattice ∩ body, and body − (inset − lattice).

The trap (a first trial, docs/fill.md): cutting the lattice with the skin's inner
surface and then fusing the skin makes the cut faces coincide with the skin's inner faces,
and OCCT's fuse then returned a body with free edges and part of its volume missing. Fusing
over an overlap instead worked on a cylinder but was far too slow on a diamond tube.
So the skin is made by hollowing: the pores (the skin's inset less the lattice) are cut out
of the body. The inset and the body are the skin's thickness apart, so no operands share a
face, and the hollowing cut meets only whole faces.
"""

from __future__ import annotations

from OCP.BRepAlgoAPI import BRepAlgoAPI_Common, BRepAlgoAPI_Cut
from OCP.TopoDS import TopoDS_Shape

from ..occtools import occt_threads, run_boolean

# OCCT's fuzzy value, as a share of the tolerance: geometry this close counts as touching. A
# body tangent to the lattice's cut planes meets the level curves there tangentially, and with
# too small a fuzzy value the common came out empty (docs/fill.md, step 3, has the values tried).
FUZZY_SHARE = 0.05


def common(a: TopoDS_Shape, b: TopoDS_Shape, what: str, fuzzy: float) -> TopoDS_Shape:
    return run_boolean(BRepAlgoAPI_Common(), [a], [b], what, fuzzy, parallel=occt_threads())


def cut(a: TopoDS_Shape, b: TopoDS_Shape, what: str, fuzzy: float) -> TopoDS_Shape:
    return run_boolean(BRepAlgoAPI_Cut(), [a], [b], what, fuzzy, parallel=occt_threads())
