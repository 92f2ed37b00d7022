"""Checks of a B-rep that share no code with how it was built.

Deviation: points OCC puts inside each curved face (its triangulation nodes, evaluated on the
face's own surface) are projected onto the nearest level set F = s by Newton along grad F;
the distance moved is the deviation. Validity: BRepCheck_Analyzer; watertightness: edges
with fewer than two faces; volume: BRepGProp.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from functools import lru_cache

import numpy as np
from OCP.BRepAdaptor import BRepAdaptor_Surface
from OCP.BRepCheck import BRepCheck_Analyzer
from OCP.GeomAbs import GeomAbs_Plane
from OCP.TopAbs import TopAbs_EDGE, TopAbs_SHELL, TopAbs_SOLID, TopAbs_VERTEX
from OCP.TopExp import TopExp_Explorer

from ..field.protocol import Boundary, field_of, levels_of
from ..field.surfaces import Surface
from ..occtools import (edge_face_map, face_area, faces, has_triangulation, max_tolerance, mesh_faces,
                        triangles, triangulated_area, triangulation, uv_nodes, volume)
from ..spec import Planes


@dataclass
class BrepCheck:
    valid: bool
    solids: int
    shells: int
    faces: int
    faces_by_kind: dict[str, int]
    free_edges: int
    volume: float
    smallest_face_area: float
    max_edge_tolerance: float
    max_vertex_tolerance: float
    deviation_max: float | None = None
    deviation_rms: float | None = None
    deviation_points: int = 0
    wall_min: float | None = None  # constant walls: 2 x the least and largest distance to F = 0
    wall_max: float | None = None  # of the faces' sample points (mm)
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        return asdict(self)


def _count(shape, kind) -> int:
    exp = TopExp_Explorer(shape, kind)
    n = 0
    while exp.More():
        n += 1
        exp.Next()
    return n


def _surface_kind(face) -> str:
    t = BRepAdaptor_Surface(face).GetType()
    return str(t).split(".")[-1].replace("GeomAbs_", "").lower()


def free_edge_count(shape) -> int:
    """Edges bordered by fewer than two faces (a closed shell has none)."""
    amap = edge_face_map(shape)
    free = 0
    for i in range(1, amap.Extent() + 1):
        if amap.FindFromIndex(i).Size() < 2:
            free += 1
    return free


# faces whose triangulated area is below this many times the least exact one found are
# integrated: a margin well past how far OCCT's triangulated areas fell from the exact ones
# on a fill (docs/fill.md, step 6)
AREA_SCREEN = 4.0


def smallest_face_area(shape) -> float:
    """The least face_area of the shape's faces (inf without faces). Faces that carry a
    triangulation (a fill's check meshes first) are screened by OCCT's triangulated areas:
    only those under AREA_SCREEN times the least exact area found so far are integrated,
    widened until no new face qualifies (so one badly underestimated face cannot hide the
    smallest): a fill's thousands of faces are not each integrated (docs/fill.md, step 6)."""
    fs = list(faces(shape))
    if not fs:
        return float("inf")
    meshed = np.array([has_triangulation(f) for f in fs])
    exact = {k: face_area(fs[k]) for k in np.flatnonzero(~meshed)}
    rough = np.full(len(fs), np.inf)
    for k in np.flatnonzero(meshed):
        rough[k] = triangulated_area(fs[k])
    reference = min(min(exact.values(), default=np.inf), rough.min())
    while True:
        new = [k for k in np.flatnonzero(rough <= AREA_SCREEN * reference) if k not in exact]
        if not new:
            return float(min(exact.values()))
        exact.update((k, face_area(fs[k])) for k in new)
        reference = min(exact.values())


Box = tuple[tuple[float, float, float], tuple[float, float, float]]


def is_cap(face, caps: Planes | None, tol: float) -> bool:
    """A planar face lying in one of the cap planes (without them: any planar face).

    Judged on the plane itself (normal along an axis, origin within tol of a cap plane), not
    on the face's bounding box: OCC pads that by an absolute 1e-7 mm, so a flatness test on
    it wrongly failed the caps of cells below ~0.15 mm."""
    adaptor = BRepAdaptor_Surface(face)
    if adaptor.GetType() != GeomAbs_Plane:
        return False
    if caps is None:
        return True
    plane = adaptor.Plane()
    n, o = plane.Axis().Direction(), plane.Location()
    normal, origin = (n.X(), n.Y(), n.Z()), (o.X(), o.Y(), o.Z())
    for axis in range(3):
        if abs(abs(normal[axis]) - 1.0) <= 1e-9:
            return min(abs(origin[axis] - c) for c in caps[axis]) <= 2 * tol
    return False


def face_sample_points(shape, deflection: float, caps: Planes | None = None,
                       tol: float = 1e-6) -> list[np.ndarray]:
    """Points inside each non-cap face: its triangulation nodes and the surface points at the
    (u, v) centroids of its triangles, so a flat facet is measured away from its corners too."""
    mesh_faces(shape, deflection, 0.3)
    out = []
    for face in faces(shape):
        if is_cap(face, caps, tol):
            continue
        meshed = triangulation(face)
        if meshed is None:
            continue
        nodes, tri, _ = meshed
        pts = [nodes]
        if tri.HasUVNodes():
            surf = BRepAdaptor_Surface(face)  # carries the face's location: no trsf on its points
            centroids = uv_nodes(tri)[triangles(tri)].mean(axis=1)
            pts.append(np.array([[p.X(), p.Y(), p.Z()] for p in (surf.Value(u, v) for u, v in centroids)]))
        out.append(np.concatenate(pts))
    return out


def level_set_distance(boundaries: list[Boundary], points: np.ndarray, iterations: int = 60) -> np.ndarray:
    """Distance from each point to the nearest of the boundaries' level sets F = s (Newton
    along grad F; L below is the field's length).

    Deliberately its own Newton, not field.numerics' projection that built the geometry: the
    check must not share code with what it checks.

    Iterates until every step is below 1e-12 L (a fixed count under-reported points far from
    the surface). A point still moving after
    `iterations` gets its last step's length added, so a deviation is never reported smaller
    than it was measured."""
    field = field_of(boundaries)
    cell_size = field.length
    f0 = field.value(points)
    lv = np.asarray(levels_of(boundaries))
    target = lv[np.argmin(np.abs(f0[:, None] - lv[None, :]), axis=1)]
    p = points.copy()
    active = np.arange(len(p))
    step_len = np.zeros(len(p))
    for _ in range(iterations):
        q = p[active]
        f = field.value(q) - target[active]
        g = field.gradient(q)
        step = (f / np.maximum(np.einsum("ij,ij->i", g, g), 1e-300))[:, None] * g
        p[active] = q - step
        step_len[active] = np.linalg.norm(step, axis=1)
        active = active[step_len[active] > 1e-12 * cell_size]
        if active.size == 0:
            break
    return np.linalg.norm(p - points, axis=1) + np.where(step_len > 1e-12 * cell_size, step_len, 0.0)


@lru_cache(maxsize=8)
def _mid_surface_seeds(surface: Surface, cell_size: float, n: int = 96):
    """Vertices of a marching-cubes mesh of F = 0 over one cell and a periodic KD-tree of them:
    this module's own starting points (not the builder's line samples)."""
    from scipy.spatial import cKDTree
    from skimage.measure import marching_cubes

    g = np.arange(n + 1) * (2 * np.pi / n)
    verts = marching_cubes(surface.value(g[:, None, None], g[None, :, None], g[None, None, :]), 0.0,
                           spacing=(cell_size / n,) * 3)[0]
    verts = np.mod(verts, cell_size)
    return verts, cKDTree(verts, boxsize=cell_size)


def mid_surface_distance(surface: Surface, cell_size: float, points: np.ndarray, iterations: int = 200) -> np.ndarray:
    """Distance from each point to F = 0, by this module's own iteration (not field/distance.py's
    Newton, which built the walls): from the nearest vertex of a marching-cubes mesh of F = 0,
    the foot x is pulled onto F = 0 along grad F, then slid in the tangent plane toward the
    point, until it moves less than 1e-13 L. Seeded so, it finds the closest point (not some
    other foot) for points within the surface's reach, where a wall's faces are."""
    p = np.asarray(points, dtype=float)
    verts, tree = _mid_surface_seeds(surface, float(cell_size))
    _, index = tree.query(np.mod(p, cell_size))
    seed = verts[index]
    x = seed + np.round((np.mod(p, cell_size) - seed) / cell_size) * cell_size + (p - np.mod(p, cell_size))
    for _ in range(iterations):
        f, g = surface.field_and_gradient(x, cell_size)
        x = x - (f / np.maximum(np.einsum("ij,ij->i", g, g), 1e-300))[:, None] * g
        g = surface.field_gradient(x, cell_size)
        n = g / np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-300)
        off = p - x
        slide = off - np.einsum("ij,ij->i", off, n)[:, None] * n
        x = x + slide
        if np.max(np.linalg.norm(slide, axis=1), initial=0.0) < 1e-13 * cell_size:
            break
    f, g = surface.field_and_gradient(x, cell_size)
    x = x - (f / np.maximum(np.einsum("ij,ij->i", g, g), 1e-300))[:, None] * g
    return np.linalg.norm(p - x, axis=1)


Walls = tuple[Surface, float, float]  # (the surface F = 0, cell size, half the wall) of constant walls


def deviation(shape, boundaries: list[Boundary], caps: Planes | None = None,
              walls: Walls | None = None) -> tuple[float, float, int, float | None, float | None] | None:
    """Largest and rms distance from the boundaries of the points sampled inside the shape's
    faces that are not caps (face_sample_points), how many there are, and with constant walls
    the least and largest wall (2 x the distance to F = 0); None without any. With walls the
    distance is | distance to F = 0 - half the wall |, measured by mid_surface_distance."""
    cell_size = field_of(boundaries).length
    clouds = face_sample_points(shape, 0.02 * cell_size, caps, tol=1e-6 * cell_size)
    if not clouds:
        return None
    pts = np.concatenate(clouds)
    if walls is None:
        d, wall = level_set_distance(boundaries, pts), None
    else:
        surface, L, half = walls
        to_mid = mid_surface_distance(surface, L, pts)
        d, wall = np.abs(to_mid - half), (2 * float(to_mid.min()), 2 * float(to_mid.max()))
    return (float(d.max()), float(np.sqrt(np.mean(d * d))), int(len(pts)),
            *(wall if wall is not None else (None, None)))


def check_brep(shape, boundaries: list[Boundary] | None = None, caps: Planes | None = None, sample=None,
               beside: bool = False, walls: Walls | None = None) -> BrepCheck:
    """Validity, topology counts, volume, slivers, tolerances and (given the boundaries the
    faces should lie on: LatticeSpec.boundaries) the deviation.

    The deviation is measured on every face that is not a planar face in one of the cap
    planes (the box faces, and plate faces: LatticeSpec.cap_planes; without caps, on every
    non-planar face), so faceted files from other tools are measured too.
    sample: a shape holding the faces to measure deviation and face areas on (a lattice's
    template cell and a few copies); validity, counts, volume and tolerances are always
    taken on the whole shape.
    walls: (surface, cell size, half the wall) of constant walls: the deviation is each
    face's distance to F = 0 less half the wall, by this module's own closest points.
    beside: measure the deviation in a forked child (parallel.Beside) while this process checks
    the rest, so the meshing and sampling run beside the other checks. Only where a fork is
    safe (no OCCT thread pool started in this process: occtools.may_have_occt_threads)."""
    measured = shape if sample is None else sample
    measures_deviation = bool(boundaries)
    pending = None
    if beside and measures_deviation:
        from ..parallel import Beside

        pending = Beside(lambda: deviation(measured, boundaries, caps, walls))
    try:
        result = _check_rest(shape, measured)
        if measures_deviation:
            # after the other checks: its meshing puts triangulations on the faces, which
            # smallest_face_area would read
            found = pending.result() if pending is not None else deviation(measured, boundaries, caps, walls)
            if found is not None:
                (result.deviation_max, result.deviation_rms, result.deviation_points,
                 result.wall_min, result.wall_max) = found
    finally:
        if pending is not None:
            pending.cancel()
    return result


def _check_rest(shape, measured) -> BrepCheck:
    """Everything check_brep measures but the deviation."""
    kinds: dict[str, int] = {}
    for face in faces(shape):
        k = _surface_kind(face)
        kinds[k] = kinds.get(k, 0) + 1
    smallest = smallest_face_area(measured)
    result = BrepCheck(
        valid=bool(BRepCheck_Analyzer(shape).IsValid()),
        solids=_count(shape, TopAbs_SOLID),
        shells=_count(shape, TopAbs_SHELL),
        faces=sum(kinds.values()),
        faces_by_kind=dict(sorted(kinds.items())),
        free_edges=free_edge_count(shape),
        volume=volume(shape),
        smallest_face_area=float(smallest),
        max_edge_tolerance=max_tolerance(shape, TopAbs_EDGE),
        max_vertex_tolerance=max_tolerance(shape, TopAbs_VERTEX),
    )
    return result


def bounding_box(shape, deflection: float) -> Box:
    """The box of the faces as bounded by their edges, from triangulation nodes (which lie on
    the faces): not the untrimmed surfaces', not the control points', not widened by tolerances."""
    mesh_faces(shape, deflection, 0.3)
    clouds = [m[0] for m in map(triangulation, faces(shape)) if m is not None]
    if not clouds:
        raise ValueError("the shape has no meshable faces")
    pts = np.concatenate(clouds)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    return (float(lo[0]), float(lo[1]), float(lo[2])), (float(hi[0]), float(hi[1]), float(hi[2]))


def judge(check: BrepCheck, tolerance: float, box_volume: float, volume_fraction: float,
          max_fraction_error: float = 0.002, extra_volume: float = 0.0, slivers: bool = True) -> list[str]:
    """What failed (empty when the body is good): the product's own acceptance rules.
    extra_volume: solid that is not lattice (plates), left out of the volume fraction;
    slivers: fail a face smaller than tolerance^2."""
    out = []
    if not check.valid:
        out.append("BRepCheck invalid")
    if check.solids == 0:
        out.append("no solid (only faces or shells)")
    if check.free_edges:
        out.append(f"{check.free_edges} free edges")
    if check.volume <= 0:
        out.append("non-positive volume")
    vf = (check.volume - extra_volume) / box_volume
    if abs(vf - volume_fraction) > max_fraction_error:
        out.append(f"volume fraction {vf:.4f} vs target {volume_fraction:.4f} "
                   f"(allowed ±{max_fraction_error:g})")
    if check.deviation_max is not None and check.deviation_max > tolerance:
        out.append(f"deviation {check.deviation_max:.3g} mm > tolerance {tolerance:.3g} mm")
    if check.max_edge_tolerance > tolerance:
        out.append(f"edge tolerance {check.max_edge_tolerance:.3g} mm > tolerance {tolerance:.3g} mm")
    if slivers and check.smallest_face_area < tolerance ** 2:
        out.append(f"sliver face: smallest face area {check.smallest_face_area:.3g} mm^2 "
                   f"< tolerance^2 = {tolerance ** 2:.3g} mm^2")
    return out


def wall_failures(check: BrepCheck, spec) -> list[str]:
    """Constant walls: the walls measured at the faces must be the spec's thickness within
    2 x the tolerance (each face lies within the tolerance of its parallel surface)."""
    if spec.walls != "constant" or check.wall_min is None:
        return []
    lo, hi = spec.thickness - 2 * spec.tolerance, spec.thickness + 2 * spec.tolerance
    if lo <= check.wall_min and check.wall_max <= hi:
        return []
    return [f"walls measured at the faces from {check.wall_min:.5g} to {check.wall_max:.5g} mm, not "
            f"{spec.thickness:.5g} mm within 2 x the tolerance"]
