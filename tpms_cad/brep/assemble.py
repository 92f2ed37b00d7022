"""Assemble a lattice B-rep from one cell's fitted geometry, reusing it by periodicity.

Each vertex, curve edge and straight edge is created once, keyed by its template element
and its cell offset (a run of curves on the caps by ("run", index)), and used by every face
that borders it, so the shell is watertight by construction (no sewing). Curves, surfaces and
pcurves are fitted once per template element and translated per cell (runs once per shape
of the lattice's outer planes, runs.py); every edge carries a compact pcurve on each face (closest points,
on the curve's own knots; on a cap the poles mapped into the plane, exact) and a tolerance
that covers the measured gap between curve and face. Only the outer boundary of the whole
lattice gets caps: one planar face per connected region of each outer face (with holes),
not one per box.
"""

from __future__ import annotations

import numpy as np
from OCP.BRep import BRep_Builder
from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeEdge, BRepBuilderAPI_MakeVertex
from OCP.Geom import Geom_Plane
from OCP.Geom2d import Geom2d_Line
from OCP.gp import gp_Ax3, gp_Dir, gp_Dir2d, gp_Pnt, gp_Pnt2d, gp_Vec
from OCP.TopoDS import TopoDS, TopoDS_Compound, TopoDS_Edge, TopoDS_Face, TopoDS_Vertex, TopoDS_Wire

from ..errors import ValidationError
from ..parallel import ordered_map
from ..progress import Progress
from .cap_regions import oriented, outer_face_regions
from .fit import SplineCurve
from .occ_splines import occ_curve, occ_pcurve, occ_surface
from .runs import Run, edge_valence, find_runs, fit_run, shape_key
from .shells import Assembly, Cell, FaceRecord, make_solids
from .template import TemplateFit
from .tiling import Tiling
from .topology import CellSkeleton, Offset, Use, VertexRef, element, root_point

EDGE_TOLERANCE_MARGIN = 1.25  # edge tolerance = margin x the largest gap measured along it


class LatticeBuilder:
    """Instantiates the template skeleton over cells = (nx, ny, nz)."""

    def __init__(self, sk: CellSkeleton, fit: TemplateFit) -> None:
        self.sk = sk
        self.fit = fit
        self.L = sk.spec.cell_size
        self.tol = 1e-7 * self.L
        self._vertices: dict[VertexRef, TopoDS_Vertex] = {}
        self._edges: dict[tuple, TopoDS_Edge] = {}
        # template OCC geometry: curves and surfaces translated per cell, pcurves shared as they are
        self._curves = {key: occ_curve(c) for key, c in fit.curves.items()}
        self._surfaces = [occ_surface(cs) for cs in fit.surfaces]
        self._pcurves = {key: occ_pcurve(p) for key, p in fit.pcurves.items()}
        self._loops = [oriented(sk, chart.loop, cs.w) for chart, cs in zip(sk.charts, fit.surfaces)]
        self.bb = BRep_Builder()
        self.runs: list[Run] = []
        self._run_of: dict[tuple, tuple[int, bool]] = {}  # (key, offset) of a piece -> (run, reversed)

    def join_runs(self, cap_loops: list[list[Use]], cells: Cell) -> None:
        """Find the runs of curves on the caps (runs.py) and fit each once per shape."""
        sk, L = self.sk, self.L
        # a boundary cell's edges -> a chart they bound (the only one for a cap's curves, which
        # is all that is asked of it: the pieces of a run)
        chart_uses: dict[tuple, tuple[int, Cell]] = {}
        for cell in np.ndindex(*cells):
            if all(0 < c < n - 1 for c, n in zip(cell, cells)):
                continue  # no edge of an inner cell reaches the lattice's outer planes
            for index, loop in enumerate(self._loops):
                for use in loop:
                    off = tuple(a + b for a, b in zip(use.offset, cell))
                    chart_uses[(use.key, off)] = (index, cell)
        absolute = [Use(key[0], key, off, False) for key, off in chart_uses]
        at = edge_valence(sk, absolute + [use for loop in cap_loops for use in loop])
        copies: dict[tuple, list[Run]] = {}  # runs by shape (translated copies)
        for run in find_runs(sk, cap_loops, at):
            copies.setdefault(shape_key(run)[1], []).append(run)
        shapes = list(copies)

        def owners(run: Run) -> list[tuple[int, Cell, Offset]]:
            """(chart, cell, cell relative to the run's first piece) of the charts along it."""
            base = run.pieces[0].offset
            found = {chart_uses[(u.key, u.offset)] for u in run.pieces}
            return [(i, cell, tuple(a - b for a, b in zip(cell, base))) for i, cell in sorted(found)]

        def fit_shape(k: int) -> tuple[SplineCurve, dict] | None:
            """The shape's curve (relative to its first piece's cell) and its pcurve and gap on
            each chart that any of its copies borders; None if the pieces are leaner."""
            first = copies[shapes[k]][0]
            budget = sum(len(self.fit.curves[u.key].poles) for u in first.pieces) - len(first.pieces) + 1
            curve = fit_run(sk, first, self.fit.curve_target, budget)
            if curve is None:
                return None
            template = SplineCurve(curve.knots, curve.poles - np.array(first.pieces[0].offset, dtype=float) * L)
            wanted = sorted({(i, rel) for run in copies[shapes[k]] for i, _, rel in owners(run)})
            return template, {(i, rel): self.fit.surfaces[i].pcurves([(template, -np.array(rel, dtype=float) * L)])[0]
                              for i, rel in wanted}

        for shape, fitted in zip(shapes, ordered_map(fit_shape, len(shapes))):
            if fitted is None:
                continue  # the pieces are leaner
            template, on_charts = fitted
            for run in copies[shape]:
                run.curve = SplineCurve(template.knots, template.poles + np.array(run.pieces[0].offset, dtype=float) * L)
                for i, cell, rel in owners(run):
                    pcurve, gap = on_charts[(i, rel)]
                    run.pcurves[(i, cell)] = pcurve
                    run.gap = max(run.gap, gap)
                for use in run.pieces:
                    self._run_of[(use.key, use.offset)] = (len(self.runs), use.reversed)
                self.runs.append(run)

    def _elements(self, loop: list[Use], cell: Cell) -> list[Use]:
        """The loop's edges: its uses with absolute offsets, each run of pieces as one use
        ("run", index) walked the way the loop walks its pieces."""
        out: list[Use] = []
        for use in loop:
            off = tuple(a + b for a, b in zip(use.offset, cell))
            found = self._run_of.get((use.key, off))
            if found is None:
                out.append(Use(use.kind, use.key, off, use.reversed))
                continue
            run = Use("run", ("run", found[0]), (0, 0, 0), use.reversed != found[1])
            if not out or out[-1] != run:
                out.append(run)
        if len(out) > 1 and out[0] == out[-1] and out[0].kind == "run":
            out.pop()  # the loop started inside a run
        return out

    def edge_tolerance(self, use: Use) -> float:
        if use.kind == "run":
            gap = self.runs[use.key[1]].gap
        else:
            gap = self.fit.edge_gap.get(use.key, 0.0) if use.kind == "curve" else 0.0
        return EDGE_TOLERANCE_MARGIN * gap + self.tol

    # -- topology -------------------------------------------------------------------------------
    def _vertex(self, v: VertexRef) -> TopoDS_Vertex:
        got = self._vertices.get(v)
        if got is None:
            got = BRepBuilderAPI_MakeVertex(gp_Pnt(*map(float, root_point(self.sk, v)))).Vertex()
            self._vertices[v] = got
        return got

    def _edge(self, use: Use) -> tuple[TopoDS_Edge, tuple]:
        """The shared edge of a use with an absolute offset (made on first use)."""
        off = use.offset
        key = (use.key, off)
        got = self._edges.get(key)
        if got is None:
            if use.kind == "run":
                run = self.runs[use.key[1]]
                v0, v1 = self._vertex(run.start), self._vertex(run.end)
                mk = BRepBuilderAPI_MakeEdge(occ_curve(run.curve), v0, v1)
            else:
                el = element(self.sk, use)
                v0, v1 = self._vertex(el.start.shifted(off)), self._vertex(el.end.shifted(off))
                if use.kind == "curve":
                    shift = gp_Vec(*map(float, np.array(off, dtype=float) * self.L))
                    mk = BRepBuilderAPI_MakeEdge(self._curves[use.key].Translated(shift), v0, v1)
                else:
                    mk = BRepBuilderAPI_MakeEdge(v0, v1)
            if not mk.IsDone():
                raise ValidationError(f"edge construction failed for {use.key}")
            got = mk.Edge()
            tol = self.edge_tolerance(use)
            self.bb.UpdateEdge(got, tol)
            self.bb.UpdateVertex(v0, tol)
            self.bb.UpdateVertex(v1, tol)
            self._edges[key] = got
        return got, key

    def _wire(self, loop: list[Use]) -> tuple[TopoDS_Wire, list[tuple]]:
        """The shared edges of a loop of absolute uses in walking order (BRep_Builder keeps
        them as they are)."""
        wire = TopoDS_Wire()
        self.bb.MakeWire(wire)
        keys = []
        for use in loop:
            edge, key = self._edge(use)
            self.bb.Add(wire, TopoDS.Edge(edge.Reversed()) if use.reversed else edge)
            keys.append(key)
        wire.Closed(True)
        return wire, keys

    def chart_face(self, index: int, cell: Cell, corner: np.ndarray) -> FaceRecord:
        """The template's chart `index` in `cell`, its surface moved to the cell's `corner` (mm)."""
        loop = self._elements(self._loops[index], cell)
        wire, keys = self._wire(loop)
        surf = self._surfaces[index].Translated(gp_Vec(*map(float, corner)))
        # BRep_Builder, not MakeFace: MakeFace "checks inside" without pcurves and may flip the wire
        face = TopoDS_Face()
        self.bb.MakeFace(face, surf, self.tol)
        self.bb.Add(face, wire)
        for use in loop:
            edge, _ = self._edge(use)
            if use.kind == "run":
                pcurve = occ_pcurve(self.runs[use.key[1]].pcurves[(index, cell)])
            else:
                pcurve = self._pcurves[(index, use.key, tuple(a - b for a, b in zip(use.offset, cell)))]
            self.bb.UpdateEdge(edge, pcurve, face, self.edge_tolerance(use))
        return FaceRecord(face, keys, cell)

    def cap_face(self, outer: list[Use], holes: list[list[Use]], axis: int, side: int,
                 nodes: tuple[int, int, int]) -> FaceRecord:
        """A planar cap on the lattice's outer plane (side 0: min, 1: max of axis); uses carry
        absolute cell offsets."""
        normal = np.zeros(3)
        normal[axis] = -1.0 if side == 0 else 1.0
        origin = np.zeros(3)
        origin[axis] = nodes[axis] * self.L
        xdir = np.eye(3)[(axis + 1) % 3]
        ydir = np.cross(normal, xdir)
        plane = Geom_Plane(gp_Ax3(gp_Pnt(*map(float, origin)), gp_Dir(*map(float, normal)), gp_Dir(*map(float, xdir))))
        face = TopoDS_Face()
        self.bb.MakeFace(face, plane, self.tol)
        keys: list[tuple] = []
        frame = np.stack([xdir, ydir], axis=1)
        for loop, ccw in [(outer, True)] + [(h, False) for h in holes]:
            loop = self._elements(oriented(self.sk, loop, normal if ccw else -normal), (0, 0, 0))
            wire, k = self._wire(loop)
            self.bb.Add(face, wire)
            keys += k
            for use in loop:
                edge, _ = self._edge(use)
                self.bb.UpdateEdge(edge, self._plane_pcurve(use, origin, frame), face, self.edge_tolerance(use))
        return FaceRecord(face, keys)

    def _plane_pcurve(self, use: Use, origin: np.ndarray, frame: np.ndarray):
        shift = np.array(use.offset, dtype=float) * self.L
        if use.kind != "segment":  # a curve's poles mapped into the plane (a run's are absolute)
            c = self.runs[use.key[1]].curve if use.kind == "run" else self.fit.curves[use.key]
            return occ_pcurve(SplineCurve(c.knots, (c.poles + shift - origin) @ frame))
        seg = self.sk.segments[use.key]
        a, b = (seg.points + shift - origin) @ frame
        d = b - a
        return Geom2d_Line(gp_Pnt2d(float(a[0]), float(a[1])), gp_Dir2d(float(d[0]), float(d[1])))


def assemble_lattice(sk: CellSkeleton, fit: TemplateFit, cells: Cell | Tiling, keep_fragments: bool = False,
                     fragment_fraction: float = 1e-2, progress: Progress | None = None) -> Assembly:
    """Faces for every cell's charts plus caps on the outer boundary, grouped into solids.
    cells: the counts (one template translated) or a Tiling saying where each cell's copy goes."""
    progress = progress or Progress.quiet()
    tiling = cells if isinstance(cells, Tiling) else Tiling.translated(cells, sk.spec.cell_size)
    if tiling.cell_size != sk.spec.cell_size or any(tiling.template_of(c) != 0 for c in tiling):
        raise ValueError("this assembly places one template, translated by the cell size; the tiling asks "
                              "for another template or step")
    cells = tiling.cells
    builder = LatticeBuilder(sk, fit)
    asm = Assembly(tiling=tiling)
    caps = []
    for axis in range(3):
        for side in (0, 1):
            nodes = [0, 0, 0]
            nodes[axis] = 0 if side == 0 else cells[axis]
            caps += [(outer, holes, axis, side, tuple(nodes)) for outer, holes in outer_face_regions(sk, cells, axis, side)]
    builder.join_runs([loop for outer, holes, *_ in caps for loop in [outer] + holes], cells)
    with progress.bar("building faces", total=len(tiling)) as bar:
        for cell in tiling:
            for i in range(len(sk.charts)):
                asm.faces.append(builder.chart_face(i, cell, tiling.translation(cell)))
            bar.update()
    for cap in caps:
        asm.faces.append(builder.cap_face(*cap))
    make_solids(asm, keep_fragments, fragment_fraction * sk.spec.volume_fraction * sk.spec.box_volume)
    return asm


def sample_faces(asm: Assembly) -> TopoDS_Compound:
    """The faces the deviation and face-area checks measure: every cap, and the charts of the
    cells the tiling says to check (Tiling.checked_cells)."""
    picked = asm.tiling.checked_cells()
    builder = BRep_Builder()
    comp = TopoDS_Compound()
    builder.MakeCompound(comp)
    for i, rec in enumerate(asm.faces):
        if i in asm.kept and (rec.cell is None or rec.cell in picked):
            builder.Add(comp, rec.face)
    return comp
