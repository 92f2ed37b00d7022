"""One edge for each run of level curves that meet where only a cap and a chart do.

On a lattice's outer planes a cap and a chart often share two or more consecutive level
curves: the root between them lies on a box edge inside the plane that no other face's edge
reaches (the charts of the boxes on either side of it were merged). Such a vertex is topology
without geometry: both curves are pieces of one smooth level curve of the plane. Each run of
them becomes one edge, its curve fitted once through the pieces' refined points with knots at
the joints, if that takes at most EXTRA_POLES more poles than the pieces had; its pcurve on
the chart is found as every pcurve is, and on the cap its poles are mapped into the plane.
Fewer edges make a smaller file (docs/brep.md, step 6). Inside a cell join.py has
joined such runs already; on a cell face the neighbour cell's curves reach every root, so
runs are looked for only where the lattice is capped, once the lattice's size is known.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable

import numpy as np

from .fit import SplineCurve, fit_curve
from .geometry import chord_parameters, curve_distance
from .topology import CellSkeleton, Curve, Offset, Use, VertexRef, element, end_to_end

PieceKey = tuple[tuple, Offset]  # an edge: (template element key, absolute cell offset)


@dataclass
class Run:
    """Consecutive level-curve uses of a cap loop (absolute offsets) that become one edge,
    oriented along the first piece's walking direction in that loop."""

    pieces: list[Use]
    start: VertexRef
    end: VertexRef
    curve: SplineCurve | None = None  # absolute coordinates
    pcurves: dict[tuple[int, Offset], SplineCurve] = field(default_factory=dict)  # (chart, cell) ->
    gap: float = 0.0  # the largest curve-chart gap measured


def ends(sk: CellSkeleton, use: Use) -> tuple[VertexRef, VertexRef]:
    """A use's first and last vertex in walking order (its offset applied)."""
    el = element(sk, use)
    a, b = el.start.shifted(use.offset), el.end.shifted(use.offset)
    return (b, a) if use.reversed else (a, b)


def edge_valence(sk: CellSkeleton, uses: Iterable[Use]) -> dict[VertexRef, set[PieceKey]]:
    """The distinct edges (element key, offset) that reach each vertex."""
    at: dict[VertexRef, set[PieceKey]] = {}
    for use in uses:
        for v in ends(sk, use):
            at.setdefault(v, set()).add((use.key, use.offset))
    return at


def find_runs(sk: CellSkeleton, cap_loops: list[list[Use]], at: dict[VertexRef, set[PieceKey]]) -> list[Run]:
    """Runs of two or more curves in the cap loops whose joints only their two edges reach.
    A loop whose every joint qualifies stays as it is (an edge must have two vertices)."""
    runs = []
    for loop in cap_loops:
        n = len(loop)
        joint = [loop[i].kind == "curve" and loop[(i + 1) % n].kind == "curve"
                 and len(at[ends(sk, loop[i])[1]]) == 2 for i in range(n)]
        if all(joint) or not any(joint):
            continue
        first = next(i for i in range(n) if not joint[i]) + 1  # a run never wraps past here
        piece: list[Use] = []
        for k in range(n):
            use = loop[(first + k) % n]
            piece.append(use)
            if not joint[(first + k) % n]:
                start, end = ends(sk, piece[0])[0], ends(sk, piece[-1])[1]
                if len(piece) > 1 and start != end:  # all but one joint: it would close on itself
                    runs.append(Run(piece, start, end))
                piece = []
    return runs


def run_points(sk: CellSkeleton, run: Run) -> np.ndarray:
    """The pieces' refined points end to end (absolute coordinates, joints once)."""
    L = sk.spec.cell_size
    parts = []
    for use in run.pieces:
        pts = sk.curves[use.key].points + np.array(use.offset, dtype=float) * L
        parts.append(pts[::-1] if use.reversed else pts)
    return end_to_end(parts)


# A run's curve may have this many poles more than its pieces (each joint's pole counted
# once): one edge, two pcurves and a vertex fewer save about three times what two more poles
# cost in the file.
EXTRA_POLES = 2


def fit_run(sk: CellSkeleton, run: Run, target: float, budget: int) -> SplineCurve | None:
    """One curve through the run's pieces with knots at their joints (where the pieces'
    curvature changes) plus `extra` uniform ones, quadratic or cubic: the fewest poles that
    keep target. None if that takes more than budget + EXTRA_POLES poles (budget: the
    pieces' poles, each joint's once); then the pieces stay."""
    first = sk.curves[run.pieces[0].key]
    points = run_points(sk, run)
    chain = Curve(first.level, first.face, -1, run.start, run.end, points)
    params = chord_parameters(points)
    sizes = [len(sk.curves[u.key].points) for u in run.pieces]
    joints = params[np.cumsum([n - 1 for n in sizes[:-1]])]
    axis = first.face[0]
    forms = sorted((len(joints) + 1 + degree + extra, degree, extra) for degree in (2, 3) for extra in range(4))
    for poles, degree, extra in forms:
        if poles > budget + EXTRA_POLES or poles > len(points):
            break
        inner = _spread(joints, np.linspace(params[0], params[-1], extra + 2)[1:-1], params[0], params[-1])
        knots = np.concatenate([[params[0]] * (degree + 1), inner, [params[-1]] * (degree + 1)])
        try:
            fitted = fit_curve(points, params, knots=knots)
        except np.linalg.LinAlgError:  # a knot span that no point reaches
            continue
        fitted.poles[:, axis] = points[0, axis]  # exactly in the outer plane
        if curve_distance(sk, chain, fitted) <= target:
            return fitted
    return None


def _spread(joints: np.ndarray, uniform: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Inner knots: the joints and the uniform ones, less any within 1e-3 of the length of an
    end or of the one before (OCCT refuses knots closer than its parametric resolution, and a
    near-double knot would be a kink)."""
    out: list[float] = []
    for t in np.sort(np.concatenate([joints, uniform])):
        if t - (out[-1] if out else lo) > 1e-3 * (hi - lo) and hi - t > 1e-3 * (hi - lo):
            out.append(float(t))
    return np.array(out)


def shape_key(run: Run) -> tuple[Offset, tuple]:
    """(the first piece's offset, the pieces relative to it): runs with the same second part
    are translated copies, fitted once."""
    base = run.pieces[0].offset
    rel = tuple((u.kind, u.key, tuple(a - b for a, b in zip(u.offset, base)), u.reversed) for u in run.pieces)
    return base, rel
