"""Assemble a lattice B-rep from one cell's fitted geometry, reusing it by periodicity.

Each vertex, curve edge and straight edge is created once, keyed by its template element
and its cell offset, and used by every face that borders it, so the shell is watertight by
construction (no sewing). Fitted curves and surfaces are made once per template element
and translated per cell; only the outer boundary of the whole lattice gets caps.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from OCP.BRep import BRep_Builder, BRep_Tool
from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeEdge, BRepBuilderAPI_MakeFace, BRepBuilderAPI_MakeVertex
from OCP.BRepGProp import BRepGProp
from OCP.GProp import GProp_GProps
from OCP.gp import gp_Dir, gp_Pln, gp_Pnt, gp_Vec
from OCP.ShapeFix import ShapeFix_Edge
from OCP.TopoDS import TopoDS, TopoDS_Compound, TopoDS_Edge, TopoDS_Face, TopoDS_Shell, TopoDS_Solid, TopoDS_Vertex, TopoDS_Wire

from ..errors import ValidationError
from ..progress import Progress
from .cells import CellSkeleton, Use, VertexRef, loop_points, root_point
from .geometry import ChartSurface, chart_frame, fit_chart, interpolate_curve


@dataclass
class FaceRecord:
    face: TopoDS_Face
    kind: str  # "bspline" | "cap"
    level: int  # index into the skeleton's levels; -1 for caps
    edges: list[tuple]  # global edge keys (for connectivity)
    cell: tuple[int, int, int]
    chart: int = -1


@dataclass
class Assembly:
    faces: list[FaceRecord] = field(default_factory=list)
    solids: list[TopoDS_Solid] = field(default_factory=list)
    volumes: list[float] = field(default_factory=list)
    dropped: list[float] = field(default_factory=list)  # volumes of dropped fragments


class LatticeBuilder:
    """Instantiates the template skeleton over cells = (nx, ny, nz)."""

    def __init__(self, sk: CellSkeleton, fit_target: float) -> None:
        self.sk = sk
        self.L = sk.spec.cell_size
        self.tol = 1e-7 * self.L
        self.fit_target = fit_target
        self.fit_errors: list[float] = []
        self._vertices: dict[VertexRef, TopoDS_Vertex] = {}
        self._edges: dict[tuple, TopoDS_Edge] = {}
        self._template_curves: dict[tuple, object] = {}
        self.surfaces: list[ChartSurface] = []  # template height-field surface per chart
        self._pcurves: dict[tuple, tuple] = {}  # (chart, curve, offset) -> (pcurve, tolerance)
        self.fix_edge = ShapeFix_Edge()
        self.bb = BRep_Builder()

    # -- template geometry (fitted once) --------------------------------------------------------
    def fit(self, progress: Progress) -> None:
        with progress.bar("fitting B-spline surfaces", total=len(self.sk.charts)) as bar:
            for chart in self.sk.charts:
                cs, err = fit_chart(self.sk, chart, self.fit_target)
                self.surfaces.append(cs)
                self.fit_errors.append(err)
                bar.update()
        for key, curve in self.sk.curves.items():
            self._template_curves[key] = interpolate_curve(curve.points, self.tol)

    # -- topology -------------------------------------------------------------------------------
    def _vertex(self, v: VertexRef) -> TopoDS_Vertex:
        got = self._vertices.get(v)
        if got is None:
            got = BRepBuilderAPI_MakeVertex(gp_Pnt(*map(float, root_point(self.sk, v)))).Vertex()
            self._vertices[v] = got
        return got

    def _edge(self, use: Use, cell: tuple[int, int, int]) -> tuple[TopoDS_Edge, tuple]:
        off = tuple(a + b for a, b in zip(use.offset, cell))
        key = (use.key, off)
        got = self._edges.get(key)
        if got is None:
            shift = np.array(off, dtype=float) * self.L
            if use.kind == "curve":
                el = self.sk.curves[use.key]
                curve = self._template_curves[use.key].Translated(gp_Vec(*map(float, shift)))
                v0, v1 = self._vertex(el.start.shifted(off)), self._vertex(el.end.shifted(off))
                mk = BRepBuilderAPI_MakeEdge(curve, v0, v1)
            else:
                el = self.sk.segments[use.key]
                v0, v1 = self._vertex(el.start.shifted(off)), self._vertex(el.end.shifted(off))
                mk = BRepBuilderAPI_MakeEdge(v0, v1)
            if not mk.IsDone():
                raise ValidationError(f"edge construction failed for {use.key}")
            got = mk.Edge()
            self._edges[key] = got
        return got, key

    def _wire(self, loop: list[Use], cell):
        """The loop's shared edges in walking order (BRep_Builder keeps them as they are)."""
        wire = TopoDS_Wire()
        self.bb.MakeWire(wire)
        keys = []
        for use in loop:
            edge, key = self._edge(use, cell)
            self.bb.Add(wire, TopoDS.Edge(edge.Reversed()) if use.reversed else edge)
            keys.append(key)
        wire.Closed(True)
        return wire, keys

    def chart_face(self, index: int, cell: tuple[int, int, int]) -> FaceRecord:
        chart = self.sk.charts[index]
        loop = _oriented(self.sk, chart.loop, chart_frame(chart.normal)[2])
        wire, keys = self._wire(loop, cell)
        cs = self.surfaces[index]
        surf = cs.surface.Translated(gp_Vec(*map(float, np.array(cell, dtype=float) * self.L)))
        # BRep_Builder, not MakeFace: MakeFace "checks inside" without pcurves and may flip the wire
        face = TopoDS_Face()
        self.bb.MakeFace(face, surf, self.tol)
        self.bb.Add(face, wire)
        # pcurves by projection (ShapeFix_Edge), once per chart edge: a translated cell's
        # pcurves are the same 2-D curves, so later cells copy them. (Interpolating the edges'
        # (u, v) in the height-field frame was tried: smaller, but OCCT's STEP reader then
        # split the edges a cap shares with a B-spline face.)
        for use in loop:
            edge, _ = self._edge(use, cell)
            key = (index, use.key, use.offset)
            cached = self._pcurves.get(key)
            if cached is None:
                self.fix_edge.FixAddPCurve(edge, face, False, self.tol)
                self.fix_edge.FixSameParameter(edge)
                self._pcurves[key] = (BRep_Tool.CurveOnSurface_s(edge, face, 0.0, 0.0), BRep_Tool.Tolerance_s(edge))
            else:
                pcurve, tol = cached
                self.bb.UpdateEdge(edge, pcurve, face, max(tol, BRep_Tool.Tolerance_s(edge)))
        return FaceRecord(face, "bspline", chart.level, keys, cell, index)

    def cap_face(self, loop: list[Use], axis: int, side: int, cell: tuple[int, int, int]) -> FaceRecord:
        """A planar cap on the lattice's outer plane (side 0: min, 1: max of axis)."""
        normal = np.zeros(3)
        normal[axis] = -1.0 if side == 0 else 1.0
        loop = _oriented(self.sk, loop, normal)
        wire, keys = self._wire(loop, cell)
        origin = np.zeros(3)
        origin[axis] = cell[axis] * self.L
        plane = gp_Pln(gp_Pnt(*map(float, origin)), gp_Dir(*map(float, normal)))
        mk = BRepBuilderAPI_MakeFace(plane, wire, True)
        if not mk.IsDone():
            raise ValidationError("cap face construction failed")
        return FaceRecord(mk.Face(), "cap", -1, keys, cell)


def _oriented(sk: CellSkeleton, loop: list[Use], normal: np.ndarray) -> list[Use]:
    """The loop turned counter-clockwise about normal (outer boundary of a forward face)."""
    pts = loop_points(sk, loop)
    area = 0.5 * np.sum(np.cross(pts, np.roll(pts, -1, axis=0)), axis=0)
    if float(area @ normal) >= 0:
        return loop
    return [Use(u.kind, u.key, u.offset, not u.reversed) for u in reversed(loop)]


def assemble_lattice(sk: CellSkeleton, cells: tuple[int, int, int], fit_target: float,
                     keep_fragments: bool = False, fragment_fraction: float = 1e-2,
                     progress: Progress | None = None) -> tuple[Assembly, LatticeBuilder]:
    """Faces for every cell's charts plus caps on the outer boundary, grouped into solids.

    fit_target: the distance each chart's surface must keep to its level set (its grid is
    refined chart by chart until it does, or the finest grid is used)."""
    progress = progress or Progress.quiet()
    builder = LatticeBuilder(sk, fit_target)
    builder.fit(progress)
    asm = Assembly()
    cell_list = list(np.ndindex(*cells))
    with progress.bar("building faces", total=len(cell_list)) as bar:
        for cell in cell_list:
            for i in range(len(sk.charts)):
                asm.faces.append(builder.chart_face(i, cell))
            bar.update()
    for axis in range(3):
        for side in (0, 1):
            b, c = [a for a in range(3) if a != axis]
            for cb in range(cells[b]):
                for cc in range(cells[c]):
                    cell = [0, 0, 0]
                    cell[axis] = 0 if side == 0 else cells[axis]
                    cell[b], cell[c] = cb, cc
                    for face_key, loops in sk.caps.items():
                        if face_key[0] != axis:
                            continue
                        for cap in loops:
                            asm.faces.append(builder.cap_face(cap.loop, axis, side, tuple(cell)))
    _make_solids(asm, keep_fragments, fragment_fraction)
    return asm, builder


def _make_solids(asm: Assembly, keep: bool, fraction: float) -> None:
    """One solid per connected shell (several shells in one solid would make cavities)."""
    parent = list(range(len(asm.faces)))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    owner: dict[tuple, int] = {}
    for i, rec in enumerate(asm.faces):
        for key in rec.edges:
            j = owner.setdefault(key, i)
            if j != i:
                parent[find(i)] = find(j)
    groups: dict[int, list[int]] = {}
    for i in range(len(asm.faces)):
        groups.setdefault(find(i), []).append(i)
    builder = BRep_Builder()
    solids, volumes = [], []
    for members in sorted(groups.values(), key=lambda g: g[0]):
        shell = TopoDS_Shell()
        builder.MakeShell(shell)
        for i in members:
            builder.Add(shell, asm.faces[i].face)
        shell.Closed(True)
        solid = TopoDS_Solid()
        builder.MakeSolid(solid)
        builder.Add(solid, shell)
        vol = shape_volume(solid)
        if vol < 0:
            shell.Reverse()
            solid = TopoDS_Solid()
            builder.MakeSolid(solid)
            builder.Add(solid, shell)
            vol = shape_volume(solid)
        solids.append(solid)
        volumes.append(vol)
    biggest = max(volumes)
    for solid, vol in zip(solids, volumes):
        if keep or vol >= fraction * biggest:
            asm.solids.append(solid)
            asm.volumes.append(vol)
        else:
            asm.dropped.append(vol)


def shape_volume(shape) -> float:
    props = GProp_GProps()
    BRepGProp.VolumeProperties_s(shape, props)
    return props.Mass()


def as_compound(solids: list[TopoDS_Solid]) -> TopoDS_Compound:
    builder = BRep_Builder()
    comp = TopoDS_Compound()
    builder.MakeCompound(comp)
    for s in solids:
        builder.Add(comp, s)
    return comp
