"""A filled body for printing: a watertight STL from the implicit field, no B-rep.

The solid is {inside the body} and ({inside the TPMS network} or {within the skin of the
body's surface}), written with signed fields (< 0 inside) as max(d_body, min(d_net, -d_body - t)),
sampled on a grid one voxel wider than the body and closed by marching cubes. d_body is the
body's exact signed distance for the built-in bodies; for a mesh body (STL, or a STEP solid's
triangulation) it is the grid's signed Euclidean distance transform of the inside, found by
the parity of the mesh's crossings along each grid column. d_net is the network's field over its
gradient's length (a first-order distance), so the two meet at consistent scales.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import trimesh
from scipy import ndimage
from skimage.measure import marching_cubes

from ..errors import InputError
from ..field.numerics import project_onto_levels
from ..progress import Progress
from ..results import Report, printable_failures
from .bodies import Body, missed_lattice

MAX_SAMPLES = 150_000_000  # grid points; ~10 GB of work arrays


@dataclass
class FillMesh:
    """The filled body as a triangle mesh and what was measured about it."""

    mesh: trimesh.Trimesh
    body: Body
    spec: object  # LatticeSpec of the covering lattice
    skin: float
    corner: tuple[float, float, float]
    resolution: int
    body_volume: float
    dropped_pieces: list[float] = field(default_factory=list)
    seconds: dict[str, float] = field(default_factory=dict)

    @cached_property
    def bodies(self) -> int:
        """Bodies in the mesh: its outward surface parts (a cavity's surface, of negative
        volume, belongs to the body around it)."""
        return sum(1 for part in self.mesh.split(only_watertight=False) if part.volume > 0)

    def failures(self) -> list[str]:
        out = printable_failures(self.mesh)
        if self.bodies != 1:
            out.append(f"{self.bodies} bodies, not one")
        return out

    def report(self) -> Report:
        m, s = self.mesh, self.spec
        return Report({"body": self.body.name, "body_volume_mm3": self.body_volume, "volume_mm3": float(m.volume),
                "porosity_in_body": 1.0 - float(m.volume) / self.body_volume,
                "parameters": {**s.describe(), "body": self.body.name, "skin": self.skin,
                               "lattice_corner": list(self.corner), "resolution": self.resolution},
                "triangles": len(m.faces), "watertight": bool(m.is_watertight),
                "winding_consistent": bool(m.is_winding_consistent), "bodies": self.bodies,
                "dropped_pieces": len(self.dropped_pieces), "dropped_piece_volume_mm3": sum(self.dropped_pieces),
                "seconds": dict(self.seconds), "failures": self.failures()})


def network_distance(spec, points: np.ndarray) -> np.ndarray:
    """The network's smooth signed field (Network.signed: for a sheet (F^2 - c^2) / 2c, which
    marching cubes interpolates well where the sheet is a voxel thick) over its gradient's
    length: about the distance (mm) near the boundary, < 0 inside, on the body's distance's
    scale. Not field/protocol.first_order_distance, whose |F| kink in the sheet's middle
    marching cubes would misplace."""
    f = spec.field.value(points)
    g = np.linalg.norm(spec.field.gradient(points), axis=1)
    return spec.network.signed(f, spec.level) / np.maximum(g, 1e-3 * np.pi / spec.cell_size)


def grid_axes(lo: np.ndarray, hi: np.ndarray, h: float) -> list[np.ndarray]:
    """Sample positions covering [lo, hi] with one sample of padding outside on each side,
    started 1/pi of a sample off lo: a body's planar faces (a box's, a cylinder's ends) then
    fall between samples, not on them, where marching cubes would make zero-area triangles."""
    return [a0 - (1 - 1 / np.pi) * h + h * np.arange(int(np.ceil((a1 - a0) / h)) + 3) for a0, a1 in zip(lo, hi)]


def check_grid(lo: np.ndarray, hi: np.ndarray, h: float, resolution: int) -> None:
    count = int(np.prod([len(a) for a in grid_axes(lo, hi, h)]))
    if count > MAX_SAMPLES:
        raise InputError(f"an STL of this body at resolution {resolution} samples {count:.3g} grid points, more "
                         f"than the limit of {MAX_SAMPLES:.3g}: a lower resolution or bigger cells", param="resolution")


def column_crossings(mesh: trimesh.Trimesh, ax: np.ndarray, ay: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where the vertical line through each grid column (x_i, y_j) crosses the mesh: column
    index i * len(ay) + j and z, for every triangle whose projection holds the column. The
    columns sit a hair off the grid lines, so none runs exactly through a mesh edge or vertex."""
    h = float(ax[1] - ax[0])
    x0, y0 = ax[0] + 1.234567e-7 * h, ay[0] + 2.345678e-7 * h
    tri = mesh.triangles
    lo, hi = tri[:, :, :2].min(axis=1), tri[:, :, :2].max(axis=1)
    i0 = np.maximum(np.ceil((lo[:, 0] - x0) / h), 0).astype(int)
    i1 = np.minimum(np.floor((hi[:, 0] - x0) / h), len(ax) - 1).astype(int)
    j0 = np.maximum(np.ceil((lo[:, 1] - y0) / h), 0).astype(int)
    j1 = np.minimum(np.floor((hi[:, 1] - y0) / h), len(ay) - 1).astype(int)
    ni, nj = np.maximum(i1 - i0 + 1, 0), np.maximum(j1 - j0 + 1, 0)
    owner = np.repeat(np.arange(len(tri)), ni * nj)
    k = np.arange(len(owner)) - np.repeat(np.cumsum(ni * nj) - ni * nj, ni * nj)
    i = i0[owner] + k // nj[owner]
    j = j0[owner] + k % nj[owner]
    px, py = x0 + i * h, y0 + j * h
    a, b, c = tri[owner, 0], tri[owner, 1], tri[owner, 2]
    det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        u = ((px - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (py - a[:, 1])) / det
        v = ((b[:, 0] - a[:, 0]) * (py - a[:, 1]) - (px - a[:, 0]) * (b[:, 1] - a[:, 1])) / det
    hit = (det != 0) & (u >= 0) & (v >= 0) & (u + v <= 1)
    z = a[hit, 2] + u[hit] * (b[hit, 2] - a[hit, 2]) + v[hit] * (c[hit, 2] - a[hit, 2])
    return (i * len(ay) + j)[hit], z


def mesh_distance(mesh: trimesh.Trimesh, axes: list[np.ndarray]) -> np.ndarray:
    """Signed distance (< 0 inside) of a closed mesh on the grid: the inside from the parity of
    each column's crossings, the distance from the Euclidean distance transform (a fraction of
    a voxel off)."""
    ax, ay, az = axes
    h = float(ax[1] - ax[0])
    column, z = column_crossings(mesh, ax, ay)
    # each crossing flips inside/outside for every sample above it: count the crossings below
    # each sample as a running sum of the crossings binned between samples
    flips = np.zeros((len(ax) * len(ay), len(az) + 1), np.int32)
    np.add.at(flips, (column, np.searchsorted(az, z)), 1)
    inside = (np.cumsum(flips[:, :-1], axis=1) % 2 == 1).reshape(len(ax), len(ay), len(az))
    outside_d = ndimage.distance_transform_edt(~inside)
    inside_d = ndimage.distance_transform_edt(inside)
    return h * np.where(inside, 0.5 - inside_d, outside_d - 0.5)


def _body_distance(body: Body, axes: list[np.ndarray]) -> np.ndarray:
    if body.distance is not None:
        ax, ay, az = axes
        return np.stack([body.distance(np.stack(np.broadcast_arrays(x, ay[:, None], az[None, :]), axis=-1))
                         for x in ax])
    mesh = body.mesh if body.mesh is not None else _triangulated(body)
    return mesh_distance(mesh, axes)


def _triangulated(body: Body) -> trimesh.Trimesh:
    """A STEP body as a fine triangle mesh (its B-rep triangulated by OCCT), vertices merged."""
    from ..io.preview import shape_mesh

    lo, hi = body.bounds()
    mesh = shape_mesh(body.shape, 1e-3 * float(np.max(hi - lo)))
    mesh.merge_vertices()
    return mesh


def fill_mesh(body: Body, spec, corner: tuple[float, float, float], skin: float, resolution: int,
              progress: Progress | None = None) -> FillMesh:
    """The filled body as a closed mesh: samples per cell edge = resolution."""
    progress = progress or Progress.quiet()
    times: dict[str, float] = {}
    t0 = time.perf_counter()
    lo, hi = body.bounds()
    h = spec.cell_size / resolution
    check_grid(lo, hi, h, resolution)
    axes = grid_axes(lo, hi, h)
    progress.step("sampling the body's distance")
    d_body = _body_distance(body, axes)
    times["body"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    shifted = [a - c for a, c in zip(axes, corner)]
    phi = np.empty_like(d_body)
    lattice_inside = False  # any sample in the lattice's material within the body (a skin's inside)
    with progress.bar("sampling the lattice", total=len(axes[0])) as bar:
        for i, x in enumerate(shifted[0]):
            pts = np.stack(np.broadcast_arrays(x, shifted[1][:, None], shifted[2][None, :]), axis=-1)
            d_net = network_distance(spec, pts.reshape(-1, 3)).reshape(pts.shape[:-1])
            lattice_inside = lattice_inside or bool((np.maximum(d_body[i] + skin, d_net) < 0).any())
            solid = d_net if not skin else np.minimum(d_net, -d_body[i] - skin)
            phi[i] = np.maximum(d_body[i], solid)
            bar.update()
    phi[phi == 0.0] = 1e-12 * h  # an exact zero makes a degenerate triangle
    # the padding samples lie outside the body (d_body >= 0.68 h there), so phi > 0 on the
    # grid's faces closes the surface by itself; forcing them larger would pull the body's
    # faces at its minimum corner a third of a sample inward
    times["lattice"] = time.perf_counter() - t1
    t2 = time.perf_counter()
    if not (d_body < 0).any():
        raise InputError(f"no sample of the grid lies inside {body.name} (thinner than a sample, {h:.3g} mm): "
                         "a higher --resolution", param="resolution")
    if skin and not (d_body < -skin).any():
        raise InputError(f"no sample of the grid lies in the inside of {body.name}'s {skin:g} mm skin (thinner "
                         f"than a sample, {h:.3g} mm): a higher --resolution or a thinner skin", param="resolution")
    if not lattice_inside:  # with a skin, phi < 0 in the skin alone: an implant of skin, no lattice
        raise missed_lattice(body.name, skin, "no sample")
    progress.step("marching cubes")
    verts, tris, _, _ = marching_cubes(phi, level=0.0, spacing=(h, h, h), gradient_direction="ascent")
    del phi
    progress.step("projecting the lattice's vertices onto the level surfaces")
    verts = _onto_levels(verts, d_body, spec, np.array(corner) - np.array([a[0] for a in axes]), skin, h)
    del d_body
    mesh = trimesh.Trimesh(verts + np.array([a[0] for a in axes]), tris, process=True)
    mesh.update_faces(mesh.unique_faces() & mesh.nondegenerate_faces())
    mesh.remove_unreferenced_vertices()
    if mesh.volume < 0:
        mesh.invert()
    mesh, dropped = _main_body(mesh)
    times["mesh"] = time.perf_counter() - t2
    times["total"] = time.perf_counter() - t0
    body_volume = float(body.mesh.volume) if body.mesh is not None else _volume(body)
    return FillMesh(mesh, body, spec, skin, corner, resolution, body_volume, dropped, times)


def _onto_levels(verts: np.ndarray, d_body: np.ndarray, spec, corner: np.ndarray, skin: float,
                 h: float) -> np.ndarray:
    """Vertices on the lattice's surface moved onto the exact level surfaces (as mesh.capped
    does for boxes): linear interpolation leaves them up to a fraction of a voxel off a thin
    sheet, which biased the volume low (docs/fill.md, STL). A vertex is the
    lattice's where the network's field, not the body's or the skin's, decides phi = 0.
    (verts and corner in grid coordinates: mm from the first sample.)"""
    q = verts - corner
    d_net = network_distance(spec, q)
    d_b = ndimage.map_coordinates(d_body, (verts / h).T, order=1, mode="nearest")
    lattice = d_net > d_b if not skin else (d_net > d_b) & (d_net < -d_b - skin)
    target = spec.network.nearest_level(spec.field.value(q[lattice]), spec.level)
    out = verts.copy()
    out[lattice] = project_onto_levels(spec.field, q[lattice], target, max_step=0.5 * h) + corner
    return out


def _main_body(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, list[float]]:
    """The largest body with its cavities, and the floating pieces' volumes. A closed skin makes the pores one cavity, so the body's surface has two
    parts: the outer one and the cavity's (of negative volume), which stays when it lies inside
    the kept part's box; every other part goes (floating pieces and their own cavities)."""
    parts = mesh.split(only_watertight=False)
    if len(parts) <= 1:
        return mesh, []
    volumes = np.array([p.volume for p in parts])
    keep = int(np.argmax(volumes))
    lo, hi = parts[keep].bounds
    cavities = [p for p, v in zip(parts, volumes)
                if v < 0 and np.all(p.bounds[0] >= lo - 1e-9) and np.all(p.bounds[1] <= hi + 1e-9)]
    dropped = [float(v) for i, v in enumerate(volumes) if v > 0 and i != keep]
    return trimesh.util.concatenate([parts[keep], *cavities]), dropped


def _volume(body: Body) -> float:
    from ..occtools import volume

    return volume(body.shape)
