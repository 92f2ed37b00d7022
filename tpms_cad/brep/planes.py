"""Where each surface type's cells are cut into boxes: the cut-plane policy, and the clearance
measure that ranks candidate plane sets (a crossing near a box corner makes a short edge, and
gmsh makes slivers of it). A new type that needs its own planes is added to DEFAULT_PLANES."""

from __future__ import annotations

import numpy as np

from ..spec import LatticeSpec

# Cut planes per cell (fractions of L) where every chart of the type is a disk and a height
# field; a type may list several sets, and each spec takes the one whose box edges the surface
# crosses farthest from the box corners and from its other crossings (see `root_clearance`).
# The I-WP's planes off its mirror planes 0 and 1/2 meet some level surface near-tangentially
# at every fixed position (k/8 puts a crossing next to a box corner at some porosity, and gmsh
# then makes slivers); the three alternatives, found by a search over mirror-symmetric sets,
# keep every crossing clear of its neighbours over the valid porosities (docs/brep.md, step 1).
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
