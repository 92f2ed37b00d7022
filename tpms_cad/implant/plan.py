"""Plan a fill before any B-rep work: every input checked, the covering lattice sized, a face
estimate from one cell's skeleton, refused past a stated limit, and the lattice placed.

A body that would sit in a pore (no lattice material inside it) is refused here too, by
sampling, without OCCT's booleans.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from OCP.BRepClass3d import BRepClass3d_SolidClassifier
from OCP.gp import gp_Pnt
from OCP.TopAbs import TopAbs_IN
from OCP.TopoDS import TopoDS_Shape

from ..brep.topology import CellSkeleton
from ..errors import InputError
from ..spec import MAX_CELLS, LatticeSpec, check_wall, make_spec
from .bodies import Body, as_brep, missed_lattice
from .placement import Placement, ranked_placements

MAX_FILL_FACES = 60_000  # estimated B-rep faces above which a fill is refused (booleans' time, memory)
# Without a skin the body's surface must stay this far (x cell size) inside the lattice's box:
# OCCT's common of a body touching the box's side planes can come back empty (docs/fill.md).
# With a skin the lattice only meets the skin's inside (the body shrunk by the skin t), so it
# covers that with t / 2 to spare (see covering_margin).
CUT_MARGIN = 0.02
SHARE_SAMPLES = 4096  # random points of the body's box that test whether it lies in a pore
MISS_CONFIDENCE = 1e-6  # chance that a body overlapping the lattice by its volume fraction shows no sample in it


@dataclass
class FillPlan:
    """What the inputs resolve to, before any B-rep work."""

    body: Body
    spec: LatticeSpec  # the covering lattice, built at [0, N L] and moved to `corner`
    corner: tuple[float, float, float]  # where the lattice's box starts (a cell corner)
    skin: float
    faces_estimate: int
    origin_given: bool = False  # the user placed the lattice (no shifted retries)
    region: TopoDS_Shape | None = None  # what the lattice is cut to (the body, or the skin's inside)
    placements: tuple[Placement, ...] = ()  # the default placement's candidates, best (the plan's corner) first
    skeleton: CellSkeleton | None = None  # the cell's, built for the face estimate: the lattice reuses it


def plan_fill(body: Body, type: str | None = "gyroid", *, porosity: float | None = None,
              level: float | None = None, network: str = "sheet", cell_size: float | None = None,
              tolerance: float | None = None, equation: str | None = None, field=None, skin: float = 0.0,
              origin: tuple[float, float, float] | None = None, max_faces: int = MAX_FILL_FACES,
              stl_resolution: int | None = None, memory_force: bool = False) -> FillPlan:
    """Check every input and size the covering lattice; refuse what cannot be built well.
    stl_resolution: plan an STL (samples per cell edge) instead of a B-rep. A fill whose
    memory estimate (budget) exceeds what is available is refused unless memory_force."""
    from ..brep.cells import build_skeleton
    from ..budget import brep_memory, check_memory, fill_stl_memory

    lo, hi = body.bounds()
    extent = hi - lo
    if not np.all(extent > 0):
        raise InputError(f"the body {body.name} has no volume (bounding box {extent.round(6).tolist()} mm)", param="body")
    cell = make_spec(type, porosity=porosity, level=level, network=network, cell_size=cell_size,
                     tolerance=tolerance, equation=equation, field=field)
    cell_size = cell.cell_size
    if cell_size > extent.min():
        raise InputError(f"cell_size {cell_size:g} mm is larger than the body {body.name} (its smallest extent "
                         f"is {extent.min():.4g} mm): a cell size up to {extent.min():.4g} mm", param="cell_size")
    thinnest = min(body.smallest, extent.min())  # a STEP body's walls are not measured: its box is
    skin = check_wall("skin", skin, cell.tolerance, thinnest / 2 - 10 * cell.tolerance,
                      f"half the thinnest part of the body {body.name}, {thinnest:.4g} mm, less 10 x tolerance")
    if isinstance(max_faces, bool) or not isinstance(max_faces, int) or max_faces < 1:
        raise InputError(f"max_faces must be a whole number of at least 1, got {max_faces!r}", param="max_faces")
    corner, cells = lattice_box(lo, hi, cell_size, origin, covering_margin(skin, cell_size))
    if stl_resolution is not None:  # the cell count is the B-rep's business; the grid is the mesh's
        from ..mesh.capped import check_resolution
        from .implicit import check_grid, grid_axes

        h = cell_size / check_resolution(stl_resolution)
        check_grid(lo, hi, h, stl_resolution)
        samples = math.prod(len(a) for a in grid_axes(lo, hi, h))
        check_memory(fill_stl_memory(cell, stl_resolution, samples, float(np.prod(extent / cell_size))),
                     f"an STL fill of {body.name} at resolution {stl_resolution}", memory_force)
        return FillPlan(body, cell, corner, skin, 0, origin is not None)
    if skin and body.inset is None:
        raise InputError(f"{body.name} is a triangle mesh: a skin on it is made in STL output (-o part.stl); "
                         "OCCT cannot offset a faceted body for a STEP skin" if body.mesh is not None else
                         f"{body.name} has no inward offset for a skin", param="skin")
    if max(cells) > MAX_CELLS:
        raise InputError(f"filling {body.name} with cells of {cell_size:g} mm takes {'x'.join(map(str, cells))} "
                         f"cells, more than {MAX_CELLS} along an axis: bigger cells, or STL output (-o part.stl)",
                         param="cell_size")
    spec = replace(cell, cells=cells)  # the level is solved once (cells are checked above)
    # the covering lattice's build is the peak; the booleans work on its boundary cells and the body's faces
    check_memory(brep_memory(spec), f"a fill of {body.name} with {spec.cells_label} cells of {cell_size:g} mm",
                 memory_force)
    skeleton = build_skeleton(spec)
    per_cell = len(skeleton.charts) + 6
    estimate = per_cell * math.prod(cells)
    if estimate > max_faces:
        raise InputError(f"filling {body.name} with {spec.cells_label} cells of {cell_size:g} mm needs about "
                         f"{estimate} faces ({per_cell} per cell), more than the limit of {max_faces}: use "
                         "bigger cells, or STL output (-o part.stl)", param="cell_size")
    body = as_brep(body)
    region = cut_region(body, skin)
    ranked: list[Placement] = []
    if origin is None:  # the default: the placement whose cut meets the level surfaces widest
        margin = covering_margin(skin, cell_size)
        slack = np.array(cells) * cell_size - (extent + 2 * margin)
        ranked = ranked_placements(spec, corner, slack, region, skeleton.planes[:-1] / skeleton.planes[-1],
                                   lambda c: lattice_box(lo, hi, cell_size, np.array(c), margin))
        # a placement that needs more cells only within the limits the plan was refused by
        ranked = [p for p in ranked if p.cells == cells or
                  (max(p.cells) <= MAX_CELLS and per_cell * math.prod(p.cells) <= max_faces)]
        corner, cells = ranked[0].corner, ranked[0].cells
        spec = replace(spec, cells=cells)
        estimate = per_cell * math.prod(cells)
    inside = points_inside_missing_lattice(body, spec, corner, skin, region)
    if inside:
        raise missed_lattice(body.name, skin, f"none of {inside} sample points")
    return FillPlan(body, spec, corner, skin, estimate, origin is not None, region, tuple(ranked), skeleton)


def points_inside_missing_lattice(body: Body, spec: LatticeSpec, corner, skin: float = 0.0,
                                  region: TopoDS_Shape | None = None, n: int = SHARE_SAMPLES) -> int:
    """0 unless the body (with a skin: the skin's inside, region, where the lattice goes) seems
    to sit in a pore; then how many of n seeded random points of the body's box lie inside it
    (all outside the lattice's material). OCCT's booleans play no part. A skin's inside that
    missed would make an implant of skin alone.

    The lattice's points are classified first, and one inside the body settles it (a normal
    body costs a few classifications); only when none is do the others get counted, and the
    body is said to miss the lattice only when enough of them (MISS_CONFIDENCE) lie inside it
    that a body overlapping the lattice by its volume fraction would have shown one."""
    if skin and region is None:
        region = cut_region(body, skin)
    lo, hi = body.bounds()
    points = lo + np.random.default_rng(0).random((n, 3)) * (hi - lo)
    in_lattice = spec.network.inside(spec.field.value(points - np.asarray(corner)), spec.level)
    if body.distance is not None:
        inside = body.distance(points) < -skin
        if (inside & in_lattice).any():
            return 0
    else:
        classifier = BRepClass3d_SolidClassifier(region if skin else body.shape)
        if any(point_state(classifier, p, 1e-9) == TopAbs_IN for p in points[in_lattice]):
            return 0
        inside = np.array([point_state(classifier, p, 1e-9) == TopAbs_IN for p in points[~in_lattice]], bool)
    needed = math.log(MISS_CONFIDENCE) / math.log(1.0 - spec.volume_fraction)
    return int(inside.sum()) if inside.sum() >= needed else 0


def cut_region(body: Body, skin: float) -> TopoDS_Shape:
    """What the lattice is cut to: the body, or with a skin the skin's inside."""
    return body.inset(skin) if skin else body.shape


def covering_margin(skin: float, cell_size: float) -> float:
    """How far the lattice's box reaches past the body's box: CUT_MARGIN without a skin; with
    one, -skin / 2 (the skin's inside, t within the body, is covered with t / 2 to spare), so
    the lattice's caps stay clear of the inside's faces."""
    return -skin / 2 if skin else CUT_MARGIN * cell_size


def lattice_box(lo: np.ndarray, hi: np.ndarray, cell_size: float, origin, margin: float
                ) -> tuple[tuple[float, float, float], tuple[int, int, int]]:
    """The lattice's corner and cell counts covering [lo, hi] with `margin` to spare. Cells
    start at `origin` (a cell corner; taken modulo the cell size, so a far-away origin loses
    no precision); without one the lattice is centred on the box (so a body is not flush with
    a box side just by being N cells wide)."""
    if origin is None:
        n = np.ceil((hi - lo + 2 * margin) / cell_size - 1e-9).astype(int)
        corner = (lo + hi) / 2 - n * cell_size / 2
    else:
        o = _point("origin", origin)
        o = lo + np.mod(o - lo, cell_size)  # the same lattice: a cell corner within one cell of lo
        first = np.floor((lo - margin - o) / cell_size + 1e-9)
        last = np.ceil((hi + margin - o) / cell_size - 1e-9)
        n = np.rint(last - first).astype(int)
        corner = o + first * cell_size
    return tuple(float(v) for v in corner), tuple(int(v) for v in np.maximum(n, 1))  # type: ignore[return-value]


def _point(name: str, value) -> np.ndarray:
    try:
        values = [float(v) for v in value]
    except (TypeError, ValueError):
        values = []
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise InputError(f"{name} takes three finite numbers (x y z in mm), got {value!r}", param=name)
    return np.array(values)


def point_state(classifier: BRepClass3d_SolidClassifier, point, tol: float):
    """Where point lies against the classifier's solid (TopAbs_IN / ON / OUT)."""
    classifier.Perform(gp_Pnt(*map(float, point)), tol)
    return classifier.State()
