"""The use cases the command line and the study share: build, judge, write.

    import tpms_cad
    cell = tpms_cad.unit_cell("diamond", porosity=0.6)           # build123d Solid
    grid = tpms_cad.lattice("gyroid", porosity=0.7, cells=2)     # 2x2x2
    tpms_cad.export_step(grid, "lattice.step")

build_brep and build_stl return a result that knows its own failures and report;
write_outputs writes a result's files all together or none. The CLI parses, calls these, prints.
"""

from __future__ import annotations

import importlib
import json
import os
import sys
import time
import weakref
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from .errors import InputError, ValidationError
from .progress import Progress
from .spec import DEFAULT_TOLERANCE, LatticeSpec, make_spec

if TYPE_CHECKING:  # OCC and the B-rep modules load in build_brep: `tpms-cad stl` never needs them
    import trimesh
    from build123d import Compound, Solid
    from OCP.TopoDS import TopoDS_Shape

    from .analysis.verify import BrepCheck
    from .brep.pool import Beside
    from .brep.template import TemplateFit
    from .brep.topology import CellSkeleton

# How the tolerance is spent: each chart surface keeps SURFACE_SHARE of it to its level set,
# each level curve CURVE_SHARE (by the fits' own estimates); an edge's tolerance covers the
# measured gap between its curve and its faces. The independent check then decides: when it
# finds a face farther than DEVIATION_SHARE of the tolerance (the fit's probes missed a peak),
# or the fewest poles bias the volume fraction by more than FIT_FRACTION_ERROR (4x4 patches at
# 1e-2 L), the shares are cut and the cell is fitted again.
SURFACE_SHARE = 0.4
CURVE_SHARE = 0.2
DEVIATION_SHARE = 0.5  # what the independent check may find, as a share of the tolerance
FIT_FRACTION_ERROR = 5e-4
# The first fit's own estimate of the volume fraction's bias (TemplateFit.volume_bias), times
# this, decides whether it is fitted once more before any B-rep is made: where the checked bias
# passed the gate (the G and D 0.7 cells at 1e-2 and 3e-3 L) it was 2.1-2.9x the estimate, of
# the same sign (docs/brep.md has the table). A bias the estimate misses is caught by the check
# after the assembly, which has a refit left for it.
BIAS_MARGIN = 2.5
MAX_FITS = 3  # of a cell, the refits included
MAX_FRACTION_ERROR = 1e-3  # the product's gate on |VF - target| (dropped fragments included)
MAX_FUSE_VOLUME_ERROR = 1e-5  # |V(lattice + plates) / (V(lattice) + V(plates)) - 1| after the fuse


@dataclass
class BrepResult:
    """The body and everything measured about it."""

    spec: LatticeSpec
    occ: TopoDS_Shape  # the solid, or a compound of solids (with kept fragments)
    check: BrepCheck
    dropped_fragments: list[float] = field(default_factory=list)
    stage_seconds: dict[str, float] = field(default_factory=dict)
    boxes_per_cell: int = 0
    max_poles: int = 0  # the most poles any chart surface needed
    fit_attempts: int = 1  # fits of the cell (more when the check cut the shares; times add up)
    fit_share: float = 1.0  # the share multiplier the result was fitted with
    fuse_volume_error: float | None = None  # with plates: V(fused) / (V(lattice) + V(plates)) - 1
    # the STEP file (bytes, seconds) being made in a forked child while the checks ran
    # (build_brep(prepare_step=True))
    prepared_step: Beside[tuple[bytes, float]] | None = field(default=None, repr=False, compare=False)

    @property
    def shape(self) -> Solid | Compound:
        """The body as a build123d Solid (or Compound of solids), to keep modelling with.
        Imported here: build123d adds ~2 s to a command that only writes files."""
        from build123d import Compound, Solid

        if self.check.solids == 1:
            return Solid(self.occ)
        return Compound(self.occ)

    @property
    def volume_fraction(self) -> float:
        """Of the lattice: the plates' volume is taken off first."""
        return (self.check.volume - self.spec.plates_volume) / self.spec.box_volume

    def failures(self) -> list[str]:
        """What failed the product's own checks (empty when the body is good). The volume
        fraction counts the corner fragments that were dropped (reported on their own), as the
        fit does: at gyroid porosity 0.4 they are 0.0014 of the box, and a cell whose surfaces
        were right failed for having dropped them."""
        from .analysis.verify import judge

        s = self.spec
        whole = replace(self.check, volume=self.check.volume + sum(self.dropped_fragments))
        failed = judge(whole, s.tolerance, s.box_volume, s.volume_fraction, MAX_FRACTION_ERROR,
                       extra_volume=s.plates_volume)
        if self.fuse_volume_error is not None and abs(self.fuse_volume_error) > MAX_FUSE_VOLUME_ERROR:
            failed.append(f"fusing the plates changed the volume by {self.fuse_volume_error:+.2e} "
                          f"(allowed ±{MAX_FUSE_VOLUME_ERROR:g})")
        return failed

    def header_parameters(self) -> dict:
        """What the STEP header records (tpms-cad check reads it back)."""
        return _header_parameters(self.spec)

    def product_name(self) -> str:
        return _product_name(self.spec)

    def discard_prepared_step(self) -> None:
        """Stop making the STEP file beside (it is not going to be written)."""
        if self.prepared_step is not None:
            self.prepared_step.cancel()
            self.prepared_step = None

    def report(self) -> dict:
        c = self.check
        return {
            "parameters": self.spec.describe(),
            "faces": c.faces, "faces_by_kind": c.faces_by_kind,
            "solids": c.solids, "shells": c.shells, "free_edges": c.free_edges, "valid": c.valid,
            "volume_mm3": c.volume, "volume_fraction": self.volume_fraction,
            "volume_fraction_target": self.spec.volume_fraction,
            "deviation_max_mm": c.deviation_max, "deviation_rms_mm": c.deviation_rms,
            "deviation_max_over_cell": None if c.deviation_max is None else c.deviation_max / self.spec.cell_size,
            "deviation_points": c.deviation_points,
            "smallest_face_area_mm2": c.smallest_face_area,
            "max_edge_tolerance_mm": c.max_edge_tolerance, "max_vertex_tolerance_mm": c.max_vertex_tolerance,
            "dropped_fragments": len(self.dropped_fragments),
            "dropped_fragment_volume_mm3": sum(self.dropped_fragments),
            "boxes_per_cell": self.boxes_per_cell, "max_poles": self.max_poles,
            "fit_attempts": self.fit_attempts, "fit_share": self.fit_share,
            **({} if self.fuse_volume_error is None else {"fuse_volume_error": self.fuse_volume_error}),
            "seconds": dict(self.stage_seconds), "failures": self.failures(),
        }


def build_brep(spec: LatticeSpec, keep_fragments: bool = False, boxes: int | None = None,
               progress: Progress | None = None, skeleton: CellSkeleton | None = None,
               prepare_step: bool = False) -> BrepResult:
    """Fit, assemble and measure: every chart and curve with the fewest poles that keep its
    share of the tolerance, fitted again with smaller shares (up to three fits) when the
    independent check finds a face beyond DEVIATION_SHARE or a volume-fraction bias.

    Args:
        spec: what to build (make_spec).
        keep_fragments: keep the small corner pieces a periodic cut leaves as extra solids
            (dropped and reported otherwise).
        boxes: cut each cell into boxes x boxes x boxes instead of the type's own planes.
        skeleton: the cell's skeleton already built for this spec (it may differ only in its
            cell counts: a fill plans with one), so it is not built again.
        prepare_step: make the STEP file in a forked child while the checks run, for
            write_outputs(step=...) to take (a 2x2x2 diamond's checks took 1.5 s and its STEP
            text 1.6 s, one after the other). Made so only without threads of OCCT's in this
            process (a mesh or a boolean on several cores may have started them: see
            occtools.occt_threads) and with a second core; else when written.
    Returns:
        BrepResult: the OCC shape, everything measured, failures() (empty when it passed).
    Raises:
        ValidationError: no solid could be built (the message says what may help).
    """
    from .brep.pool import one_blas_thread

    if spec.plates and keep_fragments:
        raise InputError("plates and keep_fragments do not go together: the plates fuse the lattice "
                         "into one solid, and kept corner fragments would be extra solids",
                         param="keep_fragments")
    with one_blas_thread():
        return _build_brep(spec, keep_fragments, boxes, progress or Progress.quiet(), skeleton, prepare_step)[0]


def build_covering_lattice(spec: LatticeSpec, progress: Progress | None = None,
                           skeleton: CellSkeleton | None = None) -> tuple[TopoDS_Shape, BrepResult]:
    """A fill's lattice, and the measure of its cell: fitted and checked as one cell (build_brep
    on 1x1x1: validity, free edges, volume fraction, deviation, refits), then laid out over
    spec.cells without those checks on the whole, because the fill checks the whole of what
    it cuts from it. On the 6x6x3 gyroid cylinder the lattice's own whole checks (BRepCheck,
    volume and edge tolerances of 10,600 faces) took 17 s of 28.

    skeleton: as in build_brep (the fill plan's). Returns (the lattice's OCC shape, the
    cell's BrepResult). The cell's checks cover the charts every cell repeats; the lattice's
    outer caps and the joins between cells are checked only on the cut result. Corner
    fragments are dropped from the lattice as build_brep drops them (not reported: the cut
    decides what is left of the corners)."""
    from .brep.assemble import as_compound, assemble_lattice
    from .brep.pool import one_blas_thread

    if spec.plates:
        raise InputError("a covering lattice has no plates", param="plates")
    progress = progress or Progress.quiet()
    with one_blas_thread():
        cell, sk, fit = _build_brep(replace(spec, cells=(1, 1, 1)), False, None, progress, skeleton)
        t0 = time.perf_counter()
        asm = assemble_lattice(replace(sk, spec=spec), fit, spec.cells, progress=progress)
    if not asm.solids:
        raise ValidationError("no solid was built")
    cell.stage_seconds["assemble"] += time.perf_counter() - t0
    cell.stage_seconds["total"] += time.perf_counter() - t0
    return (asm.solids[0] if len(asm.solids) == 1 else as_compound(asm.solids)), cell


def _detached(sk: CellSkeleton) -> CellSkeleton:
    """The skeleton without its spec, to be sent from a forked child: a spec of the user's own
    equation holds a generated function that does not pickle (the parent puts its own back)."""
    sk.spec = None  # type: ignore[assignment]
    return sk


def _first_fit(spec: LatticeSpec, boxes: int | None, progress: Progress,
               skeleton: CellSkeleton | None = None) -> tuple[CellSkeleton, TemplateFit, dict[str, float]]:
    """The skeleton (unless given) and its fit at the full shares of the tolerance, or at
    smaller ones where its own estimate of the volume fraction's bias is past the gate (see
    BIAS_MARGIN), with the seconds of each: numpy and scipy only, so it can run beside the
    import of OCP."""
    from .brep.cells import build_skeleton

    t0 = time.perf_counter()
    sk = skeleton or build_skeleton(spec, m=boxes)
    t1 = time.perf_counter()
    fit = _fit_at(sk, spec, 1.0, progress)
    predicted = BIAS_MARGIN * fit.volume_bias / spec.cell_size ** 3
    if abs(predicted) > FIT_FRACTION_ERROR:
        # a loose tolerance whose fewest poles bias the volume fraction past the gate, fitted
        # again before the assembly and checks that a refit after them costs. That bias does not
        # fall with the shares until the fewest poles rise (the diamond cell at 1e-2 L: the same
        # at 0.36 of them), so the fit goes no looser than the default tolerance, where every
        # cell of the grid keeps the gate at its first fit.
        share = min(_cut_share(1.0, predicted), DEFAULT_TOLERANCE * spec.cell_size / spec.tolerance)
        fit = _fit_at(sk, spec, share, progress)
        fit.fits = 2
    return sk, fit, {"skeleton": t1 - t0, "fit": time.perf_counter() - t1}


def _fit_at(sk: CellSkeleton, spec: LatticeSpec, share: float, progress: Progress) -> TemplateFit:
    """The cell's fit keeping `share` of each of the tolerance's shares."""
    from .brep.template import fit_template

    fit = fit_template(sk, share * CURVE_SHARE * spec.tolerance, share * SURFACE_SHARE * spec.tolerance, progress)
    fit.share = share
    return fit


def _cut_share(share: float, fraction_error: float, over: float = 0.0) -> float:
    """The shares for the next fit, after a volume-fraction error or a deviation `over` times
    the check's share: both fall about as the fits' own error does."""
    return share * max(0.1, min(0.7 * FIT_FRACTION_ERROR / max(abs(fraction_error), 1e-300), 0.8 / max(over, 1e-300)))


def _product_name(spec: LatticeSpec) -> str:
    return f"tpms {spec.surface.name} {spec.network} {spec.cells_label}"


def _header_parameters(spec: LatticeSpec) -> dict:
    return spec.describe()


def _step_file(shape: TopoDS_Shape, spec: LatticeSpec) -> tuple[bytes, float]:
    """The STEP file of a body that passes its checks, and the seconds it took to make."""
    from .io.step import step_bytes

    t0 = time.perf_counter()
    data = step_bytes(shape, _header_parameters(spec), _product_name(spec))
    return data, time.perf_counter() - t0


def _build_brep(spec: LatticeSpec, keep_fragments: bool, boxes: int | None, progress: Progress,
                skeleton: CellSkeleton | None = None,
                prepare_step: bool = False) -> tuple[BrepResult, CellSkeleton, TemplateFit]:
    from .brep.pool import Beside

    # imported before the child is forked, so that it starts on its work at once: this process
    # loads the same numpy, scipy and scikit-image modules for the assembly anyway
    for module in ("cells", "template"):
        importlib.import_module(f"{__package__}.brep.{module}")

    t0 = time.perf_counter()
    progress.step("cutting the cell into boxes, tracing curves")
    if skeleton is not None and (boxes is not None or replace(skeleton.spec, cells=spec.cells) != spec):
        skeleton = None
    if skeleton is not None:
        skeleton = replace(skeleton, spec=spec)  # the cell is the same: only assemble reads the counts
    pending = None
    try:
        if "OCP" not in sys.modules:
            # a command's first build: the skeleton and its first fit (no OCC in either) are
            # made in a forked child, its fits on every core, while this process imports OCP,
            # about a second of dynamic linking
            def beside() -> tuple[CellSkeleton, TemplateFit, dict[str, float]]:
                sk, fit, seconds = _first_fit(spec, boxes, progress, skeleton)
                return _detached(sk), fit, seconds

            pending = Beside(beside, forks=True)
        from .analysis.verify import check_brep, volume
        from .brep.assemble import as_compound, assemble_lattice, sample_faces
        from .brep.plates import add_plates
        from .occtools import may_have_occt_threads

        if pending is not None:
            sk, fit, times = pending.result()
            sk.spec = spec
        else:
            sk, fit, times = _first_fit(spec, boxes, progress, skeleton)
    finally:
        if pending is not None:
            pending.cancel()
    share, first = fit.share, fit.fits
    for attempt in range(first, MAX_FITS + 1):
        if attempt > first:
            t1 = time.perf_counter()
            fit = _fit_at(sk, spec, share, progress)
            fit.fits = attempt
            times["fit"] += time.perf_counter() - t1
        t1 = time.perf_counter()
        asm = assemble_lattice(sk, fit, spec.cells, keep_fragments=keep_fragments, progress=progress)
        if not asm.solids:
            raise ValidationError("no solid was built")
        shape = asm.solids[0] if len(asm.solids) == 1 else as_compound(asm.solids)
        times["assemble"] = times.get("assemble", 0.0) + time.perf_counter() - t1
        fuse_error = None
        if spec.plates:
            t1 = time.perf_counter()
            progress.step("fusing the plates")
            lattice_volume = volume(shape)
            shape = add_plates(shape, spec.box_size, spec.plates)
            times["plates"] = times.get("plates", 0.0) + time.perf_counter() - t1
        # the file, made on the other core while this one checks (kept only if the checks pass);
        # not after OCCT may have started its thread pool here (a mesh or a boolean on several
        # cores before this build): see occtools.occt_threads. The check's deviation is measured
        # in a forked child too, so this process meshes nothing and a refit may still fork.
        prepared = None
        forks_safe = not may_have_occt_threads()
        if prepare_step and forks_safe:
            prepared = Beside(lambda shape=shape: _step_file(shape, spec))
        t2 = time.perf_counter()
        progress.step("checking validity and deviation")
        # the deviation is measured on the template cell's faces (and a few copies), which the
        # plates' fuse leaves as they are; validity, free edges and volume on the whole body
        try:
            check = check_brep(shape, spec.surface, spec.cell_size, sk.levels, caps=spec.cap_planes,
                               sample=sample_faces(asm, spec.cells), beside=forks_safe)
        except BaseException:
            if prepared is not None:
                prepared.cancel()
            raise
        times["verify"] = times.get("verify", 0.0) + time.perf_counter() - t2
        if spec.plates:
            fuse_error = check.volume / (lattice_volume + spec.plates_volume) - 1.0
        fit_error = (check.volume - spec.plates_volume + sum(asm.dropped)) / spec.box_volume - spec.volume_fraction
        over = (check.deviation_max or 0.0) / (DEVIATION_SHARE * spec.tolerance)
        if (abs(fit_error) <= FIT_FRACTION_ERROR and over <= 1.0) or attempt == MAX_FITS:
            break
        if prepared is not None:
            prepared.cancel()
        share = _cut_share(share, fit_error, over)
    poles = max((int(np.prod(cs.poles)) for cs in fit.surfaces), default=0)
    result = BrepResult(spec, shape, check, asm.dropped, times, sk.m, poles, attempt, share, fuse_error, prepared)
    if prepared is not None:  # a result dropped unwritten stops its child
        weakref.finalize(result, prepared.cancel)
    times["total"] = time.perf_counter() - t0
    return result, sk, fit


def _build(type: str | None, cells, **kw) -> Solid | Compound:
    keep = kw.pop("keep_fragments", False)
    force = kw.pop("force", False)
    spec = make_spec(type, cells=cells, **kw)
    result = build_brep(spec, keep_fragments=keep)
    failed = result.failures()
    if failed and not force:
        raise ValidationError("; ".join(failed))
    return result.shape


def unit_cell(type: str | None = "gyroid", *, porosity: float | None = None, level: float | None = None,
              network: str = "sheet", cell_size: float = 1.0, tolerance: float | None = None,
              equation: str | None = None, keep_fragments: bool = False, force: bool = False) -> Solid | Compound:
    """One TPMS cell as a closed B-rep solid of B-spline faces and planar caps (mm).

    Args: as make_spec (type, porosity or level, network, cell_size, tolerance, equation);
        keep_fragments as build_brep; force: return a body that failed its checks.
    Returns:
        build123d Solid (a Compound when fragments are kept).
    Raises:
        InputError: bad input. ValidationError: the body failed its checks and force is False.
    """
    return _build(type, 1, porosity=porosity, level=level, network=network, cell_size=cell_size,
                  tolerance=tolerance, equation=equation, keep_fragments=keep_fragments, force=force)


def lattice(type: str | None = "gyroid", *, cells: int | tuple[int, int, int] = 2, porosity: float | None = None,
            level: float | None = None, network: str = "sheet", cell_size: float = 1.0,
            tolerance: float | None = None, equation: str | None = None, keep_fragments: bool = False,
            force: bool = False, plates: float = 0.0) -> Solid | Compound:
    """An N x N x N (or NX x NY x NZ) lattice; the cell's fitted geometry is reused by translation.

    Args: cells, then as unit_cell; plates: thickness in mm of solid plates fused on the bottom
        (z < 0) and top (z > NZ L) faces, the chapter's compression set-up (0: none).
    Returns:
        build123d Solid (a Compound when fragments are kept).
    Raises:
        InputError: bad input. ValidationError: the body failed its checks and force is False.
    """
    return _build(type, cells, porosity=porosity, level=level, network=network, cell_size=cell_size,
                  tolerance=tolerance, equation=equation, keep_fragments=keep_fragments, force=force,
                  plates=plates)


def fill(body, type: str | None = "gyroid", *, porosity: float | None = None, level: float | None = None,
         network: str = "sheet", cell_size: float = 1.0, tolerance: float | None = None,
         equation: str | None = None, skin: float = 0.0, origin: tuple[float, float, float] | None = None,
         force: bool = False) -> Solid:
    """A body filled with a TPMS lattice: lattice of whole cells over the body's bounding box,
    cut to the body (OCCT booleans), with a solid skin of thickness `skin` inside its surface.

    Args:
        body: a build123d Solid (or any OCC solid), a STEP path, a small STL path (up to
            2000 triangles, no skin), or a built-in body (tpms_cad.implant.bodies.box /
            cylinder / tube).
        type ... equation: the lattice, as make_spec; cell_size in mm.
        skin: wall thickness in mm inside the body's surface (0: the lattice is open at the cut).
        origin: where a cell corner sits (default: the lattice is centred on the body's box).
        force: return a body that failed its checks.
    Returns:
        build123d Solid.
    Raises:
        InputError: bad input (the message names it). ValidationError: the result failed its
        checks and force is False.
    """
    from build123d import Solid

    from .implant.bodies import from_any
    from .implant.fill import build_fill, plan_fill

    plan = plan_fill(from_any(body), type, porosity=porosity, level=level, network=network, cell_size=cell_size,
                     tolerance=tolerance, equation=equation, skin=skin, origin=origin)
    result = build_fill(plan, force=force)
    failed = result.failures()
    if failed and not force:
        raise ValidationError("; ".join(failed))
    return Solid(result.occ)


def printable_failures(mesh: trimesh.Trimesh) -> list[str]:
    """What a printable mesh must be and this one is not (empty when it is good)."""
    failed = [name for name, ok in (("watertight", mesh.is_watertight),
                                    ("winding_consistent", mesh.is_winding_consistent)) if not ok]
    if mesh.volume <= 0:
        failed.append("positive volume")
    return failed


@dataclass
class StlResult:
    """A capped triangle mesh of the lattice and what was measured about it."""

    spec: LatticeSpec
    mesh: trimesh.Trimesh
    notes: list[str]
    quality_before: dict
    quality_after: dict | None  # after optimize (pymeshlab), else None
    bodies: int
    seconds: float

    @property
    def target_volume(self) -> float:
        return self.spec.volume_fraction * self.spec.box_volume

    def failures(self) -> list[str]:
        return printable_failures(self.mesh)

    def report(self) -> dict:
        out = {"spec": self.spec.describe(), "notes": list(self.notes), "quality_before": self.quality_before}
        if self.quality_after is not None:
            out["quality_after"] = self.quality_after
        volume = float(self.mesh.volume)
        out.update(triangles=len(self.mesh.faces), watertight=bool(self.mesh.is_watertight),
                   winding_consistent=bool(self.mesh.is_winding_consistent), bodies=self.bodies,
                   volume=volume, target_volume=self.target_volume, volume_error=volume / self.target_volume - 1.0,
                   seconds=self.seconds)
        return out


def build_stl(spec: LatticeSpec, resolution: int = 48, optimize: bool = False, keep_fragments: bool = False,
              progress: Progress | None = None) -> StlResult:
    """The capped, watertight triangle mesh of spec's lattice (marching cubes on `resolution`
    samples per cell, vertices projected onto the level surfaces), measured.

    Args:
        spec: what to mesh (make_spec).
        resolution: samples per cell edge, 8 to 400.
        optimize: also repair and remesh isotropically with pymeshlab (edge 1.2 voxels, within
            spec.tolerance of the input).
        keep_fragments: keep the small corner pieces a periodic cut leaves (dropped and noted
            otherwise).
    Returns:
        StlResult; its failures() say whether it is printable (watertight, consistent winding,
        positive volume).
    Raises:
        InputError: resolution out of range.
    """
    from .mesh.capped import capped_mesh, check_resolution
    from .mesh.optimize import optimize_mesh, triangle_quality

    check_resolution(resolution)
    if spec.plates:
        raise InputError("plates are fused onto the B-rep (build_brep, STEP output); an STL has none",
                         param="plates")
    progress = progress or Progress.quiet()
    t0 = time.perf_counter()
    result = capped_mesh(spec, resolution, keep_fragments=keep_fragments, progress=progress)
    mesh = result.mesh
    before, after = triangle_quality(mesh).as_dict(), None
    if optimize:
        progress.step("repair and isotropic remeshing (pymeshlab)")
        mesh = optimize_mesh(mesh, edge_length=1.2 * spec.cell_size / resolution, max_deviation=spec.tolerance)
        after = triangle_quality(mesh).as_dict()
    bodies = len(mesh.split(only_watertight=False))
    return StlResult(spec, mesh, list(result.notes), before, after, bodies, time.perf_counter() - t0)


def describe_title(spec: LatticeSpec) -> str:
    """One line naming the structure, for previews."""
    return (f"{spec.network} {spec.surface.name}, porosity {spec.porosity:.2f}, "
            f"{spec.cells_label} cells of {spec.cell_size:g} mm")


def write_outputs(result: BrepResult | StlResult, *, step: str | os.PathLike | None = None,
                  stl: str | os.PathLike | None = None, ascii: bool = False,
                  preview: str | os.PathLike | None = None, preview_title: str | None = None,
                  preview_px: int = 800, mesh: str | os.PathLike | None = None, report: str | os.PathLike | None = None,
                  force: bool = False, progress: Progress | None = None) -> dict:
    """Write a result's files, all of them or none (each atomically, renamed together at the end).

    Args:
        result: from build_brep (writes step=) or build_stl (writes stl=, ascii=).
        preview: a shaded PNG render; preview_title defaults to describe_title(spec).
        mesh: with a B-rep, also tet-mesh the written STEP with gmsh (.inp, .msh, .vtu).
        report: the measurements as JSON.
        force: write a result that failed its own checks (a STEP is flagged in its header),
            and mesh past the memory estimate.
    Returns:
        The result's report with the paths written (and, for a B-rep, the STEP size and time).
    Raises:
        ValidationError: the result failed its checks and force is False; nothing is written.
        InputError: an output that does not fit the result (stl= for a B-rep, step= for a mesh).
    """
    try:
        return _write_outputs(result, step=step, stl=stl, ascii=ascii, preview=preview, preview_title=preview_title,
                              preview_px=preview_px, mesh=mesh, report=report, force=force, progress=progress)
    finally:
        if isinstance(result, BrepResult):
            result.discard_prepared_step()  # written by then, or not going to be


def _write_outputs(result: BrepResult | StlResult, *, step: str | os.PathLike | None = None,
                   stl: str | os.PathLike | None = None, ascii: bool = False,
                   preview: str | os.PathLike | None = None, preview_title: str | None = None,
                   preview_px: int = 800, mesh: str | os.PathLike | None = None,
                   report: str | os.PathLike | None = None, force: bool = False,
                   progress: Progress | None = None) -> dict:
    from .io.files import atomic_output, check_outputs, staged_outputs, staged_path

    progress = progress or Progress.quiet()
    check_outputs(step=step, stl=stl, preview=preview, mesh=mesh, report=report)
    is_brep = isinstance(result, BrepResult)
    if (stl if is_brep else step) is not None:
        raise InputError(f"a {'B-rep' if is_brep else 'mesh'} is written as {'STEP' if is_brep else 'STL'}, "
                         f"not as {'STL' if is_brep else 'STEP'}")
    if mesh is not None and (not is_brep or step is None):
        raise InputError("a tet mesh is made from a written STEP: give a B-rep (build_brep) and step=")
    spec = result.spec
    out = result.report()
    failed = result.failures()
    if failed and not force:
        if is_brep:
            raise ValidationError(f"the B-rep failed its checks ({'; '.join(failed)}); nothing written "
                                  "(--force writes it, flagged)")
        raise ValidationError(f"mesh failed its checks ({', '.join(failed)}); nothing written (--force writes it)")
    title = describe_title(spec) if preview_title is None else preview_title
    with staged_outputs():  # every output appears together or not at all
        if is_brep and step is not None:
            _write_step(result, step, failed, out)
        if not is_brep and stl is not None:
            from .io.stl import write_stl

            write_stl(result.mesh, str(stl), ascii=ascii)
            out["output"] = str(stl)
        if preview is not None:
            progress.step(f"rendering {preview}")
            from .io.preview import render_png, shape_mesh  # here: trimesh costs a STEP-only command 0.3 s

            if is_brep:

                render_png(shape_mesh(result.occ, 0.01 * spec.cell_size * max(spec.cells)), str(preview),
                           title=title, size_px=preview_px)
            else:
                render_png(result.mesh, str(preview), title=title, size_px=preview_px)
            out["preview"] = str(preview)
        if mesh is not None:
            from .mesh.tets import tet_mesh

            out["mesh"] = tet_mesh(staged_path(step), mesh, cell_size=spec.cell_size, memory_force=force,
                                   progress=progress).as_dict()
        if report is not None:
            with atomic_output(report, "w") as fh:
                json.dump(out, fh, indent=2)
    if failed and not is_brep:
        out["flagged"] = failed
    return out


def _write_step(result: BrepResult, path: str | os.PathLike, failed: list[str], out: dict) -> None:
    """The B-rep as STEP with the design in its header (and FLAGGED: what failed, if forced);
    the file made beside the checks if there is one (build_brep(prepare_step=True)).
    seconds: step_write is this process's part (the wait for the file made beside, or making
    it, and writing it), step_beside the forked child's making of it."""
    from .io.step import step_bytes, write_step_bytes

    t0 = time.perf_counter()
    if failed:  # the header says what failed: the file made beside does not
        result.discard_prepared_step()
        params = result.header_parameters()
        params["FLAGGED"] = "; ".join(failed)
        data = step_bytes(result.occ, params, name=result.product_name())
    elif result.prepared_step is not None:
        prepared, result.prepared_step = result.prepared_step, None
        data, out["seconds"]["step_beside"] = prepared.result()
    else:
        data, _ = _step_file(result.occ, result.spec)
    write_step_bytes(data, path)
    out["seconds"]["step_write"] = time.perf_counter() - t0
    out["step_bytes"] = len(data)
    out["output"] = str(path)
