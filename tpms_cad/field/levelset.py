"""Volume fraction as a function of the level constant, and the porosity -> level solve.

Voxel counting is too coarse to certify 1e-4 in volume fraction for thin sheets, so the
volume fraction is integrated exactly along lines: on each of n*n lines parallel to Z the
roots of F = s are found (sign changes on m samples, then safeguarded Newton with the exact
dF/dZ), which gives the exact length of {F <= s} on that line; the midpoint rule over the
periodic (X, Y) plane does the rest. Its error comes from the lines that graze the surface
(the length of {F <= s} has a square-root fold there); the default n = m = 256 is set by
the convergence table against n = 640 in docs/levelset.md.

Lines that a symmetry of F maps onto each other have the same length, so one line per orbit
is measured and weighted by the orbit's size (symmetry.py): the same sum to rounding (1e-15),
8 to 64 times cheaper for the built-in types.

The roots also give the slope: a root moves by ds/|dF/dZ| when the level moves by ds, so
dVF/ds is the sum of 1/|dF/dZ| over the roots. solve_level takes Newton steps on this very
function from a coarse (n = 64) solve, so its level is the root of the n = 256 volume
fraction to ~1e-13 in c (brentq's xtol was 1e-10), in a handful of evaluations.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..errors import InputError
from .network import Network
from .numerics import newton_in_brackets
from .roots import bracketed_roots
from .surfaces import TWO_PI, Surface
from .symmetry import line_orbits

NETWORKS = tuple(n.value for n in Network)
DEFAULT_LINES = 256
_CHUNK = 1024  # lines per evaluation of F when sampling
_COARSE_LINES = 64  # where the Newton solve starts: ~1e-3 from the n = 256 root, and cheap


@dataclass(frozen=True)
class _LineSamples:
    """F sampled along Z on one line per symmetry orbit of the n*n grid, kept for every level."""

    n: int
    m: int
    x: np.ndarray  # (L,) phases of the representative lines in X
    y: np.ndarray  # (L,) ... and in Y
    weights: np.ndarray  # (L,) lines in each representative's orbit (they sum to n*n)
    zs: np.ndarray  # (m,) sample phases along each line
    values: np.ndarray  # (L, m)


@lru_cache(maxsize=8)
def _samples(surface: Surface, n: int, m: int) -> _LineSamples:
    grid = (np.arange(n) + 0.5) * (TWO_PI / n)
    zs = np.arange(m) * (TWO_PI / m)
    lines, weights = line_orbits(surface, n, m)
    x, y = grid[lines // n], grid[lines % n]
    values = np.empty((lines.size, m))
    for s in range(0, lines.size, _CHUNK):  # chunks keep temporaries small
        values[s:s + _CHUNK] = surface.value(x[s:s + _CHUNK, None], y[s:s + _CHUNK, None], zs[None, :])
    return _LineSamples(n, m, x, y, weights.astype(float), zs, values)


@lru_cache(maxsize=64)
def _below(surface: Surface, level: float, n: int, m: int) -> tuple[float, float]:
    """(fraction of F <= level, its derivative in level); cached: ranges and solves revisit levels."""
    smp = _samples(surface, n, m)
    flat_values = smp.values.reshape(-1)
    inside = smp.values <= level
    cross = np.empty_like(inside)  # F crosses the level between samples k and k+1 (periodic)
    np.not_equal(inside[:, :-1], inside[:, 1:], out=cross[:, :-1])
    np.not_equal(inside[:, -1], inside[:, 0], out=cross[:, -1])
    at = np.flatnonzero(cross)
    line, k = np.divmod(at, m)
    nxt = np.where(k == m - 1, at + 1 - m, at + 1)
    f0 = flat_values[at] - level
    f1 = flat_values[nxt] - level
    lo = smp.zs[k]
    hi = lo + TWO_PI / m
    z, dfdz = _refine_roots(surface, smp.x[line], smp.y[line], lo, hi, f0, f1, level)
    w = smp.weights[line]
    # F goes up through the level where f0 <= 0: {F <= level} ends there (+z), else starts (-z)
    total = TWO_PI * float(np.dot(smp.weights, inside[:, 0])) + float(np.dot(w, np.where(f0 <= 0, z, -z)))
    # a root Newton left clipped at a bracket end does not move with the level (a sample on it
    # does); one with dF/dZ = 0 exactly (a tangent line through a sample) would make the slope inf
    off = 1e-12 * (1.0 + abs(level))
    moving = ~(((z == lo) & (np.abs(f0) > off)) | ((z == hi) & (np.abs(f1) > off))) & (dfdz != 0)
    slope = float(np.dot(w[moving], 1.0 / np.abs(dfdz[moving])))
    scale = TWO_PI * n * n
    return total / scale, slope / scale


def _refine_roots(surface: Surface, X: np.ndarray, Y: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                  f_lo: np.ndarray, f_hi: np.ndarray, level: float) -> tuple[np.ndarray, np.ndarray]:
    """Roots of F(X, Y, z) = level in [lo, hi] (bracketed), from the secant point; a root stops
    once its step is below 1e-14 (the next would be below rounding). Returns the roots and dF/dZ
    at each one's last iterate (the slope's weights)."""
    def along_z(z: np.ndarray, index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return surface.value(X[index], Y[index], z) - level, surface.gradient_z(X[index], Y[index], z)

    return newton_in_brackets(along_z, lo, hi, lo + (hi - lo) * f_lo / (f_lo - f_hi))


def volume_fraction(surface: Surface, level: float, network: str = "sheet", n: int = DEFAULT_LINES) -> float:
    """Solid volume fraction: sheet = {-c <= F <= c}, solid = {F <= c}."""
    return volume_fraction_slope(surface, level, network, n)[0]


def volume_fraction_slope(surface: Surface, level: float, network: str = "sheet",
                          n: int = DEFAULT_LINES) -> tuple[float, float]:
    """(VF(c), dVF/dc) from one set of roots; the slope makes Newton steps on VF cheap."""
    network = Network.parse(network)
    c = float(level)
    if network is Network.SOLID:
        return _below(surface, c, n, n)
    if c <= 0:
        return 0.0, 0.0
    upper, lower = _below(surface, c, n, n), _below(surface, -c, n, n)
    return upper[0] - lower[0], upper[1] + lower[1]


def solve_level(surface: Surface, volume_fraction_target: float, network: str, bounds: tuple[float, float],
                n: int = DEFAULT_LINES) -> float:
    """The level c in bounds whose volume fraction is the target.

    Newton on the monotone VF(c) with its exact slope, started from the same solve at n = 64
    (cheap, ~1e-3 off), safeguarded by bisection (roots.py): VF jumps by up to ~2e-6 where
    grazing lines gain a root pair, and there the bracket still closes on the jump.
    """
    network = Network.parse(network)
    lo, hi = bounds
    target = float(volume_fraction_target)
    vf_lo, vf_hi = volume_fraction(surface, lo, network, n), volume_fraction(surface, hi, network, n)
    if not vf_lo <= target <= vf_hi:
        raise InputError(
            f"volume fraction {target:.4f} is outside the range this {network} "
            f"{surface.name} reaches ({vf_lo:.4f} to {vf_hi:.4f})"
        )
    def residual(c: np.ndarray, index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        vf, slope = volume_fraction_slope(surface, float(c[0]), network, n)
        return np.array([vf - target]), np.array([slope])

    start = [_coarse_start(surface, target, network, bounds, (vf_lo, vf_hi))] if n > _COARSE_LINES else None
    return float(bracketed_roots(residual, [lo], [hi], [vf_lo - target], [vf_hi - target], 1e-13, start)[0])


def _coarse_start(surface: Surface, target: float, network: str, bounds: tuple[float, float],
                  reach: tuple[float, float]) -> float:
    """The solve on the n = 64 volume fraction, stretched to the fine one's values at the
    bounds (reach) so that it brackets every target the fine one reaches, right up to the ends."""
    lo, hi = bounds
    coarse_lo, coarse_hi = (volume_fraction(surface, c, network, _COARSE_LINES) for c in bounds)
    if not coarse_hi > coarse_lo:
        return 0.5 * (lo + hi)
    stretch = (reach[1] - reach[0]) / (coarse_hi - coarse_lo)

    def coarse(c: np.ndarray, index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        vf, slope = volume_fraction_slope(surface, float(c[0]), network, _COARSE_LINES)
        return np.array([reach[0] + (vf - coarse_lo) * stretch - target]), np.array([slope * stretch])

    return float(bracketed_roots(coarse, [lo], [hi], [reach[0] - target], [reach[1] - target], 1e-8)[0])
