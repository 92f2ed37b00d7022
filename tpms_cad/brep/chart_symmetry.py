"""Charts that are images of other charts under a symmetry of the cell: fitted once, mapped.

The built-in types are symmetric under signed permutations of the axes about the cell's corner
(p -> R p, taken mod L): the diamond under 24 of them, P and I-WP under 48, the gyroid's sheet
under 6 (three with F o R = -F, which swap its two level surfaces). Their cut planes are
mirror-symmetric, so such a map carries boxes onto boxes and a chart onto another chart of the
same skeleton. A chart's surface is then the image of the other's: its poles mapped by the
isometry are the exact image, as good a fit of the image chart as a fit of its own (the level
set maps onto itself). So a cell fits only the charts and curves that are no earlier one's
image (docs/brep.md has how many that leaves for each type).

A chart counts as an image only when its loop's corners (the exact roots its curves start at)
are the mapped corners of the other's, one for one, to 1e-9 L, on the mapped level, and its
marching-cubes centre and normal axis are the mapped ones too; a curve, when its roots are the
mapped roots on the mapped face. Charts and curves that the
skeleton's merges or its numerics made unlike their partners are fitted on their own.

A map counts as a symmetry when F o R = +-F at random points to 1e-12 of |F|'s scale (the
test of field/symmetry.py); one with -F only where the network's levels are symmetric (+-c)
and the material's side maps with them (a sheet; not a solid network).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..field.surfaces import TWO_PI, Surface
from ..field.symmetry import agrees
from .fit import HeightSpline, SplineCurve
from .geometry import ChartSurface
from .topology import CellSkeleton, Chart, element

_TEST_POINTS = 48
_MATCH = 1e-9  # of L: how close a mapped corner must land on the image's corner
_BUCKET = 1e-6  # of L: the grid the look-up files mapped centres on (a miss only costs a fit)


@dataclass(frozen=True, eq=False)
class Image:
    """An element that is source's image under p -> R p + t (R a signed permutation, t in L Z^3);
    reversed (curves only): its start is the image of the source's end."""

    source: int | tuple
    R: np.ndarray
    t: np.ndarray
    reversed: bool = False


@lru_cache(maxsize=32)
def axis_symmetries(surface: Surface) -> tuple[tuple[np.ndarray, int], ...]:
    """(R, s) for every signed permutation matrix R but the identity with F(R p) = s F(p):
    those a field declares (field/protocol.py), else those found by testing F."""
    declared = getattr(getattr(surface, "source", None), "symmetries", None)
    if declared is not None:
        out = []
        for R, s in declared:
            R = np.array(R, dtype=float)
            R.flags.writeable = False
            out.append((R, int(s)))
        return tuple(out)
    rng = np.random.default_rng(20261222)
    P = rng.uniform(0.0, TWO_PI, size=(_TEST_POINTS, 3))
    base = surface.value(P[:, 0], P[:, 1], P[:, 2])
    found = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1, -1), repeat=3):
            R = np.zeros((3, 3))
            R[range(3), perm] = signs
            if np.array_equal(R, np.eye(3)):
                continue
            Q = P @ R.T
            mapped = surface.value(Q[:, 0], Q[:, 1], Q[:, 2])
            for s in (1, -1):
                if agrees(s * base, mapped):
                    R.flags.writeable = False  # cached: shared by every caller
                    found.append((R, s))
    return tuple(found)


def _level_map(levels: list[float], s: int) -> list[int] | None:
    """Level index i -> the index of s * levels[i], or None where that is not a level."""
    out = []
    for value in levels:
        hits = [j for j, other in enumerate(levels) if abs(other - s * value) <= 1e-12 * max(1.0, abs(value))]
        if not hits:
            return None
        out.append(hits[0])
    return out


def cell_maps(sk: CellSkeleton) -> list[tuple[np.ndarray, list[int]]]:
    """(R, level index map) of the symmetries that carry this skeleton's boxes onto boxes."""
    n = int(sk.planes[-1])
    planes = set(int(q) for q in sk.planes[:-1])
    if planes != {(n - q) % n for q in planes}:  # mirror-symmetric cut planes only
        return []
    maps = []
    for R, s in axis_symmetries(sk.spec.surface):
        level_map = _level_map(sk.levels, s)
        # the material's side must map too: outward = sign * grad F, and grad F turns with s
        if level_map is not None and all(sk.signs[j] == s * sk.signs[i] for i, j in enumerate(level_map)):
            maps.append((R, level_map))
    return maps


class _Finder:
    """Elements seen so far, filed under where each symmetry maps them: a new element finds the
    earlier ones it may be an image of in one look-up (then checked one for one)."""

    def __init__(self, sk: CellSkeleton, maps: list) -> None:
        self.L, self.maps = sk.spec.cell_size, maps
        self._rotations = np.stack([R for R, _ in maps])
        self._seen: dict[tuple, list[tuple]] = {}

    def _cells(self, centres: np.ndarray) -> np.ndarray:
        """Centres (..., 3) as look-up buckets, wrapped per L: a centre at -1e-18 is at 0, not at L."""
        return np.round(centres / (_BUCKET * self.L)).astype(np.int64) % int(round(1.0 / _BUCKET))

    def candidates(self, level: int, points: np.ndarray) -> list[tuple]:
        return self._seen.get((level, len(points), *self._cells(points.mean(axis=0))), [])

    def add(self, source, level: int, points: np.ndarray) -> None:
        """File an element under where each map takes it (all maps' images in one product)."""
        cells = self._cells(self._rotations @ points.mean(axis=0))
        for (R, level_map), cell in zip(self.maps, cells):
            self._seen.setdefault((level_map[level], len(points), *cell), []).append((source, R))


def _whole_cells(mapped: np.ndarray, target: np.ndarray, L: float) -> np.ndarray:
    """The t in L Z^3 that takes mapped points nearest to target points (their centres)."""
    return L * np.round((target.mean(axis=0) - mapped.mean(axis=0)) / L)


def _translation(mapped: np.ndarray, target: np.ndarray, L: float) -> np.ndarray | None:
    """t in L Z^3 with mapped + t = target point for point (to _MATCH L), or None."""
    t = _whole_cells(mapped, target, L)
    if np.max(np.abs(mapped + t - target)) > _MATCH * L:
        return None
    return t


def curve_images(sk: CellSkeleton, maps: list) -> dict[tuple, Image]:
    """Curve key -> the earlier curve it is the image of. A level curve on a box face is fixed by
    its two roots (each root ends one curve per face and level) and its face: the ends must map
    onto the ends, and the source's face onto the image's (_same_face)."""
    if not maps:
        return {}
    L = sk.spec.cell_size
    finder = _Finder(sk, maps)
    images: dict[tuple, Image] = {}
    boxes = {curve.face: _face_box(sk, curve.face) for curve in sk.curves.values()}
    for key, curve in sk.curves.items():
        ends = curve.points[[0, -1]]
        if np.linalg.norm(ends[1] - ends[0]) <= _BUCKET * L:
            continue  # a closed curve: its ends do not fix it
        for source, R in finder.candidates(curve.level, ends):
            other = sk.curves[source].points
            for reverse in (False, True):  # t takes the ends' centre onto the ends' centre
                mapped = other[[-1, 0] if reverse else [0, -1]] @ R.T
                t = _translation(mapped, ends, L)
                if t is not None and _same_face(boxes[sk.curves[source].face], boxes[curve.face], R, t, L):
                    images[key] = Image(source, R, t, reverse)
                    break
            if key in images:
                break
        else:
            finder.add(key, curve.level, ends)
    return images


def _face_box(sk: CellSkeleton, face: tuple) -> np.ndarray:
    """A template face's rectangle as its (min, max) corners (2, 3)."""
    axis, q, pb, pc = face
    b, c = (a for a in range(3) if a != axis)
    box = np.empty((2, 3))
    box[:, axis] = sk.node(q)
    box[:, b] = sk.node(pb), sk.node(pb + 1)
    box[:, c] = sk.node(pc), sk.node(pc + 1)
    return box


def _same_face(source_box: np.ndarray, box: np.ndarray, R: np.ndarray, t: np.ndarray, L: float) -> bool:
    """Whether the source curve's face (its _face_box) maps onto the curve's face, to _MATCH L:
    two faces of one plane that share an edge may each hold an arc between the same two roots
    on it. A joined curve (join.py) is filed under one face of its run: a run filed under
    another face than its image's is fitted, not mapped."""
    mapped = source_box @ R.T + t
    mapped = np.stack([mapped.min(axis=0), mapped.max(axis=0)])
    return bool(np.max(np.abs(mapped - box)) <= _MATCH * L)


def mapped_curve(fitted: SplineCurve, image: Image, curve) -> SplineCurve:
    """The source's fitted curve carried onto `curve` (a skeleton Curve): its ends pinned to the
    curve's roots and its poles into the face plane, as fit_level_curve leaves its own."""
    poles = fitted.poles @ image.R.T + image.t
    knots = fitted.knots.copy()
    if image.reversed:
        poles, knots = poles[::-1].copy(), (knots[0] + knots[-1]) - knots[::-1]
    axis = curve.face[0]
    poles[:, axis] = curve.points[0, axis]
    poles[0], poles[-1] = curve.points[0], curve.points[-1]
    return SplineCurve(knots, poles)


def _corners(sk: CellSkeleton, chart: Chart) -> np.ndarray:
    """Where the loop's curves start (template coordinates, cell offsets applied)."""
    L = sk.spec.cell_size
    out = []
    for use in chart.loop:
        points = element(sk, use).points
        out.append((points[-1] if use.reversed else points[0]) + np.array(use.offset) * L)
    return np.array(out)


def chart_images(sk: CellSkeleton, maps: list) -> dict[int, Image]:
    """Chart index -> the earlier chart it is the image of: its loop's corners (the roots its
    curves start at) are the source's, mapped, one for one, on the mapped level; and, as a check
    that the corners fix the chart, its marching-cubes centre is the mapped one (to 1e-3 L) and
    its normal axis the mapped one (within 60 degrees)."""
    if not maps:
        return {}
    L = sk.spec.cell_size
    finder = _Finder(sk, maps)
    images: dict[int, Image] = {}
    all_corners = [_corners(sk, chart) for chart in sk.charts]
    for index, chart in enumerate(sk.charts):
        corners = all_corners[index]
        if len(corners) < 3:
            continue
        for source, R in finder.candidates(chart.level, corners):
            other = sk.charts[source]
            t = _matched(all_corners[source] @ R.T, corners, L)
            if (t is not None
                    and np.linalg.norm(R @ other.mesh_vertices.mean(axis=0) + t - chart.mesh_vertices.mean(axis=0)) <= 1e-3 * L
                    and float((R @ other.normal) @ chart.normal) > 0.5):
                images[index] = Image(source, R, t)
                break
        else:
            finder.add(index, chart.level, corners)
    return images


def _matched(mapped: np.ndarray, target: np.ndarray, L: float) -> np.ndarray | None:
    """The translation t in L Z^3 with mapped + t = target as point sets (to _MATCH L), or None."""
    t = _whole_cells(mapped, target, L)
    d = np.linalg.norm((mapped + t)[:, None, :] - target[None, :, :], axis=2)
    nearest = d.argmin(axis=1)
    if d[np.arange(len(mapped)), nearest].max() > _MATCH * L or len(set(nearest.tolist())) != len(target):
        return None
    return t


def mapped_surface(cs: ChartSurface, image: Image) -> ChartSurface:
    """The image of a chart's surface under p -> R p + t: the frame mapped, kept right-handed
    (a reflection swaps u and v, and the height coefficients with them)."""
    R, t = image.R, image.t
    e1, e2, w = R @ cs.e1, R @ cs.e2, R @ cs.w
    height = cs.height
    if np.linalg.det(R) < 0:
        e1, e2 = e2, e1
        height = HeightSpline(height.vknots.copy(), height.uknots.copy(), height.coef.T.copy())
    else:
        height = HeightSpline(height.uknots.copy(), height.vknots.copy(), height.coef.copy())
    return ChartSurface(height, R @ cs.origin + t, e1, e2, w, cs.error, cs.bias)


def mapped_pcurves(sk: CellSkeleton, curves: dict[tuple, SplineCurve], image: Image, index: int,
                   found: list[tuple[SplineCurve, float]]) -> list[tuple[SplineCurve, float]] | None:
    """The pcurves of chart `index` as the source chart's (`found`, in its loop's order), or
    None where a curve of its loop is not the image of one of the source's to 1e-9 L, pole for
    pole (then they are fitted). A pcurve's (u, v) are the same at a point and at its image
    (u and v swapped by a reflection, as in mapped_surface); its gap grows by the poles' gap."""
    L = sk.spec.cell_size
    R, t = image.R, image.t
    source = sk.charts[image.source]
    swap = np.linalg.det(R) < 0
    mine = [curves[use.key].poles + np.array(use.offset) * L for use in sk.charts[index].loop]
    theirs = [(curves[use.key].poles + np.array(use.offset) * L) @ R.T + t for use in source.loop]
    mine_knots = [curves[use.key].knots for use in sk.charts[index].loop]
    theirs_knots = [curves[use.key].knots for use in source.loop]
    out = []
    for poles, own_knots in zip(mine, mine_knots):
        hit = None
        for k, other in enumerate(theirs):
            if len(other) != len(poles):
                continue
            for reverse in (False, True):
                gap = float(np.max(np.linalg.norm((other[::-1] if reverse else other) - poles, axis=1)))
                if gap <= _MATCH * L and _same_knots(own_knots, theirs_knots[k], reverse):
                    hit = (k, reverse, gap)
                    break
            if hit:
                break
        if hit is None:
            return None
        k, reverse, gap = hit
        pcurve, distance = found[k]
        uv, knots = pcurve.poles[:, ::-1] if swap else pcurve.poles, pcurve.knots
        if reverse:
            uv, knots = uv[::-1], (knots[0] + knots[-1]) - knots[::-1]
        out.append((SplineCurve(knots.copy(), uv.copy()), distance + gap))
    return out


def _same_knots(mine: np.ndarray, theirs: np.ndarray, reverse: bool) -> bool:
    """Whether two curves are parametrized alike (a reversed one on the mirrored knots), so
    that a pcurve on the one's knots runs with the other too."""
    if reverse:
        theirs = (theirs[0] + theirs[-1]) - theirs[::-1]
    return len(mine) == len(theirs) and bool(np.max(np.abs(mine - theirs)) <= 1e-9 * (abs(theirs[-1] - theirs[0]) + 1e-300))
