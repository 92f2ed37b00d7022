"""Volume fraction as a function of the level constant, and the porosity -> level solve.

Voxel counting is too coarse to certify 1e-4 in volume fraction for thin sheets, so the
volume fraction is integrated exactly along lines: on each of n*n lines parallel to Z the
roots of F = s are found (sign changes on m samples, then safeguarded Newton with the exact
dF/dZ), which gives the exact length of {F <= s} on that line; the midpoint rule over the
periodic (X, Y) plane does the rest. Its error comes from the lines that graze the surface
(the length of {F <= s} has a square-root fold there); measured against n = 640 the default
n = m = 256 is within 5e-5 in volume fraction (docs/levelset.md has the table).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.optimize import brentq

from .errors import InputError
from .surfaces import TWO_PI, Surface

NETWORKS = ("sheet", "solid")
DEFAULT_LINES = 256


@dataclass(frozen=True)
class _LineSamples:
    """F sampled on n*n lines along Z (m samples each), kept so every level reuses them."""

    surface: Surface
    n: int
    m: int
    xs: np.ndarray  # (n,) phases of the lines in X (and Y)
    zs: np.ndarray  # (m,) sample phases along each line
    values: np.ndarray  # (n, n, m)


@lru_cache(maxsize=8)
def _samples(surface: Surface, n: int, m: int) -> _LineSamples:
    xs = (np.arange(n) + 0.5) * (TWO_PI / n)
    zs = np.arange(m) * (TWO_PI / m)
    values = np.empty((n, n, m))
    for i, x in enumerate(xs):  # slice by slice keeps temporaries small
        values[i] = surface.value(np.full((n, 1), x), xs[:, None], zs[None, :])
    return _LineSamples(surface, n, m, xs, zs, values)


def fraction_below(surface: Surface, level: float, n: int = DEFAULT_LINES, m: int | None = None) -> float:
    """Volume fraction of the cell where F <= level (the exact line integral, see module doc)."""
    smp = _samples(surface, n, m or n)
    m = smp.m
    inside = smp.values <= level
    nxt = np.roll(inside, -1, axis=2)
    ups = inside & ~nxt  # F goes from <= level to > level between k and k+1
    downs = ~inside & nxt
    total = np.count_nonzero(inside[:, :, 0]) * TWO_PI
    dz = TWO_PI / m
    for mask, sign in ((ups, 1.0), (downs, -1.0)):
        i, j, k = np.nonzero(mask)
        if i.size == 0:
            continue
        f0 = smp.values[i, j, k] - level
        f1 = smp.values[i, j, (k + 1) % m] - level
        z0 = smp.zs[k]
        z = _refine_roots(surface, smp.xs[i], smp.xs[j], z0, z0 + dz, f0, f1, level)
        total += sign * float(np.sum(z))
    return total / (TWO_PI * n * n)


def _refine_roots(surface: Surface, X: np.ndarray, Y: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                  f_lo: np.ndarray, f_hi: np.ndarray, level: float, iterations: int = 6) -> np.ndarray:
    """Roots of F(X, Y, z) = level in [lo, hi] (bracketed): Newton, kept inside the bracket."""
    z = lo + (hi - lo) * f_lo / (f_lo - f_hi)
    for _ in range(iterations):
        f = surface.value(X, Y, z) - level
        fz = surface.gradient(X, Y, z)[..., 2]
        step = np.divide(f, fz, out=np.zeros_like(f), where=np.abs(fz) > 1e-300)
        z = np.clip(z - step, lo, hi)
    return z


def volume_fraction(surface: Surface, level: float, network: str = "sheet", n: int = DEFAULT_LINES) -> float:
    """Solid volume fraction: sheet = {-c <= F <= c}, solid = {F <= c}."""
    if network == "sheet":
        if level <= 0:
            return 0.0
        return fraction_below(surface, level, n) - fraction_below(surface, -level, n)
    if network == "solid":
        return fraction_below(surface, level, n)
    raise InputError(f"unknown network '{network}'; valid: {', '.join(NETWORKS)}")


def solve_level(surface: Surface, volume_fraction_target: float, network: str, bounds: tuple[float, float],
                n: int = DEFAULT_LINES) -> float:
    """The level c whose volume fraction is the target (brentq on the monotone VF(c) in bounds)."""
    lo, hi = bounds

    def residual(c: float) -> float:
        return volume_fraction(surface, c, network, n) - volume_fraction_target

    r_lo, r_hi = residual(lo), residual(hi)
    if r_lo * r_hi > 0:
        raise InputError(
            f"volume fraction {volume_fraction_target:.4f} is outside the range this {network} "
            f"{surface.name} reaches ({volume_fraction_target - r_lo:.4f} to {volume_fraction_target - r_hi:.4f})"
        )
    return float(brentq(residual, lo, hi, xtol=1e-10, rtol=1e-12))
