"""The bodies a lattice fills: built-in box, cylinder and tube, a solid read from STEP, or a
closed triangle mesh read from STL (for STEP output only when it is small: as_brep).

B-rep bodies come with their inward offset (the inside of a skin of thickness t); the
built-in ones also with their exact signed distance, which the STL output samples. Built-in
bodies sit with their bounding box's minimum corner at the origin, axis z.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

import numpy as np
from OCP.BRepAlgoAPI import BRepAlgoAPI_Cut
from OCP.BRepBuilderAPI import (BRepBuilderAPI_MakeFace, BRepBuilderAPI_MakePolygon, BRepBuilderAPI_MakeSolid,
                                BRepBuilderAPI_Sewing, BRepBuilderAPI_Transform)
from OCP.BRepOffset import BRepOffset_Skin
from OCP.BRepOffsetAPI import BRepOffsetAPI_MakeOffsetShape
from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox, BRepPrimAPI_MakeCylinder
from OCP.GeomAbs import GeomAbs_Intersection
from OCP.gp import gp_Ax2, gp_Dir, gp_Pnt, gp_Trsf, gp_Vec
from OCP.ShapeFix import ShapeFix_Solid
from OCP.ShapeUpgrade import ShapeUpgrade_UnifySameDomain
from OCP.TopoDS import TopoDS_Shape

from ..errors import InputError, ValidationError
from ..occtools import shells, solids, tight_box

if TYPE_CHECKING:
    import trimesh

# A mesh body goes to a B-rep fill (STEP output) only up to this many triangles: each becomes
# a planar face that the booleans cut, so their time grows with the triangles (docs/fill.md has
# a sphere's); more is STL output's work.
MAX_MESH_TRIANGLES_FOR_BREP = 2000

Distance = Callable[[np.ndarray], np.ndarray]  # points (..., 3) -> signed distance (...), < 0 inside


@dataclass
class Body:
    """A closed solid to fill: as OCC B-rep (STEP output), and as a signed distance or a
    closed triangle mesh (STL output)."""

    name: str  # as said in messages and reports: "cylinder D 10 x H 5 mm"
    shape: TopoDS_Shape | None  # None for a mesh body until as_brep
    inset: Callable[[float], TopoDS_Shape] | None  # t -> the body shrunk by t (the inside of a skin); None: no skin
    distance: Distance | None = None  # exact signed distance (built-in bodies)
    smallest: float = math.inf  # the body's thinnest dimension (wall, height, diameter), mm
    mesh: "trimesh.Trimesh | None" = None  # a closed triangle mesh (STL bodies)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The bounding box of the body's geometry (not padded by tolerances)."""
        if self.mesh is not None:
            return np.array(self.mesh.bounds[0], float), np.array(self.mesh.bounds[1], float)
        return tight_box(self.shape)


def _round_prism(radial: np.ndarray, z: np.ndarray, height: float) -> np.ndarray:
    """Signed distance of a solid of revolution about z between z = 0 and height, given the
    signed distance `radial` of the point's radius to the profile's radial extent."""
    dz = np.abs(z - height / 2) - height / 2
    outside = np.hypot(np.maximum(radial, 0), np.maximum(dz, 0))
    return outside + np.minimum(np.maximum(radial, dz), 0)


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

    half = np.array([x, y, z]) / 2

    def distance(p: np.ndarray) -> np.ndarray:
        q = np.abs(p - half) - half
        return np.linalg.norm(np.maximum(q, 0), axis=-1) + np.minimum(q.max(axis=-1), 0)

    return Body(f"box {x:g} x {y:g} x {z:g} mm", BRepPrimAPI_MakeBox(gp_Pnt(0, 0, 0), gp_Pnt(x, y, z)).Shape(),
                inset, distance, min(x, y, z))


def cylinder(diameter: float, height: float) -> Body:
    d, h = _positive("cylinder diameter", diameter), _positive("cylinder height", height)
    r = d / 2

    def inset(t: float) -> TopoDS_Shape:
        return _cylinder(r - t, h - 2 * t, t, r)

    def distance(p: np.ndarray) -> np.ndarray:
        return _round_prism(np.hypot(p[..., 0] - r, p[..., 1] - r) - r, p[..., 2], h)

    return Body(f"cylinder D {d:g} x H {h:g} mm", _cylinder(r, h, 0.0, r), inset, distance, min(d, h))


def tube(outer: float, inner: float, height: float) -> Body:
    """A tube along z (a spinal cage's shape): outer and inner diameter, height."""
    do, di, h = (_positive(n, v) for n, v in (("tube outer diameter", outer), ("tube inner diameter", inner),
                                               ("tube height", height)))
    if di >= do:
        raise InputError(f"tube: the inner diameter ({di:g} mm) must be smaller than the outer ({do:g} mm)",
                         param="tube")
    ro, ri = do / 2, di / 2

    def ring(r_out: float, r_in: float, z0: float, hh: float) -> TopoDS_Shape:
        cut = BRepAlgoAPI_Cut(_cylinder(r_out, hh, z0, ro), _cylinder(r_in, hh + 2.0, z0 - 1.0, ro))
        return cut.Shape()

    def inset(t: float) -> TopoDS_Shape:
        return ring(ro - t, ri + t, t, h - 2 * t)

    def distance(p: np.ndarray) -> np.ndarray:
        rho = np.hypot(p[..., 0] - ro, p[..., 1] - ro)
        return _round_prism(np.abs(rho - (ro + ri) / 2) - (ro - ri) / 2, p[..., 2], h)

    return Body(f"tube D {do:g} / {di:g} x H {h:g} mm", _solid(ring(ro, ri, 0.0, h), "tube"), inset, distance,
                min((do - di) / 2, h))


def _solid(shape: TopoDS_Shape, what: str) -> TopoDS_Shape:
    """The one solid in shape, or a one-line refusal."""
    found = solids(shape)
    if len(found) != 1:
        raise InputError(f"{what} must be one closed solid; it holds {len(found)} solids", param="body")
    return found[0]


def offset_inward(shape: TopoDS_Shape, t: float, tolerance: float) -> TopoDS_Shape:
    """OCCT's offset of a solid's faces by -t (sharp edges kept by intersection), checked: a
    failed offset can come back as one 'solid' that is invalid or nearly empty (a faceted
    sphere's did: docs/fill.md). Its volume must be under the body's and at least half of
    V - A t (A the body's area: the first-order volume of the inset)."""
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps

    from ..analysis.verify import check_brep, volume

    maker = BRepOffsetAPI_MakeOffsetShape()
    maker.PerformByJoin(shape, -t, tolerance, BRepOffset_Skin, False, False, GeomAbs_Intersection)
    failed = ValidationError(f"OCCT could not offset the body inward by {t:g} mm for the skin "
                             "(try a thinner --skin, a body without tiny features, or STL output)")
    if not maker.IsDone():
        raise failed
    try:
        inner = _solid(maker.Shape(), "the skin's inner body")
    except InputError:
        raise failed from None
    check = check_brep(inner)
    area = GProp_GProps()
    BRepGProp.SurfaceProperties_s(shape, area)
    outer = volume(shape)
    if not check.valid or check.free_edges or not max(0.0, 0.5 * (outer - area.Mass() * t)) < check.volume < outer:
        raise failed
    return inner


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


def from_mesh(mesh: "trimesh.Trimesh", name: str) -> Body:
    """A body from a closed triangle mesh (segmented CT, ...): filled as STL, or as a B-rep
    after as_brep."""
    if not (mesh.is_watertight and mesh.is_winding_consistent) or len(mesh.faces) == 0:
        raise InputError(f"{name} is not a closed mesh (watertight {mesh.is_watertight}, consistent winding "
                         f"{mesh.is_winding_consistent}): a body must enclose a volume", param="body")
    if mesh.volume < 0:
        mesh = mesh.copy()
        mesh.invert()
    return Body(name, None, None, None, mesh=mesh)


def as_brep(body: Body) -> Body:
    """The body with a B-rep: a mesh body's triangles sewn into planar faces (coplanar
    neighbours merged), refused past MAX_MESH_TRIANGLES_FOR_BREP. A mesh body has no inset:
    OCCT's offset of a faceted solid fails, so its skin is STL output's work."""
    if body.shape is not None or body.mesh is None:
        return body
    triangles = len(body.mesh.faces)
    if triangles > MAX_MESH_TRIANGLES_FOR_BREP:
        raise InputError(f"{body.name} has {triangles} triangles, more than the {MAX_MESH_TRIANGLES_FOR_BREP} a "
                         "STEP fill takes (each becomes a planar face the booleans cut): use STL output "
                         "(-o part.stl), which fills the mesh directly", param="body")
    from ..occtools import volume

    shape = from_shape(mesh_to_shape(body.mesh), body.name).shape
    enclosed = volume(shape)
    if abs(enclosed - body.mesh.volume) > 1e-6 * body.mesh.volume:
        raise InputError(f"{body.name}: its B-rep encloses {enclosed:.6g} mm^3, the mesh {body.mesh.volume:.6g} "
                         "mm^3; use STL output (-o part.stl)", param="body")
    return Body(body.name, shape, None, body.distance, body.smallest, body.mesh)


def mesh_to_shape(mesh: "trimesh.Trimesh", tolerance: float = 1e-6) -> TopoDS_Shape:
    """A closed triangle mesh as an OCC solid: one planar face per triangle, sewn (OCCT's
    BRepBuilderAPI_Sewing), coplanar neighbours merged (ShapeUpgrade_UnifySameDomain)."""
    sewing = BRepBuilderAPI_Sewing(tolerance)
    points = [gp_Pnt(*map(float, v)) for v in mesh.vertices]
    for a, b, c in mesh.faces:
        wire = BRepBuilderAPI_MakePolygon(points[a], points[b], points[c], True).Wire()
        sewing.Add(BRepBuilderAPI_MakeFace(wire, True).Face())
    sewing.Perform()
    sewn = shells(sewing.SewedShape())
    if len(sewn) != 1:
        raise InputError(f"the mesh's triangles sew into {len(sewn)} shells, not one: a STEP fill takes a mesh "
                         "of one closed surface (STL output takes any closed mesh)", param="body")
    fix = ShapeFix_Solid(BRepBuilderAPI_MakeSolid(sewn[0]).Solid())
    fix.Perform()  # orients the shell outward
    unify = ShapeUpgrade_UnifySameDomain(fix.Solid(), True, True, False)
    unify.Build()
    return unify.Shape()


def from_stl(path: str | os.PathLike) -> Body:
    import trimesh

    from ..io.files import require_file

    require_file(path)
    try:
        mesh = trimesh.load_mesh(str(path), file_type="stl", process=True)
    except Exception as exc:  # trimesh raises many kinds for a bad file
        raise InputError(f"'{path}' is not a readable STL: {exc}", param="body") from None
    return from_mesh(mesh, f"'{os.path.basename(path)}'")


def missed_lattice(body_name: str, skin: float, samples: str) -> InputError:
    """The refusal of a body (with a skin: the skin's inside) that sits in a pore; samples
    says how many were looked at ("no sample", "none of 413 sample points"). STEP and STL
    fills refuse with the same words."""
    what = f"the inside of {body_name}'s {skin:g} mm skin" if skin else body_name
    return InputError(f"{what} misses the lattice: {samples} inside it lies in the lattice's material (it sits in "
                      "a pore): move the lattice (--origin) or use smaller cells" + (" or a thinner skin" if skin else ""),
                      param="origin")


def from_any(body) -> Body:
    """A Body from what a caller has: a Body, a build123d shape, an OCC shape or a STEP path."""
    if isinstance(body, Body):
        return body
    if isinstance(body, (str, os.PathLike)):
        suffix = os.path.splitext(str(body))[1].lower()
        if suffix in (".step", ".stp"):
            return from_step(body)
        if suffix == ".stl":
            return from_stl(body)
        raise InputError(f"'{body}' is neither a STEP (.step, .stp) nor an STL file", param="body")
    shape = getattr(body, "wrapped", body)  # build123d shapes hold the OCC shape
    if isinstance(shape, TopoDS_Shape):
        return from_shape(shape, "the given solid")
    if hasattr(body, "vertices") and hasattr(body, "faces") and hasattr(body, "is_watertight"):
        return from_mesh(body, "the given mesh")
    raise InputError(f"body must be a build123d Solid, an OCC shape, a STEP path or a built-in body "
                     f"(tpms_cad.implant.cylinder(...)), got {type(body).__name__}", param="body")


def moved(shape: TopoDS_Shape, by: tuple[float, float, float]) -> TopoDS_Shape:
    trsf = gp_Trsf()
    trsf.SetTranslation(gp_Vec(*map(float, by)))
    return BRepBuilderAPI_Transform(shape, trsf, True).Shape()
