"""The combinatorial skeleton of one periodic cell, cut into m x m x m boxes.

Everything is read off one periodic lattice of n^3 samples of F per cell, so the
edge roots, the face contours and the box meshes all see the same signs and agree by
construction: a root found on a box edge is exactly one end of one contour on each face
that borders that edge. Nothing here touches OCC; geometry.py turns it into curves and
surfaces, assemble.py into a B-rep.

Indexing: a template edge is (axis, p, qb, qc): it runs along `axis` over interval p, at
node indices qb, qc of the two other axes (in increasing axis order). A template face is
(axis, q, pb, pc): the plane axis = q, rectangle pb, pc of the other two axes. All indices
are taken mod m; a reference from a box or face to an element of the next cell carries an
integer cell offset (ox, oy, oz). The m cut planes per axis sit at sample indices
`planes[0] = 0 < planes[1] < ... < planes[m-1]` (planes[m] = n closes the period): the
outer planes of any lattice are at 0 mod L, the inner ones may be shifted to where the
surface crosses them well (the diamond's at 1/8 + k/4).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree
from skimage.measure import find_contours, marching_cubes

from ..errors import ValidationError
from ..field.roots import bracketed_roots
from ..spec import LatticeSpec

Offset = tuple[int, int, int]
EdgeKey = tuple[int, int, int, int]
FaceKey = tuple[int, int, int, int]


def other_axes(axis: int) -> tuple[int, int]:
    return tuple(a for a in range(3) if a != axis)  # type: ignore[return-value]


@dataclass(frozen=True)
class VertexRef:
    """Root `root` of F = levels[level] on a template edge, or a box corner (level = root = -1)."""

    level: int
    edge: tuple
    root: int
    offset: Offset

    def shifted(self, by: Offset) -> "VertexRef":
        return VertexRef(self.level, self.edge, self.root, tuple(a + b for a, b in zip(self.offset, by)))  # type: ignore


@dataclass
class Curve:
    """A level curve on a template face between two roots, as refined points (template coords)."""

    level: int
    face: FaceKey
    index: int
    start: VertexRef
    end: VertexRef
    points: np.ndarray  # (k, 3), first/last = the exact roots


@dataclass
class Segment:
    """A straight piece of a box edge inside the solid (bounds the caps)."""

    edge: EdgeKey
    index: int
    start: VertexRef
    end: VertexRef
    points: np.ndarray  # (2, 3)


@dataclass(frozen=True)
class Use:
    """One element (curve or segment) of a loop, with the cell offset it is used at."""

    kind: str  # "curve" | "segment"
    key: tuple  # ("curve", face, index) or ("segment", edge, index)
    offset: Offset
    reversed: bool


@dataclass
class Chart:
    """One disk of a level surface inside a template box, bounded by one loop of curves."""

    box: tuple[int, int, int]
    level: int
    loop: list[Use]
    normal: np.ndarray  # axis of the narrowest cone of its outward normals (unit): the height direction
    cone_deg: float
    mesh_vertices: np.ndarray  # marching-cubes vertices of the chart (template coords)
    mesh_normals: np.ndarray


@dataclass
class CapLoop:
    """One region of the solid on a template outer face (axis, 0, pb, pc)."""

    face: FaceKey
    loop: list[Use]


@dataclass
class CellSkeleton:
    spec: LatticeSpec
    planes: np.ndarray  # sample indices of the m cut planes per axis, plus n at the end
    levels: list[float]
    signs: list[float]  # outward normal = sign * grad F on each level
    roots: dict[tuple[int, EdgeKey], list[float]] = field(default_factory=dict)  # (level, edge) -> coords
    curves: dict[tuple, Curve] = field(default_factory=dict)  # ("curve", face, index)
    segments: dict[tuple, Segment] = field(default_factory=dict)  # ("segment", edge, index)
    charts: list[Chart] = field(default_factory=list)
    caps: dict[FaceKey, list[CapLoop]] = field(default_factory=dict)
    curves_on: dict[FaceKey, list[tuple]] = field(default_factory=dict)  # face -> curve keys
    segments_on: dict[EdgeKey, list[Segment]] = field(default_factory=dict)

    @property
    def m(self) -> int:
        return len(self.planes) - 1

    @property
    def n(self) -> int:
        return int(self.planes[-1])

    @property
    def delta(self) -> float:
        return self.spec.cell_size / self.n

    def node(self, k: int) -> float:
        """Coordinate of cut plane k (any integer; periodic with the cell)."""
        q, rem = divmod(k, self.m)
        return (q * self.n + int(self.planes[rem])) * self.delta

    def span(self, k: int) -> np.ndarray:
        """Sample indices (mod n) from plane k to plane k + 1, both included."""
        return np.arange(int(self.planes[k]), int(self.planes[k + 1]) + 1) % self.n


# Cut planes per cell (fractions of L) where every chart of the type is a disk and a height
# field; a type may list several sets, and each spec takes the one whose box edges the surface
# crosses farthest from the box corners and from its other crossings (see `root_clearance`).
# The I-WP's planes off its mirror planes 0 and 1/2 meet some level surface near-tangentially
# at every fixed position (k/8 leaves 0.004 L at porosity 0.6, and gmsh then makes slivers);
# the three alternatives, found by a search over 101 mirror-symmetric sets at sheet porosity
# 0.30-0.97 and solid 0.15-0.89, keep every crossing >= 0.0056 L from its neighbours.
DEFAULT_PLANES: dict[str, tuple[tuple[float, ...], ...]] = {
    "primitive": ((0, 1 / 4, 1 / 2, 3 / 4),),
    "gyroid": ((0, 1 / 4, 1 / 2, 3 / 4),),
    "diamond": ((0, 1 / 8, 3 / 8, 5 / 8, 7 / 8),),
    "iwp": (tuple(k / 8 for k in range(8)),
            tuple(k / 192 for k in (0, 16, 38, 80, 96, 112, 154, 176)),
            tuple(k / 192 for k in (0, 16, 50, 80, 96, 112, 142, 176)),
            tuple(k / 192 for k in (0, 16, 38, 60, 96, 132, 154, 176))),
}


FALLBACK_BOXES = 8  # uniform boxes per axis tried when no plane set of the type gives disks


# what a user can do when the cell does not cut into disks (the CLI has no --boxes option)
MORE_BOXES = "more boxes per cell (build_brep(spec, boxes=N)) may help, or make an STL (tpms-cad stl)"


def cut_planes(spec: LatticeSpec, boxes: int | None = None) -> tuple[tuple[float, ...], ...]:
    """The type's candidate cut-plane sets, or `boxes` uniform ones."""
    if boxes:
        return (tuple(k / boxes for k in range(boxes)),)
    return DEFAULT_PLANES.get(spec.surface.name, (tuple(k / 8 for k in range(8)),))


def crossing_clearance(f: np.ndarray, x: np.ndarray, level: float, corners: np.ndarray) -> float:
    """Smallest gap from a crossing of f = level (f sampled at x along one box-edge line) to the
    next crossing or corner (1.0 when f never crosses)."""
    d = f - level
    k = np.nonzero((d[:-1] <= 0) != (d[1:] <= 0))[0]
    if k.size == 0:
        return 1.0
    roots = x[k] - d[k] * (x[k + 1] - x[k]) / (d[k + 1] - d[k])
    marks = np.concatenate([roots, corners])
    is_root = np.concatenate([np.ones(roots.size, bool), np.zeros(corners.size, bool)])
    order = np.argsort(marks, kind="stable")
    gaps = np.diff(marks[order])
    touches = is_root[order][:-1] | is_root[order][1:]
    return float(gaps[touches].min())


def root_clearance(samples: np.ndarray, planes: np.ndarray, levels: list[float]) -> float:
    """Smallest distance (fraction of L) from a crossing of a box edge to the next crossing or
    box corner on that edge: short B-rep edges and the slivers a mesher makes of them."""
    n = int(planes[-1])
    x = np.arange(n + 1) / n
    corners = planes / n
    worst = 1.0
    for qb in planes[:-1]:
        for qc in planes[:-1]:
            for along in (samples[:, qb, qc], samples[qb, :, qc], samples[qb, qc, :]):
                f = np.append(along, along[0])
                worst = min([worst] + [crossing_clearance(f, x, s, corners) for s in levels])
    return worst


def sample_lattice(spec: LatticeSpec, n: int) -> np.ndarray:
    """F on n^3 points per cell (sample index i at i L / n): everything in the skeleton reads it.
    The phases go in as broadcast axes, so each cos(X) is taken n times, not n^3."""
    g = np.arange(n) * (2 * np.pi / n)
    return np.ascontiguousarray(spec.surface.value(g[:, None, None], g[None, :, None], g[None, None, :]))


def build_skeleton(spec: LatticeSpec, m: int | None = None, samples: int = 96) -> CellSkeleton:
    """Roots, face curves, box charts and cap loops of one cell (periodic template).

    m: uniform boxes per axis instead of the type's default planes; samples: per cell edge.
    Of several candidate plane sets the one with the largest `root_clearance` is tried first,
    the next if its charts are not disks, and FALLBACK_BOXES uniform boxes if none gives disks.
    """
    candidates = cut_planes(spec, m)
    n = max(samples, 24 * max(len(f) for f in candidates))
    n = int(np.ceil(n / 24) * 24)  # multiples of 1/8 (and 1/6) land on samples
    if spec.network == "sheet":
        levels, signs = [-spec.level, spec.level], [-1.0, 1.0]
    else:
        levels, signs = [spec.level], [1.0]
    values = sample_lattice(spec, n)
    plane_sets = [np.array([int(round(f * n)) for f in fractions] + [n]) for fractions in candidates]
    if any(np.any(np.diff(planes) < 4) for planes in plane_sets):
        raise ValidationError("cut planes are too close for the sample grid")
    if len(plane_sets) > 1:
        clearance = [root_clearance(values, planes, levels) for planes in plane_sets]
        plane_sets = [plane_sets[i] for i in sorted(range(len(plane_sets)), key=lambda i: -clearance[i])]
    for attempt, planes in enumerate(plane_sets):
        try:
            return _skeleton_on(CellSkeleton(spec, planes, levels, signs), values)
        except ValidationError:
            if attempt < len(plane_sets) - 1:
                continue
            if m is None and FALLBACK_BOXES not in {len(p) - 1 for p in plane_sets}:
                # e.g. a thick gyroid sheet (porosity 0.3): quarter-cell boxes hold annuli
                return build_skeleton(spec, m=FALLBACK_BOXES, samples=samples)
            raise
    raise AssertionError("unreachable")


def _skeleton_on(sk: CellSkeleton, samples: np.ndarray) -> CellSkeleton:
    _find_roots(sk, samples)
    _trace_curves(sk, samples)
    _find_charts(sk, samples)
    _find_caps(sk)
    from .join import join_curves  # merge and join build on this module
    from .merge import merge_charts

    merge_charts(sk)
    join_curves(sk)
    return sk


# --- roots on box edges -----------------------------------------------------------------------
def _edge_samples(sk: CellSkeleton, samples: np.ndarray, edge: EdgeKey) -> np.ndarray:
    axis, p, qb, qc = edge
    b, c = other_axes(axis)
    along = sk.span(p)
    idx = [0, 0, 0]
    idx[axis] = along
    idx[b] = np.full(along.size, int(sk.planes[qb]))
    idx[c] = np.full(along.size, int(sk.planes[qc]))
    return samples[idx[0], idx[1], idx[2]]


def _point_on_edge(sk: CellSkeleton, edge: EdgeKey, coord: float) -> np.ndarray:
    axis, p, qb, qc = edge
    b, c = other_axes(axis)
    pt = np.zeros(3)
    pt[axis] = coord
    pt[b] = sk.node(qb)
    pt[c] = sk.node(qc)
    return pt


def template_keys(m: int):
    """Every (axis, i, j, k) with i, j, k < m, in a fixed order: the keys of all template edges
    (axis, p, qb, qc) and, read the other way, of all template faces (axis, q, pb, pc)."""
    for axis in range(3):
        for i in range(m):
            for j in range(m):
                for k in range(m):
                    yield (axis, i, j, k)


def _find_roots(sk: CellSkeleton, samples: np.ndarray) -> None:
    """Every crossing of every level along every template edge, bracketed by the samples
    (each sign change between two samples is one root), all solved in one batch."""
    delta = sk.delta
    surf, L = sk.spec.surface, sk.spec.cell_size
    brackets = []  # (level index, edge, lo coordinate, f at lo, f at hi)
    for edge in template_keys(sk.m):
        vals = _edge_samples(sk, samples, edge)
        base = sk.node(edge[1])
        for li, s in enumerate(sk.levels):
            d = vals - s
            sk.roots[(li, edge)] = []
            for k in np.nonzero((d[:-1] <= 0) != (d[1:] <= 0))[0]:
                brackets.append((li, edge, base + k * delta, d[k], d[k + 1]))
    if not brackets:
        return
    lo = np.array([b[2] for b in brackets])
    level = np.array([sk.levels[b[0]] for b in brackets])
    axis = np.array([b[1][0] for b in brackets])
    base = np.array([_point_on_edge(sk, b[1], 0.0) for b in brackets])

    def along_edges(t: np.ndarray, index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = base[index].copy()
        p[np.arange(len(index)), axis[index]] = t
        grad = surf.field_gradient(p, L)
        return surf.field(p, L) - level[index], grad[np.arange(len(index)), axis[index]]

    roots = bracketed_roots(along_edges, lo, lo + delta, [b[3] for b in brackets], [b[4] for b in brackets],
                            xtol=1e-14 * L)
    for (li, edge, *_), t in zip(brackets, roots):
        sk.roots[(li, edge)].append(float(t))


def root_point(sk: CellSkeleton, v: VertexRef) -> np.ndarray:
    """Position of a vertex (template coordinates plus its cell offset)."""
    L = sk.spec.cell_size
    if v.root < 0:  # a box corner: edge holds the node indices
        base = np.array([sk.node(k) for k in v.edge[1:]])
    else:
        base = _point_on_edge(sk, v.edge, sk.roots[(v.level, v.edge)][v.root])
    return base + np.array(v.offset) * L


# --- curves on box faces ----------------------------------------------------------------------
def _norm_edge(axis: int, p: int, nodes: dict[int, int], m: int) -> tuple[EdgeKey, Offset]:
    """Template edge key and cell offset for an edge given by absolute node indices."""
    off = [0, 0, 0]
    off[axis] = p // m
    key = [axis, p % m]
    for a in other_axes(axis):
        off[a] = nodes[a] // m
        key.append(nodes[a] % m)
    return tuple(key), tuple(off)  # type: ignore[return-value]


def face_boundary_edges(face: FaceKey, m: int) -> dict[str, tuple[EdgeKey, Offset]]:
    """The four edges of a template face: 'b0','b1' run along c at b-node pb / pb+1; 'c0','c1' along b."""
    axis, q, pb, pc = face
    b, c = other_axes(axis)
    return {
        "b0": _norm_edge(c, pc, {axis: q, b: pb}, m),
        "b1": _norm_edge(c, pc, {axis: q, b: pb + 1}, m),
        "c0": _norm_edge(b, pb, {axis: q, c: pc}, m),
        "c1": _norm_edge(b, pb, {axis: q, c: pc + 1}, m),
    }


def _face_samples(sk: CellSkeleton, samples: np.ndarray, face: FaceKey) -> np.ndarray:
    axis, q, pb, pc = face
    b, c = other_axes(axis)
    ib, ic = sk.span(pb), sk.span(pc)
    idx: list = [None, None, None]
    idx[axis] = np.full((ib.size, ic.size), int(sk.planes[q]))
    idx[b] = ib[:, None] * np.ones((1, ic.size), dtype=int)
    idx[c] = ic[None, :] * np.ones((ib.size, 1), dtype=int)
    return samples[idx[0], idx[1], idx[2]]


def _face_point(sk: CellSkeleton, face: FaceKey, rc: np.ndarray) -> np.ndarray:
    """Template coordinates of (row, col) sample positions on a face."""
    axis, q, pb, pc = face
    b, c = other_axes(axis)
    pts = np.zeros((len(rc), 3))
    pts[:, axis] = sk.node(q)
    pts[:, b] = sk.node(pb) + rc[:, 0] * sk.delta
    pts[:, c] = sk.node(pc) + rc[:, 1] * sk.delta
    return pts


def _endpoint_ref(sk: CellSkeleton, level: int, face: FaceKey, rc: np.ndarray) -> VertexRef:
    """The exact root that a contour end on the face boundary stands for."""
    row, col = rc
    rows = sk.span(face[2]).size - 1
    cols = sk.span(face[3]).size - 1
    edges = face_boundary_edges(face, sk.m)
    tol = 1e-6
    if abs(row) < tol or abs(row - rows) < tol:
        name, along, count = ("b0" if abs(row) < tol else "b1"), col, cols
    elif abs(col) < tol or abs(col - cols) < tol:
        name, along, count = ("c0" if abs(col) < tol else "c1"), row, rows
    else:
        raise ValidationError(f"contour on face {face} ends inside the face")
    edge, off = edges[name]
    k = min(int(np.floor(along)), count - 1)
    delta = sk.delta
    lo = sk.node(edge[1]) + k * delta
    roots = sk.roots[(level, edge)]
    for i, t in enumerate(roots):
        if lo - 1e-12 <= t <= lo + delta + 1e-12:
            return VertexRef(level, edge, i, off)
    raise ValidationError(
        f"the level surface touches a box corner (edge {edge}); this happens at symmetric levels "
        "such as c = 0 of a solid network; a level or porosity a little different avoids it")


def _refine_in_plane(sk: CellSkeleton, level: np.ndarray, pts: np.ndarray, axis: np.ndarray,
                     iterations: int = 5) -> np.ndarray:
    """Newton onto F = level inside each point's box-face plane (the gradient's `axis`
    component dropped); level and axis per point, so every curve of the cell goes in one batch."""
    surf, L = sk.spec.surface, sk.spec.cell_size
    p = pts.copy()
    keep = np.ones((len(p), 3))
    keep[np.arange(len(p)), axis] = 0.0
    for _ in range(iterations):
        f = surf.field(p, L) - level
        g = surf.field_gradient(p, L) * keep
        g2 = np.einsum("ij,ij->i", g, g)
        p -= (f / np.maximum(g2, 1e-300))[:, None] * g
    return p


def _refine_batch(sk: CellSkeleton, pieces: list[tuple[np.ndarray, float, int]]) -> list[np.ndarray]:
    """_refine_in_plane over many (points, level, axis) pieces at once."""
    sizes = [len(p) for p, _, _ in pieces]
    level = np.concatenate([np.full(n, s) for n, (_, s, _) in zip(sizes, pieces)])
    axis = np.concatenate([np.full(n, a) for n, (_, _, a) in zip(sizes, pieces)])
    done = _refine_in_plane(sk, level, np.concatenate([p for p, _, _ in pieces]), axis)
    return np.split(done, np.cumsum(sizes)[:-1])


def _resample(points: np.ndarray, count: int) -> np.ndarray:
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.linspace(0.0, s[-1], count)
    return np.stack([np.interp(t, s, points[:, k]) for k in range(3)], axis=-1)


def curve_sample_spacing(spec: LatticeSpec) -> float:
    """Spacing of the exact points a level curve is fitted to: 0.008 L at the default
    tolerance (1e-3 L), closer for tighter ones (a cubic's error falls as spacing^4)."""
    L = spec.cell_size
    return 0.008 * L * min(1.0, (spec.tolerance / (1e-3 * L)) ** 0.25)


def _trace_curves(sk: CellSkeleton, samples: np.ndarray) -> None:
    spacing = curve_sample_spacing(sk.spec)
    found = []  # (face, level index, start, end, contour points)
    for face in template_keys(sk.m):
        arr = _face_samples(sk, samples, face)
        for li, s in enumerate(sk.levels):
            for contour in find_contours(arr, s):
                if np.allclose(contour[0], contour[-1]) and len(contour) > 2:
                    raise ValidationError(
                        f"a closed level curve lies inside box face {face}; " + MORE_BOXES)
                start = _endpoint_ref(sk, li, face, contour[0])
                end = _endpoint_ref(sk, li, face, contour[-1])
                found.append((face, li, start, end, _face_point(sk, face, contour)))
    if not found:
        return
    rough = _refine_batch(sk, [(pts, sk.levels[li], face[0]) for face, li, _, _, pts in found])
    resampled = []
    for pts in rough:
        length = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
        resampled.append(_resample(pts, int(np.clip(np.ceil(length / spacing), 12, 400))))
    refined = _refine_batch(sk, [(pts, sk.levels[f[1]], f[0][0]) for pts, f in zip(resampled, found)])
    index: dict[tuple, int] = {}
    for (face, li, start, end, _), pts in zip(found, refined):
        k = index.get((face, li), 0)
        index[(face, li)] = k + 1
        pts[0] = root_point(sk, start)
        pts[-1] = root_point(sk, end)
        sk.curves[("curve", face, li, k)] = Curve(li, face, k, start, end, pts)
        sk.curves_on.setdefault(face, []).append(("curve", face, li, k))


# --- charts in boxes --------------------------------------------------------------------------
def box_faces(box: tuple[int, int, int], m: int) -> list[tuple[FaceKey, Offset]]:
    """The six faces of a template box as (template face, cell offset)."""
    out = []
    for axis in range(3):
        b, c = other_axes(axis)
        for side in (0, 1):
            q = box[axis] + side
            off = [0, 0, 0]
            off[axis] = q // m
            out.append(((axis, q % m, box[b], box[c]), tuple(off)))
    return out


def loops_of(uses: list[tuple[Use, VertexRef, VertexRef]]) -> list[list[Use]]:
    """Split elements (each joining two vertices) into closed loops, walked in order."""
    at: dict[VertexRef, list[int]] = {}
    for i, (_, a, b) in enumerate(uses):
        at.setdefault(a, []).append(i)
        at.setdefault(b, []).append(i)
    for v, items in at.items():
        if len(items) != 2:
            raise ValidationError(f"vertex {v} joins {len(items)} boundary pieces, not 2")
    done = [False] * len(uses)
    loops = []
    for first in range(len(uses)):
        if done[first]:
            continue
        loop = []
        i, forward = first, True
        while not done[i]:
            done[i] = True
            use, a, b = uses[i]
            loop.append(Use(use.kind, use.key, use.offset, not forward))
            tip = b if forward else a
            nxt = [j for j in at[tip] if j != i] or [i]
            i = nxt[0]
            forward = uses[i][1] == tip
        loops.append(loop)
    return loops


def _box_uses(sk: CellSkeleton, box, level: int) -> list[tuple[Use, VertexRef, VertexRef]]:
    uses = []
    for face, off in box_faces(box, sk.m):
        for key in sk.curves_on.get(face, []):
            curve = sk.curves[key]
            if curve.level == level:
                uses.append((Use("curve", key, off, False), curve.start.shifted(off), curve.end.shifted(off)))
    return uses


def loop_points(sk: CellSkeleton, loop: list[Use]) -> np.ndarray:
    """The loop's points in order (template coords, offsets applied), closing point dropped."""
    L = sk.spec.cell_size
    parts = []
    for use in loop:
        el = sk.curves[use.key] if use.kind == "curve" else sk.segments[use.key]
        pts = el.points[::-1] if use.reversed else el.points
        parts.append(pts[:-1] + np.array(use.offset) * L)
    return np.concatenate(parts)


def _find_charts(sk: CellSkeleton, samples: np.ndarray) -> None:
    m, L, delta = sk.m, sk.spec.cell_size, sk.delta
    pending = []  # (box, level, loop, vertices, normals) of each chart, axes found in one batch
    for box in np.ndindex(m, m, m):
        ii = [sk.span(box[a]) for a in range(3)]
        block = samples[np.ix_(*ii)]
        origin = np.array([sk.node(k) for k in box])
        for li, s in enumerate(sk.levels):
            uses = _box_uses(sk, box, li)
            loops = loops_of(uses) if uses else []
            if not (block.min() < s < block.max()):
                if loops:
                    raise ValidationError(f"box {box}: curves but no surface")
                continue
            verts, faces, normals, _ = marching_cubes(block, s, spacing=(delta,) * 3)
            verts += origin
            comp = _components(len(verts), faces)
            count = comp.max() + 1
            if count != len(loops):
                raise ValidationError(
                    f"box {box} level {li}: {count} surface pieces but {len(loops)} boundary loops "
                    "(a piece that is not a disk); " + MORE_BOXES)
            tree = cKDTree(verts)
            taken = set()
            for loop in loops:
                pts = loop_points(sk, loop)
                _, near = tree.query(pts)
                label = int(np.bincount(comp[near]).argmax())
                if label in taken:
                    raise ValidationError(f"box {box}: two loops bound one surface piece (an annulus)")
                taken.add(label)
                mask = comp == label
                g = sk.spec.surface.field_gradient(verts[mask], L) * sk.signs[li]
                pending.append((box, li, loop, verts[mask], g / np.linalg.norm(g, axis=1, keepdims=True)))
    axes = cone_axes([p[4] for p in pending])
    for (box, li, loop, verts, nrm), axis in zip(pending, axes):
        cone = float(np.degrees(np.arccos(np.clip(nrm @ axis, -1, 1))).max())
        if cone > 80.0:
            raise ValidationError(f"box {box}: a chart turns {cone:.0f} deg; " + MORE_BOXES)
        sk.charts.append(Chart(box, li, loop, axis, cone, verts, nrm))


def cone_axes(normals: list[np.ndarray], iterations: int = 300, sample: int = 256) -> np.ndarray:
    """For each set of unit normals, the axis of (nearly) the narrowest cone holding them.

    Steps toward the worst-served normal with shrinking weights (Badoiu-Clarkson); it makes
    the height fields flatter than the mean normal does (D at porosity 0.5: 68 -> 55 deg).
    All charts go in one batch (padded with their own first normal) on an evenly strided
    sample of `sample` to 2 `sample` normals each: the axis needs the spread, not every vertex."""
    if not normals:
        return np.zeros((0, 3))
    picked = [n[:: max(1, len(n) // sample)] for n in normals]
    size = max(len(p) for p in picked)
    N = np.stack([np.concatenate([p, np.repeat(p[:1], size - len(p), axis=0)]) for p in picked])
    w = np.stack([p.mean(axis=0) for p in picked])
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    rows = np.arange(len(N))
    for k in range(iterations):
        worst = N[rows, np.argmin(np.matmul(N, w[:, :, None])[..., 0], axis=1)]  # 4x einsum's speed
        w = w + (worst - w) / (k + 2)
        w /= np.linalg.norm(w, axis=1, keepdims=True)
    return w


def _components(count: int, faces: np.ndarray) -> np.ndarray:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    i = np.concatenate([faces[:, 0], faces[:, 1], faces[:, 2]])
    j = np.concatenate([faces[:, 1], faces[:, 2], faces[:, 0]])
    graph = coo_matrix((np.ones(len(i)), (i, j)), shape=(count, count))
    return connected_components(graph, directed=False)[1]


# --- caps on the outer faces ------------------------------------------------------------------
def _inside(sk: CellSkeleton, pts: np.ndarray) -> np.ndarray:
    f = sk.spec.surface.field(pts, sk.spec.cell_size)
    if sk.spec.network == "sheet":
        return np.abs(f) <= sk.spec.level
    return f <= sk.spec.level


def _find_caps(sk: CellSkeleton) -> None:
    """Loops of curves and straight edge pieces around the solid's regions on plane 0."""
    m = sk.m
    for axis in range(3):
        for pb in range(m):
            for pc in range(m):
                face = (axis, 0, pb, pc)
                uses = []
                for key in sk.curves_on.get(face, []):
                    curve = sk.curves[key]
                    uses.append((Use("curve", key, (0, 0, 0), False), curve.start, curve.end))
                for name, (edge, off) in face_boundary_edges(face, m).items():
                    for seg in _edge_segments(sk, edge):
                        uses.append((Use("segment", ("segment", edge, seg.index), off, False),
                                     seg.start.shifted(off), seg.end.shifted(off)))
                sk.caps[face] = [CapLoop(face, loop) for loop in loops_of(uses)] if uses else []


def _edge_segments(sk: CellSkeleton, edge: EdgeKey) -> list[Segment]:
    """Pieces of a template edge inside the solid, between roots and the edge's end nodes."""
    if edge in sk.segments_on:
        return sk.segments_on[edge]
    axis, p, qb, qc = edge
    b, c = other_axes(axis)
    node0 = [0, 0, 0]
    node0[axis], node0[b], node0[c] = p, qb, qc
    node1 = list(node0)
    node1[axis] += 1
    points: list[tuple[float, VertexRef]] = [(sk.node(p), _corner(node0, sk.m))]
    for li in range(len(sk.levels)):
        for i, t in enumerate(sk.roots[(li, edge)]):
            points.append((t, VertexRef(li, edge, i, (0, 0, 0))))
    points.append((sk.node(p + 1), _corner(node1, sk.m)))
    points.sort(key=lambda x: x[0])
    out = []
    for k in range(len(points) - 1):
        (t0, v0), (t1, v1) = points[k], points[k + 1]
        mid = _point_on_edge(sk, edge, 0.5 * (t0 + t1))
        if _inside(sk, mid[None])[0]:
            a = _point_on_edge(sk, edge, t0)
            b_ = _point_on_edge(sk, edge, t1)
            seg = Segment(edge, len(out), v0, v1, np.stack([a, b_]))
            sk.segments[("segment", edge, seg.index)] = seg
            out.append(seg)
    sk.segments_on[edge] = out
    return out


def _corner(node: list[int], m: int) -> VertexRef:
    off = tuple(v // m for v in node)
    return VertexRef(-1, ("node",) + tuple(v % m for v in node), -1, off)  # type: ignore[arg-type]
