"""Skeleton stages in the boxes: the surface's pieces in each box (disks, or the plane set is
refused), the chart of each boundary loop with the axis of its narrowest normal cone, and the
cap loops on the cell's outer faces."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree
from skimage.measure import marching_cubes

from ..errors import ValidationError
from .planes import MORE_BOXES
from .topology import (
    CapLoop,
    CellSkeleton,
    Chart,
    EdgeKey,
    Segment,
    Use,
    VertexRef,
    box_faces,
    corner_ref,
    face_boundary_edges,
    loop_points,
    loops_of,
    other_axes,
    point_on_edge,
)


def _box_uses(sk: CellSkeleton, box, level: int) -> list[tuple[Use, VertexRef, VertexRef]]:
    uses = []
    for face, off in box_faces(box, sk.m):
        for key in sk.curves_on.get(face, []):
            curve = sk.curves[key]
            if curve.level == level:
                uses.append((Use("curve", key, off, False), curve.start.shifted(off), curve.end.shifted(off)))
    return uses


def _box_meshes(sk: CellSkeleton, samples: np.ndarray, boxes) -> list[tuple]:
    """(box, level, vertices, faces, whether each vertex lies on the box's faces) of every box
    and level the surface crosses. Marching cubes runs in sample units, where a vertex on a
    box face has that face's coordinate exactly; scaled as skimage scales with `spacing`."""
    meshes = []
    scale = np.r_[(sk.delta,) * 3]
    for box in boxes:
        ii = [sk.span(box[a]) for a in range(3)]
        block = samples[np.ix_(*ii)]
        origin = np.array([sk.node(k) for k in box])
        last = np.array(block.shape) - 1
        for li, s in enumerate(sk.levels):
            if block.min() < s < block.max():
                verts, faces, _, _ = marching_cubes(block, s)
                on_face = np.any((verts == 0) | (verts == last), axis=1)
                meshes.append((box, li, verts * scale + origin, faces, on_face))
    return meshes


def euler_characteristics(labels: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """V - E + F of each connected piece of a triangle mesh (vertex labels 0, 1, ...): 1 for a
    disk, 0 for an annulus, 2 for a closed sphere. (The edges counted one by one: the
    reference for the count from boundary vertices that surface_pieces uses.)"""
    a = faces.astype(np.int64).ravel()
    b = faces[:, [1, 2, 0]].astype(np.int64).ravel()
    keys = np.sort(np.minimum(a, b) * len(labels) + np.maximum(a, b))
    first = keys[np.concatenate([[True], keys[1:] != keys[:-1]])] // len(labels)  # an end of each edge
    count = int(labels.max()) + 1
    return (np.bincount(labels, minlength=count) - np.bincount(labels[first], minlength=count)
            + np.bincount(labels[faces[:, 0]], minlength=count))


def boundary_euler_characteristics(labels: np.ndarray, faces: np.ndarray, on_face: np.ndarray) -> np.ndarray:
    """euler_characteristics of the pieces of a box's marching-cubes mesh without counting
    edges (sorting them is the slow part of the count): the mesh's boundary runs along
    the box's faces, every edge lies in two triangles except one per boundary vertex
    (2E = 3F + B), and V - E + F = V - F/2 - B/2. B counts the vertices on the box's faces,
    which may hold more than the boundary's (where a sample lies at the level): the count is
    then too small, never too large, so a piece it calls a disk has at least a disk's
    characteristic (find_charts refuses a closed piece: it has no loop)."""
    count = int(labels.max()) + 1
    return (np.bincount(labels, minlength=count) - 0.5 * np.bincount(labels[faces[:, 0]], minlength=count)
            - 0.5 * np.bincount(labels[on_face], minlength=count))


def surface_pieces(sk: CellSkeleton, samples: np.ndarray) -> dict[tuple, list[tuple]]:
    """Per box: (level, vertices, piece label of each vertex) of every level the surface
    crosses there. Refused as soon as a piece is not a disk (its Euler characteristic is not
    1), before any curve is traced: a plane set that holds an annulus (the I-WP's first set at
    porosity 0.7) fails on its meshes, not after its curves and charts. The boxes go slab by
    slab (x), so it fails after the slab that holds the annulus."""
    m = sk.m
    pieces: dict[tuple, list[tuple]] = {}
    for slab in range(m):
        meshes = _box_meshes(sk, samples, [(slab, j, k) for j in range(m) for k in range(m)])
        for (box, li, verts, faces, _), (labels, chi) in zip(meshes, _components([(v, f, on) for _, _, v, f, on in meshes])):
            if np.any(chi != 1):  # counted edge by edge (a sample at the level can put a vertex
                chi = euler_characteristics(labels, faces)  # on a box face that is not on the boundary)
            if np.any(chi != 1):
                raise ValidationError(f"box {box} level {li}: a surface piece that is not a disk (Euler "
                                      f"characteristic {chi[chi != 1][0]:g}); " + MORE_BOXES)
            pieces.setdefault(box, []).append((li, verts, labels))
    return pieces


def find_charts(sk: CellSkeleton, pieces: dict[tuple, list[tuple]]) -> None:
    """One chart per boundary loop in each box (pieces: surface_pieces), refused unless each
    piece is bounded by exactly one loop."""
    m = sk.m
    pending = []  # (box, level, loop, vertices, normals) of each chart, axes found in one batch
    for box in np.ndindex(m, m, m):
        meshes = {li: mesh for li, *mesh in pieces.get(box, [])}
        for li in range(len(sk.levels)):
            uses = _box_uses(sk, box, li)
            loops = loops_of(uses) if uses else []
            if li not in meshes:
                if loops:
                    raise ValidationError(f"box {box}: curves but no surface")
                continue
            verts, comp = meshes[li]
            count = comp.max() + 1
            if count != len(loops):
                raise ValidationError(  # each piece is a disk (surface_pieces): the curves missed one
                    f"box {box} level {li}: {count} surface pieces but {len(loops)} boundary loops "
                    "(the traced curves and the surface's pieces disagree); " + MORE_BOXES)
            tree = cKDTree(verts)
            taken = set()
            for loop in loops:
                pts = loop_points(sk, loop)
                _, near = tree.query(pts)
                label = int(np.bincount(comp[near]).argmax())
                if label in taken:
                    raise ValidationError(f"box {box}: two loops meet one surface piece (the traced curves "
                                          "and the surface's pieces disagree); " + MORE_BOXES)
                taken.add(label)
                mask = comp == label
                g = sk.spec.field.gradient(verts[mask]) * sk.signs[li]
                pending.append((box, li, loop, verts[mask], g / np.linalg.norm(g, axis=1, keepdims=True)))
    axes = cone_axes([p[4] for p in pending])
    for (box, li, loop, verts, nrm), axis in zip(pending, axes):
        cone = cone_degrees(nrm, axis)
        if cone > 80.0:
            raise ValidationError(f"box {box}: a chart turns {cone:.0f} deg; " + MORE_BOXES)
        sk.charts.append(Chart(box, li, loop, axis, verts, nrm))


def cone_degrees(normals: np.ndarray, axis: np.ndarray) -> float:
    """The cone about axis that holds the unit normals: their largest angle from it (deg)."""
    return float(np.degrees(np.arccos(np.clip(normals @ axis, -1, 1))).max())


def cone_axes(normals: list[np.ndarray], iterations: int = 300, sample: int = 256) -> np.ndarray:
    """For each set of unit normals, the axis of (nearly) the narrowest cone holding them.

    Steps toward the worst-served normal with shrinking weights (Badoiu-Clarkson); it makes
    the height fields flatter than the mean normal does (docs/brep.md, step 4).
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
        worst = N[rows, np.argmin(np.matmul(N, w[:, :, None])[..., 0], axis=1)]  # matmul: faster than einsum here
        w = w + (worst - w) / (k + 2)
        w /= np.linalg.norm(w, axis=1, keepdims=True)
    return w


def _components(meshes: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Of each (vertices, faces, vertices on the box's faces) mesh: its vertices' piece labels
    (0, 1, ...) and each piece's Euler characteristic. One graph of all the meshes side by
    side, so scipy is called once per slab, not once per box and level (its per-call cost
    dominated when each box and level was a call)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    if not meshes:
        return []
    sizes = np.array([len(verts) for verts, _, _ in meshes])
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    faces = np.concatenate([tri + start for (_, tri, _), start in zip(meshes, starts)])
    i = np.concatenate([faces[:, 0], faces[:, 1], faces[:, 2]])
    j = np.concatenate([faces[:, 1], faces[:, 2], faces[:, 0]])
    total = int(sizes.sum())
    labels = connected_components(coo_matrix((np.ones(len(i)), (i, j)), shape=(total, total)), directed=False)[1]
    chi = boundary_euler_characteristics(labels, faces, np.concatenate([on for _, _, on in meshes]))
    out = []
    for part in np.split(labels, starts[1:]):
        ids, local = np.unique(part, return_inverse=True)
        out.append((local.reshape(-1), chi[ids]))
    return out


# --- caps on the outer faces ------------------------------------------------------------------
def _inside(sk: CellSkeleton, pts: np.ndarray) -> np.ndarray:
    return sk.spec.network.inside(sk.spec.field.value(pts), sk.spec.level)


def find_caps(sk: CellSkeleton) -> None:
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
    points: list[tuple[float, VertexRef]] = [(sk.node(p), corner_ref(node0, sk.m))]
    for li in range(len(sk.levels)):
        for i, t in enumerate(sk.roots[(li, edge)]):
            points.append((t, VertexRef(li, edge, i, (0, 0, 0))))
    points.append((sk.node(p + 1), corner_ref(node1, sk.m)))
    points.sort(key=lambda x: x[0])
    out = []
    for k in range(len(points) - 1):
        (t0, v0), (t1, v1) = points[k], points[k + 1]
        mid = point_on_edge(sk, edge, 0.5 * (t0 + t1))
        if _inside(sk, mid[None])[0]:
            a = point_on_edge(sk, edge, t0)
            b_ = point_on_edge(sk, edge, t1)
            seg = Segment(edge, len(out), v0, v1, np.stack([a, b_]))
            sk.segments[("segment", edge, seg.index)] = seg
            out.append(seg)
    sk.segments_on[edge] = out
    return out
