"""A lattice specification checked once at the door: type, network, level, size, cells.

Every command and API entry point builds a LatticeSpec first, so every bad input gets the
same one-line message naming its valid range before any work starts.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from .connectivity import LevelRange
from .connectivity import level_range as _level_range
from .errors import InputError
from .levelset import NETWORKS, solve_level, volume_fraction
from .surfaces import Surface, get_surface

MAX_CELLS = 50


@dataclass(frozen=True)
class LatticeSpec:
    """What to build: a resolved level constant and the box it fills."""

    surface: Surface
    network: str
    level: float
    volume_fraction: float
    cell_size: float
    cells: tuple[int, int, int]
    tolerance: float

    @property
    def porosity(self) -> float:
        return 1.0 - self.volume_fraction

    @property
    def box_size(self) -> tuple[float, float, float]:
        return tuple(n * self.cell_size for n in self.cells)  # type: ignore[return-value]

    @property
    def box_volume(self) -> float:
        return math.prod(self.box_size)

    def describe(self) -> dict:
        """The design parameters, as recorded in reports and file headers."""
        d = asdict(self)
        d["surface"] = self.surface.name
        d["equation"] = self.surface.expression
        d["porosity"] = self.porosity
        d["cells"] = list(self.cells)
        return d


def _finite_number(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise InputError(f"{name} must be a finite number, got {value!r}")
    return v


def porosity_range(surface: Surface, network: str) -> tuple[float, float]:
    """(lowest, highest) porosity where the network is one piece with open pores (open interval)."""
    rng = level_range(surface, network)
    if network == "sheet":
        return 1.0 - volume_fraction(surface, rng.high, "sheet"), 1.0
    return 1.0 - volume_fraction(surface, rng.high, "solid"), 1.0 - volume_fraction(surface, rng.low, "solid")


def level_range(surface: Surface, network: str) -> LevelRange:
    if network not in NETWORKS:
        raise InputError(f"unknown --network '{network}'; valid: {', '.join(NETWORKS)}")
    return _level_range(surface, network)


def _cells(cells: int | tuple[int, ...] | list[int]) -> tuple[int, int, int]:
    values = [cells] if isinstance(cells, (int, float, str)) else list(cells)
    if len(values) not in (1, 3):
        raise InputError(f"--cells takes one number or three (nx ny nz), got {len(values)}")
    out = []
    for v in values:
        f = _finite_number("--cells", v)
        if f != int(f) or not 1 <= f <= MAX_CELLS:
            raise InputError(f"--cells must be whole numbers from 1 to {MAX_CELLS}, got {v!r}")
        out.append(int(f))
    return tuple(out * 3 if len(out) == 1 else out)  # type: ignore[return-value]


def make_spec(
    type: str | None = None,
    *,
    equation: str | None = None,
    network: str = "sheet",
    porosity: float | None = None,
    level: float | None = None,
    cell_size: float = 1.0,
    cells: int | tuple[int, ...] = 1,
    tolerance: float | None = None,
) -> LatticeSpec:
    """Check every input and solve the level constant for the porosity (or the reverse)."""
    surface = get_surface(type, equation)
    network = str(network).lower()
    rng = level_range(surface, network)
    cell_size = _finite_number("--cell-size", cell_size)
    if cell_size <= 0 or cell_size > 1e4:
        raise InputError(f"--cell-size must be > 0 and <= 10000 mm, got {cell_size:g}")
    cell_tuple = _cells(cells)
    if tolerance is None:
        tolerance = 1e-3 * cell_size
    tolerance = _finite_number("--tolerance", tolerance)
    if not 1e-7 * cell_size <= tolerance <= 0.05 * cell_size:
        raise InputError(
            f"--tolerance must be from {1e-7 * cell_size:g} to {0.05 * cell_size:g} mm "
            f"(1e-7 to 0.05 x cell size), got {tolerance:g}"
        )
    if (porosity is None) == (level is None):
        raise InputError("give exactly one of --porosity and --level")
    what = f"{network} {surface.name}"
    if level is not None:
        c = _finite_number("--level", level)
        if not rng.low < c < rng.high:
            raise InputError(
                f"--level {c:g} is outside the range where the {what} is one piece with open pores: "
                f"{rng.low:.4f} < level < {rng.high:.4f}"
            )
        vf = volume_fraction(surface, c, network)
    else:
        p = _finite_number("--porosity", porosity)
        lo, hi = porosity_range(surface, network)
        if not lo < p < hi:
            raise InputError(
                f"--porosity {p:g} is outside the range where the {what} is one piece with open pores: "
                f"{lo:.4f} < porosity < {hi:.4f}"
            )
        vf = 1.0 - p
        c = solve_level(surface, vf, network, (rng.low, rng.high))
    return LatticeSpec(surface, network, float(c), float(vf), cell_size, cell_tuple, float(tolerance))
