"""Exact distance to a level surface: each point's closest point on F = level, by Newton on
the Lagrange conditions, seeded at the nearest of a dense sample of the surface.

The first-order distance (F - level) / |grad F| is not the distance off the surface (on the
gyroid it is 4 % off at 0.05 L and 18 % at 0.1 L), so what a constant wall is measured by must
be this one. The closest point x of p satisfies p - x = lambda grad F(x), F(x) = level: four
equations in (x, lambda), solved with the Hessian of F. Seeded at the nearest sample (a
periodic KD-tree over the cell), Newton converges to the closest point wherever p is within
the surface's reach; farther away, where it may not converge (near the medial axis), the
last iterate is projected onto the surface, so the distance is to a point of the surface and
never below the true one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .level_samples import level_samples
from .numerics import project_onto_levels
from .protocol import SurfaceField
from .surfaces import TWO_PI, Surface


@dataclass(frozen=True)
class ClosestPoints:
    """Per query point: its closest point on the surface, the signed distance (the sign of
    F - level at the point), and whether Newton converged."""

    foot: np.ndarray  # (N, 3) mm
    distance: np.ndarray  # (N,) mm, signed
    converged: np.ndarray  # (N,) bool


class LevelSurface:
    """F = level of a periodic surface at cell size L, ready for closest-point queries."""

    def __init__(self, surface: Surface, cell_size: float, level: float = 0.0, lines: int = 96) -> None:
        self.field = SurfaceField(surface, cell_size)
        self.level, self.cell_size = float(level), float(cell_size)
        samples = level_samples(surface, level, lines)
        self.samples = np.mod(samples.points * (cell_size / TWO_PI), cell_size)
        self._tree = cKDTree(self.samples, boxsize=cell_size)

    def closest(self, points: np.ndarray, iterations: int = 30) -> ClosestPoints:
        """The closest points of points (N, 3) in mm (any position: the cell repeats)."""
        L = self.cell_size
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        _, index = self._tree.query(np.mod(p, L))
        seed = self.samples[index]
        x = seed + np.round((np.mod(p, L) - seed) / L) * L + (p - np.mod(p, L))  # the seed's copy nearest p
        g = self.field.gradient(x)
        lam = np.einsum("ij,ij->i", p - x, g) / np.maximum(np.einsum("ij,ij->i", g, g), 1e-300)
        done = np.zeros(len(p), bool)
        for _ in range(iterations):
            f, g = self.field.value_and_gradient(x)
            h = self.field.hessian(x)
            r = np.concatenate([(x - p + lam[:, None] * g), (f - self.level)[:, None]], axis=1)
            J = np.zeros((len(p), 4, 4))
            J[:, :3, :3] = np.eye(3) + lam[:, None, None] * h
            J[:, :3, 3] = g
            J[:, 3, :3] = g
            step = np.linalg.solve(J, -r[..., None])[..., 0]
            # no step longer than a tenth of a cell: a far point must not jump across the lattice
            scale = np.minimum(1.0, 0.1 * L / np.maximum(np.linalg.norm(step[:, :3], axis=1), 1e-300))
            x = x + scale[:, None] * step[:, :3]
            lam = lam + scale * step[:, 3]
            done = np.linalg.norm(step[:, :3], axis=1) < 1e-13 * L
            if done.all():
                break
        f = self.field.value(p) - self.level
        converged = done & self._on(x)
        if not converged.all():  # near the medial axis, far from the surface: onto it, by its normal
            x[~converged] = project_onto_levels(self.field, x[~converged], self.level, iterations=20)
        return ClosestPoints(x, np.sign(f) * np.linalg.norm(p - x, axis=1), converged)

    def _on(self, x: np.ndarray) -> np.ndarray:
        g = np.maximum(np.linalg.norm(self.field.gradient(x), axis=1), 1e-300)
        return np.abs(self.field.value(x) - self.level) <= 1e-9 * g * self.cell_size
