"""The skeleton's data model: vertices, curves, segments, loops, charts and caps of one periodic
cell cut into m x m x m boxes, and the index arithmetic that names them.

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
from functools import lru_cache
from types import MappingProxyType
from typing import Mapping

import numpy as np

from ..errors import ValidationError
from ..field.protocol import Boundary
from ..spec import LatticeSpec

Offset = tuple[int, int, int]
EdgeKey = tuple[int, int, int, int]
FaceKey = tuple[int, int, int, int]


def other_axes(axis: int) -> tuple[int, int]:
    return tuple(a for a in range(3) if a != axis)  # type: ignore[return-value]


@dataclass(frozen=True)
class VertexRef:
    """Root `root` of F = levels[level] on a template edge, or a box corner (level = root = -1,
    edge = ("node", i, j, k): the corner's node indices; see corner_ref)."""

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
    key: tuple  # ("curve", face, level, index) or ("segment", edge, index)
    offset: Offset
    reversed: bool


@dataclass
class Chart:
    """One disk of a level surface inside a template box, bounded by one loop of curves."""

    box: tuple[int, int, int]
    level: int
    loop: list[Use]
    normal: np.ndarray  # axis of the narrowest cone of its outward normals (unit): the height direction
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
    curves: dict[tuple, Curve] = field(default_factory=dict)  # ("curve", face, level, index)
    segments: dict[tuple, Segment] = field(default_factory=dict)  # ("segment", edge, index)
    charts: list[Chart] = field(default_factory=list)
    caps: dict[FaceKey, list[CapLoop]] = field(default_factory=dict)
    curves_on: dict[FaceKey, list[tuple]] = field(default_factory=dict)  # face -> curve keys
    segments_on: dict[EdgeKey, list[Segment]] = field(default_factory=dict)

    @property
    def m(self) -> int:
        return len(self.planes) - 1

    @property
    def boundaries(self) -> list[Boundary]:
        """The levels with their outward sides, as boundaries of the spec's field (the checks read these)."""
        field = self.spec.field
        return [Boundary(field, level, side) for level, side in zip(self.levels, self.signs)]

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


def point_on_edge(sk: CellSkeleton, edge: EdgeKey, coord: float) -> np.ndarray:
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


def root_point(sk: CellSkeleton, v: VertexRef) -> np.ndarray:
    """Position of a vertex (template coordinates plus its cell offset)."""
    L = sk.spec.cell_size
    if v.root < 0:  # a box corner: edge holds the node indices
        base = np.array([sk.node(k) for k in v.edge[1:]])
    else:
        base = point_on_edge(sk, v.edge, sk.roots[(v.level, v.edge)][v.root])
    return base + np.array(v.offset) * L


def _norm_edge(axis: int, p: int, nodes: dict[int, int], m: int) -> tuple[EdgeKey, Offset]:
    """Template edge key and cell offset for an edge given by absolute node indices."""
    off = [0, 0, 0]
    off[axis] = p // m
    key = [axis, p % m]
    for a in other_axes(axis):
        off[a] = nodes[a] // m
        key.append(nodes[a] % m)
    return tuple(key), tuple(off)  # type: ignore[return-value]


@lru_cache(maxsize=None)  # asked for each end of every contour
def face_boundary_edges(face: FaceKey, m: int) -> Mapping[str, tuple[EdgeKey, Offset]]:
    """The four edges of a template face: 'b0','b1' run along c at b-node pb / pb+1; 'c0','c1'
    along b (read-only: every caller shares the cached mapping)."""
    axis, q, pb, pc = face
    b, c = other_axes(axis)
    return MappingProxyType({
        "b0": _norm_edge(c, pc, {axis: q, b: pb}, m),
        "b1": _norm_edge(c, pc, {axis: q, b: pb + 1}, m),
        "c0": _norm_edge(b, pb, {axis: q, c: pc}, m),
        "c1": _norm_edge(b, pb, {axis: q, c: pc + 1}, m),
    })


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


def element(sk: CellSkeleton, use: Use) -> "Curve | Segment":
    """The curve or straight segment a use refers to."""
    return sk.curves[use.key] if use.kind == "curve" else sk.segments[use.key]


def loop_points(sk: CellSkeleton, loop: list[Use]) -> np.ndarray:
    """The loop's points in order (template coords, offsets applied), closing point dropped."""
    L = sk.spec.cell_size
    parts = []
    for use in loop:
        el = element(sk, use)
        pts = el.points[::-1] if use.reversed else el.points
        parts.append(pts[:-1] + np.array(use.offset) * L)
    return np.concatenate(parts)


def end_to_end(parts: list[np.ndarray]) -> np.ndarray:
    """Point runs that each start where the one before ends, as one run (each joint once)."""
    return np.concatenate([parts[0]] + [p[1:] for p in parts[1:]])


def corner_ref(node: list[int], m: int) -> VertexRef:
    off = tuple(v // m for v in node)
    return VertexRef(-1, ("node",) + tuple(v % m for v in node), -1, off)  # type: ignore[arg-type]
