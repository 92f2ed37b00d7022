"""B-spline curves and height-field B-spline surfaces fitted to the level sets (OCC).

Curves interpolate points that Newton put on F = s inside their box face, ending exactly at
the shared roots. A chart surface is a height field over the chart's mean normal: heights by
Newton along the normal on a regular grid (started from the nearest marching-cubes vertex,
so it stays on this sheet), interpolated by GeomAPI_PointsToBSplineSurface, then moved from
the chart's frame to the cell.
"""

from __future__ import annotations

import numpy as np
from dataclasses import dataclass

from OCP.collections import Array2_double, HArray1_double, HArray1_gp_Pnt
from OCP.Geom import Geom_BSplineCurve, Geom_BSplineSurface
from OCP.GeomAPI import GeomAPI_Interpolate, GeomAPI_PointsToBSplineSurface
from OCP.gp import gp_Ax3, gp_Dir, gp_Pnt, gp_Trsf
from scipy.spatial import cKDTree

from ..errors import ValidationError
from .cells import CellSkeleton, Chart, loop_points


def chord_parameters(points: np.ndarray) -> np.ndarray:
    """Chord-length parameters of a polyline (curves interpolate their points at these)."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


def _params(t: np.ndarray) -> HArray1_double:
    arr = HArray1_double(1, len(t))
    for i, v in enumerate(t):
        arr.SetValue(i + 1, float(v))
    return arr


def interpolate_curve(points: np.ndarray, tolerance: float) -> Geom_BSplineCurve:
    """C2 cubic B-spline through the points at their chord-length parameters."""
    arr = HArray1_gp_Pnt(1, len(points))
    for i, p in enumerate(points):
        arr.SetValue(i + 1, gp_Pnt(*map(float, p)))
    interp = GeomAPI_Interpolate(arr, _params(chord_parameters(points)), False, tolerance)
    interp.Perform()
    if not interp.IsDone():
        raise ValidationError("B-spline curve interpolation failed")
    return interp.Curve()


@dataclass
class ChartSurface:
    """A fitted height field: surface(u, v) = origin + u e1 + v e2 + h(u, v) w, so the
    parameters of a point p near it are simply ((p - origin) . e1, (p - origin) . e2)."""

    surface: Geom_BSplineSurface
    origin: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    grid: int

    def uv(self, points: np.ndarray) -> np.ndarray:
        d = points - self.origin
        return np.stack([d @ self.e1, d @ self.e2], axis=1)


def chart_frame(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Right-handed (e1, e2, w) with w the chart normal."""
    w = normal / np.linalg.norm(normal)
    helper = np.eye(3)[int(np.argmin(np.abs(w)))]
    e1 = np.cross(helper, w)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(w, e1)
    return e1, e2, w


GRIDS = (10, 14, 20, 28, 40, 56)


def fit_chart(sk: CellSkeleton, chart: Chart, target: float, grids: tuple[int, ...] = GRIDS) -> tuple[ChartSurface, float]:
    """The coarsest height grid whose surface is within target of the level set on this chart.

    The fit's own error estimate (not the independent check in verify.py): the gap between
    the surface and the exact boundary curve points, and the first-order distance
    |F - s| / |grad F| of the surface over the chart's marching-cubes vertices.
    """
    best = None
    for grid in grids:
        cs = fit_chart_surface(sk, chart, grid)
        err = chart_fit_error(sk, chart, cs)
        if best is None or err < best[1]:
            best = (cs, err)
        if err <= target:
            break
    return best  # type: ignore[return-value]


def chart_fit_error(sk: CellSkeleton, chart: Chart, cs: ChartSurface) -> float:
    surf, L = sk.spec.surface, sk.spec.cell_size
    boundary = loop_points(sk, chart.loop)
    inner = chart.mesh_vertices[:: max(1, len(chart.mesh_vertices) // 400)]
    pts = np.concatenate([boundary, inner])
    uv = cs.uv(pts)
    on = np.array([_xyz(cs.surface.Value(float(u), float(v))) for u, v in uv])
    gap = float(np.max(np.linalg.norm(on[: len(boundary)] - boundary, axis=1)))
    g = np.linalg.norm(surf.field_gradient(on, L), axis=1)
    dist = np.abs(surf.field(on, L) - sk.levels[chart.level]) / np.maximum(g, 1e-300)
    return max(gap, float(dist.max()))


def _xyz(p) -> tuple[float, float, float]:
    return p.X(), p.Y(), p.Z()


def fit_chart_surface(sk: CellSkeleton, chart: Chart, grid: int) -> ChartSurface:
    """Height-field B-spline of one chart on a grid x grid height field, in template coordinates."""
    level = sk.levels[chart.level]
    e1, e2, w = chart_frame(chart.normal)
    boundary = loop_points(sk, chart.loop)
    cloud = np.concatenate([chart.mesh_vertices, boundary])
    origin = cloud.mean(axis=0)
    uv = np.stack([(cloud - origin) @ e1, (cloud - origin) @ e2], axis=1)
    heights = (cloud - origin) @ w
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    box = sk.spec.cell_size / sk.m
    margin = 0.06 * (hi - lo) + 1e-3 * box
    lo, hi = lo - margin, hi + margin
    us = np.linspace(lo[0], hi[0], grid)
    vs = np.linspace(lo[1], hi[1], grid)
    U, V = np.meshgrid(us, vs, indexing="ij")
    base = origin + U[..., None] * e1 + V[..., None] * e2
    t = _solve_heights(sk, level, base, w, np.stack([U, V], axis=-1), uv, heights,
                       (boundary - origin) @ np.stack([e1, e2], axis=1), float(max(us[1] - us[0], vs[1] - vs[0])))
    z = Array2_double(1, grid, 1, grid)
    for i in range(grid):
        for j in range(grid):
            z.SetValue(i + 1, j + 1, float(t[i, j]))
    fit = GeomAPI_PointsToBSplineSurface()
    fit.Interpolate(z, float(us[0]), float(us[1] - us[0]), float(vs[0]), float(vs[1] - vs[0]))
    if not fit.IsDone():
        raise ValidationError(f"surface fit failed for a chart in box {chart.box}")
    bs = fit.Surface()
    trsf = gp_Trsf()
    ax = gp_Ax3(gp_Pnt(*map(float, origin)), gp_Dir(*map(float, w)), gp_Dir(*map(float, e1)))
    trsf.SetTransformation(ax, gp_Ax3())  # chart frame -> cell coordinates
    bs.Transform(trsf)
    return ChartSurface(bs, origin, e1, e2, grid)


def _newton_heights(sk: CellSkeleton, level: float, base: np.ndarray, w: np.ndarray, t0: np.ndarray,
                    reach: float, iterations: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """Newton along w from t0, allowed to move at most `reach`; returns heights and success."""
    surf, L = sk.spec.surface, sk.spec.cell_size
    t = t0.copy()
    for _ in range(iterations):
        p = base + t[..., None] * w
        f = surf.field(p, L) - level
        fw = surf.field_gradient(p, L) @ w
        step = np.divide(f, fw, out=np.zeros_like(f), where=np.abs(fw) > 1e-12)
        t = np.clip(t - np.clip(step, -0.5 * reach, 0.5 * reach), t0 - reach, t0 + reach)
    p = base + t[..., None] * w
    g = np.linalg.norm(surf.field_gradient(p, L), axis=-1)
    ok = np.abs(surf.field(p, L) - level) <= 1e-10 * np.maximum(g, 1e-300) * L
    return t, ok


def _solve_heights(sk: CellSkeleton, level: float, base: np.ndarray, w: np.ndarray, grid_uv: np.ndarray,
                   cloud_uv: np.ndarray, cloud_h: np.ndarray, boundary_uv: np.ndarray, spacing: float) -> np.ndarray:
    """Heights of the level set over the grid, on this chart's sheet.

    Inside the chart's outline Newton starts from the nearest marching-cubes vertex. Outside
    it (the margin the trimmed face never shows) heights are continued outward wave by wave,
    each point starting from its solved neighbours and allowed to move only a little, so the
    continuation cannot jump to another sheet; where the sheet folds away, the neighbours'
    linear extrapolation stands in.
    """
    from matplotlib.path import Path

    shape = grid_uv.shape[:2]
    flat = grid_uv.reshape(-1, 2)
    inside = Path(boundary_uv).contains_points(flat).reshape(shape)
    _, near = cKDTree(cloud_uv).query(flat)
    t = cloud_h[near].reshape(shape)
    solved = np.zeros(shape, dtype=bool)
    if inside.any():
        t_in, ok = _newton_heights(sk, level, base[inside], w, t[inside], 4.0 * spacing)
        t[inside] = t_in
        solved[inside] = ok
    if not solved.any():
        raise ValidationError("no height of a chart converged")
    while not solved.all():
        front = ~solved & _dilate(solved)
        est = _extrapolate(t, solved, front)
        t_new, ok = _newton_heights(sk, level, base[front], w, est[front], 1.5 * spacing)
        t[front] = np.where(ok, t_new, est[front])
        solved[front] = True
    return t


def _dilate(mask: np.ndarray) -> np.ndarray:
    out = mask.copy()
    out[1:] |= mask[:-1]
    out[:-1] |= mask[1:]
    out[:, 1:] |= mask[:, :-1]
    out[:, :-1] |= mask[:, 1:]
    return out


def _extrapolate(t: np.ndarray, solved: np.ndarray, front: np.ndarray) -> np.ndarray:
    """Start heights for front points: mean over directions of linear extrapolation 2 t1 - t2
    from solved neighbours (or t1 where only one neighbour in that direction is solved)."""
    est = np.zeros_like(t)
    count = np.zeros_like(t)
    n0, n1 = t.shape
    for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        for i, j in zip(*np.nonzero(front)):
            i1, j1, i2, j2 = i + di, j + dj, i + 2 * di, j + 2 * dj
            if 0 <= i1 < n0 and 0 <= j1 < n1 and solved[i1, j1]:
                if 0 <= i2 < n0 and 0 <= j2 < n1 and solved[i2, j2]:
                    est[i, j] += 2 * t[i1, j1] - t[i2, j2]
                else:
                    est[i, j] += t[i1, j1]
                count[i, j] += 1
    return np.where(count > 0, est / np.maximum(count, 1), t)
