"""Build a lattice: the tolerance budget, the fits and their refits, the assembly, the checks.

build_brep spends the tolerance (shares of it for the surfaces and curves), fits the cell,
assembles the lattice and checks it independently, fitting again with smaller shares when
the check finds the fit's estimates too hopeful; build_stl meshes the same spec. Both
return a result (results.py) that knows its own failures and report.
"""

from __future__ import annotations

import sys
import time
import weakref
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from .errors import InputError, ValidationError
from .progress import Progress
from .results import BrepResult, StlResult, step_file
from .spec import DEFAULT_TOLERANCE, LatticeSpec

if TYPE_CHECKING:  # OCC and the B-rep modules load in build_brep: `tpms-cad stl` never needs them
    from OCP.TopoDS import TopoDS_Shape

    from .brep.template import TemplateFit
    from .brep.topology import CellSkeleton


# How the tolerance is spent: each chart surface keeps SURFACE_SHARE of it to its level set,
# each level curve CURVE_SHARE (by the fits' own estimates); an edge's tolerance covers the
# measured gap between its curve and its faces. The independent check then decides: when it
# finds a face farther than DEVIATION_SHARE of the tolerance (the fit's probes missed a peak),
# or the fewest poles bias the volume fraction by more than FIT_FRACTION_ERROR (at loose
# tolerances: docs/brep.md), the shares are cut and the cell is fitted again.
SURFACE_SHARE = 0.4
CURVE_SHARE = 0.2
DEVIATION_SHARE = 0.5  # what the independent check may find, as a share of the tolerance
FIT_FRACTION_ERROR = 5e-4
# The first fit's own estimate of the volume fraction's bias (TemplateFit.volume_bias), times
# this, decides whether it is fitted once more before any B-rep is made: where the checked bias
# passed the gate the estimate had its sign but only part of its size (docs/brep.md has the
# table). A bias the estimate misses is caught by the check
# after the assembly, which has a refit left for it.
BIAS_MARGIN = 2.5
MAX_FITS = 3  # of a cell, the refits included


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
            write_outputs(step=...) to take (on a lattice the two take about as long as each
            other: docs/brep.md). Made so only without threads of OCCT's in this
            process (a mesh or a boolean on several cores may have started them: see
            occtools.occt_threads) and with a second core; else when written.
    Returns:
        BrepResult: the OCC shape, everything measured, failures() (empty when it passed).
    Raises:
        ValidationError: no solid could be built (the message says what may help).
    """
    from .parallel import one_blas_thread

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
    it cuts from it: checking the whole lattice as well was most of the lattice stage
    (docs/fill.md, step 2).

    skeleton: as in build_brep (the fill plan's). Returns (the lattice's OCC shape, the
    cell's BrepResult). The cell's checks cover the charts every cell repeats; the lattice's
    outer caps and the joins between cells are checked only on the cut result. Corner
    fragments are dropped from the lattice as build_brep drops them (not reported: the cut
    decides what is left of the corners)."""
    from .brep.assemble import assemble_lattice
    from .occtools import as_compound
    from .parallel import one_blas_thread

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
        # fall with the shares until the fewest poles rise (docs/brep.md), so the fit goes no looser than the default tolerance, where every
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


def _build_brep(spec: LatticeSpec, keep_fragments: bool, boxes: int | None, progress: Progress,
                skeleton: CellSkeleton | None = None,
                prepare_step: bool = False) -> tuple[BrepResult, CellSkeleton, TemplateFit]:
    from .parallel import Beside

    # imported before the child is forked, so that it starts on its work at once: this process
    # loads the same numpy, scipy and scikit-image modules for the assembly anyway
    from .brep import cells, template

    del cells, template  # loaded now; the child and the assembly import them again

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
            # made in a forked child, its fits on every core, while this process imports OCP
            # (dynamic linking the child need not wait for)
            def beside() -> tuple[CellSkeleton, TemplateFit, dict[str, float]]:
                sk, fit, seconds = _first_fit(spec, boxes, progress, skeleton)
                return _detached(sk), fit, seconds

            pending = Beside(beside, forks=True)
        from .analysis.verify import check_brep
        from .brep.assemble import assemble_lattice, sample_faces
        from .brep.plates import add_plates
        from .occtools import as_compound, may_have_occt_threads, volume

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
            prepared = Beside(lambda shape=shape: step_file(shape, spec))
        t2 = time.perf_counter()
        progress.step("checking validity and deviation")
        # the deviation is measured on the template cell's faces (and a few copies), which the
        # plates' fuse leaves as they are; validity, free edges and volume on the whole body
        try:
            check = check_brep(shape, sk.boundaries, caps=spec.cap_planes,
                               sample=sample_faces(asm), beside=forks_safe, walls=spec.walls_measure)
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

