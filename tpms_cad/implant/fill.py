"""Fill a body with a TPMS lattice: the lattice of whole cells over the body's bounding box,
cut to the body, with an optional solid skin; then the same kind of checks as a lattice gets.

Plan first (plan_fill: every input checked, the cell count and a face estimate from one cell's
skeleton, refused past a stated limit before any B-rep is built), then build_fill: the lattice
B-rep (build_brep, which must pass its own checks), moved to the lattice's origin, cut by
OCCT (implant/cut.py), its floating pieces dropped and reported, and measured: validity,
one solid, free edges, volume, the lattice faces' deviation from the level sets, and the cut
faces' distance from the body's surface.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from OCP.BRepClass3d import BRepClass3d_SolidClassifier
from OCP.BRepMesh import BRepMesh_IncrementalMesh
from OCP.GeomAbs import GeomAbs_BSplineSurface
from OCP.gp import gp_Pnt
from OCP.TopAbs import TopAbs_ON

from ..analysis.verify import BrepCheck, check_brep, level_set_distance, volume
from ..api import BrepResult, build_brep
from ..errors import InputError, ValidationError
from ..occtools import faces, solids, triangulation
from ..progress import Progress
from ..spec import LatticeSpec, make_spec
from .bodies import Body, moved
from .cut import FUZZY_SHARE, SKIN_OVERLAP, common, cut, fuse

MAX_FILL_FACES = 60_000  # estimated B-rep faces above which a fill is refused (booleans' time, memory)
# Without a skin the body's surface must stay this far (x cell size) inside the lattice's box:
# a cylinder touching the box's side planes (D 4 mm in 2 x 2 cells of 2 mm) left OCCT's
# common with nothing at all. (With a skin the lattice is cut by the skin's inside, which
# keeps clear of the box by three quarters of the skin.)
CUT_MARGIN = 0.02


@dataclass
class FillPlan:
    """What the inputs resolve to, before any B-rep work."""

    body: Body
    spec: LatticeSpec  # the covering lattice, built at [0, N L] and moved to `corner`
    corner: tuple[float, float, float]  # where the lattice's box starts (a cell corner)
    skin: float
    faces_estimate: int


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
    skin = float(skin)
    if not math.isfinite(skin) or skin < 0:
        raise InputError(f"skin must be 0 (none) or a positive thickness in mm, got {skin!r}", param="skin")
    if skin and skin < 10 * cell.tolerance:
        raise InputError(f"skin must be 0 (none) or at least {10 * cell.tolerance:g} mm (10 x tolerance), "
                         f"got {skin:g}", param="skin")
    if skin and 2 * skin >= min(body.smallest, extent.min()):
        thin = min(body.smallest, extent.min())
        raise InputError(f"skin {skin:g} mm is too thick for the body {body.name}: its thinnest part is "
                         f"{thin:.4g} mm, so the skin must be under {thin / 2:.4g} mm", param="skin")
    first, last = _cell_range(lo, hi, cell_size, origin, margin=0.0 if skin else CUT_MARGIN * cell_size)
    cells = tuple(int(n) for n in last - first)
    spec = make_spec(type, porosity=porosity, level=level, network=network, cell_size=cell_size,
                     tolerance=tolerance, equation=equation, cells=cells)
    if stl_resolution is not None:
        from ..mesh.capped import check_resolution
        from .implicit import check_grid

        check_grid(lo, hi, cell_size / check_resolution(stl_resolution), stl_resolution)
        estimate = 0
    elif body.shape is None:
        raise InputError(f"{body.name} is a triangle mesh: it is filled as STL (-o part.stl); a B-rep "
                         "(STEP) needs a B-rep body", param="body")
    else:
        per_cell = len(build_skeleton(spec).charts) + 6
        estimate = per_cell * math.prod(cells)
    if estimate > max_faces:
        raise InputError(f"filling {body.name} with {spec.cells_label} cells of {cell_size:g} mm needs about "
                         f"{estimate} faces ({per_cell} per cell), more than the limit of {max_faces}: use "
                         "bigger cells, or STL output (-o part.stl)", param="cell_size")
    corner = tuple(float(v) for v in first * cell_size + (0.0 if origin is None else np.asarray(origin, float)))
    return FillPlan(body, spec, corner, skin, estimate)  # type: ignore[arg-type]


def _cell_range(lo: np.ndarray, hi: np.ndarray, cell_size: float, origin, margin: float):
    """First and last cell index per axis of the lattice covering [lo, hi] with `margin` to
    spare. Cell indices count from `origin` (a cell corner); without one the lattice is
    centred on the box (so a body is not flush with a box side just by being N cells wide).
    Returns index arrays; the corner for origin None is first * cell_size."""
    if origin is None:
        n = np.ceil((hi - lo + 2 * margin) / cell_size - 1e-9)
        start = (lo + hi) / 2 - n * cell_size / 2
        return start / cell_size, start / cell_size + n
    o = np.array([float(v) for v in origin])
    if o.shape != (3,) or not np.all(np.isfinite(o)):
        raise InputError(f"origin takes three finite numbers (x y z in mm), got {origin!r}", param="origin")
    first = np.floor((lo - margin - o) / cell_size + 1e-9)
    last = np.ceil((hi + margin - o) / cell_size - 1e-9)
    return first, last


@dataclass
class FillResult(BrepResult):
    """A filled body and what was measured about it (spec: the covering lattice)."""

    plan: FillPlan | None = None
    body_volume: float = 0.0
    skin_volume: float = 0.0
    dropped_pieces: list[float] = field(default_factory=list)  # volumes of floating pieces, mm^3
    cut_faces: int = 0
    cut_faces_off: int = 0  # cut faces with a sample farther than the tolerance from the body's surface
    lattice_report: dict = field(default_factory=dict)

    @property
    def volume_fraction(self) -> float:
        """Of the body: the solid share inside it (skin included)."""
        return self.check.volume / self.body_volume

    def failures(self) -> list[str]:
        c, tol = self.check, self.spec.tolerance
        out = []
        if not c.valid:
            out.append("BRepCheck invalid")
        if c.solids != 1:
            out.append(f"{c.solids} solids, not one")
        if c.free_edges:
            out.append(f"{c.free_edges} free edges")
        if c.volume <= 0:
            out.append("non-positive volume")
        if c.deviation_max is not None and c.deviation_max > tol:
            out.append(f"deviation {c.deviation_max:.3g} mm > tolerance {tol:.3g} mm")
        if self.cut_faces_off:
            out.append(f"{self.cut_faces_off} cut face(s) leave the body's surface by more than the tolerance "
                       f"{tol:.3g} mm")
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
            "dropped_pieces": len(self.dropped_pieces), "dropped_piece_volume_mm3": sum(self.dropped_pieces),
            "cells": list(self.spec.cells), "lattice_corner_mm": list(self.plan.corner),
            "seconds": dict(self.stage_seconds), "failures": self.failures(),
        }


def _on_surface(classifiers: list[BRepClass3d_SolidClassifier], points: np.ndarray, tol: float) -> np.ndarray:
    on = np.zeros(len(points), bool)
    for i, p in enumerate(points):
        for cls in classifiers:
            cls.Perform(gp_Pnt(*map(float, p)), tol)
            if cls.State() == TopAbs_ON:
                on[i] = True
                break
    return on


def measure(shape, plan: FillPlan, boundaries: list) -> tuple[BrepCheck, int, int]:
    """The fill's check: BRepCheck, counts, volume; the lattice faces' deviation from the level
    sets; the cut faces' distance from the body's surface (or the skin's inner surface).

    A face is a cut face when its surface is not a B-spline (built-in bodies are planes and
    cylinders) or, on a body with B-spline faces of its own, when most of its samples lie on
    the body's surface."""
    from OCP.BRepAdaptor import BRepAdaptor_Surface

    spec = plan.spec
    L, tol = spec.cell_size, spec.tolerance
    check = check_brep(shape)
    classifiers = [BRepClass3d_SolidClassifier(b) for b in boundaries]
    BRepMesh_IncrementalMesh(shape, 0.02 * L, False, 0.3, False)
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


def build_fill(plan: FillPlan, progress: Progress | None = None, force: bool = False) -> FillResult:
    """The lattice B-rep, moved and cut to the body (with the skin fused over it), measured."""
    progress = progress or Progress.quiet()
    spec, body, t = plan.spec, plan.body, plan.skin
    times: dict[str, float] = {}
    t0 = time.perf_counter()
    lattice = build_brep(spec, progress=progress)
    failed = lattice.failures()
    if failed and not force:
        raise ValidationError(f"the covering lattice failed its checks ({'; '.join(failed)})")
    times["lattice"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    placed = moved(lattice.occ, plan.corner)
    fuzzy = FUZZY_SHARE * spec.tolerance
    if not t:
        progress.step(f"cutting {spec.cells_label} cells to the body (OCCT boolean)")
        result = common(placed, body.shape, "cutting the lattice to the body", fuzzy)
        skin_volume, boundaries = 0.0, [body.shape]
    else:
        progress.step("the skin: the body less its inward offset")
        inner = body.inset(t)
        skin = cut(body.shape, inner, "making the skin", fuzzy)
        skin_volume = volume(skin)
        progress.step(f"cutting {spec.cells_label} cells to the skin's inside, grown into the skin")
        core = common(placed, body.inset((1.0 - SKIN_OVERLAP) * t), "cutting the lattice to the skin's inside", fuzzy)
        progress.step("fusing the skin")
        result = fuse(core, skin, "fusing the skin", fuzzy)
        boundaries = [body.shape, inner]
    times["booleans"] = time.perf_counter() - t1
    pieces = solids(result)
    if not pieces:
        raise InputError(f"the lattice does not reach into the body {body.name}: nothing is left after the cut "
                         "(a smaller cell size, or move the lattice with origin)", param="body")
    volumes = [volume(p) for p in pieces]
    keep = int(np.argmax(volumes))
    dropped = [v for i, v in enumerate(volumes) if i != keep]
    shape = pieces[keep]
    t2 = time.perf_counter()
    progress.step("checking validity, deviation and the cut faces")
    check, cut_faces, cut_off = measure(shape, plan, boundaries)
    times["verify"] = time.perf_counter() - t2
    times["total"] = time.perf_counter() - t0
    return FillResult(spec, shape, check, stage_seconds=times, boxes_per_cell=lattice.boxes_per_cell,
                      max_poles=lattice.max_poles, fit_attempts=lattice.fit_attempts, fit_share=lattice.fit_share,
                      plan=plan, body_volume=volume(body.shape), skin_volume=skin_volume, dropped_pieces=dropped,
                      cut_faces=cut_faces, cut_faces_off=cut_off, lattice_report=lattice.report())
