"""Merge neighbouring charts across box faces inside the cell: fewer, larger B-spline faces.

The uniform box grid cuts the level surfaces into more disks than a height field needs
(docs/brep.md, step 5, has the counts). Two charts of the same level that share exactly one
level curve on a box face inside the cell (never on the cell's own boundary planes, where
lattices are cut and capped) are one disk again once that curve is removed; they are merged
when the union's normals still fit in a cone of MERGE_CONE_DEG and their boundaries touch
nowhere else (a pinch would make the union an annulus). Narrowest unions go first; each
round merges disjoint pairs, until none qualifies. Everything stays deterministic: ties break
by chart order.
"""

from __future__ import annotations

import numpy as np

from .charts import cone_axes, cone_degrees
from .topology import CellSkeleton, Chart, Use, VertexRef

# Unions up to this cone fit with few poles. The cone is the only guard of a one-to-one
# projection along the new axis (no outline test); a fold would show in the deviation check.
MERGE_CONE_DEG = 65.0


def _vertices(sk: CellSkeleton, loop: list[Use]) -> set[VertexRef]:
    out = set()
    for use in loop:
        curve = sk.curves[use.key]
        out |= {curve.start.shifted(use.offset), curve.end.shifted(use.offset)}
    return out


def _joined(sk: CellSkeleton, a: list[Use], b: list[Use], key: tuple) -> list[Use] | None:
    """The loop of the union of two disks along the curve `key`, or None if they also touch
    elsewhere (the union would not be a disk)."""
    ia = next(i for i, u in enumerate(a) if u.key == key)
    ib = next(i for i, u in enumerate(b) if u.key == key)
    if a[ia].offset != b[ib].offset:
        return None
    curve = sk.curves[key]
    ends = {curve.start.shifted(a[ia].offset), curve.end.shifted(a[ia].offset)}
    if a[ia].reversed == b[ib].reversed:  # walk b the other way round
        b = [Use(u.kind, u.key, u.offset, not u.reversed) for u in reversed(b)]
        ib = len(b) - 1 - ib
    a = a[ia + 1:] + a[:ia]
    b = b[ib + 1:] + b[:ib]
    if not a or not b or _vertices(sk, a) & _vertices(sk, b) != ends:
        return None
    return a + b


def _union_normals(a: Chart, b: Chart) -> np.ndarray:
    return np.concatenate([a.mesh_normals, b.mesh_normals])


def _cone_lower_bound(a: Chart, b: Chart) -> float:
    """A lower bound (deg) on the cone of the union's normals about any axis: half the angle
    between a's normal farthest from b's axis and b's normal farthest from a's (no cone
    holds two normals with less than half their angle)."""
    na, nb = a.mesh_normals, b.mesh_normals
    far_a = na[int(np.argmin(na @ b.normal))]
    far_b = nb[int(np.argmin(nb @ a.normal))]
    return 0.5 * float(np.degrees(np.arccos(np.clip(far_a @ far_b, -1.0, 1.0))))


def _pair_cones(charts: list[Chart], pairs: list[tuple[int, int]], known: dict,
                cone_limit: float = MERGE_CONE_DEG) -> tuple[list[np.ndarray | None], list[float]]:
    """Axis and cone of each pair's union. A pair that neither side of was merged in the last
    round is the same as before: its answer is kept (keyed by the two charts, held alive
    there, so a new chart cannot take a freed one's id), and its normals are not gathered
    again. Most of the later rounds' pairs are. A pair whose _cone_lower_bound is past
    cone_limit is never merged, whatever its axis: it gets no axis and the bound as its cone,
    without the axis search (the cone found would be larger still; the merges are the same)."""
    todo = []
    for i, j in pairs:
        key = (id(charts[i]), id(charts[j]))
        if key in known:
            continue
        bound = _cone_lower_bound(charts[i], charts[j])
        if bound > cone_limit + 1e-9:  # clear of the limit by more than any rounding of either angle
            known[key] = (charts[i], charts[j], None, bound)
        else:
            todo.append((i, j))
    normals = [_union_normals(charts[i], charts[j]) for i, j in todo]
    for (i, j), nrm, axis in zip(todo, normals, cone_axes(normals, sample=128)):
        cone = cone_degrees(nrm, axis)
        known[(id(charts[i]), id(charts[j]))] = (charts[i], charts[j], axis, cone)
    answers = [known[(id(charts[i]), id(charts[j]))] for i, j in pairs]
    return [a[2] for a in answers], [a[3] for a in answers]


def merge_charts(sk: CellSkeleton, cone_limit: float = MERGE_CONE_DEG) -> None:
    """Merge charts in place (sk.charts), and drop the curves that no face bounds any more."""
    charts = list(sk.charts)
    known: dict[tuple[int, int], tuple[Chart, Chart, np.ndarray | None, float]] = {}  # pair's axis and cone
    while True:
        owners: dict[tuple, list[int]] = {}
        for i, chart in enumerate(charts):
            for use in chart.loop:
                if use.key[1][1] != 0:  # a box face inside the cell
                    owners.setdefault(use.key, []).append(i)
        pairs: dict[tuple[int, int], list[tuple]] = {}
        for key, own in owners.items():
            if len(own) == 2 and own[0] != own[1]:
                pairs.setdefault((min(own), max(own)), []).append(key)
        candidates = sorted((pair, keys[0]) for pair, keys in pairs.items() if len(keys) == 1)
        if not candidates:
            break
        axes, cones = _pair_cones(charts, [pair for pair, _ in candidates], known, cone_limit)
        merged: dict[int, Chart] = {}
        absorbed: set[int] = set()
        for k in sorted(range(len(candidates)), key=lambda k: (cones[k], k)):
            (i, j), key = candidates[k]
            if cones[k] > cone_limit or {i, j} & (set(merged) | absorbed):
                continue
            loop = _joined(sk, charts[i].loop, charts[j].loop, key)
            if loop is None:
                continue
            a, b = charts[i], charts[j]
            merged[i] = Chart(a.box, a.level, loop, axes[k],
                              np.concatenate([a.mesh_vertices, b.mesh_vertices]), _union_normals(a, b))
            absorbed.add(j)
        if not merged:
            break
        charts = [merged.get(i, c) for i, c in enumerate(charts) if i not in absorbed]
    sk.charts = charts
    bounding = {use.key for chart in charts for use in chart.loop}
    bounding |= {use.key for loops in sk.caps.values() for cap in loops for use in cap.loop}
    for key in [k for k in sk.curves if k not in bounding]:
        del sk.curves[key]
    for face, keys in sk.curves_on.items():
        sk.curves_on[face] = [k for k in keys if k in sk.curves]
