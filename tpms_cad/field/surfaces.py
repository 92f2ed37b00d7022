"""The TPMS level-set functions of the chapter's Table 3.1, with exact derivatives.

Every surface is a function F of the phases X = 2*pi*x/L, Y = 2*pi*y/L, Z = 2*pi*z/L,
2*pi-periodic in each. Built-in types and user equations go through the same path:
a sympy expression, differentiated exactly, lambdified to vectorised numpy.

I-WP uses the Table 3.1 form 2(cXcY+cYcZ+cZcX) - (c2X+c2Y+c2Z). The chapter's Eq. 3.5 writes
cos^2 where Table 3.1 has cos 2X; that form differs by a constant shift and puts level 0 at
the function's maximum, so only the Table 3.1 form matches the level constants of Table 3.2.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Callable

import numpy as np

from ..errors import InputError

TWO_PI = 2.0 * np.pi

# name, label, aliases, Table 3.1 expression
_BUILTIN = [
    ("primitive", "P", ("p", "schwarz-p", "schwarz_p"), "cos(X) + cos(Y) + cos(Z)"),
    ("gyroid", "G", ("g",), "sin(X)*cos(Y) + sin(Z)*cos(X) + sin(Y)*cos(Z)"),
    ("diamond", "D", ("d", "schwarz-d", "schwarz_d"), "cos(X)*cos(Y)*cos(Z) - sin(X)*sin(Y)*sin(Z)"),
    ("iwp", "I-WP", ("i-wp", "i_wp", "iw-p"),
     "2*(cos(X)*cos(Y) + cos(Y)*cos(Z) + cos(Z)*cos(X)) - (cos(2*X) + cos(2*Y) + cos(2*Z))"),
    ("frd", "F-RD", ("f-rd", "f_rd"),
     "4*cos(X)*cos(Y)*cos(Z) - (cos(2*X)*cos(2*Y) + cos(2*X)*cos(2*Z) + cos(2*Y)*cos(2*Z))"),
    ("lidinoid", "L", ("l",),
     "0.5*(sin(2*X)*cos(Y)*sin(Z) + sin(2*Y)*cos(Z)*sin(X) + sin(2*Z)*cos(X)*sin(Y))"
     " - 0.5*(cos(2*X)*cos(2*Y) + cos(2*Y)*cos(2*Z) + cos(2*Z)*cos(2*X)) + 0.15"),
]


def lambdified(expression: str, kind: str, generated: bool = True) -> Callable:
    """F ("value"), its gradient, both ("value_gradient"), dF/dZ ("dz") or Hessian as a
    vectorised numpy function of (X, Y, Z). Built-in expressions come from surface_code.py
    (generated from these same expressions), others from sympy: sympy is slow to import,
    so only custom equations pay for it."""
    from .surface_code import FUNCTIONS

    if generated and (expression, kind) in FUNCTIONS:
        return FUNCTIONS[(expression, kind)]
    import sympy as sp

    from .expression import PHASE_SYMBOLS, parse_equation

    F = parse_equation(expression)
    if kind == "value":
        out = F
    elif kind == "gradient":
        out = [sp.diff(F, s) for s in PHASE_SYMBOLS]
    elif kind == "value_gradient":  # one pass: the terms F and its gradient share (half the work)
        out = [F] + [sp.diff(F, s) for s in PHASE_SYMBOLS]
    elif kind == "dz":
        out = sp.diff(F, PHASE_SYMBOLS[2])
    elif kind == "hessian":
        # abs() differentiates to sign() and then to DiracDelta, which numpy cannot evaluate;
        # it is zero everywhere but on the kink, which is what a sampled Hessian sees
        out = [[sp.diff(F, a, b).replace(sp.DiracDelta, lambda *_: sp.S.Zero) for b in PHASE_SYMBOLS]
               for a in PHASE_SYMBOLS]
    else:
        raise ValueError(f"unknown kind {kind!r}")
    return sp.lambdify(PHASE_SYMBOLS, out, "numpy", cse=True)


def _full(part, X: np.ndarray, Y: np.ndarray, Z: np.ndarray) -> np.ndarray:
    """A generated function's output as a float array of the inputs' broadcast shape."""
    return np.broadcast_to(np.asarray(part, dtype=float), np.broadcast(X, Y, Z).shape)


def _stacked(parts, X: np.ndarray, Y: np.ndarray, Z: np.ndarray) -> np.ndarray:
    """Generated outputs stacked on a last axis. Where every part is already a float array
    of the inputs' shape (a built-in type at points: the fits' common case, thousands of
    calls a cell) they are stacked as they are, without a broadcast view of each."""
    shape = np.shape(X)
    if all(type(p) is np.ndarray and p.dtype == np.float64 and p.shape == shape for p in parts) \
            and shape == np.shape(Y) == np.shape(Z):
        return np.stack(parts, axis=-1)
    return np.stack([_full(p, X, Y, Z) for p in parts], axis=-1)


@dataclass(frozen=True, eq=False)
class Surface:
    """A periodic level-set function F(X, Y, Z) and its exact derivatives (in phase units)."""

    name: str
    label: str
    expression: str
    aliases: tuple[str, ...] = field(default=())

    @cached_property
    def _sympy(self):
        """The parsed expression as sympy (imported here: built-in types never need it)."""
        from .expression import parse_equation

        return parse_equation(self.expression)

    @cached_property
    def _value_fn(self) -> Callable:
        return lambdified(self.expression, "value")

    @cached_property
    def _gradient_fn(self) -> Callable:
        return lambdified(self.expression, "gradient")

    @cached_property
    def _value_gradient_fn(self) -> Callable:
        return lambdified(self.expression, "value_gradient")

    @cached_property
    def _dz_fn(self) -> Callable:
        return lambdified(self.expression, "dz")

    @cached_property
    def _hessian_fn(self) -> Callable:
        return lambdified(self.expression, "hessian")

    def __hash__(self) -> int:
        return hash(self.expression)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Surface) and other.expression == self.expression

    # --- phase coordinates (X = 2*pi*x/L) -------------------------------------------------
    # The generated functions return scalars for constant terms; each part is broadcast to the
    # inputs' shape, so every method returns full float arrays.
    def value(self, X: np.ndarray, Y: np.ndarray, Z: np.ndarray) -> np.ndarray:
        """F at phases (broadcast arrays)."""
        return _full(self._value_fn(X, Y, Z), X, Y, Z)

    def gradient(self, X: np.ndarray, Y: np.ndarray, Z: np.ndarray) -> np.ndarray:
        """dF/d(X, Y, Z), stacked on the last axis."""
        return _stacked(self._gradient_fn(X, Y, Z), X, Y, Z)

    def value_and_gradient(self, X: np.ndarray, Y: np.ndarray, Z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """F and dF/d(X, Y, Z) in one evaluation (they share their sines and cosines)."""
        parts = self._value_gradient_fn(X, Y, Z)
        return _full(parts[0], X, Y, Z), _stacked(parts[1:], X, Y, Z)

    def gradient_z(self, X: np.ndarray, Y: np.ndarray, Z: np.ndarray) -> np.ndarray:
        """dF/dZ alone: the volume-fraction line integral along Z needs only this component."""
        return _full(self._dz_fn(X, Y, Z), X, Y, Z)

    def hessian(self, X: np.ndarray, Y: np.ndarray, Z: np.ndarray) -> np.ndarray:
        """Second derivatives in phase units, shape (..., 3, 3)."""
        rows = self._hessian_fn(X, Y, Z)
        return np.stack([np.stack([_full(v, X, Y, Z) for v in row], axis=-1) for row in rows], axis=-2)

    # --- world coordinates (mm) ------------------------------------------------------------
    def field(self, points: np.ndarray, cell_size: float = 1.0) -> np.ndarray:
        """F at points (..., 3) in mm, for a cubic cell of edge cell_size."""
        p = np.asarray(points, dtype=float) * (TWO_PI / cell_size)
        return self.value(p[..., 0], p[..., 1], p[..., 2])

    def field_gradient(self, points: np.ndarray, cell_size: float = 1.0) -> np.ndarray:
        """grad F with respect to x, y, z in mm (chain rule through X = 2*pi*x/L)."""
        k = TWO_PI / cell_size
        p = np.asarray(points, dtype=float) * k
        return self.gradient(p[..., 0], p[..., 1], p[..., 2]) * k

    def field_and_gradient(self, points: np.ndarray, cell_size: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """field and field_gradient at the same points, in one evaluation."""
        k = TWO_PI / cell_size
        p = np.asarray(points, dtype=float) * k
        f, g = self.value_and_gradient(p[..., 0], p[..., 1], p[..., 2])
        return f, g * k


BUILTIN_SURFACES: dict[str, Surface] = {
    name: Surface(name=name, label=label, expression=expr, aliases=aliases)
    for name, label, aliases, expr in _BUILTIN
}
SURFACE_NAMES = tuple(BUILTIN_SURFACES)


def _lookup_table() -> dict[str, Surface]:
    table: dict[str, Surface] = {}
    for surf in BUILTIN_SURFACES.values():
        for key in (surf.name, surf.label, *surf.aliases):
            table[key.lower()] = surf
    return table


_LOOKUP = _lookup_table()


def get_surface(type_name: str | None = None, equation: str | None = None) -> Surface:
    """The surface for a type name (case-insensitive, aliases P, G, D, I-WP, F-RD, L) or equation."""
    if equation is not None:
        if type_name not in (None, "custom"):
            raise InputError("give either type or equation, not both", param="type")
        return custom_surface(equation)
    if type_name is None:
        raise InputError(f"type is required (one of {', '.join(SURFACE_NAMES)})", param="type")
    surf = _LOOKUP.get(str(type_name).strip().lower()) if isinstance(type_name, str) else None
    if surf is None:
        choices = ", ".join(f"{s.name} ({s.label})" for s in BUILTIN_SURFACES.values())
        raise InputError(f"unknown type {type_name!r}; valid types: {choices}", param="type")
    return surf


def _bad(text: str) -> InputError:
    return InputError(f"equation {text}", param="equation")


def custom_surface(equation: str) -> Surface:
    """A user surface; refused unless it is 2*pi-periodic in X, Y and Z, finite, and its
    derivatives evaluate (all of it now, so no error surfaces deep inside a build)."""
    if not isinstance(equation, str):
        raise _bad(f"must be a string such as 'cos(X)+cos(Y)+cos(Z)', got {equation!r}")
    surf = Surface(name="custom", label="custom", expression=equation.strip())
    surf._value_fn  # parse now so syntax errors surface before any work
    rng = np.random.default_rng(0)
    pts = rng.uniform(0.0, TWO_PI, size=(64, 3))
    try:
        with np.errstate(all="ignore"):
            base = surf.value(pts[:, 0], pts[:, 1], pts[:, 2])
            finite = all(np.all(np.isfinite(a)) for a in (
                base, surf.gradient(*pts.T), surf.hessian(*pts.T)))
    except Exception as exc:  # lambdify of a construct numpy lacks, overflow to a Python int...
        raise _bad(f"cannot be evaluated numerically ({type(exc).__name__})") from None
    if not finite:
        raise _bad("is not finite everywhere in the cell (division by zero, overflow or sqrt of a negative?)")
    scale = max(1.0, float(np.max(np.abs(base))))
    for axis in range(3):
        shifted = pts.copy()
        shifted[:, axis] += TWO_PI
        with np.errstate(all="ignore"):
            moved = surf.value(shifted[:, 0], shifted[:, 1], shifted[:, 2])
        if not np.max(np.abs(moved - base)) <= 1e-9 * scale:
            raise _bad(f"must be 2*pi-periodic in X, Y and Z (it is not in {'XYZ'[axis]})")
    if np.ptp(base) < 1e-12:
        raise _bad("is constant; it defines no surface")
    return surf
