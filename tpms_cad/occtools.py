"""Reading OCC shapes as Python data: faces and solids in explorer order, the faces of each
edge, a meshed face's triangulation as arrays, the largest tolerance, volumes and areas; and
running a boolean on lists of shapes. The builders (brep, implant), the checks (analysis),
the renders (io.preview) and the STEP writer (io.step) all need them."""

from __future__ import annotations

import os
from typing import Iterator

import numpy as np
from OCP.BRep import BRep_Builder, BRep_Tool
from OCP.BRepGProp import BRepGProp
from OCP.BRepMesh import BRepMesh_IncrementalMesh
from OCP.GProp import GProp_GProps
from OCP.ShapeAnalysis import ShapeAnalysis_ShapeTolerance
from OCP.TopAbs import TopAbs_EDGE, TopAbs_FACE, TopAbs_SHELL, TopAbs_SOLID
from OCP.TopExp import TopExp, TopExp_Explorer
from OCP.TopLoc import TopLoc_Location
from OCP.TopoDS import TopoDS, TopoDS_Compound, TopoDS_Face, TopoDS_Shape, TopoDS_Shell, TopoDS_Solid
from OCP.collections import IndexedDataMap_TopoDS_Shape_List_TopoDS_Shape_TopTools_ShapeMapHasher as EdgeFaceMap

from .parallel import several_workers


def faces(shape: TopoDS_Shape) -> Iterator[TopoDS_Face]:
    """Every face of shape, in the explorer's (deterministic) order."""
    exp = TopExp_Explorer(shape, TopAbs_FACE)
    while exp.More():
        yield TopoDS.Face(exp.Current())
        exp.Next()


def solids(shape: TopoDS_Shape) -> list[TopoDS_Solid]:
    """Every solid of shape, in the explorer's order (a boolean's result is a compound)."""
    return _sub_shapes(shape, TopAbs_SOLID, TopoDS.Solid)


def shells(shape: TopoDS_Shape) -> list[TopoDS_Shell]:
    """Every shell of shape, in the explorer's order (what sewing faces gave)."""
    return _sub_shapes(shape, TopAbs_SHELL, TopoDS.Shell)


def edge_face_map(shape: TopoDS_Shape) -> EdgeFaceMap:
    """Each distinct edge (FindKey(i)) with the faces it bounds (FindFromIndex(i); a seam
    edge's face twice)."""
    amap = EdgeFaceMap()
    TopExp.MapShapesAndAncestors_s(shape, TopAbs_EDGE, TopAbs_FACE, amap)
    return amap


def faces_of_edge(amap: EdgeFaceMap, i: int) -> list[TopoDS_Shape]:
    """The faces of edge_face_map's i-th edge. Read by First / Last when there are at most two
    (every edge of a manifold solid): iterating OCP's List_TopoDS_Shape in Python is slow,
    and a fill has thousands of edges (docs/fill.md, step 6)."""
    found = amap.FindFromIndex(i)
    size = found.Size()
    if size > 2:
        return list(found)
    return [] if size == 0 else [found.First()] if size == 1 else [found.First(), found.Last()]


def _sub_shapes(shape: TopoDS_Shape, kind, cast) -> list:
    out = []
    exp = TopExp_Explorer(shape, kind)
    while exp.More():
        out.append(cast(exp.Current()))
        exp.Next()
    return out


def run_boolean(op, arguments: list[TopoDS_Shape], tools: list[TopoDS_Shape], what: str,
                fuzzy: float = 0.0, parallel: bool = False) -> TopoDS_Shape:
    """An OCCT boolean (a BRepAlgoAPI_Common / Fuse / Cut) on lists of shapes, built with
    OCP 8's list arguments; a ValidationError naming `what` if OCCT gives no result."""
    from OCP.collections import List_TopoDS_Shape

    from .errors import ValidationError

    args, tls = List_TopoDS_Shape(), List_TopoDS_Shape()
    for shape in arguments:
        args.Append(shape)
    for shape in tools:
        tls.Append(shape)
    op.SetArguments(args)
    op.SetTools(tls)
    op.SetRunParallel(parallel)
    if fuzzy:
        op.SetFuzzyValue(fuzzy)
    op.Build()
    if not op.IsDone():
        raise ValidationError(f"OCCT's boolean failed while {what}")
    return op.Shape()


_THREADS_STARTED_IN: int | None = None  # the process that let OCCT start its thread pool


def occt_threads() -> bool:
    """Whether OCCT may run on its own threads here: the command may use several cores, and
    this is not a forked child of a process that started OCCT's thread pool. fork copies the
    pool but none of its threads, so a child that asks it for work waits for ever
    (scripts/mesh_grid.py's workers hung so in BRepMesh, their parent having checked a cell)."""
    global _THREADS_STARTED_IN
    if not several_workers():
        return False
    if _THREADS_STARTED_IN is None:
        _THREADS_STARTED_IN = os.getpid()
    return _THREADS_STARTED_IN == os.getpid()


def may_have_occt_threads() -> bool:
    """Whether OCCT may have started its thread pool in this process or before a fork: a
    child forked now must not use OCCT where it might ask that pool for work."""
    return _THREADS_STARTED_IN is not None


def mesh_faces(shape: TopoDS_Shape, deflection: float, angle: float) -> None:
    """BRepMesh every face of shape (linear deflection, angular in radians), on OCCT's threads
    (all cores) where occt_threads() allows. Each face is meshed on its own: the nodes and
    triangles come out the same as on one thread (tests/test_verify.py), faster on a fill
    (docs/fill.md, step 6)."""
    BRepMesh_IncrementalMesh(shape, deflection, False, angle, occt_threads())


def has_triangulation(face: TopoDS_Face) -> bool:
    """Whether BRepMesh has meshed the face."""
    return BRep_Tool.Triangulation_s(face, TopLoc_Location()) is not None


def triangulation(face: TopoDS_Face):
    """(nodes as an (n, 3) array in place, the Poly_Triangulation, its placement) of a face
    meshed by BRepMesh, or None if it has no mesh."""
    loc = TopLoc_Location()
    tri = BRep_Tool.Triangulation_s(face, loc)
    if tri is None:
        return None
    trsf = loc.Transformation()
    nodes = np.array([[p.X(), p.Y(), p.Z()] for p in
                      (tri.Node(i).Transformed(trsf) for i in range(1, tri.NbNodes() + 1))])
    return nodes, tri, trsf


def uv_nodes(tri) -> np.ndarray:
    """A Poly_Triangulation's (u, v) nodes, (n, 2) (it must have them: HasUVNodes)."""
    return np.array([[q.X(), q.Y()] for q in (tri.UVNode(i) for i in range(1, tri.NbNodes() + 1))])


def tight_box(shape: TopoDS_Shape) -> tuple[np.ndarray, np.ndarray]:
    """The bounding box of shape's geometry, not padded by tolerances (BRepBndLib's optimal box)."""
    from OCP.Bnd import Bnd_Box
    from OCP.BRepBndLib import BRepBndLib

    box = Bnd_Box()
    BRepBndLib.AddOptimal_s(shape, box, False, False)
    lo, hi = box.CornerMin(), box.CornerMax()
    return np.array([lo.X(), lo.Y(), lo.Z()]), np.array([hi.X(), hi.Y(), hi.Z()])


def triangles(tri) -> np.ndarray:
    """A Poly_Triangulation's triangles as 0-based node indices, (m, 3)."""
    return np.array([tri.Triangle(k).Get() for k in range(1, tri.NbTriangles() + 1)]) - 1


def max_tolerance(shape, kind) -> float:
    """The largest tolerance of the shape's edges (kind TopAbs_EDGE) or vertices: OCCT's own
    loop (ShapeAnalysis_ShapeTolerance, mode 1 = max), much faster than a Python loop over a
    lattice's edges (docs/brep.md); 0 for a shape without them."""
    return float(ShapeAnalysis_ShapeTolerance().Tolerance(shape, 1, kind))


def volume(shape, eps: float | None = None) -> float:
    """Volume; eps asks for adaptive integration to that relative error (slow on lattices).

    The default Gauss rule gives identical numbers for identical geometry, which is what a
    re-read comparison needs. Since the lean fits (few knots, so few Gauss points) it reads a
    little low, far inside the volume fraction's gate, where adaptive integration would cost
    several times the time (docs/brep.md has both)."""
    props = GProp_GProps()
    if eps is None:
        BRepGProp.VolumeProperties_s(shape, props)
    else:
        BRepGProp.VolumeProperties_s(shape, props, eps, True)
    return props.Mass()


def face_area(face, eps: float = 1e-3) -> float:
    """Area to a relative error of about eps (adaptive integration).

    The sliver check and the report need a few digits: eps = 1e-3 gives them, and on our
    cells' faces faster than OCCT's fixed Gauss rule (docs/brep.md)."""
    props = GProp_GProps()
    BRepGProp.SurfaceProperties_s(face, props, eps, True)
    return props.Mass()


def triangulated_area(face) -> float:
    """The area of a meshed face's triangulation: a cheap screen before face_area."""
    props = GProp_GProps()
    BRepGProp.SurfaceProperties_s(face, props, False, True)  # SkipShared off, UseTriangulation
    return props.Mass()


def as_compound(shapes: list) -> TopoDS_Compound:
    """One compound holding the shapes (solids, shells, faces)."""
    builder = BRep_Builder()
    comp = TopoDS_Compound()
    builder.MakeCompound(comp)
    for s in shapes:
        builder.Add(comp, s)
    return comp
