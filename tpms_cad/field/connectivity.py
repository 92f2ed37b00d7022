"""Where a network stays one connected piece with open pores (the chapter's Fig. 3.10).

The topology of {F <= c} and {F > c} changes only where c passes a critical value of F
(Morse theory), so the valid level range is bounded by critical values. They are found
exactly (Newton on grad F = 0 with the exact Hessian, from every grid minimum of |grad F|);
between two consecutive critical values one percolation test on a grid settles the
topology for the whole interval, far from any pinch-off where a grid could be fooled.

That is too slow for every command, so the built-in types read their ranges from
data/level_ranges.json, written by this same code (scripts/make_level_ranges.py; a test
recomputes it). level_range is the entry point; it computes whatever is not in the file.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

import numpy as np

from .network import Network
from .surfaces import TWO_PI, Surface

_PERCOLATION_GRID = 48  # samples per period; the test grid spans two periods per axis
RANGES_FILE = "data/level_ranges.json"  # inside the package


@lru_cache(maxsize=32)
def critical_values(surface: Surface, grid: int = 48, starts: int = 20) -> tuple[float, ...]:
    """Sorted distinct values of F at its critical points (grad F = 0).

    Newton starts from every minimum of |grad F| on a fine grid and from every point of a
    coarse one: close pairs of critical points (the lidinoid has them) hide from either alone.
    """
    g = np.arange(grid) * (TWO_PI / grid)
    X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
    grad2 = np.sum(surface.gradient(X, Y, Z) ** 2, axis=-1)
    from scipy import ndimage  # here: built-in types read their ranges from the data file

    local_min = grad2 == ndimage.minimum_filter(grad2, size=3, mode="wrap")
    coarse = (np.arange(starts) + 0.25) * (TWO_PI / starts)
    cX, cY, cZ = np.meshgrid(coarse, coarse, coarse, indexing="ij")
    p = np.concatenate([
        np.stack([X[local_min], Y[local_min], Z[local_min]], axis=-1),
        np.stack([cX.ravel(), cY.ravel(), cZ.ravel()], axis=-1),
    ])
    for _ in range(60):
        grad = surface.gradient(p[:, 0], p[:, 1], p[:, 2])
        hess = surface.hessian(p[:, 0], p[:, 1], p[:, 2])
        p = p - np.clip(_solve(hess, grad), -0.3, 0.3)
    grad = surface.gradient(p[:, 0], p[:, 1], p[:, 2])
    ok = np.linalg.norm(grad, axis=-1) < 1e-9
    return tuple(_distinct(np.sort(surface.value(p[ok, 0], p[ok, 1], p[ok, 2]))))


def _distinct(sorted_values) -> list[float]:
    """Sorted values with near-duplicates (within 1e-7) merged."""
    distinct: list[float] = []
    for v in sorted_values:
        if not distinct or v - distinct[-1] > 1e-7:
            distinct.append(float(v))
    return distinct


def _solve(hess: np.ndarray, grad: np.ndarray) -> np.ndarray:
    """Newton steps H^-1 g, damped where H is singular (degenerate critical points)."""
    reg = hess + 1e-12 * np.eye(3)
    try:
        return np.linalg.solve(reg, grad[..., None])[..., 0]
    except np.linalg.LinAlgError:
        return np.stack([np.linalg.lstsq(h, v, rcond=None)[0] for h, v in zip(reg, grad)])


def percolates(mask: np.ndarray) -> bool:
    """True when one component of mask spans the box along each of the three axes."""
    from scipy import ndimage

    labels, count = ndimage.label(mask)
    if count == 0:
        return False
    for axis in range(3):
        first = np.unique(np.take(labels, 0, axis=axis))
        last = np.unique(np.take(labels, -1, axis=axis))
        if not (set(first[first > 0]) & set(last[last > 0])):
            return False
    return True


@lru_cache(maxsize=8)
def _double_period_field(surface: Surface) -> np.ndarray:
    g = (np.arange(2 * _PERCOLATION_GRID) + 0.5) * (TWO_PI / _PERCOLATION_GRID)
    return surface.value(g[:, None, None], g[None, :, None], g[None, None, :])


@dataclass(frozen=True)
class LevelRange:
    """Open interval (low, high) of level constants c where the network is valid."""

    low: float
    high: float


def level_range(surface: Surface, network: str) -> LevelRange:
    """valid_level_range, read from the shipped file when it holds this surface's expression."""
    shipped = shipped_level_ranges().get(surface.expression)
    if shipped is not None and network in shipped:
        return shipped[network]
    return valid_level_range(surface, network)


@lru_cache(maxsize=1)
def shipped_level_ranges() -> dict[str, dict[str, LevelRange]]:
    """{expression: {network: LevelRange}} from RANGES_FILE (keyed by expression: an edited
    built-in formula misses the file and is computed, and the test flags the stale entry)."""
    text = resources.files("tpms_cad").joinpath(RANGES_FILE).read_text(encoding="utf-8")
    return {
        entry["expression"]: {net: LevelRange(*bounds) for net, bounds in entry["ranges"].items()}
        for entry in json.loads(text)["surfaces"].values()
    }


def _solid_ok(field: np.ndarray, c: float) -> bool:
    return percolates(field <= c) and percolates(field > c)


def _sheet_ok(field: np.ndarray, c: float) -> bool:
    sheet = np.abs(field) <= c
    return percolates(sheet) and percolates(field > c) and percolates(field < -c)


@lru_cache(maxsize=32)
def valid_level_range(surface: Surface, network: str) -> LevelRange:
    """The widest interval of levels, bounded by critical values, where the network is valid.

    solid {F <= c}: the solid and the void {F > c} both percolate.
    sheet {-c <= F <= c}: the sheet and both pore networks {F > c}, {F < -c} percolate; c > 0.
    """
    field = _double_period_field(surface)
    crit = critical_values(surface)
    if Network.parse(network) is Network.SHEET:
        bounds = _distinct(sorted([0.0] + [abs(v) for v in crit]))  # -c passes the negative ones
        ok = [_sheet_ok(field, 0.5 * (a + b)) for a, b in zip(bounds[:-1], bounds[1:])]
        high = 0.0
        for (a, b), good in zip(zip(bounds[:-1], bounds[1:]), ok):
            if not good:
                break
            high = b
        return LevelRange(0.0, high)
    intervals = list(zip(crit[:-1], crit[1:]))
    good = [(a, b) for a, b in intervals if _solid_ok(field, 0.5 * (a + b))]
    if not good:
        return LevelRange(0.0, 0.0)
    # merge adjacent good intervals and take the one containing the most range
    merged: list[list[float]] = []
    for a, b in good:
        if merged and abs(merged[-1][1] - a) < 1e-12:
            merged[-1][1] = b
        else:
            merged.append([a, b])
    low, high = max(merged, key=lambda ab: ab[1] - ab[0])
    return LevelRange(low, high)
