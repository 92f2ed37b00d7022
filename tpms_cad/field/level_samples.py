"""Points on a level surface F = s with their area weights, and its curvatures there: exact
line integrals, no mesh (the morphology's areas and curvature means, and the mid-surface
measures a constant-thickness sheet is sized from, field/walls.py).

On n x n lines along each axis a the roots of F = s are found (sign change + Newton); each root
adds |n_a| dA, and summing the three axes gives the integral of n_x^2 + n_y^2 + n_z^2 = 1 over
the surface, i.e. its area. The integrand is continuous (no 1/|n_a| blow-up where lines graze
the surface), so the midpoint rule converges quickly; the same weighted roots give area means
of anything evaluated at them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .numerics import newton_in_brackets
from .surfaces import TWO_PI, Surface


@dataclass
class LevelSamples:
    """Points on F = s with their area weights (phase units), from the axis line integrals."""

    points: np.ndarray  # (k, 3) phase coordinates in [0, 2 pi)
    weights: np.ndarray  # (k,) area element of each point

    @property
    def area(self) -> float:
        return float(self.weights.sum())


def level_samples(surface: Surface, level: float, n: int = 128) -> LevelSamples:
    """Roots of F = level on n x n lines along each axis, weighted |n_a| dA (module doc)."""
    u = (np.arange(n) + 0.5) * (TWO_PI / n)
    t = np.arange(n) * (TWO_PI / n)
    dt = TWO_PI / n
    da = dt * dt
    pts, wts = [], []
    for axis in range(3):
        a, b = [k for k in range(3) if k != axis]
        coords = np.zeros((n, n, n, 3))
        coords[..., a] = u[:, None, None]
        coords[..., b] = u[None, :, None]
        coords[..., axis] = t[None, None, :]
        f = surface.value(coords[..., 0], coords[..., 1], coords[..., 2]) - level
        nxt = np.roll(f, -1, axis=2)
        i, j, k = np.nonzero((f <= 0) != (nxt <= 0))
        lo = t[k]
        f0, f1 = f[i, j, k], nxt[i, j, k]
        s = lo + dt * f0 / (f0 - f1)
        p = np.stack([u[i], u[j]], axis=1)
        point = np.zeros((len(s), 3))
        point[:, a], point[:, b] = p[:, 0], p[:, 1]

        def along(t_: np.ndarray, index: np.ndarray, point=point, axis=axis) -> tuple[np.ndarray, np.ndarray]:
            point[:, axis] = t_  # every root takes every step (stop=None): index is all of them
            return (surface.value(point[:, 0], point[:, 1], point[:, 2]) - level,
                    surface.gradient(point[:, 0], point[:, 1], point[:, 2])[:, axis])

        s, _ = newton_in_brackets(along, lo, lo + dt, s, stop=None)
        point[:, axis] = s
        grad = surface.gradient(point[:, 0], point[:, 1], point[:, 2])
        w = np.abs(grad[:, axis]) / np.maximum(np.linalg.norm(grad, axis=1), 1e-300) * da
        pts.append(np.mod(point, TWO_PI))
        wts.append(w)
    return LevelSamples(np.concatenate(pts), np.concatenate(wts))


def curvatures(surface: Surface, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean H and Gaussian K of the level surfaces through points (phase units, normal grad F)."""
    X, Y, Z = points.T
    g = surface.gradient(X, Y, Z)
    h = surface.hessian(X, Y, Z)
    g2 = np.einsum("ij,ij->i", g, g)
    gn = np.sqrt(g2)
    ghg = np.einsum("ij,ijk,ik->i", g, h, g)
    trace = np.trace(h, axis1=1, axis2=2)
    H = (ghg - g2 * trace) / (2.0 * gn ** 3)
    adj = np.empty_like(h)  # adjugate of the Hessian
    for r in range(3):
        for c in range(3):
            minor = np.delete(np.delete(h, c, axis=1), r, axis=2)
            adj[:, r, c] = (-1) ** (r + c) * (minor[:, 0, 0] * minor[:, 1, 1] - minor[:, 0, 1] * minor[:, 1, 0])
    K = np.einsum("ij,ijk,ik->i", g, adj, g) / g2 ** 2
    return H, K
