"""The seam between a field and everything built from it: an implicit field in millimetres,
and the boundaries (field, level, outward side) a network is made of.

Downstream code (the B-rep's checks, the projections onto level surfaces, the capped meshes,
the fills) reads a Field and its Boundaries, not a surface name with a cell size and a scalar
level. The built-in types and user equations are one kind of Field (SurfaceField: a Surface
of phases X = 2 pi x / L at cell size L); a Python object with the same methods is another
(make_spec(field=...)), and distance, graded and blended fields will be more.

A Field gives, at points (..., 3) in mm:
    value(points) -> (...)              F
    gradient(points) -> (..., 3)         grad F, per mm
    value_and_gradient(points)           both, in one evaluation where they share work
    hessian(points) -> (..., 3, 3)       second derivatives, per mm^2
and says
    length: float                        its length scale in mm (a cell's edge): iteration
                                         stops and sampling densities are relative to it
    period: (px, py, pz)                 its period per axis in mm, None where it has none
    symmetries: tuple | None             optional: the signed axis permutations (R, s) with
                                         F(R p) = s F(p) that it declares; None (or absent):
                                         they are found by testing F at random points
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from .surfaces import TWO_PI, Surface

MIN_PERIOD, MAX_PERIOD = 1e-3, 1e4  # mm: the cell sizes a build supports (spec.MIN_CELL_SIZE, MAX_CELL_SIZE)


@runtime_checkable
class Field(Protocol):
    """An implicit field F(x, y, z) in mm, with its exact derivatives (see the module's text)."""

    length: float
    period: tuple[float | None, float | None, float | None]

    def value(self, points: np.ndarray) -> np.ndarray: ...

    def gradient(self, points: np.ndarray) -> np.ndarray: ...

    def value_and_gradient(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...

    def hessian(self, points: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class SurfaceField:
    """A Surface of phases at cell size L, in mm: the built-in types and user equations."""

    surface: Surface
    cell_size: float

    @property
    def length(self) -> float:
        return self.cell_size

    @property
    def period(self) -> tuple[float, float, float]:
        return (self.cell_size,) * 3

    @property
    def symmetries(self) -> None:
        """Found by testing (brep/chart_symmetry.axis_symmetries)."""
        return None

    def value(self, points: np.ndarray) -> np.ndarray:
        return self.surface.field(points, self.cell_size)

    def gradient(self, points: np.ndarray) -> np.ndarray:
        return self.surface.field_gradient(points, self.cell_size)

    def value_and_gradient(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.surface.field_and_gradient(points, self.cell_size)

    def hessian(self, points: np.ndarray) -> np.ndarray:
        k = TWO_PI / self.cell_size
        p = np.asarray(points, dtype=float) * k
        return self.surface.hessian(p[..., 0], p[..., 1], p[..., 2]) * (k * k)


@dataclass(frozen=True)
class Boundary:
    """One surface bounding a network: where field = level, with the material on the side
    where side * (field - level) < 0 (the outward normal is side * grad F / |grad F|)."""

    field: Field
    level: float
    side: float

    def signed(self, f: np.ndarray) -> np.ndarray:
        """side * (F - level) from F's values: < 0 on the material's side."""
        return self.side * (f - self.level)

    def normal(self, points: np.ndarray) -> np.ndarray:
        """The outward unit normal at points (on or near the boundary)."""
        g = self.field.gradient(points)
        return self.side * g / np.maximum(np.linalg.norm(g, axis=-1, keepdims=True), 1e-300)


def levels_of(boundaries: list[Boundary]) -> list[float]:
    """The levels of the boundaries, in their order."""
    return [b.level for b in boundaries]


def field_of(boundaries: list[Boundary]) -> Field:
    """The one field all the boundaries are levels of (a network of one field)."""
    first = boundaries[0].field
    if any(b.field is not first and b.field != first for b in boundaries[1:]):
        raise ValueError("the boundaries are levels of more than one field")
    return first


def first_order_distance(boundaries: list[Boundary], points: np.ndarray) -> np.ndarray:
    """Signed distance to the material (< 0 inside it), to first order: the largest
    side * (F - level) / |grad F| over the boundaries (the material is where all are < 0).
    For a sheet (-c <= F <= c) that is (|F| - c) / |grad F|; exact only at the boundary."""
    field = field_of(boundaries)
    f = field.value(points)
    norm = np.maximum(np.linalg.norm(field.gradient(points), axis=-1), 1e-300)
    return np.max([b.signed(f) for b in boundaries], axis=0) / norm


@dataclass(frozen=True, eq=False)
class FieldSurface(Surface):
    """A periodic Field (a cube of edge L: its period on every axis) seen as a Surface of
    phases X = 2 pi x / L, for the stages that work in phases: the level solve, the valid
    range, the B-rep's skeleton and its symmetries. The field is called with points (N, 3)
    whatever shape the stage samples in. Equal only to itself (the field is whatever object
    the user made, and is taken as it is: change it after make_spec and cached ranges and
    symmetries are stale), so caches keyed by surfaces keep fields apart."""

    source: Field | None = None

    @property
    def cell_size(self) -> float:
        return float(self.source.period[0])

    def __hash__(self) -> int:
        return id(self.source)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, FieldSurface) and other.source is self.source

    def _call(self, method: str, points: np.ndarray, trailing: tuple[int, ...]) -> np.ndarray:
        """The field's method on points (..., 3) in mm, as rows (N, 3), reshaped back."""
        p = np.asarray(points, dtype=float)
        out = np.asarray(getattr(self.source, method)(p.reshape(-1, 3)), dtype=float)
        return out.reshape(p.shape[:-1] + trailing)

    def _both(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = np.asarray(points, dtype=float)
        f, g = self.source.value_and_gradient(p.reshape(-1, 3))
        return (np.asarray(f, dtype=float).reshape(p.shape[:-1]),
                np.asarray(g, dtype=float).reshape(p.shape[:-1] + (3,)))

    def _points(self, X, Y, Z) -> np.ndarray:
        X, Y, Z = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (X, Y, Z)))
        return np.stack([X, Y, Z], axis=-1) * (self.cell_size / TWO_PI)

    def value(self, X, Y, Z) -> np.ndarray:
        return self._call("value", self._points(X, Y, Z), ())

    def gradient(self, X, Y, Z) -> np.ndarray:
        return self._call("gradient", self._points(X, Y, Z), (3,)) * (self.cell_size / TWO_PI)

    def value_and_gradient(self, X, Y, Z) -> tuple[np.ndarray, np.ndarray]:
        f, g = self._both(self._points(X, Y, Z))
        return f, g * (self.cell_size / TWO_PI)

    def gradient_z(self, X, Y, Z) -> np.ndarray:
        return self.gradient(X, Y, Z)[..., 2]

    def hessian(self, X, Y, Z) -> np.ndarray:
        return self._call("hessian", self._points(X, Y, Z), (3, 3)) * (self.cell_size / TWO_PI) ** 2

    def _scale(self, cell_size: float) -> float:
        """Points given for cell size `cell_size` are this field's points times this."""
        return 1.0 if cell_size == self.cell_size else self.cell_size / cell_size

    def field(self, points: np.ndarray, cell_size: float = 1.0) -> np.ndarray:
        return self._call("value", np.asarray(points, dtype=float) * self._scale(cell_size), ())

    def field_gradient(self, points: np.ndarray, cell_size: float = 1.0) -> np.ndarray:
        k = self._scale(cell_size)
        return self._call("gradient", np.asarray(points, dtype=float) * k, (3,)) * k

    def field_and_gradient(self, points: np.ndarray, cell_size: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        k = self._scale(cell_size)
        f, g = self._both(np.asarray(points, dtype=float) * k)
        return f, g * k


def field_surface(field: object, name: str | None = None) -> FieldSurface:
    """A user's Field as a Surface, refused (InputError, one line) unless it has the protocol's
    methods, one period L on every axis within the cell sizes a build supports, finite values
    and derivatives of the promised shapes, a gradient that is F's (against central
    differences, per mm), value_and_gradient that agrees with both, a declared symmetry that
    holds, and repeats over its period (all tested now, so no error surfaces deep inside a
    build)."""
    from ..errors import InputError
    from .symmetry import agrees

    def bad(why: str) -> InputError:
        return InputError(f"field {why}", param="field")

    missing = [m for m in ("value", "gradient", "value_and_gradient", "hessian") if not callable(getattr(field, m, None))]
    if missing:
        raise bad(f"must have the methods value, gradient, value_and_gradient and hessian of points in mm "
                  f"(tpms_cad.field.protocol.Field); {type(field).__name__} lacks {', '.join(missing)}")
    try:
        period = tuple(float(p) for p in getattr(field, "period"))
    except (TypeError, ValueError, AttributeError):
        period = ()
    if len(period) != 3 or len(set(period)) != 1 or not np.isfinite(period[0]):
        raise bad(f"must repeat with one period L > 0 mm on x, y and z (a cubic cell), got period="
                  f"{getattr(field, 'period', None)!r}")
    L = period[0]
    if not MIN_PERIOD <= L <= MAX_PERIOD:
        raise bad(f"period must be from {MIN_PERIOD:g} to {MAX_PERIOD:g} mm (a cell size), got {L:g}")
    label = name or getattr(field, "name", None) or type(field).__name__
    surf = FieldSurface(name="field", label=str(label), expression=f"field:{label}", source=field)
    rng = np.random.default_rng(0)
    pts = rng.uniform(0.0, L, size=(64, 3))
    try:
        with np.errstate(all="ignore"):
            f = np.asarray(field.value(pts), dtype=float)
            g = np.asarray(field.gradient(pts), dtype=float)
            h = np.asarray(field.hessian(pts), dtype=float)
            both = field.value_and_gradient(pts)
            step = 1e-6 * L
            fd = np.stack([(np.asarray(field.value(pts + e), dtype=float) - np.asarray(field.value(pts - e), dtype=float))
                           / (2 * step) for e in np.eye(3) * step], axis=-1)
    except Exception as exc:
        raise bad(f"could not be evaluated at points of shape (64, 3) ({type(exc).__name__}: {exc})") from None
    if f.shape != (64,) or g.shape != (64, 3) or h.shape != (64, 3, 3):
        raise bad(f"value, gradient and hessian of points (N, 3) must have shapes (N,), (N, 3), (N, 3, 3); "
                  f"got {f.shape}, {g.shape}, {h.shape}")
    if not (np.all(np.isfinite(f)) and np.all(np.isfinite(g)) and np.all(np.isfinite(h))):
        raise bad("is not finite everywhere in the cell")
    scale = max(1.0, float(np.max(np.abs(f))))
    if np.ptp(f) < 1e-12 * scale:
        raise bad("is constant; it defines no surface")
    g_scale = max(float(np.max(np.abs(g))), 1e-300)
    if not np.max(np.abs(fd - g)) <= 1e-4 * g_scale:
        raise bad("gradient is not the derivative of its value per mm (checked against central differences)")
    if not (np.allclose(np.asarray(both[0], dtype=float), f, rtol=0, atol=1e-12 * scale)
            and np.allclose(np.asarray(both[1], dtype=float), g, rtol=0, atol=1e-12 * g_scale)):
        raise bad("value_and_gradient does not give what value and gradient give")
    for axis in range(3):
        moved = pts.copy()
        moved[:, axis] += L
        if not np.max(np.abs(np.asarray(field.value(moved), dtype=float) - f)) <= 1e-9 * scale:
            raise bad(f"does not repeat with its period {L:g} mm along {'xyz'[axis]}")
    for R, s in getattr(field, "symmetries", None) or ():
        R = np.asarray(R, dtype=float)
        if R.shape != (3, 3) or not np.array_equal(np.abs(R) @ np.ones(3), np.ones(3)) \
                or not agrees(s * f[None, :], np.asarray(field.value(pts @ R.T), dtype=float)[None, :])[0]:
            raise bad(f"declares a symmetry F(R p) = {s:+g} F(p) that does not hold (R = {R.tolist()})")
    return surf
