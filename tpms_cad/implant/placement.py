"""Where the lattice sits in a body when the user gives no origin: the cell shift (within the
slack of the cell counts where that is enough) whose cut meets the level surfaces at the
widest angles, clear of near-tangent box planes.

Where the surface the lattice is cut by (the body's, or with a skin its inside's) crosses a
level surface at a small angle, the cut leaves a thin wedge of material; where it just misses
one, a thin lens. gmsh can only fill those with slivers (docs/fill.md has the diamond tube
that showed it). `tangency_angle` measures that on samples of the cut surface, numpy only, so
scoring a few dozen placements is cheap.

A second, older lesson: a face extreme of the cut surface (where a plane normal to an axis
touches it) near one of the lattice's box planes made OCCT lose the whole lattice; on a plane
(a body flush with the cells) or PLANE_CLEARANCE off it, it did not (docs/fill.md has the
distances). So placements with such an extreme are taken only when no other is left.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
from OCP.BRepAdaptor import BRepAdaptor_Surface
from OCP.BRepBuilderAPI import BRepBuilderAPI_Copy
from OCP.GeomAbs import GeomAbs_Cylinder, GeomAbs_Plane
from OCP.TopoDS import TopoDS_Shape

from ..occtools import faces, mesh_faces, tight_box, triangles, triangulation, uv_nodes
from ..spec import LatticeSpec

PLANE_CLEARANCE = 0.03  # x cell size: a face extreme this far from every box plane is clear
EXACT = 1e-6  # x cell size: this close, the extreme is on the plane (the fuzzy boolean's case)
CANDIDATES = 24  # shifted placements scored besides the centred one, all with its cell counts
EXTRA = 8  # more, over a whole cell, along axes whose slack cannot clear a plane
SAMPLES_PER_CELL = 60  # cut-surface samples per cell length (spacing L / 60)


@dataclass
class Placement:
    corner: tuple[float, float, float]
    cells: tuple[int, int, int]  # the cells that cover the body from this corner
    angle: float  # degrees: the smallest sampled effective crossing angle (tangency_angle)
    planes_clear: bool  # no face extreme of the cut surface near (not on) a box plane
    centred: bool = False  # the lattice centred on the body's box (the unshifted candidate)


def surface_samples(shape: TopoDS_Shape, spacing: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(points, unit normals) spread over every face of shape at about one per spacing^2.

    Each face's BRepMesh triangles cover its (u, v) domain (to within spacing / 10 of its
    boundary: chords of a curved edge); every triangle gets points in proportion to its area,
    evaluated on the surface itself (exact, not on the facets). Planes and cylinders are
    evaluated in numpy, other surfaces point by point."""
    # a copy, meshed afresh: the same samples whatever meshed the body before, and no fine
    # mesh left on the user's body
    shape = BRepBuilderAPI_Copy(shape, False, False).Shape()
    mesh_faces(shape, spacing / 10, 0.2)
    rng = np.random.default_rng(seed)
    points, normals = [], []
    for face in faces(shape):
        meshed = triangulation(face)
        if meshed is None or not meshed[1].HasUVNodes():
            continue
        nodes, tri, _ = meshed
        corners, uv = triangles(tri), uv_nodes(tri)
        e1, e2 = nodes[corners[:, 1]] - nodes[corners[:, 0]], nodes[corners[:, 2]] - nodes[corners[:, 0]]
        area = 0.5 * np.linalg.norm(np.cross(e1, e2), axis=1)
        count = rng.poisson(area / spacing ** 2)
        if count.sum() == 0:
            continue
        which = np.repeat(np.arange(len(corners)), count)
        a, b = rng.random((2, which.size))
        flip = a + b > 1
        a[flip], b[flip] = 1 - a[flip], 1 - b[flip]
        t = uv[corners[which]]
        p, n = _evaluate(BRepAdaptor_Surface(face), t[:, 0] + a[:, None] * (t[:, 1] - t[:, 0])
                         + b[:, None] * (t[:, 2] - t[:, 0]))
        points.append(p)
        normals.append(n)
    if not points:
        return np.zeros((0, 3)), np.zeros((0, 3))
    return np.concatenate(points), np.concatenate(normals)


def _xyz(v) -> np.ndarray:
    return np.array([v.X(), v.Y(), v.Z()])


def _evaluate(surface: BRepAdaptor_Surface, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points and unit normals (either sign) of a face's surface at (u, v)."""
    kind = surface.GetType()
    u, v = uv[:, :1], uv[:, 1:]
    if kind in (GeomAbs_Plane, GeomAbs_Cylinder):
        ax = surface.Plane().Position() if kind == GeomAbs_Plane else surface.Cylinder().Position()
        o, x, y, z = _xyz(ax.Location()), _xyz(ax.XDirection()), _xyz(ax.YDirection()), _xyz(ax.Direction())
        if kind == GeomAbs_Plane:
            return o + u * x + v * y, np.broadcast_to(z, (len(uv), 3)).copy()
        radial = np.cos(u) * x + np.sin(u) * y
        return o + surface.Cylinder().Radius() * radial + v * z, radial
    from OCP.gp import gp_Pnt, gp_Vec

    pts, nrm = np.empty((len(uv), 3)), np.empty((len(uv), 3))
    p, du, dv = gp_Pnt(), gp_Vec(), gp_Vec()
    for i, (s, t) in enumerate(uv):
        surface.D1(float(s), float(t), p, du, dv)
        pts[i], n = _xyz(p), np.cross(_xyz(du), _xyz(dv))
        nrm[i] = n / max(np.linalg.norm(n), 1e-300)
    return pts, nrm


def tangency_angle(spec: LatticeSpec, corner, points: np.ndarray, normals: np.ndarray) -> float:
    """The smallest effective angle (degrees) at which the cut surface meets a level surface.

    At each sample: theta, the angle between the cut surface's normal and grad F, and d, how far
    the level surface passes (|F - c| / |grad F|). A crossing at angle theta has samples with
    d ~ 0; a level surface that just misses the cut surface by d, with normals aligned, would
    meet it at about sqrt(2 kappa d) radians (kappa ~ 2 pi / L, a level surface's curvature).
    So the effective angle sqrt(theta^2 + 2 kappa d) is small exactly where wedges and lenses are."""
    if not len(points):
        return 90.0
    L = spec.cell_size
    q = points - np.asarray(corner, float)
    f = spec.field.value(q)
    g = spec.field.gradient(q)
    gn = np.maximum(np.linalg.norm(g, axis=1), 1e-300)
    theta = np.arccos(np.clip(np.abs(np.einsum("ij,ij->i", g, normals)) / gn, 0.0, 1.0))
    kappa = 2 * np.pi / L
    worst = np.inf
    for boundary in spec.boundaries:
        d = np.abs(f - boundary.level) / gn
        worst = min(worst, float(np.sqrt(theta ** 2 + 2 * kappa * d).min()))
    return float(np.degrees(min(worst, np.pi / 2)))


def face_extremes(shape: TopoDS_Shape) -> list[np.ndarray]:
    """Per axis, the distinct coordinates where planes normal to it touch a face of shape
    (each face's tight bounding box, without tolerances)."""
    both = np.array([end for face in faces(shape) for end in tight_box(face)]).reshape(-1, 3)
    return [np.unique(np.round(both[:, axis], 12)) for axis in range(3)]


def plane_gaps(extremes: np.ndarray, corner: float, cell_size: float, fractions: np.ndarray) -> np.ndarray:
    """Each extreme's distance (x cell size) to the nearest box plane corner + L (k + fraction)."""
    phase = np.mod((extremes - corner) / cell_size, 1.0)[:, None] - np.asarray(fractions)[None, :]
    return np.abs(phase - np.round(phase)).min(axis=1) if extremes.size else np.ones(1)


def planes_clear(extremes: list[np.ndarray], corner, cell_size: float, fractions: np.ndarray) -> bool:
    for axis in range(3):
        g = plane_gaps(extremes[axis], corner[axis], cell_size, fractions)
        if not np.all((g <= EXACT) | (g >= PLANE_CLEARANCE)):
            return False
    return True


def ranked_placements(spec: LatticeSpec, corner, slack: np.ndarray, region: TopoDS_Shape,
                      fractions: np.ndarray, recount: Callable) -> list[Placement]:
    """The centred corner and CANDIDATES others, best first: clear planes before near ones, the
    centred cell counts before more cells, then the widest tangency angle. Seeded: the same
    inputs give the same placement.

    The candidates shift within +-slack / 2 (slack per axis: how much longer the cells are than
    what they must cover), so they keep the counts and one lattice build serves them all. Where
    an axis has too little slack to clear a plane (under 2 x PLANE_CLEARANCE cells), EXTRA more
    shift over a whole cell there, at the price of another cell: recount(corner) -> (corner,
    cells) counts them."""
    L = spec.cell_size
    points, normals = surface_samples(region, L / SAMPLES_PER_CELL)
    extremes = face_extremes(region)
    rng = np.random.default_rng(1)
    c0 = np.asarray(corner, float)
    room = np.maximum(slack, 0.0)
    shifts = [np.zeros(3)] + list((rng.random((CANDIDATES, 3)) - 0.5) * 0.98 * room)
    tight = room < 2 * PLANE_CLEARANCE * L
    if tight.any():
        u = rng.random((EXTRA, 3))
        shifts += list(np.where(tight, u * L, (u - 0.5) * 0.98 * room))
    out = []
    for k, s in enumerate(shifts):
        c, cells = recount(tuple(float(v) for v in c0 + s))
        out.append(Placement(c, cells, tangency_angle(spec, c, points, normals),
                             planes_clear(extremes, c, L, fractions), centred=k == 0))
    base = math.prod(out[0].cells)  # the centred corner's
    return sorted(out, key=lambda p: (not p.planes_clear, math.prod(p.cells) > base, -p.angle))
