"""Fill a body with a TPMS lattice: the lattice of whole cells over the body's bounding box,
cut to the body, with an optional solid skin; then the same kind of checks as a lattice gets.

Plan first (plan_fill: every input checked, the cell count and a face estimate from one cell's
skeleton, refused past a stated limit before any B-rep is built), then build_fill: the lattice
B-rep (build_covering_lattice: its cell must pass build_brep's checks), moved to the lattice's origin, cut by
OCCT (implant/cut.py), its floating pieces dropped and reported, and measured: validity,
one solid, free edges, volume, the lattice faces' deviation from the level sets, and the cut
faces' distance from the body's surface.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np
from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeSolid
from OCP.BRepClass3d import BRepClass3d_SolidClassifier
from OCP.BRepLib import BRepLib
from OCP.GeomAbs import GeomAbs_BSplineSurface
from OCP.gp import gp_Pnt
from OCP.TopAbs import TopAbs_IN, TopAbs_ON
from OCP.TopoDS import TopoDS, TopoDS_Shape

from ..analysis.verify import BrepCheck, check_brep, judge, level_set_distance, volume
from ..api import BrepResult, build_covering_lattice
from ..brep.topology import CellSkeleton
from ..errors import InputError, ValidationError
from ..occtools import faces, mesh_faces, shells, solids, triangulation
from ..progress import Progress
from ..spec import MAX_CELLS, LatticeSpec, check_wall, make_spec
from .bodies import Body, Distance, as_brep, missed_lattice, moved
from .edge_ends import PinnedEnds, pin_edge_ends
from .placement import Placement, ranked_placements
from .cut import FUZZY_SHARE, common, cut
from .split_cut import split_boolean

MAX_FILL_FACES = 60_000  # estimated B-rep faces above which a fill is refused (booleans' time, memory)
# Without a skin the body's surface must stay this far (x cell size) inside the lattice's box:
# a cylinder touching the box's side planes (D 4 mm in 2 x 2 cells of 2 mm) left OCCT's
# common with nothing at all. With a skin the lattice only meets the skin's inside (the body
# shrunk by the skin t), so it covers that with t / 2 to spare (see covering_margin).
CUT_MARGIN = 0.02
FILL_FRACTION_ERROR = 0.02  # |lattice volume fraction inside the body - target| a fill may have
SHARE_SAMPLES = 4096  # random points of the body's box that test whether it lies in a pore
MISS_CONFIDENCE = 1e-6  # chance that a body overlapping the lattice by its volume fraction shows no sample in it
RETRIES = 3  # placements tried after a lost lattice: the next best-ranked ones (default origin only)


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
              level: float | None = None, network: str = "sheet", cell_size: float = 1.0,
              tolerance: float | None = None, equation: str | None = None, skin: float = 0.0,
              origin: tuple[float, float, float] | None = None, max_faces: int = MAX_FILL_FACES,
              stl_resolution: int | None = None) -> FillPlan:
    """Check every input and size the covering lattice; refuse what cannot be built well.
    stl_resolution: plan an STL (samples per cell edge) instead of a B-rep."""
    from ..brep.cells import build_skeleton

    lo, hi = body.bounds()
    extent = hi - lo
    if not np.all(extent > 0):
        raise InputError(f"the body {body.name} has no volume (bounding box {extent.round(6).tolist()} mm)", param="body")
    cell = make_spec(type, porosity=porosity, level=level, network=network, cell_size=cell_size,
                     tolerance=tolerance, equation=equation)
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
        from .implicit import check_grid

        check_grid(lo, hi, cell_size / check_resolution(stl_resolution), stl_resolution)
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
    in_lattice = spec.network.inside(spec.surface.field(points - np.asarray(corner), spec.cell_size), spec.level)
    if body.distance is not None:
        inside = body.distance(points) < -skin
        if (inside & in_lattice).any():
            return 0
    else:
        classifier = BRepClass3d_SolidClassifier(region if skin else body.shape)
        if any(_state(classifier, p, 1e-9) == TopAbs_IN for p in points[in_lattice]):
            return 0
        inside = np.array([_state(classifier, p, 1e-9) == TopAbs_IN for p in points[~in_lattice]], bool)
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


@dataclass
class FillResult(BrepResult):
    """A filled body and what was measured about it (spec: the covering lattice)."""

    plan: FillPlan | None = None
    body_volume: float = 0.0
    skin_volume: float = 0.0
    dropped_pieces: list[float] = field(default_factory=list)  # volumes of floating pieces, mm^3
    cut_faces: int = 0
    cut_faces_off: int = 0  # cut faces with a sample farther than the tolerance from the body's surface
    pinned_ends: PinnedEnds | None = None  # the boolean's curve ends moved onto their vertices
    cut_route: str = ""  # "split": only the faces crossing the body's surface were cut; "occt": OCCT's boolean

    @property
    def volume_fraction(self) -> float:
        """Of the body: the solid share inside it (skin included)."""
        return self.check.volume / self.body_volume

    def failures(self) -> list[str]:
        """A lattice's acceptance rules (verify.judge: validity, free edges, deviation, edge
        tolerance), with the volume fraction taken inside the skin's inside (the body without a
        skin) and allowed FILL_FRACTION_ERROR: a finite body's cut moves it a little (0.002 on a
        cylinder D 4 mm), a boolean that lost a piece (14 % in the first trial) a lot. Plus: one
        solid, and every cut face on the body's surface. Not the sliver rule: where the body's
        surface just clips a sheet the cut leaves a face below tolerance^2 (5e-6 mm^2 on the
        diamond tube), which is the body's shape there, not a fault; smallest_face_area reports it."""
        core = self.body_volume - self.skin_volume
        out = judge(self.check, self.spec.tolerance, core, self.spec.volume_fraction, FILL_FRACTION_ERROR,
                    extra_volume=self.skin_volume, slivers=False)
        if self.check.solids > 1:
            out.append(f"{self.check.solids} solids, not one")
        if self.cut_faces_off:
            out.append(f"{self.cut_faces_off} cut face(s) leave the body's surface by more than the tolerance "
                       f"{self.spec.tolerance:.3g} mm")
        return out

    def header_parameters(self) -> dict:
        assert self.plan is not None
        params = self.spec.describe()
        params.update(body=self.plan.body.name, skin=self.plan.skin, lattice_corner=list(self.plan.corner))
        return params

    def product_name(self) -> str:
        assert self.plan is not None
        return f"tpms {self.spec.surface.name} {self.spec.network} in {self.plan.body.name}"

    def report(self) -> dict:
        assert self.plan is not None
        c = self.check
        lattice_volume = c.volume - self.skin_volume
        return {
            "parameters": self.header_parameters(), "body": self.plan.body.name,
            "body_volume_mm3": self.body_volume, "volume_mm3": c.volume,
            "skin_volume_mm3": self.skin_volume, "lattice_volume_mm3": lattice_volume,
            "porosity_in_body": 1.0 - c.volume / self.body_volume,
            "lattice_porosity_in_body": 1.0 - lattice_volume / (self.body_volume - self.skin_volume),
            "faces": c.faces, "faces_by_kind": c.faces_by_kind, "faces_estimate": self.plan.faces_estimate,
            "solids": c.solids, "shells": c.shells, "free_edges": c.free_edges, "valid": c.valid,
            "deviation_max_mm": c.deviation_max, "deviation_rms_mm": c.deviation_rms,
            "deviation_points": c.deviation_points, "cut_faces": self.cut_faces,
            "cut_faces_off_surface": self.cut_faces_off,
            "smallest_face_area_mm2": c.smallest_face_area,
            "max_edge_tolerance_mm": c.max_edge_tolerance, "max_vertex_tolerance_mm": c.max_vertex_tolerance,
            "pinned_curve_ends": self.pinned_ends.ends if self.pinned_ends else 0,
            "unpinned_curve_ends": self.pinned_ends.left if self.pinned_ends else 0,
            "largest_pinned_gap_mm": self.pinned_ends.largest_gap if self.pinned_ends else 0.0,
            "cut_route": self.cut_route,
            "dropped_pieces": len(self.dropped_pieces), "dropped_piece_volume_mm3": sum(self.dropped_pieces),
            "notes": list(c.notes),
            "cells": list(self.spec.cells), "lattice_corner_mm": list(self.plan.corner),
            "seconds": dict(self.stage_seconds), "failures": self.failures(),
        }


def _state(classifier: BRepClass3d_SolidClassifier, point, tol: float):
    """Where point lies against the classifier's solid (TopAbs_IN / ON / OUT)."""
    classifier.Perform(gp_Pnt(*map(float, point)), tol)
    return classifier.State()


def _on_surface(classifiers: list[BRepClass3d_SolidClassifier], points: np.ndarray, tol: float) -> np.ndarray:
    return np.array([any(_state(cls, p, tol) == TopAbs_ON for cls in classifiers) for p in points], bool)


def measure(shape, plan: FillPlan, boundaries: list) -> tuple[BrepCheck, int, int]:
    """The fill's check: BRepCheck, counts, volume; the lattice faces' deviation from the level
    sets; the cut faces' distance from the body's surface (or the skin's inner surface).

    A face is a cut face when its surface is not a B-spline (built-in bodies are planes and
    cylinders) or, on a body with B-spline faces of its own, when most of its samples lie on
    the body's surface."""
    from OCP.BRepAdaptor import BRepAdaptor_Surface

    spec = plan.spec
    L, tol = spec.cell_size, spec.tolerance
    mesh_faces(shape, 0.02 * L, 0.3)  # first: check_brep screens face areas on it
    check = check_brep(shape)
    classifiers = [BRepClass3d_SolidClassifier(b) for b in boundaries]
    lattice_pts, cut_faces, cut_off = [], 0, 0
    body_has_splines = any(BRepAdaptor_Surface(f).GetType() == GeomAbs_BSplineSurface for f in faces(plan.body.shape))
    for face in faces(shape):
        meshed = triangulation(face)
        if meshed is None:
            continue
        nodes = meshed[0]
        spline = BRepAdaptor_Surface(face).GetType() == GeomAbs_BSplineSurface
        if spline and body_has_splines:
            probe = nodes[:: max(1, len(nodes) // 5)]
            spline = _on_surface(classifiers, probe, tol).mean() < 0.5
        if spline:
            lattice_pts.append(nodes)
            continue
        cut_faces += 1
        probe = nodes[:: max(1, len(nodes) // 20)]
        if not _on_surface(classifiers, probe, tol).all():
            cut_off += 1
    if lattice_pts:
        pts = np.concatenate(lattice_pts) - np.array(plan.corner)
        d = level_set_distance(spec.surface, L, spec.network.levels(spec.level), pts)
        check.deviation_max, check.deviation_rms = float(d.max()), float(np.sqrt(np.mean(d * d)))
        check.deviation_points = int(len(pts))
    return check, cut_faces, cut_off


def _material_distance(spec: LatticeSpec, corner) -> Distance:
    """Signed distance (first order, < 0 in the material) to the lattice's level surfaces, the
    lattice's cell corner at `corner`."""
    origin = np.asarray(corner, float)

    def distance(points: np.ndarray) -> np.ndarray:
        local = points - origin
        grad = np.linalg.norm(spec.surface.field_gradient(local, spec.cell_size), axis=1)
        return spec.network.distance(spec.surface.field(local, spec.cell_size), grad, spec.level)

    return distance


def _region_distance(body: Body, skin: float) -> Distance | None:
    """The signed distance of what the lattice is cut to (cut_region), if the body has an exact
    one: a built-in body's inset by t is {d <= -t}, so d + t has its sign everywhere, is exact
    inside it and 1-Lipschitz (outside, near the inset's edges, it is less than the distance),
    which is all split_cut's box test and fuzzy margin need."""
    if body.distance is None:
        return None
    return body.distance if not skin else (lambda p: body.distance(p) + skin)


class LatticePart(NamedTuple):
    """What the first boolean of a fill made."""

    part: TopoDS_Shape  # the lattice the body keeps (no skin), or the pores (a skin)
    volume: float
    share: float  # the lattice's share of the region it fills
    route: str  # "split" (split_cut) or "occt" (OCCT's boolean on the whole lattice)
    volumes: list[float] | None  # of each solid of part, when known
    unclear: str | None  # why the split cut, tried, was not clear


def _lattice_part(placed, region, region_volume: float, fuzzy: float, body: Body, skin: float, spec: LatticeSpec,
                  corner, progress: Progress, split_cut: bool = True) -> LatticePart:
    """The lattice's part in the body, or with a skin the pores.

    No skin: lattice ∩ body (region: the body). A skin: the pores, inset − lattice (region: the
    skin's inset), which the body is hollowed by afterwards (_hollowed); the share is known
    after this first boolean, so a placement that lost the lattice costs one boolean, not two.
    A body with an exact distance is cut by splitting only the faces that cross its surface
    (split_cut); OCCT's boolean when that is not clear, the body has no distance, or not split_cut."""
    what = "cutting the lattice out of the skin's inside" if skin else "cutting the lattice to the body"
    region_distance = _region_distance(body, skin) if split_cut else None
    progress.step(what + (" (OCCT's fuse of the faces that cross its surface)" if region_distance is not None else
                          " (OCCT boolean)"))
    split = None if region_distance is None else split_boolean(
        placed, region, region_distance, _material_distance(spec, corner), pores=bool(skin), fuzzy=fuzzy,
        tolerance=spec.tolerance)
    if split is not None and not isinstance(split, str):
        part, volumes = split
        part_volume, route = sum(volumes), "split"
    else:
        part = cut(region, placed, what, fuzzy) if skin else common(placed, region, what, fuzzy)
        part_volume, volumes, route = volume(part), None, "occt"
    share = 1.0 - part_volume / region_volume if skin else part_volume / region_volume
    return LatticePart(part, part_volume, share, route, volumes, split if isinstance(split, str) else None)


def _hollowed(body: Body, voided_volume: float, pores, region, t: float, fuzzy: float, progress: Progress):
    """body − pores, the pores lying in the skin's inset (region), t inside the body.

    No face of one meets the other, so the result is the body's shells with each pore's shell
    added, reversed, as a void: OCCT's cut gives the same solid, in 8.1 s on the diamond tube
    (3,500 faces) against 0.9 s. The cut is still the route when a pore is not one shell (an
    island of material inside it), the inset comes closer to the body than half the skin, or
    the voids' volume does not add up: voided_volume, the body's less the pores' (both known)."""
    progress.step("hollowing the body by the pores")
    pore_solids = solids(pores)
    if all(len(shells(p)) == 1 for p in pore_solids) and _surfaces_apart(body.shape, region) > 0.5 * t:
        maker = BRepBuilderAPI_MakeSolid()
        for shell in shells(body.shape):
            maker.Add(shell)
        for pore in pore_solids:
            maker.Add(TopoDS.Shell(shells(pore)[0].Reversed()))
        if maker.IsDone():
            solid = maker.Solid()
            # OrientClosedSolid only looks from infinity: a void the wrong way round would add
            # its volume, so the volume must be the body's less the pores' (to 1e-6: the
            # integration of the same faces in another solid differs by 3e-9 on the cylinder)
            if BRepLib.OrientClosedSolid_s(solid) and abs(volume(solid) - voided_volume) <= 1e-6 * voided_volume:
                return solid
    return cut(body.shape, pores, "hollowing the body by the pores", fuzzy)


def _share_holds(cut_part: LatticePart, spec: LatticeSpec) -> bool:
    """Whether the lattice's share of the region it fills is the target's (FILL_FRACTION_ERROR):
    not, when a boolean lost part of the lattice."""
    return abs(cut_part.share - spec.volume_fraction) <= FILL_FRACTION_ERROR and bool(solids(cut_part.part))


def _surfaces_apart(a, b) -> float:
    """The least distance between two solids' surfaces (their shells: one solid inside the
    other is not distance 0 here)."""
    from OCP.BRepExtrema import BRepExtrema_DistShapeShape

    from ..brep.assemble import as_compound

    try:
        dist = BRepExtrema_DistShapeShape(as_compound(shells(a)), as_compound(shells(b)))
        return dist.Value() if dist.IsDone() else 0.0
    except Exception:  # OCCT's Standard_Failure: not measured, so the caller takes the boolean
        return 0.0


def _placement_notes(plan: FillPlan, used: int) -> list[str]:
    """How the default placement was chosen (used: the index of the one cut), for the report;
    nothing when the user placed the lattice."""
    if plan.origin_given or not plan.placements:
        return []
    taken = plan.placements[used]
    note = (f"the lattice's corner at {tuple(round(c, 6) for c in taken.corner)} (ranked {used + 1} of "
            f"{len(plan.placements)}): the smallest sampled angle between its cut and the level surfaces is "
            f"{taken.angle:.1f} degrees")
    if not taken.planes_clear:
        note += "; a face extreme of the cut surface lies near a box plane" + (
            "" if any(p.planes_clear for p in plan.placements) else " (no candidate was clear)")
    centred = next((p for p in plan.placements if p.centred), None)
    if centred is not None and centred is not taken:
        note += f"; centred on the body: {centred.angle:.1f} degrees" + (
            "" if centred.planes_clear else ", near a box plane")
    return [note]


def _placements(plan: FillPlan):
    """(corner, spec) to try: the plan's, then (default origin only) the next RETRIES ranked
    placements with their cell counts."""
    yield plan.corner, plan.spec
    if plan.origin_given:
        return
    for other in plan.placements[1:1 + RETRIES]:
        yield other.corner, replace(plan.spec, cells=other.cells)


def build_fill(plan: FillPlan, progress: Progress | None = None, force: bool = False) -> FillResult:
    """The lattice B-rep, moved and cut to the body (hollowing it with a skin), measured.

    OCCT's booleans sometimes lose the lattice (a cylinder of radius 5.6 mm round a diamond
    lattice of 3 mm cells: an empty common, and an empty cut, whatever the fuzzy value or
    seam), so each result's lattice share is compared with the target first; one off by more
    than FILL_FRACTION_ERROR is tried again with the lattice shifted (default origin only),
    and the shift is reported."""
    progress = progress or Progress.quiet()
    body, t = plan.body, plan.skin
    times: dict[str, float] = {}
    notes: list[str] = []
    t0 = time.perf_counter()
    body_volume = volume(body.shape)
    region = plan.region if plan.region is not None else cut_region(body, t)
    region_volume = volume(region) if t else body_volume
    built: dict[tuple, tuple[TopoDS_Shape, BrepResult]] = {}
    for attempt, (corner, spec) in enumerate(_placements(plan)):
        t1 = time.perf_counter()
        if spec.cells not in built:
            built[spec.cells] = build_covering_lattice(spec, progress=progress, skeleton=plan.skeleton)
        covering, lattice = built[spec.cells]
        failed = lattice.failures()
        if failed and not force:
            raise ValidationError(f"the covering lattice's cell failed its checks ({'; '.join(failed)})")
        times["lattice"] = times.get("lattice", 0.0) + time.perf_counter() - t1
        t1 = time.perf_counter()
        fuzzy = FUZZY_SHARE * spec.tolerance
        cut_part = _lattice_part(moved(covering, corner), region, region_volume, fuzzy, body, t, spec, corner,
                                 progress)
        if cut_part.route == "split" and not _share_holds(cut_part, spec):
            # closed and outward, yet the wrong share: not the split's to trust; OCCT's boolean on this placement
            notes.append(f"the split cut gave a lattice share of {cut_part.share:.4f} (target "
                         f"{spec.volume_fraction:.4f}), so OCCT's boolean cut the whole lattice")
            cut_part = _lattice_part(moved(covering, corner), region, region_volume, fuzzy, body, t, spec, corner,
                                     progress, split_cut=False)
        times["booleans"] = times.get("booleans", 0.0) + time.perf_counter() - t1
        if _share_holds(cut_part, spec):
            break
        notes.append(f"OCCT's boolean gave a lattice share of {cut_part.share:.4f} (target "
                     f"{spec.volume_fraction:.4f}) with the lattice's corner at {tuple(round(c, 6) for c in corner)}")
    else:
        raise ValidationError(f"OCCT's booleans lost the lattice in every placement tried ({'; '.join(notes)}); "
                              + ("another --origin may avoid it, or STL output" if plan.origin_given else
                                 "STL output (-o part.stl) does not use them"))
    if attempt:
        notes[-1] += f"; the lattice was shifted to a corner at {tuple(round(c, 6) for c in corner)}"
    if cut_part.unclear:
        notes.append(f"the split cut was not clear ({cut_part.unclear}), so OCCT's boolean cut the whole lattice")
    part, part_volume, route, part_volumes = cut_part.part, cut_part.volume, cut_part.route, cut_part.volumes
    result = part
    if t:
        t1 = time.perf_counter()
        result = _hollowed(body, body_volume - part_volume, part, region, t, fuzzy, progress)
        times["booleans"] += time.perf_counter() - t1
    boundaries = [body.shape, region] if t else [body.shape]
    skin_volume = body_volume - region_volume if t else 0.0
    pieces = solids(result)
    if not pieces:
        raise ValidationError("OCCT's boolean left no solid while hollowing the body by the pores")
    # the largest piece is kept; a single one needs no volume here (measure() takes it), and
    # on the tube each integral is 2-3 s
    if not t and part_volumes is not None:
        volumes = part_volumes
    else:
        volumes = [volume(p) for p in pieces] if len(pieces) > 1 else [0.0]
    keep = int(np.argmax(volumes))
    dropped = [v for i, v in enumerate(volumes) if i != keep]
    t2 = time.perf_counter()
    progress.step("pinning the cut edges' ends to their vertices")
    shape, pinned = pin_edge_ends(pieces[keep])
    times["pin_ends"] = time.perf_counter() - t2
    t2 = time.perf_counter()
    progress.step("checking validity, deviation and the cut faces")
    placed_plan = replace(plan, spec=spec, corner=corner)
    check, cut_faces, cut_off = measure(shape, placed_plan, boundaries)
    check.notes.extend(_placement_notes(plan, attempt) + notes)
    times["verify"] = time.perf_counter() - t2
    times["total"] = time.perf_counter() - t0
    return FillResult(spec, shape, check, stage_seconds=times, boxes_per_cell=lattice.boxes_per_cell,
                      max_poles=lattice.max_poles, fit_attempts=lattice.fit_attempts, fit_share=lattice.fit_share,
                      plan=placed_plan, body_volume=body_volume, skin_volume=skin_volume,
                      dropped_pieces=dropped, cut_faces=cut_faces, cut_faces_off=cut_off, pinned_ends=pinned,
                      cut_route=route)
