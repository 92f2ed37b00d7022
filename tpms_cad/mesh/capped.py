"""Capped, watertight triangle meshes of a lattice (the chapter's 3.4.5 / 3.5.2 path).

One implicit function phi describes the solid (phi < 0 inside); one layer of "outside"
samples around the box makes marching cubes close the surface on the box faces by itself
(the chapter's ISOCAPS step), and snapping those cap vertices onto the box planes makes the
caps exactly flat. The result is closed by construction, not by repair.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh
from skimage.measure import marching_cubes

from ..errors import InputError
from ..field.numerics import project_onto_levels
from ..progress import Progress
from ..spec import LatticeSpec

DEFAULT_RESOLUTION = 48  # samples per cell edge
RESOLUTION_RANGE = (8, 400)  # below 8 a sheet falls between samples; above 400 a cell is 64 M samples


def check_resolution(resolution: int) -> int:
    """The resolution, or an InputError naming the valid range (before any sampling or estimate)."""
    lo, hi = RESOLUTION_RANGE
    if not lo <= resolution <= hi:
        raise InputError(f"resolution must be from {lo} to {hi} samples per cell, got {resolution}", param="resolution")
    return resolution
DEFAULT_FRAGMENT_FRACTION = 1e-2  # drop pieces smaller than this share of the largest


@dataclass
class MeshResult:
    mesh: trimesh.Trimesh
    dropped_fragments: int = 0
    notes: list[str] = field(default_factory=list)


def implicit_solid(spec: LatticeSpec, points: np.ndarray) -> np.ndarray:
    """phi(points) < 0 inside the solid; smooth across the sheet's mid-surface (Network.signed)."""
    return spec.network.signed(spec.field.value(points), spec.level)


def _grid_axes(spec: LatticeSpec, resolution: int) -> list[np.ndarray]:
    """Sample positions per axis: the box from 0 to n*L plus one padding sample each side."""
    axes = []
    for n in spec.cells:
        count = n * resolution
        h = spec.cell_size / resolution
        axes.append(np.arange(-1, count + 2) * h)
    return axes


def capped_mesh(
    spec: LatticeSpec,
    resolution: int = DEFAULT_RESOLUTION,
    keep_fragments: bool = False,
    fragment_fraction: float = DEFAULT_FRAGMENT_FRACTION,
    progress: Progress | None = None,
) -> MeshResult:
    """A closed, outward-oriented triangle mesh of the lattice box filled by spec's solid."""
    progress = progress or Progress.quiet()
    ax, ay, az = _grid_axes(spec, resolution)
    h = spec.cell_size / resolution
    phi = np.empty((ax.size, ay.size, az.size))
    with progress.bar("sampling field", total=ax.size) as bar:
        for i, x in enumerate(ax):
            pts = np.stack(np.broadcast_arrays(x, ay[:, None], az[None, :]), axis=-1)
            phi[i] = implicit_solid(spec, pts)
            bar.update()
    outside = max(1.0, float(np.max(np.abs(phi)))) * 1e3
    phi[[0, -1], :, :] = outside
    phi[:, [0, -1], :] = outside
    phi[:, :, [0, -1]] = outside
    progress.step("marching cubes")
    verts, faces, _, _ = marching_cubes(phi, level=0.0, spacing=(h, h, h), gradient_direction="ascent")
    verts -= h  # padding layer sits at -h
    verts = np.clip(verts, 0.0, np.array(spec.box_size))  # caps onto the box planes exactly
    progress.step("projecting vertices onto the level surfaces")
    verts = project_to_levels(spec, verts, h)
    mesh = trimesh.Trimesh(verts, faces, process=True)
    mesh.update_faces(mesh.unique_faces())
    mesh.remove_unreferenced_vertices()
    if mesh.volume < 0:
        mesh.invert()
    return _drop_fragments(mesh, keep_fragments, fragment_fraction)


def project_to_levels(spec: LatticeSpec, verts: np.ndarray, h: float, iterations: int = 4) -> np.ndarray:
    """Move marching-cubes vertices onto the exact level surfaces F = +-c (Newton steps).

    Linear interpolation puts vertices up to a fraction of a voxel off a thin sheet; the
    projection removes that error. Vertices on a box plane move only within the plane, so the
    caps stay flat; cap-interior vertices (those at a grid node, from the padding layer) stay.
    """
    box = np.array(spec.box_size)
    on_grid = np.all(np.abs(verts / h - np.round(verts / h)) < 2e-3, axis=1)
    movable = ~on_grid
    p = verts[movable].copy()
    fixed = (np.abs(p) < 1e-9 * h) | (np.abs(p - box) < 1e-9 * h)  # coordinates on a box plane
    target = spec.network.nearest_level(spec.field.value(p), spec.level)
    p = project_onto_levels(spec.field, p, target, keep=~fixed, iterations=iterations,
                            max_step=0.5 * h)
    out = verts.copy()
    out[movable] = np.clip(p, 0.0, box)
    return out


def _drop_fragments(mesh: trimesh.Trimesh, keep: bool, fraction: float) -> MeshResult:
    """Keep the main body; report the corner pieces a periodic cut leaves (the chapter's section 3.6).

    Pieces of zero volume (flat leftovers of cap vertices snapped onto a box plane) are not
    geometry at all and always go.
    """
    bodies = mesh.split(only_watertight=False)
    if len(bodies) <= 1:
        return MeshResult(mesh)
    with np.errstate(invalid="ignore", divide="ignore"):
        volumes = np.array([abs(b.volume) for b in bodies])
    real = volumes > 1e-9 * volumes.max()
    keep_mask = real if keep else volumes >= fraction * volumes.max()
    kept = [b for b, k in zip(bodies, keep_mask) if k]
    result = trimesh.util.concatenate(kept) if len(kept) > 1 else kept[0]
    dropped = real & ~keep_mask
    notes = []
    if dropped.any():
        notes.append(
            f"dropped {int(dropped.sum())} fragment(s) smaller than {fraction:g} of the main body "
            f"(together {volumes[dropped].sum() / volumes.max():.2e} of it); --keep-fragments keeps them"
        )
    if keep and len(kept) > 1:
        notes.append(f"{len(kept)} separate bodies kept")
    return MeshResult(result, int(dropped.sum()), notes)
