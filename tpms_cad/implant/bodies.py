"""The bodies a lattice fills: built-in box, cylinder and tube, or a solid read from STEP.

Every body comes with its inward offset (the inside of a skin of thickness t) and, for the
built-in ones, an exact membership test, which the tests use for their independent volume
estimates. Built-in bodies sit with their bounding box's minimum corner at the origin, axis z.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Callable

import numpy as np
from OCP.BRepAlgoAPI import BRepAlgoAPI_Cut
from OCP.BRepBuilderAPI import BRepBuilderAPI_Transform
from OCP.BRepOffset import BRepOffset_Skin
from OCP.BRepOffsetAPI import BRepOffsetAPI_MakeOffsetShape
from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox, BRepPrimAPI_MakeCylinder
from OCP.GeomAbs import GeomAbs_Intersection
from OCP.gp import gp_Ax2, gp_Dir, gp_Pnt, gp_Trsf, gp_Vec
from OCP.TopoDS import TopoDS_Shape

from ..errors import InputError, ValidationError
from ..occtools import solids

Inside = Callable[[np.ndarray], np.ndarray]  # points (n, 3) -> bool (n,)


@dataclass
class Body:
    """A closed solid to fill, and how to make its inward offset."""

    name: str  # as said in messages and reports: "cylinder D 10 x H 5 mm"
    shape: TopoDS_Shape
    inset: Callable[[float], TopoDS_Shape]  # t -> the body shrunk by t (the inside of a skin)
    inside: Inside | None = None  # exact membership (built-in bodies), for independent checks
    smallest: float = math.inf  # the body's thinnest dimension (wall, height, diameter), mm


def _positive(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v) or v <= 0:
        raise InputError(f"{name} must be a positive length in mm, got {value!r}", param=name)
    return v


def _cylinder(radius: float, height: float, z0: float = 0.0, centre: float = 0.0) -> TopoDS_Shape:
    return BRepPrimAPI_MakeCylinder(gp_Ax2(gp_Pnt(centre, centre, z0), gp_Dir(0, 0, 1)), radius, height).Shape()


def box(x: float, y: float, z: float) -> Body:
    x, y, z = (_positive(n, v) for n, v in (("box x", x), ("box y", y), ("box z", z)))

    def inset(t: float) -> TopoDS_Shape:
        return BRepPrimAPI_MakeBox(gp_Pnt(t, t, t), gp_Pnt(x - t, y - t, z - t)).Shape()

    def inside(p: np.ndarray) -> np.ndarray:
        return np.all((p >= 0) & (p <= (x, y, z)), axis=1)

    return Body(f"box {x:g} x {y:g} x {z:g} mm", BRepPrimAPI_MakeBox(gp_Pnt(0, 0, 0), gp_Pnt(x, y, z)).Shape(),
                inset, inside, min(x, y, z))


def cylinder(diameter: float, height: float) -> Body:
    d, h = _positive("cylinder diameter", diameter), _positive("cylinder height", height)
    r = d / 2

    def inset(t: float) -> TopoDS_Shape:
        return _cylinder(r - t, h - 2 * t, t, r)

    def inside(p: np.ndarray) -> np.ndarray:
        return ((p[:, 0] - r) ** 2 + (p[:, 1] - r) ** 2 <= r * r) & (p[:, 2] >= 0) & (p[:, 2] <= h)

    return Body(f"cylinder D {d:g} x H {h:g} mm", _cylinder(r, h, 0.0, r), inset, inside, min(d, h))


def tube(outer: float, inner: float, height: float) -> Body:
    """A tube along z (a spinal cage's shape): outer and inner diameter, height."""
    do, di, h = (_positive(n, v) for n, v in (("tube outer diameter", outer), ("tube inner diameter", inner),
                                               ("tube height", height)))
    if di >= do:
        raise InputError(f"the tube's inner diameter ({di:g} mm) must be smaller than its outer ({do:g} mm)",
                         param="tube")
    ro, ri = do / 2, di / 2

    def ring(r_out: float, r_in: float, z0: float, hh: float) -> TopoDS_Shape:
        cut = BRepAlgoAPI_Cut(_cylinder(r_out, hh, z0, ro), _cylinder(r_in, hh + 2.0, z0 - 1.0, ro))
        return cut.Shape()

    def inset(t: float) -> TopoDS_Shape:
        return ring(ro - t, ri + t, t, h - 2 * t)

    def inside(p: np.ndarray) -> np.ndarray:
        rr = (p[:, 0] - ro) ** 2 + (p[:, 1] - ro) ** 2
        return (rr <= ro * ro) & (rr >= ri * ri) & (p[:, 2] >= 0) & (p[:, 2] <= h)

    return Body(f"tube D {do:g} / {di:g} x H {h:g} mm", _solid(ring(ro, ri, 0.0, h), "tube"), inset, inside,
                min((do - di) / 2, h))


def _solid(shape: TopoDS_Shape, what: str) -> TopoDS_Shape:
    """The one solid in shape, or a one-line refusal."""
    found = solids(shape)
    if len(found) != 1:
        raise InputError(f"{what} must be one closed solid; it holds {len(found)} solids", param="body")
    return found[0]


def offset_inward(shape: TopoDS_Shape, t: float, tolerance: float) -> TopoDS_Shape:
    """OCCT's offset of a solid's faces by -t (sharp edges kept by intersection)."""
    maker = BRepOffsetAPI_MakeOffsetShape()
    maker.PerformByJoin(shape, -t, tolerance, BRepOffset_Skin, False, False, GeomAbs_Intersection)
    if not maker.IsDone():
        raise ValidationError(f"OCCT could not offset the body inward by {t:g} mm for the skin "
                              "(try a thinner --skin, or a body without tiny features)")
    return _solid(maker.Shape(), "the skin's inner body")


def from_shape(shape: TopoDS_Shape, name: str) -> Body:
    """A body from an OCC shape (its one solid); refused unless closed, valid and of positive
    volume. Its inset is OCCT's offset."""
    from ..analysis.verify import check_brep

    solid = _solid(shape, name)
    check = check_brep(solid)
    if check.free_edges:
        raise InputError(f"{name} is not a closed solid ({check.free_edges} free edges)", param="body")
    if not check.valid or check.volume <= 0:
        raise InputError(f"{name} is not a valid solid (BRepCheck {'invalid' if not check.valid else 'valid'}, "
                         f"volume {check.volume:.3g} mm^3)", param="body")
    return Body(name, solid, lambda t: offset_inward(solid, t, 1e-4))


def from_step(path: str | os.PathLike) -> Body:
    """The one solid of a STEP file."""
    from ..analysis.stepcheck import read_step

    return from_shape(read_step(path), f"'{os.path.basename(path)}'")


def from_any(body) -> Body:
    """A Body from what a caller has: a Body, a build123d shape, an OCC shape or a STEP path."""
    if isinstance(body, Body):
        return body
    if isinstance(body, (str, os.PathLike)):
        suffix = os.path.splitext(str(body))[1].lower()
        if suffix in (".step", ".stp"):
            return from_step(body)
        if suffix == ".stl":
            raise InputError(f"'{body}' is an STL mesh: filling a mesh body is not built yet; give the body as "
                             "STEP (a solid), or use --box, --cylinder or --tube", param="body")
        raise InputError(f"'{body}' is neither a STEP (.step, .stp) nor an STL file", param="body")
    shape = getattr(body, "wrapped", body)  # build123d shapes hold the OCC shape
    if isinstance(shape, TopoDS_Shape):
        return from_shape(shape, "the given solid")
    raise InputError(f"body must be a build123d Solid, an OCC shape, a STEP path or a built-in body "
                     f"(tpms_cad.implant.cylinder(...)), got {type(body).__name__}", param="body")


def moved(shape: TopoDS_Shape, by: tuple[float, float, float]) -> TopoDS_Shape:
    trsf = gp_Trsf()
    trsf.SetTranslation(gp_Vec(*map(float, by)))
    return BRepBuilderAPI_Transform(shape, trsf, True).Shape()
