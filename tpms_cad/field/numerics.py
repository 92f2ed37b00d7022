"""Level-set numerics the construction shares: Newton projection onto F = level, and Newton
roots inside brackets along lines.

Users: mesh.capped (STL vertices onto the levels), brep.cells (level-curve points in their box
face), field.levelset (volume-fraction roots along z) and analysis.morphology (area samples).
analysis.verify.level_set_distance is deliberately not one of them: the independent check must
not share code with what it checks, so a bug here cannot hide itself there.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from .protocol import Field


def project_onto_levels(field: Field, points: np.ndarray, levels: np.ndarray | float,
                        keep: np.ndarray | None = None, iterations: int = 4,
                        max_step: float | None = None) -> np.ndarray:
    """Newton steps p -= (F(p) - level) grad F / |grad F|^2 (mm), per point.

    levels: one level or one per point. keep: (N, 3) mask of the coordinates each point may move
    along (a point on a plane stays in it). max_step clips each coordinate's step (mm), so a point
    far from the surface cannot jump to another sheet. A point whose (kept) gradient is below
    1e-150 does not move (the level curves' copy used to divide by max(|g|^2, 1e-300) there).
    """
    p = np.array(points, dtype=float)
    for _ in range(iterations):
        f, g = field.value_and_gradient(p)
        f = f - levels
        if keep is not None:
            g = np.where(keep, g, 0.0)
        g2 = np.einsum("ij,ij->i", g, g)
        step = np.divide(f, g2, out=np.zeros_like(f), where=g2 > 1e-300)[:, None] * g
        if max_step is not None:
            step = np.clip(step, -max_step, max_step)
        p -= step
    return p


def newton_in_brackets(value_and_slope: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]],
                       lo: np.ndarray, hi: np.ndarray, start: np.ndarray, iterations: int = 6,
                       stop: float | None = 1e-14) -> tuple[np.ndarray, np.ndarray]:
    """Roots t of g(t) = 0, one per bracket [lo, hi], by Newton kept inside the bracket.

    value_and_slope(t, index) gives g and dg/dt at the points `index` (of the brackets) placed
    at t. A root leaves the iteration once its step is at most `stop` (None: every root takes
    every iteration). Returns the roots and the slope at each one's last iterate. Unlike
    field.roots.bracketed_roots (Newton safeguarded by bisection, for brackets that may hold a
    steep or flat stretch), this takes plain Newton steps from a close start.
    """
    t = np.array(start, dtype=float)
    slope = np.zeros_like(t)
    active = np.arange(t.size)
    for _ in range(iterations):
        g, d = value_and_slope(t[active], active)
        step = np.divide(g, d, out=np.zeros_like(g), where=np.abs(d) > 1e-300)
        t[active] = np.clip(t[active] - step, lo[active], hi[active])
        slope[active] = d
        if stop is not None:
            active = active[np.abs(step) > stop]
            if active.size == 0:
                break
    return t, slope
