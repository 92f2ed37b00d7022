"""Morphology of a TPMS cell, the numbers the chapter compares before FEA (3.2, 3.8-3.10).

Everything is computed from F itself, per periodic cell, not from a mesh:

- surface area: exact line integrals (field/level_samples.py); the same weighted roots give
  area means of the curvatures.
- curvatures of the level surfaces from grad F and the Hessian (mean H, Gaussian K).
- wall thickness of a sheet: at points of the mid-surface F = 0, the distance to F = -c plus
  the distance to F = +c, each by Newton along grad F (the thickness along the normal).
  For a solid network: twice the distance to the surface along the solid's skeleton.
- pore size: distances from void voxels to a dense cloud of surface points (periodic
  KD-tree); largest inscribed sphere = twice the largest distance (refined off the grid),
  mean pore size = mean of twice the distance along the void's skeleton (medial axis).
- interconnectivity: periodic components of the void, each tested for spanning all axes.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy import ndimage
from scipy.optimize import minimize
from scipy.spatial import cKDTree

from ..field.connectivity import percolates
from ..field.level_samples import curvatures, level_samples
from ..field.network import Network
from ..field.protocol import Boundary, SurfaceField
from ..field.surfaces import TWO_PI
from ..spec import LatticeSpec
from .verify import level_set_distance

BIOMEDICAL_PORE_UM = (100.0, 700.0)  # the chapter's window for bone ingrowth
BIOMEDICAL_MIN_POROSITY = 0.5
MAX_VOXELS = 96  # finest voxel grid for pores (thin sheets ask for more; the dilated masks keep walls closed)


def _periodic_components(mask: np.ndarray) -> list[np.ndarray]:
    """Connected components of mask on the periodic grid (faces glued to their opposites)."""
    labels, count = ndimage.label(mask)
    parent = list(range(count + 1))

    def find(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for axis in range(3):
        first, last = np.take(labels, 0, axis=axis), np.take(labels, -1, axis=axis)
        for x, y in set(zip(first[(first > 0) & (last > 0)].tolist(), last[(first > 0) & (last > 0)].tolist())):
            parent[find(x)] = find(y)
    roots = np.array([find(k) for k in range(count + 1)])
    merged = roots[labels]
    return [merged == r for r in np.unique(roots[1:])] if count else []


def _skeleton_values(mask: np.ndarray, values: np.ndarray) -> np.ndarray:
    """values on the medial axis of mask (skeleton of the periodic mask, tiled to avoid ends)."""
    from skimage.morphology import skeletonize

    n = mask.shape[0]
    pad = n // 4
    tiled = np.pad(mask, pad, mode="wrap")
    skel = skeletonize(tiled)[pad:pad + n, pad:pad + n, pad:pad + n].astype(bool)
    return values[skel]


@dataclass
class Morphology:
    """Per-cell morphology in mm (lengths), mm^2, mm^3; curvatures in 1/mm and 1/mm^2."""

    surface: str
    network: str
    level: float
    cell_size: float
    cells: tuple[int, int, int]
    porosity: float
    solid_volume_mm3: float  # of the whole lattice
    surface_area_mm2: float  # solid-void interface of the whole lattice (no box caps)
    surface_to_volume_per_mm: float
    wall_thickness_min_mm: float
    wall_thickness_mean_mm: float
    wall_thickness_max_mm: float
    pore_size_max_mm: float  # diameter of the largest inscribed sphere in the void
    pore_size_mean_mm: float  # mean inscribed diameter along the void's medial axis
    void_networks: int
    void_interconnected: bool  # every void network spans the cell along x, y and z
    mean_curvature_mean: float
    mean_curvature_rms: float
    gaussian_curvature_mean: float
    gaussian_curvature_min: float
    gaussian_curvature_max: float
    biomedical_verdict: str
    cell_size_for_window_mm: tuple[float, float]

    def as_dict(self) -> dict:
        return asdict(self)


def _verdict(porosity: float, pore_mean_mm: float, cell_size: float) -> tuple[str, tuple[float, float]]:
    lo, hi = BIOMEDICAL_PORE_UM
    per_mm = pore_mean_mm / cell_size  # the pore size scales with the cell size
    window = (lo / 1000.0 / per_mm, hi / 1000.0 / per_mm)
    pore_um = 1000.0 * pore_mean_mm
    problems = []
    if porosity <= BIOMEDICAL_MIN_POROSITY:
        problems.append(f"porosity {porosity:.2f} is not above {BIOMEDICAL_MIN_POROSITY:.2f}")
    if not lo <= pore_um <= hi:
        problems.append(f"mean pore size {pore_um:.0f} um is outside {lo:.0f}-{hi:.0f} um")
    if problems:
        return "outside the bone-ingrowth window: " + "; ".join(problems), window
    return f"inside the bone-ingrowth window (pore {pore_um:.0f} um in {lo:.0f}-{hi:.0f} um, porosity > 50 %)", window


def morphology(spec: LatticeSpec, lines: int = 128, voxels: int = 64) -> Morphology:
    """Porosity, surface area, walls, pores, interconnectivity and curvature of spec's structure
    (the module doc says how each is measured); totals are for the whole lattice.

    Args:
        spec: the structure (make_spec).
        lines: lines per axis for the level-surface samples (area, curvature).
        voxels: voxels per cell edge for the pore and wall maps (refined for thin sheets).
    Returns:
        Morphology, with as_dict() for reports and the biomedical verdict for the cell size.
    Raises:
        Nothing of its own: spec was checked by make_spec.
    """
    s = spec.surface
    scale = spec.cell_size / TWO_PI  # phase -> mm
    cells = int(np.prod(spec.cells))
    levels = spec.network.levels(spec.level)
    samples = [level_samples(s, lv, lines) for lv in levels]
    area_phase = sum(sm.area for sm in samples)
    cloud = np.concatenate([sm.points for sm in samples])
    weights = np.concatenate([sm.weights for sm in samples])
    H, K = curvatures(s, cloud)
    H, K = H / scale, K / scale ** 2
    wsum = weights.sum()

    if spec.network is Network.SHEET:
        mid = level_samples(s, 0.0, lines)
        # cell size 2 pi: verify's Newton projection then works in phase units
        phases = SurfaceField(s, TWO_PI)
        t = (level_set_distance([Boundary(phases, -spec.level, -1.0)], mid.points)
             + level_set_distance([Boundary(phases, spec.level, 1.0)], mid.points))
        sheet_wall = (float(t.min()), float(np.sum(t * mid.weights) / mid.weights.sum()), float(t.max()))
        # a wall thinner than three voxels would leak in the voxel masks: refine the grid
        voxels = int(min(MAX_VOXELS, max(voxels, np.ceil(2 * TWO_PI / sheet_wall[0]))))

    g = (np.arange(voxels) + 0.5) * (TWO_PI / voxels)
    grid = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1)
    F = s.value(grid[..., 0], grid[..., 1], grid[..., 2])
    # solid voxels: those within half a voxel diagonal of the solid, so walls stay closed
    reach = 0.5 * np.sqrt(3) * (TWO_PI / voxels) * np.linalg.norm(
        s.gradient(grid[..., 0], grid[..., 1], grid[..., 2]), axis=-1)
    solid = spec.network.inside(F, spec.level, reach)
    void = ~solid
    tree = cKDTree(cloud, boxsize=TWO_PI + 1e-12)
    dist = np.zeros(F.shape)
    dist[void] = tree.query(grid[void])[0]

    def clearance(p: np.ndarray) -> float:
        return -tree.query(np.mod(p, TWO_PI))[0]

    best = grid[np.unravel_index(np.argmax(dist), dist.shape)]
    pore_max = -minimize(clearance, best, method="Nelder-Mead",
                         options={"xatol": 1e-6, "fatol": 1e-9, "initial_simplex": best + 0.5 * (TWO_PI / voxels)
                                  * np.vstack([np.zeros(3), np.eye(3)])}).fun
    pore_mean = float(np.mean(_skeleton_values(void, dist)))

    if spec.network is Network.SHEET:
        wall = sheet_wall
    else:
        inner = F <= spec.level
        sdist = np.zeros(F.shape)
        sdist[inner] = tree.query(grid[inner])[0]
        t = 2.0 * _skeleton_values(inner, sdist)
        wall = (float(t.min()), float(t.mean()), float(2.0 * sdist.max()))

    components = _periodic_components(void)
    porosity = spec.porosity
    verdict, window = _verdict(porosity, 2.0 * pore_mean * scale, spec.cell_size)
    return Morphology(
        surface=s.name, network=spec.network, level=spec.level, cell_size=spec.cell_size, cells=spec.cells,
        porosity=porosity, solid_volume_mm3=spec.volume_fraction * spec.box_volume,
        surface_area_mm2=area_phase * scale ** 2 * cells,
        surface_to_volume_per_mm=area_phase * scale ** 2 / (spec.volume_fraction * spec.cell_size ** 3),
        wall_thickness_min_mm=wall[0] * scale, wall_thickness_mean_mm=wall[1] * scale,
        wall_thickness_max_mm=wall[2] * scale,
        pore_size_max_mm=2.0 * float(pore_max) * scale, pore_size_mean_mm=2.0 * pore_mean * scale,
        void_networks=len(components), void_interconnected=bool(components) and all(percolates(np.tile(c, (2, 2, 2))) for c in components),
        mean_curvature_mean=float(np.sum(H * weights) / wsum),
        mean_curvature_rms=float(np.sqrt(np.sum(H * H * weights) / wsum)),
        gaussian_curvature_mean=float(np.sum(K * weights) / wsum),
        gaussian_curvature_min=float(K.min()), gaussian_curvature_max=float(K.max()),
        biomedical_verdict=verdict, cell_size_for_window_mm=window,
    )
