"""A lattice specification checked once at the door: type, network, level, size, cells.

Every command and API entry point builds a LatticeSpec first, so every bad input gets the
same one-line message naming its valid range before any work starts.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields

from .errors import InputError
from .field.connectivity import LevelRange
from .field.connectivity import level_range as _level_range
from .field.levelset import solve_level, volume_fraction
from .field.network import Network
from .field.protocol import Boundary, Field, FieldSurface, SurfaceField, field_surface
from .field.surfaces import Surface, get_surface

MAX_CELLS = 50
# OCC's own precision is an absolute 1e-7 mm: edge tolerances never go below it, so every
# tolerance must stay well above it; everything else in a build scales with the cell size.
MIN_CELL_SIZE = 1e-3  # mm: its default tolerance (1e-3 L) is then 10x OCC's precision
DEFAULT_TOLERANCE = 1e-3  # x cell size
MAX_CELL_SIZE = 1e4  # mm
MIN_TOLERANCE = 1e-6  # mm
TOLERANCE_RANGE = (1e-5, 0.05)  # x cell size: finer fits need more poles than a fit may have
MAX_PLATES = 100.0  # x cell size: compression plates thicker than this are a different model

Planes = tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]  # plane positions per axis


@dataclass(frozen=True)
class LatticeSpec:
    """What to build: a resolved level constant and the box it fills."""

    surface: Surface
    network: Network
    level: float
    volume_fraction: float
    cell_size: float
    cells: tuple[int, int, int]
    tolerance: float
    plates: float = 0.0  # mm: solid plates this thick on the bottom (z < 0) and top (z > H); 0 none
    walls: str = "levelset"  # "levelset": -c <= F <= c; "constant": within thickness / 2 of F = 0
    thickness: float = 0.0  # mm: the constant wall (walls "constant"), and level = thickness / 2

    @property
    def porosity(self) -> float:
        return 1.0 - self.volume_fraction

    @property
    def field(self) -> Field:
        """The field in mm that every stage after the level solve reads (field/protocol.py):
        the surface at the cell size, so its length is the cell size also for a user's field
        (whose points may then come in any shape (..., 3))."""
        return SurfaceField(self.surface, self.cell_size)

    @property
    def wall_surface(self) -> Surface | None:
        """With constant walls, the surface F = 0 the walls are offset from (else None)."""
        return self.surface.source.surface if self.walls == "constant" else None

    @property
    def walls_measure(self) -> tuple[Surface, float, float] | None:
        """What a check measures constant walls against: (F = 0's surface, cell size, half the
        wall); None for level-set sheets."""
        return None if self.walls != "constant" else (self.wall_surface, self.cell_size, self.level)

    @property
    def boundaries(self) -> list[Boundary]:
        """The surfaces that bound the material: (field, level, outward side) each."""
        return self.network.boundaries(self.field, self.level)

    @property
    def box_size(self) -> tuple[float, float, float]:
        return tuple(n * self.cell_size for n in self.cells)  # type: ignore[return-value]

    @property
    def cells_label(self) -> str:
        """The cell counts as written in messages and names: 2x2x2."""
        return "x".join(map(str, self.cells))

    @property
    def box_volume(self) -> float:
        """The lattice's box (plates not included): what the volume fraction is of."""
        return math.prod(self.box_size)

    @property
    def plates_volume(self) -> float:
        x, y, _ = self.box_size
        return 2.0 * x * y * self.plates

    @property
    def body_box(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """The solid's bounding box: the lattice box, grown in z by the plates."""
        x, y, h = self.box_size
        return (0.0, 0.0, -self.plates), (x, y, h + self.plates)

    @property
    def cap_planes(self) -> Planes:
        """The planes whose planar faces are caps or plate faces, not level surfaces: the box
        faces, and with plates the plates' outer faces too."""
        x, y, h = self.box_size
        z = (0.0, h) if not self.plates else (-self.plates, 0.0, h, h + self.plates)
        return (0.0, x), (0.0, y), z

    def describe(self) -> dict:
        """The design parameters, as recorded in reports and file headers."""
        d = {f.name: getattr(self, f.name) for f in fields(self)}  # shallow: a user's field is not copied
        d["surface"] = self.surface.name
        d["network"] = str(self.network)  # a plain string: reports print and compare as text
        d["equation"] = self.surface.expression
        d["porosity"] = self.porosity
        d["cells"] = list(self.cells)
        if not self.plates:
            del d["plates"]  # files and reports of plain lattices read as they did
        if self.walls == "levelset":
            del d["walls"], d["thickness"]  # likewise the level-set sheets
        return d


def _finite_number(name: str, value: float) -> float:
    """value as a float; a string, a bool or anything else is refused (no silent coercion)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InputError(f"{name} must be a number, got {value!r}", param=name)
    v = float(value)
    if not math.isfinite(v):
        raise InputError(f"{name} must be a finite number, got {value!r}", param=name)
    return v


def check_cell_size(value: float, name: str = "cell_size") -> float:
    """The cell size in mm, refused outside the range a build supports."""
    v = _finite_number(name, value)
    if not MIN_CELL_SIZE <= v <= MAX_CELL_SIZE:
        raise InputError(f"{name} must be from {MIN_CELL_SIZE:g} to {MAX_CELL_SIZE:g} mm, got {v:g}", param=name)
    return v


def tolerance_range(cell_size: float) -> tuple[float, float]:
    """(smallest, largest) tolerance in mm a build can meet for this cell size."""
    return max(TOLERANCE_RANGE[0] * cell_size, MIN_TOLERANCE), TOLERANCE_RANGE[1] * cell_size


def porosity_range(surface: Surface, network: str | Network) -> tuple[float, float]:
    """(lowest, highest) porosity where the network is one piece with open pores (open interval)."""
    network = Network.parse(network)
    rng = level_range(surface, network)
    if network is Network.SHEET:
        return 1.0 - volume_fraction(surface, rng.high, network), 1.0
    return 1.0 - volume_fraction(surface, rng.high, network), 1.0 - volume_fraction(surface, rng.low, network)


def level_range(surface: Surface, network: str | Network) -> LevelRange:
    return _level_range(surface, Network.parse(network))


def _cells(cells: int | tuple[int, ...] | list[int]) -> tuple[int, int, int]:
    if isinstance(cells, (str, bytes)):
        raise InputError(f"cells must be whole numbers from 1 to {MAX_CELLS}, got {cells!r}", param="cells")
    values = [cells] if isinstance(cells, numbers.Real) else list(cells)
    if len(values) not in (1, 3):
        raise InputError(f"cells takes one number or three (nx ny nz), got {len(values)}", param="cells")
    out = []
    for v in values:
        f = _finite_number("cells", v)
        if f != int(f) or not 1 <= f <= MAX_CELLS:
            raise InputError(f"cells must be whole numbers from 1 to {MAX_CELLS}, got {v!r}", param="cells")
        out.append(int(f))
    return tuple(out * 3 if len(out) == 1 else out)  # type: ignore[return-value]


def _no_valid_range(surface: Surface, network: str) -> InputError:
    """Why a surface has no usable level at all (rather than an empty 'a < porosity < a')."""
    from .field.expression import PHASE_SYMBOLS

    if isinstance(surface, FieldSurface):
        return InputError(f"the field {surface.label} has no usable {network} network: at no level are the solid "
                          "and its pores each one piece through x, y and z", param="field")
    unused = [str(s) for s in PHASE_SYMBOLS if s not in surface._sympy.free_symbols]
    why = (f"it does not depend on {', '.join(unused)}" if unused else
           "at no level are the solid and its pores each one piece through x, y and z")
    return InputError(f"the {surface.name} surface has no usable {network} network: {why}",
                      param="equation" if surface.name == "custom" else "type")


def make_spec(
    type: str | None = None,
    *,
    equation: str | None = None,
    field: Field | None = None,
    network: str | Network = "sheet",
    porosity: float | None = None,
    level: float | None = None,
    cell_size: float | None = None,
    cells: int | tuple[int, ...] = 1,
    tolerance: float | None = None,
    plates: float = 0.0,
    walls: str | None = None,
    thickness: float | None = None,
) -> LatticeSpec:
    """Check every input and solve the level constant for the porosity (or the reverse).

    Args:
        type: a built-in type (gyroid, diamond, primitive, iwp, frd, lidinoid, or P, G, D, I-WP, ...),
            or None with equation.
        equation: your own 2 pi-periodic F(X, Y, Z), X = 2 pi x / L.
        field: or your own field as a Python object in mm (tpms_cad.field.protocol.Field:
            value, gradient, value_and_gradient, hessian of points, one period L on every
            axis); the cell size is its period.
        network: "sheet" (-c <= F <= c) or "solid" (F <= c), or a Network.
        porosity / level: exactly one; the other is solved (valid ranges depend on type and network).
        cell_size: cell edge in mm (default 1, or the field's period); cells: N or (NX, NY, NZ); tolerance: allowed deviation in mm
            (default 1e-3 x cell size).
        plates: thickness in mm of solid plates on the bottom and top faces (the chapter's
            compression set-up), fused to the lattice; 0 for none.
        walls: "levelset" (the sheet -c <= F <= c, whose wall varies; the default) or
            "constant" (the chapter's bilayer: every point within thickness / 2 of F = 0;
            sheets only; the default when a thickness is given).
        thickness: the constant wall in mm (implies walls "constant"); or give the porosity
            and it is solved (Steiner's formula, field/walls.py).
    Returns:
        LatticeSpec, the one validated description every builder takes.
    Raises:
        InputError: any input outside its range; the message names the parameter and the range.
    """
    if field is not None:
        if type is not None or equation is not None:
            raise InputError("give one of type, equation and field", param="field")
        surface = field_surface(field)
        if cell_size is not None and _finite_number("cell_size", cell_size) != surface.cell_size:
            raise InputError(f"cell_size is the field's period, {surface.cell_size:g} mm; got {cell_size!r}",
                             param="cell_size")
        cell_size = surface.cell_size
    else:
        surface = get_surface(type, equation)
    if cell_size is None:
        cell_size = 1.0
    network = Network.parse(network)
    rng = level_range(surface, network)
    if not rng.low < rng.high:
        raise _no_valid_range(surface, network)
    cell_size = check_cell_size(cell_size)
    cell_tuple = _cells(cells)
    if tolerance is None:
        tolerance = DEFAULT_TOLERANCE * cell_size
    tolerance = _finite_number("tolerance", tolerance)
    t_lo, t_hi = tolerance_range(cell_size)
    if not t_lo <= tolerance <= t_hi:
        raise InputError(
            f"tolerance must be from {t_lo:g} to {t_hi:g} mm ({TOLERANCE_RANGE[0]:g} to {TOLERANCE_RANGE[1]:g} "
            f"x cell size, at least {MIN_TOLERANCE:g} mm), got {tolerance:g}", param="tolerance")
    plates = check_plates(plates, tolerance, cell_size)
    if thickness is not None or (walls is not None and str(walls).lower() != "levelset"):
        return _constant_walls(surface, network, walls, thickness, porosity, level, field, cell_size, cell_tuple,
                               float(tolerance), plates)
    if (porosity is None) == (level is None):
        raise InputError("give exactly one of porosity and level", param="porosity")
    what = f"{network} {surface.name}"
    if level is not None:
        c = _finite_number("level", level)
        if not rng.low < c < rng.high:
            raise InputError(
                f"level {c:g} is outside the range where the {what} is one piece with open pores: "
                f"{rng.low:.4f} < level < {rng.high:.4f}", param="level")
        vf = volume_fraction(surface, c, network)
    else:
        p = _finite_number("porosity", porosity)
        lo, hi = porosity_range(surface, network)
        if not lo < p < hi:
            raise InputError(
                f"porosity {p:g} is outside the range where the {what} is one piece with open pores: "
                f"{lo:.4f} < porosity < {hi:.4f}", param="porosity")
        vf = 1.0 - p
        c = solve_level(surface, vf, network, (rng.low, rng.high))
    return LatticeSpec(surface, network, float(c), float(vf), cell_size, cell_tuple, float(tolerance), plates)


def check_plates(value: float, tolerance: float, cell_size: float) -> float:
    """Plate thickness in mm: 0 (none), or from 10 x the tolerance to MAX_PLATES x the cell size."""
    return check_wall("plates", value, tolerance, MAX_PLATES * cell_size, f"{MAX_PLATES:g} x cell size")


def check_wall(name: str, value: float, tolerance: float, upper: float, upper_is: str) -> float:
    """A solid wall's thickness in mm (plates, a skin): 0 for none, else from 10 x the tolerance
    (thinner is below what the fits resolve) to `upper` (what `upper_is` says it is)."""
    v = _finite_number(name, value)
    lo = 10.0 * tolerance
    if v != 0.0 and not lo <= v <= upper:
        raise InputError(f"{name} must be 0 (none) or from {lo:g} to {upper:.4g} mm (10 x tolerance to "
                         f"{upper_is}), got {v:g}", param=name)
    return v


WALLS = ("levelset", "constant")


def _constant_walls(surface: Surface, network: Network, walls: str, thickness: float | None,
                    porosity: float | None, level: float | None, field, cell_size: float,
                    cells: tuple[int, int, int], tolerance: float, plates: float) -> LatticeSpec:
    """The spec of a constant-wall sheet: the surface's signed distance (field/distance.py)
    with levels +-thickness / 2, the thickness given or solved from the porosity."""
    from .field.distance import DistanceField
    from .field.walls import constant_walls

    kind = "constant" if walls is None else str(walls).lower()
    if kind not in WALLS:
        raise InputError(f"walls must be one of {', '.join(WALLS)}, got {walls!r}", param="walls")
    if kind == "levelset":
        raise InputError("a thickness makes constant walls, not level-set ones: leave out walls levelset, or "
                         "say constant", param="thickness")
    if field is not None:
        raise InputError("constant walls are offset from a built-in type's or an equation's F = 0, not a field",
                         param="field")
    if network is not Network.SHEET:
        raise InputError("walls constant are a sheet's (the band around F = 0); a solid network has no wall",
                         param="walls")
    if level is not None:
        raise InputError("a level sets the level-set sheet; constant walls take a thickness or a porosity",
                         param="level")
    if (thickness is None) == (porosity is None):
        raise InputError("give exactly one of thickness and porosity for constant walls", param="thickness")
    t, vf = constant_walls(surface, thickness=None if thickness is None else _finite_number("thickness", thickness),
                           porosity=None if porosity is None else _finite_number("porosity", porosity),
                           cell_size=cell_size)
    if t < 10.0 * tolerance:
        raise InputError(f"a wall of {t:.4g} mm is thinner than 10 x the tolerance ({10 * tolerance:g} mm), below "
                         "what the fits resolve: a finer tolerance or a thicker wall", param="thickness")
    view = FieldSurface(name=surface.name, label=surface.label, expression=surface.expression,
                        aliases=surface.aliases, source=DistanceField(surface, cell_size, t / 2))
    return LatticeSpec(view, Network.SHEET, t / 2, float(vf), cell_size, cells, tolerance, plates,
                       walls="constant", thickness=float(t))
