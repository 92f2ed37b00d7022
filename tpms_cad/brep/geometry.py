"""Curves and height-field chart surfaces fitted to the level sets with the fewest poles.

A level curve is a least-squares quadratic Bezier or cubic through Newton-refined points of
F = s in its box face, its ends pinned to the shared roots: the first form (CURVE_FORMS) whose
in-plane distance to the level curve keeps CURVE_SHARE of the tolerance. A chart surface is a height field
h(u, v) over the chart's frame (origin, e1, e2, w): heights solved by Newton along w inside
the chart's outline, plus the exact boundary points, fitted by least squares with a small
pole grid whose distance to the level set keeps the surface's share (the fewest found). An edge's pcurve on a
chart maps the curve's points to their closest surface points and is fitted on the curve's
own knots (as few poles as the curve; see ChartSurface.pcurves for why not the exact
along-w map); on a planar cap the poles are mapped into the plane, which is exact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
from skimage.measure import points_in_poly

from ..errors import ValidationError
from .fit import DEGREE, HeightSpline, SplineCurve, clamped_knots, design, fit_curve, height_coef, tensor_values
from .topology import CellSkeleton, Chart, Curve, loop_points

POLE_COUNTS = (4, 5, 6, 7, 8, 10, 12, 14, 17, 20, 24, 28, 34, 40, 48)
# A level curve's (degree, poles) in the order tried: a quadratic Bezier first (one pole fewer
# in 3-D and in each pcurve: most of a cell's short curves keep their share with it), then cubics.
CURVE_FORMS = ((2, 3),) + tuple((DEGREE, n) for n in POLE_COUNTS)


def chord_parameters(points: np.ndarray) -> np.ndarray:
    """Chord-length parameters of a polyline (mm)."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


# --- curves -----------------------------------------------------------------------------------
def curve_distance(sk: CellSkeleton, curve: Curve, fitted: SplineCurve) -> float:
    """Largest first-order distance |F - s| / |grad F in the face plane| along the fitted curve."""
    f, g = sk.spec.field.value_and_gradient(fitted(fitted.samples(8)))
    g[:, curve.face[0]] = 0.0
    f = f - sk.levels[curve.level]
    return float(np.max(np.abs(f) / np.maximum(np.linalg.norm(g, axis=1), 1e-300)))


def fit_level_curve(sk: CellSkeleton, curve: Curve, target: float) -> tuple[SplineCurve, float]:
    """The fewest poles whose curve stays within target of the level curve (ends exact)."""
    params = chord_parameters(curve.points)
    axis = curve.face[0]
    best: tuple[SplineCurve, float] | None = None
    for degree, poles in CURVE_FORMS:
        if poles > len(curve.points):
            break
        fitted = fit_curve(curve.points, params, poles, degree=degree)
        fitted.poles[:, axis] = curve.points[0, axis]  # exactly in the box face's plane
        err = curve_distance(sk, curve, fitted)
        if best is None or err < best[1]:
            best = (fitted, err)
        if err <= target:
            break
    assert best is not None
    return best


# --- chart surfaces ---------------------------------------------------------------------------
def chart_frame(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Right-handed (e1, e2, w) with w the chart normal."""
    w = normal / np.linalg.norm(normal)
    helper = np.eye(3)[int(np.argmin(np.abs(w)))]
    e1 = np.cross(helper, w)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(w, e1)
    return e1, e2, w


@dataclass
class ChartSurface:
    """surface(u, v) = origin + u e1 + v e2 + h(u, v) w: a point's parameters along w are
    ((p - origin) . e1, (p - origin) . e2), the start of every closest-point projection."""

    height: HeightSpline
    origin: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    w: np.ndarray
    error: float  # the fit's own estimate of its distance to the level set
    bias: float = 0.0  # the volume (mm^3) between it and the level set over the chart, + outward

    @property
    def poles(self) -> tuple[int, int]:
        return self.height.coef.shape  # type: ignore[return-value]

    def uv(self, points: np.ndarray) -> np.ndarray:
        d = points - self.origin
        return np.stack([d @ self.e1, d @ self.e2], axis=1)

    def points(self, uv: np.ndarray) -> np.ndarray:
        return self.points_from(uv, self.height(uv))

    def project(self, points: np.ndarray, iterations: int = 10) -> np.ndarray:
        """(u, v) of the closest surface points (Gauss-Newton from the points' own (u, v))."""
        uv = self.uv(points)
        scale = float(np.ptp(uv)) + 1e-300
        for _ in range(iterations):
            h, grad = self.height.with_gradient(uv)
            r = self.points_from(uv, h) - points
            su = self.e1 + grad[:, :1] * self.w
            sv = self.e2 + grad[:, 1:] * self.w
            a, b, c = np.sum(su * su, 1), np.sum(su * sv, 1), np.sum(sv * sv, 1)
            gu, gv = np.sum(su * r, 1), np.sum(sv * r, 1)
            det = a * c - b * b
            step = np.stack([(c * gu - b * gv) / det, (a * gv - b * gu) / det], axis=1)
            uv = uv - step
            if np.abs(step).max() < 1e-13 * scale:
                break
        return uv

    def points_from(self, uv: np.ndarray, h: np.ndarray) -> np.ndarray:
        return self.origin + uv[:, :1] * self.e1 + uv[:, 1:] * self.e2 + h[:, None] * self.w

    def pcurves(self, curves: list[tuple[SplineCurve, np.ndarray]]) -> list[tuple[SplineCurve, float]]:
        """The (u, v) curves of 3-D curves (each translated by its shift), and the largest
        distance of each from its curve (what the edge tolerance must cover); one batch.

        A pcurve maps each curve point to its closest surface point, fitted on the curve's
        own knots (as few poles as the curve). Mapping the poles along w would be exact in the
        chart frame but leaves a larger gap (the height error, not the distance), and OCCT's
        STEP reader, which re-runs SameParameter on every edge, swaps such a pcurve for the
        closest-point one it makes itself: the faces' trimming and the re-read volume moved
        (docs/brep.md, step 7). A closest-point pcurve is what it would make, so it is kept."""
        params = [c.samples(16) for c, _ in curves]
        checks = [c.samples(64) for c, _ in curves]  # the gap peaks between fitted samples
        pts = np.concatenate([c(t) + shift for (c, shift), t in zip(curves, params)])
        uv = np.split(self.project(pts), np.cumsum([len(t) for t in params])[:-1])
        fitted = [fit_curve(u, t, knots=c.knots) for u, t, (c, _) in zip(uv, params, curves)]
        targets = [c(t) + shift for (c, shift), t in zip(curves, checks)]
        on = self.points(np.concatenate([f(t) for f, t in zip(fitted, checks)]))
        gaps = np.linalg.norm(on - np.concatenate(targets), axis=1)
        split = np.split(gaps, np.cumsum([len(t) for t in checks])[:-1])
        return [(f, float(g.max())) for f, g in zip(fitted, split)]


@dataclass
class _ChartData:
    """What a chart's fits are made from and measured on (frame coordinates)."""

    uv: np.ndarray  # fitted samples: boundary points + Newton heights inside the outline
    h: np.ndarray
    boundary: int  # the first `boundary` samples are the exact boundary points
    lo: np.ndarray
    hi: np.ndarray
    probe: np.ndarray  # marching-cubes vertices (uv) where the fit is measured
    cell: float  # the (u, v) area of one raster cell


def _chart_data(sk: CellSkeleton, chart: Chart, origin, e1, e2, w, grid: int) -> _ChartData:
    level = sk.levels[chart.level]
    boundary = loop_points(sk, chart.loop)
    frame = np.stack([e1, e2], axis=1)
    b_uv = (boundary - origin) @ frame
    b_h = (boundary - origin) @ w
    m_uv = (chart.mesh_vertices - origin) @ frame
    m_h = (chart.mesh_vertices - origin) @ w
    lo, hi = b_uv.min(axis=0), b_uv.max(axis=0)
    lo, hi = np.minimum(lo, m_uv.min(axis=0)), np.maximum(hi, m_uv.max(axis=0))
    margin = 0.04 * (hi - lo) + 1e-3 * sk.spec.cell_size / sk.m
    lo, hi = lo - margin, hi + margin
    us = np.linspace(lo[0], hi[0], grid + 2)[1:-1]
    vs = np.linspace(lo[1], hi[1], grid + 2)[1:-1]
    du, dv = float(us[1] - us[0]), float(vs[1] - vs[0])
    G = np.stack(np.meshgrid(us, vs, indexing="ij"), axis=-1).reshape(-1, 2)
    G = G[points_in_poly(G, b_uv)]
    if len(G):
        _, near = cKDTree(m_uv).query(G)
        base = origin + G @ frame.T
        t, ok = _newton_heights(sk, level, base, w, m_h[near], 4.0 * max(du, dv))
        G, t = G[ok], t[ok]
    else:
        t = np.zeros(0)
    step = max(1, len(m_uv) // 600)
    return _ChartData(np.concatenate([b_uv, G]), np.concatenate([b_h, t]), len(b_uv), lo, hi, m_uv[::step],
                      du * dv)


def _newton_heights(sk: CellSkeleton, level: float, base: np.ndarray, w: np.ndarray, t0: np.ndarray,
                    reach: float, iterations: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """Newton along w from t0, allowed to move at most `reach`; returns heights and success.
    Stops once every step is below 1e-14 L (quadratic convergence: 3-5 steps from the
    marching-cubes heights, instead of all `iterations`)."""
    field, L = sk.spec.field, sk.spec.cell_size
    t = t0.copy()
    for _ in range(iterations):
        f, g = field.value_and_gradient(base + t[..., None] * w)
        f, fw = f - level, g @ w
        step = np.divide(f, fw, out=np.zeros_like(f), where=np.abs(fw) > 1e-12)
        t = np.clip(t - np.clip(step, -0.5 * reach, 0.5 * reach), t0 - reach, t0 + reach)
        if not len(step) or np.max(np.abs(step)) < 1e-14 * L:
            break
    f, g = field.value_and_gradient(base + t[..., None] * w)
    ok = np.abs(f - level) <= 1e-10 * np.maximum(np.linalg.norm(g, axis=-1), 1e-300) * L
    return t, ok


class _GridFits:
    """Height fields of one chart's samples on pole grids of any size. A grid's basis values
    along u depend only on its u pole count (uniform knots over the same range), so each
    axis's design matrices are made once per count and shared by every grid that uses it:
    the descent in fewest_poles revisits the same counts."""

    def __init__(self, sk: CellSkeleton, chart: Chart, frame: tuple, data: _ChartData) -> None:
        self.sk, self.chart, self.frame, self.data = sk, chart, frame, data
        self._bases: dict[tuple[int, int], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        # a grid's surface, kept: the descent in fewest_poles asks again for grids the ladder
        # (or an earlier step) already fitted on these samples
        self._fitted: dict[tuple[int, int], ChartSurface] = {}

    def _basis(self, axis: int, count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(knots, basis at the samples, basis at the probes) along one axis."""
        got = self._bases.get((axis, count))
        if got is None:
            d = self.data
            knots = clamped_knots(float(d.lo[axis]), float(d.hi[axis]), count)
            got = (knots, design(knots, d.uv[:, axis]), design(knots, d.probe[:, axis]))
            self._bases[(axis, count)] = got
        return got

    def fit(self, poles: tuple[int, int]) -> ChartSurface:
        """The grid's least-squares surface, with error = the fit's own estimate: the height
        gap at the exact boundary points, and the first-order distance |F - s| / |grad F| of
        the surface over the chart's marching-cubes vertices. Made once per grid."""
        poles = (int(poles[0]), int(poles[1]))
        got = self._fitted.get(poles)
        if got is None:
            got = self._fitted[poles] = self._fit(poles)
        return got

    def bias(self, cs: ChartSurface) -> float:
        """An estimate of the volume between a fitted grid's surface and the level set over the
        chart: the height differences at the raster's samples inside the outline, each times
        its cell's area; positive where the surface lies outward (w is the axis of the
        material's outward normals), so the material grows by it. The least squares make all
        the samples' residuals sum to zero (the basis sums to one and the penalty spares
        constants), so this is the boundary samples' residuals with the sign turned: how far
        the fit leans off the exact boundary points, into the inside. Where the volume
        fraction's checked bias matters it finds its sign but only part of its size, hence
        build.BIAS_MARGIN (docs/brep.md has the table)."""
        d, n = self.data, self.data.boundary
        (_, Bu, _), (_, Bv, _) = self._basis(0, cs.poles[0]), self._basis(1, cs.poles[1])
        return float(np.sum(tensor_values(Bu[n:], cs.height.coef, Bv[n:]) - d.h[n:])) * d.cell

    def _fit(self, poles: tuple[int, int]) -> ChartSurface:
        d, (origin, e1, e2, w) = self.data, self.frame
        uk, Bu, Pu = self._basis(0, poles[0])
        vk, Bv, Pv = self._basis(1, poles[1])
        coef = height_coef(Bu, Bv, d.h)
        cs = ChartSurface(HeightSpline(uk, vk, coef), origin, e1, e2, w, 0.0)
        n = d.boundary
        gap = float(np.max(np.abs(tensor_values(Bu[:n], coef, Bv[:n]) - d.h[:n])))
        on = cs.points_from(d.probe, tensor_values(Pu, coef, Pv))
        f, g = self.sk.spec.field.value_and_gradient(on)
        dist = np.abs(f - self.sk.levels[self.chart.level]) / np.maximum(np.linalg.norm(g, axis=1), 1e-300)
        cs.error = max(gap, float(dist.max()))
        return cs


def fit_chart(sk: CellSkeleton, chart: Chart, target: float) -> ChartSurface:
    """The smallest pole grid found whose surface keeps target to the level set on this chart.

    After a miss the next grid is predicted from the bicubic rate (error ~ n^-4), undershot by
    10 % and at most three steps of POLE_COUNTS on: fewer fits than one step at a time.
    The longer side takes the ladder's count and the shorter one its share by aspect ratio;
    fewest_poles then walks down from the first grid that keeps target."""
    e1, e2, w = chart_frame(chart.normal)
    frame = (chart.mesh_vertices.mean(axis=0), e1, e2, w)
    best: ChartSurface | None = None
    fits, grid = None, 0
    k = 0
    while k < len(POLE_COUNTS):
        n = POLE_COUNTS[k]
        want = 2 * n + 6
        if fits is None or want > grid:
            grid = max(want, 24)  # one raster serves pole grids up to 9 per side
            fits = _GridFits(sk, chart, frame, _chart_data(sk, chart, *frame, grid))
        ext = fits.data.hi - fits.data.lo
        cs = fits.fit(tuple(int(max(DEGREE + 1, round(n * e / ext.max()))) for e in ext))
        if best is None or cs.error < best.error:
            best = cs
        if cs.error <= target:
            best = fewest_poles(fits, cs, target)
            break
        predicted = 0.9 * n * (cs.error / target) ** 0.25
        k = min(max(k + 1, int(np.searchsorted(POLE_COUNTS, predicted))), k + 3)
    if best is None:
        raise ValidationError(f"no surface could be fitted to a chart in box {chart.box}")
    best.bias = fits.bias(best)
    return best


# Grid changes tried from a fitting grid, fewest poles first: one row or column fewer, or two
# or three fewer along one side for one more along the other (with these the descent ends
# where an exhaustive search over grids does: docs/brep.md, step 4).
_SHRINK_MOVES = ((-1, 0), (0, -1), (-2, 1), (1, -2), (-3, 1), (1, -3))


def fewest_poles(fits: _GridFits, cs: ChartSurface, target: float) -> ChartSurface:
    """Walk down from a grid that keeps target while a smaller one still does: a greedy
    descent that costs a few more fits per chart and leaves fewer surface poles than the
    ladder's first fitting grid (docs/brep.md, step 4)."""
    tried: set[tuple[int, int]] = set()
    while True:
        nu, nv = cs.poles
        moves = sorted(((nu + du, nv + dv) for du, dv in _SHRINK_MOVES), key=lambda p: (p[0] * p[1], p))
        for poles in moves:
            if min(poles) < DEGREE + 1 or poles[0] * poles[1] >= nu * nv or poles in tried:
                continue
            tried.add(poles)
            smaller = fits.fit(poles)
            if smaller.error <= target:
                cs = smaller
                break
        else:
            return cs
