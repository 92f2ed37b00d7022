"""Least-squares B-splines in numpy: curves with fixed ends, bicubic height fields over charts.

The B-rep spends its tolerance here: each curve (a quadratic Bezier or a cubic) and each chart
surface (bicubic, C2 inside) is fitted with a few poles on clamped knots, uniform but for a
run's joints (runs.py), and the caller looks for the fewest poles whose independent measure
of the distance to the level set keeps its share of the tolerance.
Everything is a plain knot vector plus poles, evaluated through scipy's B-spline design
matrices, so fits are measured in bulk before any OCC object is made.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np
from scipy.interpolate import BSpline, NdBSpline
from scipy.linalg import LinAlgError, get_lapack_funcs

DEGREE = 3


def clamped_knots(lo: float, hi: float, poles: int, degree: int = DEGREE) -> np.ndarray:
    """Full knot vector (ends repeated degree + 1 times) with uniform inner knots."""
    inner = np.linspace(lo, hi, poles - degree + 1)
    return np.concatenate([[lo] * degree, inner, [hi] * degree])


def greville(knots: np.ndarray) -> np.ndarray:
    """Greville abscissae: the poles of the identity function x(u) = u on these knots (of
    DEGREE: the surfaces' knots)."""
    count = len(knots) - DEGREE - 1
    return np.array([knots[i + 1: i + DEGREE + 1].mean() for i in range(count)])


def design(knots: np.ndarray, x: np.ndarray, degree: int = DEGREE) -> np.ndarray:
    """Dense basis matrix B[i, j] = N_j(x_i) (x clipped into the knot range): the spline whose
    coefficients are the identity, faster than the sparse design_matrix for the small fits
    here (no sparse round trip; construct_fast skips the checks of a knot vector,
    which clamped_knots or runs._spread made)."""
    x = np.clip(np.asarray(x, dtype=float), knots[degree], knots[-degree - 1])
    return BSpline.construct_fast(knots, np.eye(len(knots) - degree - 1), degree)(x)


def _spline_curve(knots: bytes, poles: bytes, dim: int) -> SplineCurve:
    return SplineCurve(np.frombuffer(knots).copy(), np.frombuffer(poles).reshape(-1, dim).copy())


@dataclass
class SplineCurve:
    """A clamped B-spline curve in any dimension: knots (full vector) and poles (n, d); its
    degree is read from the knots (the first knot is repeated degree + 1 times)."""

    knots: np.ndarray
    poles: np.ndarray

    def __reduce__(self):
        """Pickled as two strings of float64 bytes: a cell's fit holds thousands of curves and
        pcurves, which go from the fit workers to the forked child and on to the command, and
        numpy's own pickling of their arrays was most of that time."""
        poles = np.ascontiguousarray(self.poles, dtype=float)
        return _spline_curve, (np.ascontiguousarray(self.knots, dtype=float).tobytes(), poles.tobytes(),
                               poles.shape[1])

    @property
    def degree(self) -> int:
        return len(self.knots) - len(self.poles) - 1

    def __call__(self, t: np.ndarray) -> np.ndarray:
        t = np.clip(t, self.knots[0], self.knots[-1])
        return BSpline.construct_fast(self.knots, self.poles, self.degree)(t)

    def samples(self, per_span: int = 8) -> np.ndarray:
        """Parameters spread evenly over every knot span (for measuring the curve): each span's
        np.linspace(a, b, per_span, endpoint=False), a + k (b - a) / per_span, for all spans in
        one broadcast (the same operations, so the same numbers; thousands of calls a cell)."""
        knots = self.knots
        values = knots[np.concatenate([[True], knots[1:] != knots[:-1]])]  # sorted: its distinct values
        a = values[:-1, None]
        step = (values[1:, None] - a) / per_span
        return np.concatenate([(np.arange(per_span) * step + a).ravel(), values[-1:]])


def fit_curve(points: np.ndarray, params: np.ndarray, poles: int | None = None,
              knots: np.ndarray | None = None, degree: int = DEGREE) -> SplineCurve:
    """Least-squares B-spline through points at params, with the first and last pole (and so
    the curve's ends) exactly at the first and last point: shared vertices stay exact.
    Either `poles` and `degree` (uniform clamped knots) or a full knot vector `knots` (which
    fixes the degree: its first knot's multiplicity less one)."""
    if knots is None:
        assert poles is not None
        poles = max(degree + 1, min(poles, len(points)))
        knots = clamped_knots(float(params[0]), float(params[-1]), poles, degree)
    else:
        degree = int(np.count_nonzero(knots == knots[0])) - 1
    poles = len(knots) - degree - 1
    B = design(knots, params, degree)
    ctrl = np.empty((poles, points.shape[1]))
    ctrl[0], ctrl[-1] = points[0], points[-1]
    rhs = points - np.outer(B[:, 0], ctrl[0]) - np.outer(B[:, -1], ctrl[-1])
    ctrl[1:-1] = _least_squares(B[:, 1:-1], rhs)
    return SplineCurve(knots, ctrl)


@dataclass
class HeightSpline:
    """h(u, v) = sum c_ij N_i(u) N_j(v) on uniform clamped knots over a rectangle."""

    uknots: np.ndarray
    vknots: np.ndarray
    coef: np.ndarray  # (nu, nv)

    @cached_property
    def _spline(self) -> NdBSpline:
        return NdBSpline((self.uknots, self.vknots), self.coef, DEGREE)

    def _clip(self, uv: np.ndarray) -> np.ndarray:
        lo = [self.uknots[0], self.vknots[0]]
        hi = [self.uknots[-1], self.vknots[-1]]
        return np.clip(uv, lo, hi)

    def __call__(self, uv: np.ndarray) -> np.ndarray:
        return self._spline(self._clip(uv))

    def with_gradient(self, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """h and (dh/du, dh/dv) at uv."""
        uv = self._clip(uv)
        s = self._spline
        return s(uv), np.stack([s(uv, nu=(1, 0)), s(uv, nu=(0, 1))], axis=1)


_POTRF, _POTRS = get_lapack_funcs(("potrf", "potrs"), (np.zeros((1, 1)),))  # float64


def cholesky_solve(normal: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """x with normal x = rhs (normal symmetric positive definite): scipy's
    cho_solve(cho_factor(normal), rhs), the same LAPACK routines on the same arguments and so
    the same numbers, without its checks and array-API wrapper (their cost is per call, and a
    cell's fits make thousands of calls). Raises LinAlgError when normal is not positive definite or the
    solution is not finite (where scipy's checks raised ValueError on non-finite input)."""
    c, info = _POTRF(normal, lower=False, overwrite_a=False, clean=False)
    if info != 0:
        raise LinAlgError(f"Cholesky factorization failed (LAPACK potrf info {info})")
    x, info = _POTRS(c, rhs, lower=False, overwrite_b=False)
    if info != 0 or not np.all(np.isfinite(x)):  # scipy's checks refused non-finite input
        raise LinAlgError(f"Cholesky solve failed (LAPACK potrs info {info}, or a value not finite)")
    return x


def _least_squares(A: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Normal equations by Cholesky: B-spline Gram matrices are well conditioned, and this is
    much faster than an SVD for the hundreds of small fits a cell needs."""
    return cholesky_solve(A.T @ A, A.T @ rhs)


@lru_cache(maxsize=None)
def _roughness(nu: int, nv: int) -> np.ndarray:
    """Du'Du + Dv'Dv: the second-difference penalty's normal matrix on an (nu, nv) grid."""
    Du = np.kron(np.diff(np.eye(nu), 2, axis=0), np.eye(nv))
    Dv = np.kron(np.eye(nu), np.diff(np.eye(nv), 2, axis=0))
    return Du.T @ Du + Dv.T @ Dv


def height_coef(Bu: np.ndarray, Bv: np.ndarray, h: np.ndarray, smoothing: float = 1e-8) -> np.ndarray:
    """Least squares of scattered heights, given the samples' basis values along u and v
    (design matrices), with a small second-difference penalty on the coefficients (P-spline)
    so poles that no sample reaches continue the surface linearly into the margin that the
    trimmed face never shows. Returns the (nu, nv) coefficients."""
    nu, nv = Bu.shape[1], Bv.shape[1]
    A = (Bu[:, :, None] * Bv[:, None, :]).reshape(len(h), nu * nv)
    normal = A.T @ A + (smoothing * len(h) / (nu * nv)) * _roughness(nu, nv)
    return cholesky_solve(normal, A.T @ h).reshape(nu, nv)


def tensor_values(Bu: np.ndarray, coef: np.ndarray, Bv: np.ndarray) -> np.ndarray:
    """h at points whose basis values along u and v are the rows of Bu and Bv."""
    return np.sum((Bu @ coef) * Bv, axis=1)
