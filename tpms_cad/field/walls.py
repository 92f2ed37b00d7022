"""Walls of a given thickness: the chapter's bilayer (3.4.4), every point within T/2 of the
surface F = 0, and how its porosity follows from T.

For a band of half-width h = T/2 around a closed surface in the periodic cell, Steiner's
formula with Gauss-Bonnet gives the band's volume exactly while the normal offset is
injective: V = A T + (pi / 6) chi T^3, A the surface's area per cell and chi its Euler
characteristic per cell (the odd-order term, the integral of the mean curvature, cancels
between the two sides of a symmetric band, so this needs no H = 0). A and chi are measured on
the project's own surfaces (field/level_samples.py: area by exact line integrals, chi by
Gauss-Bonnet over the same weighted roots, rounded to the even integer it must be), not taken
from papers on the exact Weierstrass surfaces, which differ.

The offset stays injective while h is below the surface's reach: the smaller of 1 / kappa_max
(the largest principal curvature on F = 0) and half the nearest approach of two distant parts
(measured along the normals: from each sample, the distance to where its normal line next
crosses F = 0). Everything here is for a cell of edge 1; lengths scale with the cell size.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.optimize import brentq

from ..errors import InputError
from .level_samples import curvatures, level_samples
from .surfaces import TWO_PI, Surface

LINES = 128  # lines per axis for the mid-surface's samples (area, curvature, normals)
RAY_STEP = 1.0 / 512  # of the cell: the normal lines' sampling for the nearest approach
EULER_SLACK = 0.05  # how far the measured chi may sit from its even integer
# Half the wall is offered up to this share of the reach: near the reach the closest point of
# a band point is nearly ambiguous (two parts of F = 0 almost as near), and no build past it is
# tested (docs/walls.md, The range)
REACH_SHARE = 0.8


@dataclass(frozen=True)
class MidSurface:
    """F = 0 of one cell of edge 1, measured."""

    area: float  # per cell
    euler: int  # chi per cell, the even integer Gauss-Bonnet's measure rounds to
    euler_measured: float
    kappa_max: float  # the largest principal curvature, per cell edge
    approach: float  # the nearest approach of two distant parts, along a normal
    samples: int

    @property
    def reach(self) -> float:
        """The largest half-thickness whose offset is injective."""
        return min(1.0 / self.kappa_max, 0.5 * self.approach)

    @property
    def thickness_range(self) -> tuple[float, float]:
        """(0, largest T) of walls this surface carries: T / 2 below REACH_SHARE of the reach,
        and the band's volume still growing with T (A + (pi / 2) chi T^2 > 0)."""
        grows = math.sqrt(2.0 * self.area / (math.pi * -self.euler)) if self.euler < 0 else math.inf
        return 0.0, min(2.0 * REACH_SHARE * self.reach, grows)

    def volume_fraction(self, thickness: float) -> float:
        """The band's volume per cell of edge 1 at wall thickness T (Steiner, exact in range)."""
        return self.area * thickness + math.pi / 6.0 * self.euler * thickness ** 3

    def porosity_range(self) -> tuple[float, float]:
        """(lowest, highest) porosity of constant walls in the thickness range (open interval)."""
        return 1.0 - self.volume_fraction(self.thickness_range[1]), 1.0

    def thickness_for(self, volume_fraction: float) -> float:
        """T with volume_fraction(T) = the given one (monotone in range; a cubic, solved)."""
        hi = self.thickness_range[1]
        return float(brentq(lambda t: self.volume_fraction(t) - volume_fraction, 0.0, hi, xtol=1e-15, rtol=1e-15))


MID_SURFACES_FILE = "data/mid_surfaces.json"  # scripts/make_mid_surfaces.py writes it


@lru_cache(maxsize=16)
def mid_surface(surface: Surface, lines: int = LINES) -> MidSurface:
    """F = 0 of the surface, measured (see the module's text): read from the shipped file when it
    holds this surface's expression (the measure takes seconds), else measured; refused
    (InputError) where Gauss-Bonnet gives no even integer."""
    shipped = shipped_mid_surfaces().get(surface.expression) if lines == LINES else None
    mid = shipped if shipped is not None else measure_mid_surface(surface, lines)
    if abs(mid.euler_measured - mid.euler) > EULER_SLACK:
        raise InputError(f"walls constant are not offered on the {surface.name} surface: Gauss-Bonnet over its "
                         f"F = 0 gives chi = {mid.euler_measured:.3f}, not the even integer of a smooth closed "
                         "surface", param="walls")
    return mid


@lru_cache(maxsize=1)
def shipped_mid_surfaces() -> dict[str, MidSurface]:
    """{expression: MidSurface} from MID_SURFACES_FILE (keyed by expression, as the level ranges
    are: an edited built-in formula misses the file and is measured)."""
    import json
    from importlib import resources

    text = resources.files("tpms_cad").joinpath(MID_SURFACES_FILE).read_text(encoding="utf-8")
    return {entry["expression"]: MidSurface(**entry["measured"]) for entry in json.loads(text)["surfaces"].values()}


def measure_mid_surface(surface: Surface, lines: int = LINES) -> MidSurface:
    """Measure F = 0 of the surface: area, chi, kappa_max, nearest approach."""
    samples = level_samples(surface, 0.0, lines)
    H, K = curvatures(surface, samples.points)  # phase units
    euler_measured = float(np.sum(K * samples.weights) / TWO_PI)
    kappa = np.abs(H) + np.sqrt(np.maximum(H * H - K, 0.0))
    points = samples.points / TWO_PI
    normals = surface.gradient(*samples.points.T)
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
    return MidSurface(area=float(samples.area / TWO_PI ** 2), euler=2 * int(round(euler_measured / 2.0)),
                      euler_measured=euler_measured, kappa_max=float(kappa.max() * TWO_PI),
                      approach=_nearest_approach(surface, points, normals), samples=len(points))


def _nearest_approach(surface: Surface, points: np.ndarray, normals: np.ndarray, reach: float = 0.5,
                      chunk: int = 4096) -> float:
    """The least distance, over the samples, from a sample to where its normal line (either
    way) next crosses F = 0: a sign change of F past the sample's own side, refined by bisection."""
    steps = np.arange(1, int(reach / RAY_STEP) + 1) * RAY_STEP
    best = math.inf
    for side in (1.0, -1.0):
        for start in range(0, len(points), chunk):
            p, n = points[start:start + chunk], side * normals[start:start + chunk]
            ray = (p[:, None, :] + steps[None, :, None] * n[:, None, :]) * TWO_PI
            f = surface.value(ray[..., 0], ray[..., 1], ray[..., 2])
            own = np.sign(f[:, 0])  # the side the ray leaves into
            crossed = np.sign(f) != own[:, None]
            hit = crossed.any(axis=1)
            if not hit.any():
                continue
            first = np.argmax(crossed, axis=1)[hit]
            lo, hi = steps[first - 1], steps[first]  # first >= 1: step 1 is on the ray's own side
            base, dirs, sign = p[hit], n[hit], own[hit]
            for _ in range(40):  # bisection on the bracket
                mid = 0.5 * (lo + hi)
                q = (base + mid[:, None] * dirs) * TWO_PI
                same = np.sign(surface.value(q[:, 0], q[:, 1], q[:, 2])) == sign
                lo, hi = np.where(same, mid, lo), np.where(same, hi, mid)
            best = min(best, float(hi.min()))
    return best


def constant_walls(surface: Surface, *, thickness: float | None = None, porosity: float | None = None,
                   cell_size: float = 1.0) -> tuple[float, float]:
    """(wall thickness T in mm, volume fraction) of a constant-wall sheet from one of them,
    refused (InputError naming the range) outside the surface's range for constant walls."""
    mid = mid_surface(surface)
    t_hi = mid.thickness_range[1] * cell_size
    if (thickness is None) == (porosity is None):
        raise InputError("give exactly one of thickness and porosity", param="thickness")
    if thickness is not None:
        t = float(thickness)
        if not (math.isfinite(t) and 0.0 < t < t_hi):
            raise InputError(f"thickness {t:g} mm is outside the range of constant walls on the {surface.name} "
                             f"surface at cell size {cell_size:g} mm: 0 < thickness < {t_hi:.4g} mm (half of it "
                             f"must stay below {REACH_SHARE:g} of the surface's reach)", param="thickness")
        return t, mid.volume_fraction(t / cell_size)
    p = float(porosity)
    lo, hi = mid.porosity_range()
    if not (math.isfinite(p) and lo < p < hi):
        raise InputError(f"porosity {p:g} is outside the range of constant walls on the {surface.name} surface: "
                         f"{lo:.4f} < porosity < {hi:.4f}", param="porosity")
    return mid.thickness_for(1.0 - p) * cell_size, 1.0 - p
