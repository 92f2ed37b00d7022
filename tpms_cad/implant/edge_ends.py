"""Edges whose curves end where a STEP file says they do: at their vertices.

A STEP edge is two vertex points and its curves, with no parameter range: a reader finds where
each curve starts and ends from the vertices. OCCT's booleans leave edges whose 3-D curve and
pcurves run past, or stop short of, their vertices by up to the vertex tolerance (the cut meets
the lattice's tolerant seams), and OCCT's reader closed those gaps its own way: the re-read
volume moved, and again at every further write and read. Pinning each such curve's ends (the
3-D curve's on the vertex, a pcurve's on the vertex's projection onto its face, which the
lattice's own edges already satisfy) leaves the reader nothing to choose, and the volume comes
back (docs/fill.md, step 5, has the volumes). Tolerances grow to cover the moved ends.
"""

from __future__ import annotations

from dataclasses import dataclass

from OCP.Adaptor3d import Adaptor3d_CurveOnSurface
from OCP.BRep import BRep_Builder, BRep_Tool
from OCP.BRepAdaptor import BRepAdaptor_Curve
from OCP.BRepBuilderAPI import BRepBuilderAPI_Copy
from OCP.BRepLib import BRepLib_ValidateEdge
from OCP.Geom import Geom_BSplineCurve, Geom_Line, Geom_TrimmedCurve
from OCP.Geom2d import Geom2d_BSplineCurve, Geom2d_Line, Geom2d_TrimmedCurve
from OCP.Geom2dConvert import Geom2dConvert
from OCP.Geom2dAdaptor import Geom2dAdaptor_Curve
from OCP.GeomAdaptor import GeomAdaptor_Surface
from OCP.GeomConvert import GeomConvert
from OCP.gp import gp_Pnt2d
from OCP.ShapeAnalysis import ShapeAnalysis_Surface
from OCP.TopAbs import TopAbs_FORWARD
from OCP.TopExp import TopExp
from OCP.TopLoc import TopLoc_Location
from OCP.TopoDS import TopoDS, TopoDS_Edge, TopoDS_Face, TopoDS_Shape

from ..occtools import edge_face_map, faces_of_edge

GAP = 1e-9  # mm: a curve end this close to its target is left alone


@dataclass
class PinnedEnds:
    """What pin_edge_ends changed: for the report and the tests."""
    ends: int = 0  # curve ends (of 3-D curves and pcurves) moved onto their vertex
    largest_gap: float = 0.0  # mm, the farthest an end was moved (in 3-D)
    left: int = 0  # ends not moved (not a B-spline, or no safe target), and pcurves whose distance could not be measured


class _Face:
    """A face as pcurves see it: FORWARD (BRep_Tool reverses a seam's pcurves on a REVERSED
    face, BRep_Builder does not), its surface and one projector, made once per face."""

    def __init__(self, face: TopoDS_Face):
        self.face = TopoDS.Face(face.Oriented(TopAbs_FORWARD))
        self.surface = BRep_Tool.Surface_s(self.face)
        self.adaptor = GeomAdaptor_Surface(self.surface)
        self.projector = ShapeAnalysis_Surface(self.surface)


def pin_edge_ends(shape: TopoDS_Shape) -> tuple[TopoDS_Shape, PinnedEnds]:
    """A copy of shape with every B-spline curve end that is off its vertex moved onto it, and
    the edge tolerances grown to cover the move. The copy is of the topology only: the moved
    curves are new objects, so shape (and a body it shares edges with) is left as it was."""
    shape = BRepBuilderAPI_Copy(shape, False, False).Shape()
    edge_faces = edge_face_map(shape)
    builder = BRep_Builder()
    counts = PinnedEnds()
    faces: dict[int, list[_Face]] = {}  # by hash: the distinct faces seen so far
    for i in range(1, edge_faces.Extent() + 1):
        edge = TopoDS.Edge(edge_faces.FindKey(i).Oriented(TopAbs_FORWARD))
        if BRep_Tool.Degenerated_s(edge):
            continue
        ends = [(BRep_Tool.Pnt_s(v), BRep_Tool.Tolerance_s(v)) for v in (TopExp.FirstVertex_s(edge), TopExp.LastVertex_s(edge))]
        own_faces = _distinct(faces_of_edge(edge_faces, i), faces)
        moved = _pin_curve(edge, ends, builder, counts)
        for face in own_faces:
            moved = _pin_pcurves(edge, face, ends, builder, counts) or moved
        if moved:
            _cover(edge, own_faces, builder, counts)
    return shape, counts


def _distinct(face_list, cache: dict[int, list[_Face]]) -> list[_Face]:
    """The distinct faces of an edge (a seam's face is listed twice), each made once.

    Keyed by the shape's own hash (TShape and location, not orientation): hash(face.TShape())
    of OCP's handle takes next to no distinct values, so a search keyed by it ran through most
    of the faces."""
    out: list[_Face] = []
    for face in face_list:
        bucket = cache.setdefault(hash(face), [])
        known = next((f for f in bucket if f.face.IsSame(face)), None)
        if known is None:
            known = _Face(TopoDS.Face(face))
            bucket.append(known)
        if all(known is not f for f in out):
            out.append(known)
    return out


def _pinned(curve, first: float, last: float, targets, distance, cls, counts: PinnedEnds):
    """A copy of curve cut to [first, last] with its end poles on targets (a target None: that
    end is not moved), or None when nothing moved; ends that could not be moved count as left."""
    gaps = [distance(curve.Value(t), p) if p is not None else 0.0 for t, p in zip((first, last), targets)]
    wanted = [gap > GAP for gap in gaps]
    counts.left += sum(p is None for p in targets)
    if not any(wanted):
        return None
    if isinstance(curve, cls):
        pinned = curve.Copy()
    else:
        pinned = _as_bspline(curve, first, last)
        if pinned is None:
            counts.left += sum(wanted)
            return None
    if pinned.IsPeriodic():  # a periodic curve's first pole is not its end
        pinned.SetNotPeriodic()
    if first > pinned.FirstParameter() or last < pinned.LastParameter():
        pinned.Segment(first, last)
    for index, point, move in ((1, targets[0], wanted[0]), (pinned.NbPoles(), targets[1], wanted[1])):
        if move:
            pinned.SetPole(index, point)
    if any(move and distance(pinned.Value(t), p) > GAP for t, p, move in zip((first, last), targets, wanted)):
        counts.left += sum(wanted)  # the pole was not the end after all: leave the curve as it was
        return None
    counts.ends += sum(wanted)
    counts.largest_gap = max(counts.largest_gap, max(gaps))
    return pinned


def _as_bspline(curve, first: float, last: float):
    """A line (3-D or 2-D, or either trimmed) on [first, last] as the B-spline of degree 1 it
    is, so that its ends can be pinned; None for any other curve. The booleans make lines
    where a lattice face meets a body's planar face, and leave their ends off the vertices
    like any other curve's. OCCT's reader then re-projected such a line onto the lattice face,
    and the new pcurve opened the face's loop in (u, v), moving the faces' areas and the
    solid's re-read volume (docs/fill.md, step 5)."""
    basis = curve.BasisCurve() if hasattr(curve, "BasisCurve") else curve
    if isinstance(basis, Geom_Line):
        return GeomConvert.CurveToBSplineCurve_s(Geom_TrimmedCurve(curve, first, last))
    if isinstance(basis, Geom2d_Line):
        return Geom2dConvert.CurveToBSplineCurve_s(Geom2d_TrimmedCurve(curve, first, last))
    return None


def _pin_curve(edge: TopoDS_Edge, ends, builder: BRep_Builder, counts: PinnedEnds) -> bool:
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


def _pin_pcurves(edge: TopoDS_Edge, face: _Face, ends, builder: BRep_Builder, counts: PinnedEnds) -> bool:
    """The edge's pcurve(s) on face with their ends on the vertices' projections onto it."""
    first, last, curves = _pcurves(edge, face)
    if any(c is None for c in curves):
        return False
    on_surface = lambda a, b: face.surface.Value(a.X(), a.Y()).Distance(face.surface.Value(b.X(), b.Y()))
    changed = False
    for k, curve in enumerate(curves):
        targets = [_projection(face, curve.Value(t), *end) for t, end in zip((first, last), ends)]
        pinned = _pinned(curve, first, last, targets, on_surface, Geom2d_BSplineCurve, counts)
        if pinned is not None:
            curves[k], changed = pinned, True
    if not changed:
        return False
    tolerance = BRep_Tool.Tolerance_s(edge)
    if len(curves) == 2:
        builder.UpdateEdge(edge, curves[0], curves[1], face.face, tolerance)
    else:
        builder.UpdateEdge(edge, curves[0], face.face, tolerance)
    builder.Range(edge, face.face, first, last)
    return True


def _pcurves(edge: TopoDS_Edge, face: _Face) -> tuple[float, float, list]:
    """The edge's range on face and its pcurve there, two on a seam (FORWARD's first)."""
    first, last = BRep_Tool.Range_s(edge, face.face)
    sides = [edge] + ([TopoDS.Edge(edge.Reversed())] if BRep_Tool.IsClosed_s(edge, face.face) else [])
    return first, last, [BRep_Tool.CurveOnSurface_s(side, face.face, first, last) for side in sides]


def _projection(face: _Face, near: gp_Pnt2d, point, tolerance: float) -> gp_Pnt2d | None:
    """(u, v) of point's projection onto the face's surface, in the period of near; None when
    it lies farther off than the vertex's tolerance, or farther from near in (u, v) than a few
    tolerances span (at a pole or an apex u is arbitrary, and a jump would open the wire).
    An end already within GAP of point is its own target: no projection (most ends are, and
    projecting them was most of the pinning's time)."""
    if face.surface.Value(near.X(), near.Y()).Distance(point) <= GAP:
        return near
    uv = face.projector.NextValueOfUV(near, point, GAP, -1.0)
    u, v = uv.X(), uv.Y()
    surface = face.surface
    if surface.IsUPeriodic():
        u += round((near.X() - u) / surface.UPeriod()) * surface.UPeriod()
    if surface.IsVPeriodic():
        v += round((near.Y() - v) / surface.VPeriod()) * surface.VPeriod()
    if surface.Value(u, v).Distance(point) > tolerance:
        return None
    reach = 10 * tolerance  # wide: UResolution is the bound at the surface's fastest point, short on a chart
    if abs(u - near.X()) > face.adaptor.UResolution(reach) or abs(v - near.Y()) > face.adaptor.VResolution(reach):
        return None
    return gp_Pnt2d(u, v)


def _cover(edge: TopoDS_Edge, faces: list[_Face], builder: BRep_Builder, counts: PinnedEnds) -> None:
    """Grow the edge's tolerance (and its vertices') to its curves' largest distance apart."""
    tolerance = BRep_Tool.Tolerance_s(edge)
    reference = BRepAdaptor_Curve(edge)
    for face in faces:
        first, last, curves = _pcurves(edge, face)
        for pcurve in curves:  # (BRepAdaptor_Curve(edge, face) carries no curve on a plane)
            if pcurve is None:
                continue
            check = BRepLib_ValidateEdge(reference, Adaptor3d_CurveOnSurface(Geom2dAdaptor_Curve(pcurve, first, last),
                                                                             face.adaptor), True)
            check.Process()
            if not check.IsDone():
                counts.left += 1  # unmeasured: the checks that follow (BRepCheck) judge the edge
                continue
            tolerance = max(tolerance, check.GetMaxDistance())
    builder.UpdateEdge(edge, tolerance)
    for vertex in (TopExp.FirstVertex_s(edge), TopExp.LastVertex_s(edge)):
        builder.UpdateVertex(vertex, tolerance)
