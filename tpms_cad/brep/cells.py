"""The combinatorial skeleton of one periodic cell, cut into m x m x m boxes: its build stages.

Everything is read off one periodic lattice of n^3 samples of F per cell, so the
edge roots, the face contours and the box meshes all see the same signs and agree by
construction: a root found on a box edge is exactly one end of one contour on each face
that borders that edge. Nothing here touches OCC; geometry.py turns it into curves and
surfaces, assemble.py into a B-rep.

The data model and its indexing are in topology.py, the cut planes in planes.py, the
chart and cap stages in charts.py.
"""

from __future__ import annotations

import numpy as np
from skimage.measure import find_contours

from ..errors import ValidationError
from ..field.numerics import project_onto_levels
from ..field.roots import bracketed_roots
from ..spec import LatticeSpec
from .charts import find_caps, find_charts, surface_pieces
from .join import join_curves
from .merge import merge_charts
from .planes import FALLBACK_BOXES, MORE_BOXES, cut_planes, root_clearance
from .topology import (
    CellSkeleton,
    Curve,
    EdgeKey,
    FaceKey,
    VertexRef,
    face_boundary_edges,
    other_axes,
    point_on_edge,
    root_point,
    template_keys,
)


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
    boundaries = spec.boundaries
    levels, signs = [b.level for b in boundaries], [b.side for b in boundaries]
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
    pieces = surface_pieces(sk, samples)
    find_roots(sk, samples)
    trace_curves(sk, samples)
    find_charts(sk, pieces)
    find_caps(sk)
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


def find_roots(sk: CellSkeleton, samples: np.ndarray) -> None:
    """Every crossing of every level along every template edge, bracketed by the samples
    (each sign change between two samples is one root), all solved in one batch."""
    delta = sk.delta
    field, L = sk.spec.field, sk.spec.cell_size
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
    base = np.array([point_on_edge(sk, b[1], 0.0) for b in brackets])

    def along_edges(t: np.ndarray, index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = base[index].copy()
        p[np.arange(len(index)), axis[index]] = t
        f, grad = field.value_and_gradient(p)
        return f - level[index], grad[np.arange(len(index)), axis[index]]

    roots = bracketed_roots(along_edges, lo, lo + delta, [b[3] for b in brackets], [b[4] for b in brackets],
                            xtol=1e-14 * L)
    for (li, edge, *_), t in zip(brackets, roots):
        sk.roots[(li, edge)].append(float(t))


# --- curves on box faces ----------------------------------------------------------------------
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
    keep = np.ones((len(pts), 3))
    keep[np.arange(len(pts)), axis] = 0.0
    return project_onto_levels(sk.spec.field, pts, level, keep=keep, iterations=iterations)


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


def _same_point(a: np.ndarray, b: np.ndarray) -> bool:
    """np.allclose for two (row, col) points, without its per-call overhead (a cell has thousands)."""
    return all(abs(x - y) <= 1e-8 + 1e-5 * abs(y) for x, y in zip(a.tolist(), b.tolist()))


def trace_curves(sk: CellSkeleton, samples: np.ndarray) -> None:
    spacing = curve_sample_spacing(sk.spec)
    found = []  # (face, level index, start, end, contour points)
    for face in template_keys(sk.m):
        arr = _face_samples(sk, samples, face)
        for li, s in enumerate(sk.levels):
            for contour in find_contours(arr, s):
                if len(contour) > 2 and _same_point(contour[0], contour[-1]):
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
