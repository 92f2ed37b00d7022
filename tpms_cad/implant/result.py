"""A filled body and what was measured about it: the fill's own acceptance rules.

measure() checks what build_fill made: validity, counts, volume, the lattice faces' deviation
from the level sets, and the cut faces' distance from the body's surface.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from OCP.BRepClass3d import BRepClass3d_SolidClassifier
from OCP.GeomAbs import GeomAbs_BSplineSurface
from OCP.TopAbs import TopAbs_ON

from ..analysis.verify import BrepCheck, check_brep, judge, level_set_distance
from ..occtools import faces, mesh_faces, triangulation
from ..results import BrepResult, Report
from .edge_ends import PinnedEnds
from .plan import FillPlan, point_state

FILL_FRACTION_ERROR = 0.02  # |lattice volume fraction inside the body - target| a fill may have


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
        skin) and allowed FILL_FRACTION_ERROR: a finite body's cut moves it a little, a boolean
        that lost a piece a lot (docs/fill.md). Plus: one solid, and every cut face on the body's
        surface. Not the sliver rule: where the body's surface just clips a sheet the cut leaves
        a face below tolerance^2, which is the body's shape there, not a fault; smallest_face_area reports it."""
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

    def report(self) -> Report:
        assert self.plan is not None
        c = self.check
        lattice_volume = c.volume - self.skin_volume
        return Report({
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
        })


def _on_surface(classifiers: list[BRepClass3d_SolidClassifier], points: np.ndarray, tol: float) -> np.ndarray:
    return np.array([any(point_state(cls, p, tol) == TopAbs_ON for cls in classifiers) for p in points], bool)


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
        d = level_set_distance(spec.boundaries, pts)
        check.deviation_max, check.deviation_rms = float(d.max()), float(np.sqrt(np.mean(d * d)))
        check.deviation_points = int(len(pts))
    return check, cut_faces, cut_off
