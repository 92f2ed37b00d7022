"""The caps of a lattice: the solid's regions on each outer face of its box, as planar loops
(outer boundary and holes) made of the template's per-box cap loops laid out over the face.
"""

from __future__ import annotations

import numpy as np
from skimage.measure import points_in_poly

from .tiling import Cell
from .topology import CellSkeleton, Use, VertexRef, element, loop_points, loops_of, other_axes


def oriented(sk: CellSkeleton, loop: list[Use], normal: np.ndarray) -> list[Use]:
    """The loop turned counter-clockwise about normal (outer boundary of a forward face)."""
    pts = loop_points(sk, loop)
    area = 0.5 * np.sum(np.cross(pts, np.roll(pts, -1, axis=0)), axis=0)
    if float(area @ normal) >= 0:
        return loop
    return [Use(u.kind, u.key, u.offset, not u.reversed) for u in reversed(loop)]


def outer_face_regions(sk: CellSkeleton, cells: Cell, axis: int, side: int) -> list[tuple[list[Use], list[list[Use]]]]:
    """The solid's regions on one outer face of the lattice, as (outer loop, holes).

    The template's per-box cap loops are laid out over the face; straight pieces used twice
    lie on box edges inside the face and drop out, which merges the boxes' regions."""
    b, c = other_axes(axis)
    count: dict[tuple, int] = {}
    pieces: list[tuple[Use, VertexRef, VertexRef]] = []
    for cb in range(cells[b]):
        for cc in range(cells[c]):
            cell = [0, 0, 0]
            cell[axis] = 0 if side == 0 else cells[axis]
            cell[b], cell[c] = cb, cc
            for face_key, loops in sk.caps.items():
                if face_key[0] != axis:
                    continue
                for cap in loops:
                    for use in cap.loop:
                        off = tuple(u + v for u, v in zip(use.offset, cell))
                        el = element(sk, use)
                        absolute = Use(use.kind, use.key, off, False)
                        if absolute in count:
                            count[absolute] += 1
                            continue
                        count[absolute] = 1
                        pieces.append((absolute, el.start.shifted(off), el.end.shifted(off)))
    kept = [p for p in pieces if count[p[0]] == 1]
    if not kept:
        return []
    return _nest(sk, loops_of(kept), axis)


def _nest(sk: CellSkeleton, loops: list[list[Use]], axis: int) -> list[tuple[list[Use], list[list[Use]]]]:
    """Group planar loops into faces: a loop inside an even number of others is an outer
    boundary, and holds the loops one level deeper that lie inside it."""
    b, c = other_axes(axis)
    polys = [loop_points(sk, lp)[:, [b, c]] for lp in loops]
    inside = [[j for j in range(len(loops)) if j != i and points_in_poly(polys[i][:1], polys[j])[0]]
              for i in range(len(loops))]
    depth = [len(x) for x in inside]
    faces = []
    for i in range(len(loops)):
        if depth[i] % 2:
            continue
        holes = [loops[j] for j in range(len(loops)) if depth[j] == depth[i] + 1 and i in inside[j]]
        faces.append((loops[i], holes))
    return faces
