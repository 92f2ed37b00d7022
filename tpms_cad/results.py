"""What a build hands back: the body or mesh and everything measured about it.

Every result answers the same questions (the Result protocol): what it was built from (spec),
what failed its own checks (failures) and what was measured (report, a dict that prints as a
person reads it); a B-rep's also what its STEP header records (header_parameters,
product_name). The lattice's results are here, the fill's beside its code (implant/result.py:
FillResult, a BrepResult; implant/implicit.py: FillMesh). The builders (build.py, implant/)
make them; outputs.py writes them; the CLI prints them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Protocol

from .spec import LatticeSpec

if TYPE_CHECKING:  # OCC loads with a B-rep: `tpms-cad stl` never needs it
    import trimesh
    from build123d import Compound, Solid
    from OCP.TopoDS import TopoDS_Shape

    from .analysis.verify import BrepCheck
    from .parallel import Beside

MAX_FRACTION_ERROR = 1e-3  # the product's gate on |VF - target| (dropped fragments included)
MAX_FUSE_VOLUME_ERROR = 1e-5  # |V(lattice + plates) / (V(lattice) + V(plates)) - 1| after the fuse


class Report(dict):
    """A result's measurements: a dict (JSON, comparisons) that prints as indented lines."""

    def __str__(self) -> str:
        return "\n".join(_lines(self, 0))


def _lines(value, depth: int) -> list[str]:
    pad = "  " * depth
    out = []
    for key, item in value.items():
        if isinstance(item, dict) and item:
            out.append(f"{pad}{key}:")
            out.extend(_lines(item, depth + 1))
        else:
            out.append(f"{pad}{key}: {_plain(item)}")
    return out


def _plain(value) -> str:
    """A value as a person reads it: numbers to 6 significant digits, lists inline."""
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, (list, tuple)):
        joint = "; " if any(isinstance(v, str) for v in value) else ", "  # notes hold commas
        return "[" + joint.join(_plain(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{}"
    return "none" if value is None else str(value)


class Result(Protocol):
    """What every build result answers (BrepResult, StlResult, implant's FillResult and FillMesh)."""

    spec: LatticeSpec

    def failures(self) -> list[str]:
        """What failed the product's own checks; empty when the result is good."""
        ...

    def report(self) -> Report:
        """Everything measured, failures included."""
        ...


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
        Imported here: build123d is slow to import, and a command that only writes files never
        needs it."""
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
        fit does: at low porosity they are large enough that a cell whose surfaces were right
        failed for having dropped them (docs/brep.md)."""
        from .analysis.verify import judge, wall_failures

        s = self.spec
        whole = replace(self.check, volume=self.check.volume + sum(self.dropped_fragments))
        failed = judge(whole, s.tolerance, s.box_volume, s.volume_fraction, MAX_FRACTION_ERROR,
                       extra_volume=s.plates_volume)
        failed += wall_failures(self.check, s)
        if self.fuse_volume_error is not None and abs(self.fuse_volume_error) > MAX_FUSE_VOLUME_ERROR:
            failed.append(f"fusing the plates changed the volume by {self.fuse_volume_error:+.2e} "
                          f"(allowed ±{MAX_FUSE_VOLUME_ERROR:g})")
        return failed

    def header_parameters(self) -> dict:
        """What the STEP header records (tpms-cad check reads it back)."""
        return header_parameters(self.spec)

    def product_name(self) -> str:
        return product_name(self.spec)

    def discard_prepared_step(self) -> None:
        """Stop making the STEP file beside (it is not going to be written)."""
        if self.prepared_step is not None:
            self.prepared_step.cancel()
            self.prepared_step = None

    def report(self) -> Report:
        c = self.check
        return Report({
            "parameters": self.spec.describe(),
            "faces": c.faces, "faces_by_kind": c.faces_by_kind,
            "solids": c.solids, "shells": c.shells, "free_edges": c.free_edges, "valid": c.valid,
            "volume_mm3": c.volume, "volume_fraction": self.volume_fraction,
            "volume_fraction_target": self.spec.volume_fraction,
            "deviation_max_mm": c.deviation_max, "deviation_rms_mm": c.deviation_rms,
            "deviation_max_over_cell": None if c.deviation_max is None else c.deviation_max / self.spec.cell_size,
            "deviation_points": c.deviation_points,
            **({} if c.wall_min is None else {"wall_min_mm": c.wall_min, "wall_max_mm": c.wall_max}),
            "smallest_face_area_mm2": c.smallest_face_area,
            "max_edge_tolerance_mm": c.max_edge_tolerance, "max_vertex_tolerance_mm": c.max_vertex_tolerance,
            "dropped_fragments": len(self.dropped_fragments),
            "dropped_fragment_volume_mm3": sum(self.dropped_fragments),
            "boxes_per_cell": self.boxes_per_cell, "max_poles": self.max_poles,
            "fit_attempts": self.fit_attempts, "fit_share": self.fit_share,
            **({} if self.fuse_volume_error is None else {"fuse_volume_error": self.fuse_volume_error}),
            "seconds": dict(self.stage_seconds), "failures": self.failures(),
        })


def product_name(spec: LatticeSpec) -> str:
    """The STEP product's name: the type (a user field's own name) and the network and cells."""
    kind = spec.surface.label if spec.surface.name == "field" else spec.surface.name
    return f"tpms {kind} {spec.network} {spec.cells_label}"


def header_parameters(spec: LatticeSpec) -> dict:
    return spec.describe()


def step_file(shape: TopoDS_Shape, spec: LatticeSpec) -> tuple[bytes, float]:
    """The STEP file of a body that passes its checks, and the seconds it took to make."""
    from .io.step import step_bytes

    t0 = time.perf_counter()
    data = step_bytes(shape, header_parameters(spec), product_name(spec))
    return data, time.perf_counter() - t0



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

    def report(self) -> Report:
        out = Report({"spec": self.spec.describe(), "notes": list(self.notes), "quality_before": self.quality_before})
        if self.quality_after is not None:
            out["quality_after"] = self.quality_after
        volume = float(self.mesh.volume)
        out.update(triangles=len(self.mesh.faces), watertight=bool(self.mesh.is_watertight),
                   winding_consistent=bool(self.mesh.is_winding_consistent), bodies=self.bodies,
                   volume=volume, target_volume=self.target_volume, volume_error=volume / self.target_volume - 1.0,
                   seconds=self.seconds)
        return out

