"""Exact distance to a level surface: each point's closest point on F = level, by Newton on
the Lagrange conditions, seeded at the nearest of a dense sample of the surface.

The first-order distance (F - level) / |grad F| is not the distance off the surface (it drifts
with the curvature, by several percent at a wall's half-thickness: docs/walls.md), so what a
constant wall is measured by must be this one. The closest point x of p satisfies p - x = lambda grad F(x), F(x) = level: four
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

    def closest(self, points: np.ndarray, iterations: int = 30, near: bool = False) -> ClosestPoints:
        """The closest points of points (N, 3) in mm (any position: the cell repeats).
        near: every point is well within the reach, so Newton starts from its projection
        along grad F (project_onto_levels) instead of the nearest sample, a KD-tree query
        that costs more than the Newton steps."""
        L = self.cell_size
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        x = project_onto_levels(self.field, p, self.level, iterations=3) if near else p.copy()
        # the nearest sample where no projection was asked for, or it did not reach the surface
        # (a point near a critical point of F, where grad F vanishes)
        seeded = ~self._on(x, 1e-3) if near else np.ones(len(p), bool)
        if seeded.any():
            q = p[seeded]
            _, index = self._tree.query(np.mod(q, L))
            seed = self.samples[index]
            x[seeded] = seed + np.round((np.mod(q, L) - seed) / L) * L + (q - np.mod(q, L))  # its copy nearest q
        g = self.field.gradient(x)
        lam = np.einsum("ij,ij->i", p - x, g) / np.maximum(np.einsum("ij,ij->i", g, g), 1e-300)
        done = np.zeros(len(p), bool)
        active = np.arange(len(p))
        for _ in range(iterations):  # Newton on the points still moving only
            xa, la = x[active], lam[active]
            f, g = self.field.value_and_gradient(xa)
            h = self.field.hessian(xa)
            r = np.concatenate([(xa - p[active] + la[:, None] * g), (f - self.level)[:, None]], axis=1)
            J = np.zeros((len(active), 4, 4))
            J[:, :3, :3] = np.eye(3) + la[:, None, None] * h
            J[:, :3, 3] = g
            J[:, 3, :3] = g
            ok = np.abs(np.linalg.det(J)) > 1e-200  # a singular system (grad F = 0) takes no step
            step = np.zeros((len(active), 4))
            step[ok] = np.linalg.solve(J[ok], -r[ok][..., None])[..., 0]
            # no step longer than a tenth of a cell: a far point must not jump across the lattice
            length = np.linalg.norm(step[:, :3], axis=1)
            scale = np.minimum(1.0, 0.1 * L / np.maximum(length, 1e-300))
            x[active] = xa + scale[:, None] * step[:, :3]
            lam[active] = la + scale * step[:, 3]
            moving = length >= 1e-13 * L
            done[active[~moving]] = True
            active = active[moving]
            if not len(active):
                break
        f = self.field.value(p) - self.level
        converged = done & self._on(x)
        if not converged.all():  # near the medial axis, far from the surface: onto it, by its normal
            x[~converged] = project_onto_levels(self.field, x[~converged], self.level, iterations=20)
        return ClosestPoints(x, np.sign(f) * np.linalg.norm(p - x, axis=1), converged)

    def _on(self, x: np.ndarray, within: float = 1e-9) -> np.ndarray:
        """Whether x lies on the level to `within` cells (first order)."""
        g = np.maximum(np.linalg.norm(self.field.gradient(x), axis=1), 1e-300)
        return np.abs(self.field.value(x) - self.level) <= within * g * self.cell_size


class DistanceField:
    """The signed distance to F = 0 of a periodic surface at cell size L, as a Field (mm): its
    levels +-h are the parallel surfaces of a constant wall T = 2 h (the chapter's bilayer).
    The gradient is the unit normal at the closest point; the Hessian is S (I + d S)^-1, S the
    shape operator there (grad n in the tangent plane, eigenvalues the principal curvatures),
    so the principal curvatures of the level d are kappa / (1 + d kappa).

    It is exact wherever a point could lie within the walls or near them; elsewhere only the
    side of +-h matters (the skeleton's samples, membership), and |F| / G (G the largest
    |grad F|, so never more than the distance: F changes by at most G per mm) stands in. A
    point is "elsewhere" when that lower bound is past 1.05 h, or when its first-order
    distance d1 = F / |grad F| is past h by a factor 1 + eps, eps measured on this surface
    (1.5 x the largest |d1 / d - 1| over random points with |d| from h / 2 to 2 h, plus 0.02)
    and small (below 0.5): on the P sheet d1 is far off near F's critical points, and there
    the bound decides. Near the medial axis the closest point is not unique; the walls never
    reach there."""

    def __init__(self, surface: Surface, cell_size: float, half_thickness: float, probes: int = 20_000) -> None:
        self.surface, self.cell_size = surface, float(cell_size)
        self.length = self.cell_size
        self.period = (self.cell_size,) * 3
        self.half_thickness = float(half_thickness)
        self.name = f"{surface.name} walls {2 * half_thickness:g} mm"
        self._level = LevelSurface(surface, cell_size)
        self.field = self._level.field
        h = self.half_thickness
        p = np.random.default_rng(20261222).uniform(0.0, self.cell_size, size=(probes, 3))
        exact = self._level.closest(p).distance
        f, g = self.field.value_and_gradient(p)
        first = f / np.maximum(np.linalg.norm(g, axis=1), 1e-300)
        near = (np.abs(exact) >= 0.5 * h) & (np.abs(exact) <= 2.0 * h)
        self.eps = 1.5 * float(np.max(np.abs(first[near] / exact[near] - 1.0), initial=0.0)) + 0.02
        self.exact = (h / (1.0 + self.eps), h * (1.0 + self.eps)) if self.eps < 0.5 else (0.0, np.inf)
        n = 64  # the largest |grad F| on a grid, grown for what falls between its points
        grid = (np.stack(np.meshgrid(*[np.arange(n) / n] * 3, indexing="ij"), axis=-1) * self.cell_size).reshape(-1, 3)
        self.gradient_bound = 1.1 * float(np.max(np.linalg.norm(self.field.gradient(grid), axis=1)))

    def _evaluate(self, points: np.ndarray, hessian: bool = False):
        p = np.asarray(points, dtype=float)
        flat = p.reshape(-1, 3)
        f, g = self.field.value_and_gradient(flat)
        gn = np.maximum(np.linalg.norm(g, axis=1), 1e-300)
        d = np.clip(f / gn, -self.cell_size, self.cell_size)  # no point is farther than a cell from F = 0
        grad = g / gn[:, None]
        hess = np.zeros((len(flat), 3, 3))
        near = (np.abs(d) > self.exact[0]) & (np.abs(d) < self.exact[1]) \
            & (np.abs(f) <= 1.05 * self.half_thickness * self.gradient_bound)
        far = np.abs(f) > 1.05 * self.half_thickness * self.gradient_bound
        d[far] = np.sign(f[far]) * np.maximum(np.abs(f[far]) / self.gradient_bound, 1.05 * self.half_thickness)
        if near.any():
            # a gradient projection seeds Newton only where the first order is good (a finite
            # shell); elsewhere (eps large) it may lead to a stationary point that is not the
            # closest, so the nearest sample seeds it
            found = self._level.closest(flat[near], near=bool(np.isfinite(self.exact[1])))
            d[near] = found.distance
            gf = self.field.gradient(found.foot)
            n = gf / np.linalg.norm(gf, axis=1, keepdims=True)
            grad[near] = n
            if hessian:
                tangent = np.eye(3) - n[:, :, None] * n[:, None, :]
                S = tangent @ self.field.hessian(found.foot) @ tangent / np.linalg.norm(gf, axis=1)[:, None, None]
                hess[near] = S @ np.linalg.inv(np.eye(3) + found.distance[:, None, None] * S)
        if hessian and (~near).any():  # first order: grad of F / |grad F|, enough off the walls
            far = ~near
            H = self.field.hessian(flat[far])
            n = grad[far]
            tangent = np.eye(3) - n[:, :, None] * n[:, None, :]
            hess[far] = tangent @ H @ tangent / gn[far][:, None, None]
        shape = p.shape[:-1]
        return d.reshape(shape), grad.reshape(shape + (3,)), hess.reshape(shape + (3, 3))

    def value(self, points: np.ndarray) -> np.ndarray:
        return self._evaluate(points)[0]

    def gradient(self, points: np.ndarray) -> np.ndarray:
        return self._evaluate(points)[1]

    def value_and_gradient(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        d, g, _ = self._evaluate(points)
        return d, g

    def hessian(self, points: np.ndarray) -> np.ndarray:
        return self._evaluate(points, hessian=True)[2]
