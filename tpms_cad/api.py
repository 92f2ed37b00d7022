"""Python entry points: TPMS unit cells and lattices as build123d solids.

    import tpms_cad
    cell = tpms_cad.unit_cell("diamond", porosity=0.6)           # build123d Solid
    grid = tpms_cad.lattice("gyroid", porosity=0.7, cells=2)     # 2x2x2
    tpms_cad.export_step(grid, "lattice.step")
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np
from OCP.TopoDS import TopoDS_Shape

from .brep.assemble import as_compound, assemble_lattice, fit_template, sample_faces
from .brep.cells import build_skeleton
from .errors import ValidationError
from .progress import Progress
from .spec import LatticeSpec, make_spec
from .verify import BrepCheck, check_brep, judge

if TYPE_CHECKING:
    from build123d import Compound, Solid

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
MAX_FRACTION_ERROR = 1e-3  # the product's gate on |VF - target| (dropped fragments included)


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
        return self.check.volume / self.spec.box_volume

    def failures(self) -> list[str]:
        """What failed the product's own checks (empty when the body is good). The volume
        fraction counts the corner fragments that were dropped (reported on their own), as the
        fit does: at gyroid porosity 0.4 they are 0.0014 of the box, and a cell whose surfaces
        were right failed for having dropped them."""
        s = self.spec
        whole = replace(self.check, volume=self.check.volume + sum(self.dropped_fragments))
        return judge(whole, s.tolerance, s.box_volume, s.volume_fraction, MAX_FRACTION_ERROR)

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
            "seconds": self.stage_seconds, "failures": self.failures(),
        }


def build_brep(spec: LatticeSpec, keep_fragments: bool = False, boxes: int | None = None,
               progress: Progress | None = None) -> BrepResult:
    """Fit, assemble and measure: every chart and curve with the fewest poles that keep its
    share of the tolerance, fitted again with smaller shares (up to three fits) when the
    independent check finds a face beyond DEVIATION_SHARE or a volume-fraction bias."""
    progress = progress or Progress.quiet()
    times: dict[str, float] = {}
    t0 = time.perf_counter()
    progress.step("cutting the cell into boxes, tracing curves")
    sk = build_skeleton(spec, m=boxes)
    times["skeleton"] = time.perf_counter() - t0
    share = 1.0
    for attempt in range(1, 4):
        t1 = time.perf_counter()
        fit = fit_template(sk, share * CURVE_SHARE * spec.tolerance, share * SURFACE_SHARE * spec.tolerance, progress)
        times["fit"] = times.get("fit", 0.0) + time.perf_counter() - t1
        t1 = time.perf_counter()
        asm = assemble_lattice(sk, fit, spec.cells, keep_fragments=keep_fragments, progress=progress)
        if not asm.solids:
            raise ValidationError("no solid was built")
        shape = asm.solids[0] if len(asm.solids) == 1 else as_compound(asm.solids)
        times["assemble"] = times.get("assemble", 0.0) + time.perf_counter() - t1
        t2 = time.perf_counter()
        progress.step("checking validity and deviation")
        check = check_brep(shape,
                           spec.surface, spec.cell_size, sk.levels, box=((0.0, 0.0, 0.0), spec.box_size),
                           sample=sample_faces(asm, spec.cells))
        times["verify"] = times.get("verify", 0.0) + time.perf_counter() - t2
        fit_error = (check.volume + sum(asm.dropped)) / spec.box_volume - spec.volume_fraction
        over = (check.deviation_max or 0.0) / (DEVIATION_SHARE * spec.tolerance)
        if (abs(fit_error) <= FIT_FRACTION_ERROR and over <= 1.0) or attempt == 3:
            break
        # both fall about as the fit error does
        share *= max(0.1, min(0.7 * FIT_FRACTION_ERROR / max(abs(fit_error), 1e-300), 0.8 / max(over, 1e-300)))
    poles = max((int(np.prod(cs.poles)) for cs in fit.surfaces), default=0)
    result = BrepResult(spec, shape, check, asm.dropped, times, sk.m, poles, attempt, share)
    times["total"] = time.perf_counter() - t0
    return result


def _build(type: str | None, cells, **kw) -> Solid | Compound:
    keep = kw.pop("keep_fragments", False)
    force = kw.pop("force", False)
    spec = make_spec(type, cells=cells, **kw)
    result = build_brep(spec, keep_fragments=keep)
    if result.failures() and not force:
        raise ValidationError("; ".join(result.failures()))
    return result.shape


def unit_cell(type: str | None = "gyroid", *, porosity: float | None = None, level: float | None = None,
              network: str = "sheet", cell_size: float = 1.0, tolerance: float | None = None,
              equation: str | None = None, keep_fragments: bool = False, force: bool = False) -> Solid | Compound:
    """One TPMS cell as a closed B-rep solid of B-spline faces and planar caps (mm)."""
    return _build(type, 1, porosity=porosity, level=level, network=network, cell_size=cell_size,
                  tolerance=tolerance, equation=equation, keep_fragments=keep_fragments, force=force)


def lattice(type: str | None = "gyroid", *, cells: int | tuple[int, int, int] = 2, porosity: float | None = None,
            level: float | None = None, network: str = "sheet", cell_size: float = 1.0,
            tolerance: float | None = None, equation: str | None = None, keep_fragments: bool = False,
            force: bool = False) -> Solid | Compound:
    """An N x N x N (or NX x NY x NZ) lattice; the cell's fitted geometry is reused by translation."""
    return _build(type, cells, porosity=porosity, level=level, network=network, cell_size=cell_size,
                  tolerance=tolerance, equation=equation, keep_fragments=keep_fragments, force=force)
