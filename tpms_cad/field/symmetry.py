"""Symmetries of F that map the volume-fraction line grid onto itself, and its line orbits.

The line integral (levelset) measures {F <= s} on n*n lines parallel to Z. A map
sigma(X, Y, Z) = (sx*A + ax*pi/2, sy*B + ay*pi/2, sz*Z + az*pi/2), (A, B) = (X, Y) or (Y, X),
with F o sigma = F carries each line onto another line of the grid (n divisible by 4) and its
m samples onto that line's samples (m divisible by 4), so both lines give the same length
from the same bracketed roots. Lines in one orbit are measured once and weighted by the
orbit's size: the built-in types have 8 (P) to 64 (D) such maps, so the line integral costs
8-64 times less and gives the same number (to rounding).

A map counts as a symmetry when F o sigma = F at random points to 1e-12 of |F|'s scale, the
same numerical test custom_surface uses for periodicity.
"""

from __future__ import annotations

import itertools
from functools import lru_cache

import numpy as np

from .surfaces import TWO_PI, Surface

_QUARTER = np.pi / 2
_TEST_POINTS = 48

# (swap, sx, sy, sz, ax, ay, az): every signed swap of X, Y with quarter-period shifts, and Z -> +-Z + shift
_CANDIDATES = np.array(
    [(sw, sx, sy, sz, ax, ay, az)
     for sw in (0, 1) for sx, sy, sz in itertools.product((1, -1), repeat=3)
     for ax, ay, az in itertools.product(range(4), repeat=3)]
)


@lru_cache(maxsize=32)
def line_symmetries(surface: Surface) -> np.ndarray:
    """The candidate maps (rows of swap, sx, sy, sz, ax, ay, az) with F o sigma = F; a group."""
    rng = np.random.default_rng(20240613)
    X, Y, Z = rng.uniform(0.0, TWO_PI, size=(3, 1, _TEST_POINTS))
    sw, sx, sy, sz, ax, ay, az = (_CANDIDATES[:, k, None] for k in range(7))
    A = np.where(sw == 1, Y, X)
    B = np.where(sw == 1, X, Y)
    base = surface.value(X, Y, Z)
    mapped = surface.value(sx * A + ax * _QUARTER, sy * B + ay * _QUARTER, sz * Z + az * _QUARTER)
    return _CANDIDATES[agrees(base, mapped)]


def agrees(base: np.ndarray, mapped: np.ndarray) -> np.ndarray:
    """Whether F at mapped points equals F at the test points (the last axis) to 1e-12 of
    |F|'s scale there: the numerical test a map must pass to count as a symmetry."""
    scale = max(1.0, float(np.max(np.abs(base))))
    return np.max(np.abs(mapped - base), axis=-1) <= 1e-12 * scale


@lru_cache(maxsize=16)
def line_orbits(surface: Surface, n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """(representative line indices i*n + j, orbit sizes) covering the n*n grid of Z lines.

    Lines are at X_i = (i + 1/2) 2pi/n; with n or m not divisible by 4 every line is its own orbit.
    """
    lines = np.arange(n * n)
    if n % 4 or m % 4:
        return lines, np.ones(n * n, dtype=np.int64)
    index = np.arange(n)
    representative = lines
    for sw, sx, sy, _, ax, ay, _ in line_symmetries(surface):
        # (i + 1/2) h -> s (i + 1/2) h + shift: index i + shift (s = 1) or n - 1 - i + shift (s = -1)
        new_a = (index if sx == 1 else n - 1 - index) + ax * (n // 4)
        new_b = (index if sy == 1 else n - 1 - index) + ay * (n // 4)
        image = (new_a[:, None] % n) * n + new_b[None, :] % n  # image of line (a, b)
        representative = np.minimum(representative, (image.T if sw else image).ravel())
    return np.unique(representative, return_counts=True)
