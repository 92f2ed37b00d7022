"""Edges whose curves end where a STEP file says they do: at their vertices.

A STEP edge is two vertex points and its curves, with no parameter range: a reader finds where
each curve starts and ends from the vertices. OCCT's booleans leave edges whose 3-D curve and
pcurves run past, or stop short of, their vertices by up to the vertex tolerance (the cut meets
the lattice's tolerant seams), and OCCT's reader closed those gaps its own way: the re-read
volume of a filled cylinder moved by 1.2e-5, and by as much again at every further write and
read. Pinning each such curve's ends (the 3-D curve's on the vertex, a pcurve's on the
vertex's projection onto its face, which the lattice's own edges already satisfy) leaves the
reader nothing to choose, and the volume comes back to 1e-10. Tolerances grow to cover the
moved ends.
"""

from __future__ import annotations

from dataclasses import dataclass

from OCP.Adaptor3d import Adaptor3d_CurveOnSurface
from OCP.BRep import BRep_Builder, BRep_Tool
from OCP.BRepAdaptor import BRepAdaptor_Curve
from OCP.BRepBuilderAPI import BRepBuilderAPI_Copy
from OCP.BRepLib import BRepLib_ValidateEdge
from OCP.collections import IndexedDataMap_TopoDS_Shape_List_TopoDS_Shape_TopTools_ShapeMapHasher as EdgeFaceMap
from OCP.Geom import Geom_BSplineCurve
from OCP.Geom2d import Geom2d_BSplineCurve
from OCP.Geom2dAdaptor import Geom2dAdaptor_Curve
from OCP.GeomAdaptor import GeomAdaptor_Surface
from OCP.gp import gp_Pnt2d
from OCP.ShapeAnalysis import ShapeAnalysis_Surface
from OCP.TopAbs import TopAbs_EDGE, TopAbs_FACE, TopAbs_FORWARD
from OCP.TopExp import TopExp
from OCP.TopLoc import TopLoc_Location
from OCP.TopoDS import TopoDS, TopoDS_Shape

GAP = 1e-9  # mm: a curve end this far from its vertex (or its projection) is left alone


@dataclass
class PinnedEnds:
    """What pin_edge_ends changed: for the report and the tests."""
    curves: int  # 3-D curves and pcurves whose end poles were moved
    largest_gap: float  # mm, the largest end moved
    left: int  # ends off their vertex on a curve that is not a B-spline (not moved)


def pin_edge_ends(shape) -> tuple[TopoDS_Shape, PinnedEnds]:
    """A copy of shape with every B-spline curve end that is off its vertex moved onto it, and
    the edge tolerances grown to cover the move. The copy is of the topology only: the moved
    curves are new objects, so shape (and a body it shares edges with) is left as it was."""
    shape = BRepBuilderAPI_Copy(shape, False, False).Shape()
    edge_faces = EdgeFaceMap()
    TopExp.MapShapesAndAncestors_s(shape, TopAbs_EDGE, TopAbs_FACE, edge_faces)
    builder = BRep_Builder()
    counts = PinnedEnds(0, 0.0, 0)
    for i in range(1, edge_faces.Extent() + 1):
        edge = TopoDS.Edge(edge_faces.FindKey(i).Oriented(TopAbs_FORWARD))
        if BRep_Tool.Degenerated_s(edge):
            continue
        ends = [(BRep_Tool.Pnt_s(v), BRep_Tool.Tolerance_s(v)) for v in (TopExp.FirstVertex_s(edge), TopExp.LastVertex_s(edge))]
        moved_faces = []
        if _pin_curve(edge, ends, builder, counts):
            moved_faces.append(None)
        seen: list = []
        for face in edge_faces.FindFromIndex(i):
            face = TopoDS.Face(face)
            if any(face.IsSame(f) for f in seen):
                continue
            seen.append(face)
            if _pin_pcurves(edge, face, ends, builder, counts):
                moved_faces.append(face)
        if moved_faces:
            _cover(edge, edge_faces.FindFromIndex(i), builder)
    return shape, counts


def _pinned(curve, first: float, last: float, targets, distance, cls, counts: PinnedEnds):
    """A copy of curve cut to [first, last] with its end poles on targets, or None when both
    ends are already there (or it is no B-spline: then counted as left)."""
    gaps = [distance(curve.Value(t), p) for t, p in zip((first, last), targets)]
    if max(gaps) <= GAP:
        return None
    if not isinstance(curve, cls):
        counts.left += 1
        return None
    pinned = curve.Copy()
    if first > pinned.FirstParameter() or last < pinned.LastParameter():
        pinned.Segment(first, last)
    for index, point, gap in ((1, targets[0], gaps[0]), (pinned.NbPoles(), targets[1], gaps[1])):
        if gap > GAP:
            pinned.SetPole(index, point)
    counts.curves += 1
    counts.largest_gap = max(counts.largest_gap, max(gaps))
    return pinned


def _pin_curve(edge, ends, builder: BRep_Builder, counts: PinnedEnds) -> bool:
    location = TopLoc_Location()
    first, last = BRep_Tool.Range_s(edge)
    curve = BRep_Tool.Curve_s(edge, location, first, last)
    if curve is None:
        return False
    to_local = location.Transformation().Inverted()
    targets = [p.Transformed(to_local) for p, _ in ends]
    pinned = _pinned(curve, first, last, targets, lambda a, b: a.Distance(b), Geom_BSplineCurve, counts)
    if pinned is None:
        return False
    builder.UpdateEdge(edge, pinned, location, BRep_Tool.Tolerance_s(edge))
    builder.Range(edge, first, last, True)
    return True


def _pin_pcurves(edge, face, ends, builder: BRep_Builder, counts: PinnedEnds) -> bool:
    """The edge's pcurve(s) on face with their ends on the vertices' projections onto it."""
    surface = BRep_Tool.Surface_s(face)
    projector = ShapeAnalysis_Surface(surface)
    first, last = BRep_Tool.Range_s(edge, face)
    sides = [edge] + ([TopoDS.Edge(edge.Reversed())] if BRep_Tool.IsClosed_s(edge, face) else [])
    curves, changed = [], False
    for side in sides:
        curve = BRep_Tool.CurveOnSurface_s(side, face, first, last)
        targets = [_projection(surface, projector, curve.Value(t), *end) for t, end in zip((first, last), ends)]
        if None in targets:  # a vertex farther from the face than its tolerance: leave it to the checks
            curves.append(curve)
            continue
        pinned = _pinned(curve, first, last, targets, lambda a, b: a.Distance(b), Geom2d_BSplineCurve, counts)
        curves.append(curve if pinned is None else pinned)
        changed |= pinned is not None
    if not changed:
        return False
    tolerance = BRep_Tool.Tolerance_s(edge)
    if len(curves) == 2:
        builder.UpdateEdge(edge, curves[0], curves[1], face, tolerance)
    else:
        builder.UpdateEdge(edge, curves[0], face, tolerance)
    builder.Range(edge, face, first, last)
    return True


def _projection(surface, projector: ShapeAnalysis_Surface, near: gp_Pnt2d, point, tolerance: float) -> gp_Pnt2d | None:
    """(u, v) of point's projection onto surface, in the period of near; None when it lies
    farther off than the vertex's tolerance (that end is then not moved)."""
    uv = projector.NextValueOfUV(near, point, GAP, -1.0)
    u, v = uv.X(), uv.Y()
    if surface.IsUPeriodic():
        u += round((near.X() - u) / surface.UPeriod()) * surface.UPeriod()
    if surface.IsVPeriodic():
        v += round((near.Y() - v) / surface.VPeriod()) * surface.VPeriod()
    if surface.Value(u, v).Distance(point) > tolerance:
        return None
    return gp_Pnt2d(u, v)


def _cover(edge, faces, builder: BRep_Builder) -> None:
    """Grow the edge's tolerance (and its vertices') to its curves' largest distance apart."""
    tolerance = BRep_Tool.Tolerance_s(edge)
    reference = BRepAdaptor_Curve(edge)
    for face in faces:
        face = TopoDS.Face(face)
        first, last = BRep_Tool.Range_s(edge, face)
        surface = GeomAdaptor_Surface(BRep_Tool.Surface_s(face))
        sides = [edge] + ([TopoDS.Edge(edge.Reversed())] if BRep_Tool.IsClosed_s(edge, face) else [])
        for side in sides:  # (BRepAdaptor_Curve(edge, face) carries no curve on a plane)
            pcurve = Geom2dAdaptor_Curve(BRep_Tool.CurveOnSurface_s(side, face, first, last), first, last)
            check = BRepLib_ValidateEdge(reference, Adaptor3d_CurveOnSurface(pcurve, surface), True)
            check.Process()
            if check.IsDone():
                tolerance = max(tolerance, check.GetMaxDistance())
    builder.UpdateEdge(edge, tolerance)
    for vertex in (TopExp.FirstVertex_s(edge), TopExp.LastVertex_s(edge)):
        builder.UpdateVertex(vertex, tolerance)
