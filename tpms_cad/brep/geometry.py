"""B-spline curves and height-field B-spline surfaces fitted to the level sets (OCC).

Curves interpolate points that Newton put on F = s inside their box face, ending exactly at
the shared roots. A chart surface is a height field over the chart's mean normal: heights by
Newton along the normal on a regular grid (started from the nearest marching-cubes vertex,
so it stays on this sheet), interpolated by GeomAPI_PointsToBSplineSurface, then moved from
the chart's frame to the cell.
"""

from __future__ import annotations

import numpy as np
from OCP.collections import Array2_double, HArray1_gp_Pnt
from OCP.Geom import Geom_BSplineCurve, Geom_BSplineSurface
from OCP.GeomAPI import GeomAPI_Interpolate, GeomAPI_PointsToBSplineSurface
from OCP.gp import gp_Ax3, gp_Dir, gp_Pnt, gp_Trsf
from scipy.spatial import cKDTree

from ..errors import ValidationError
from .cells import CellSkeleton, Chart, loop_points


def interpolate_curve(points: np.ndarray, tolerance: float) -> Geom_BSplineCurve:
    """C2 cubic B-spline through the points, in order."""
    arr = HArray1_gp_Pnt(1, len(points))
    for i, p in enumerate(points):
        arr.SetValue(i + 1, gp_Pnt(*map(float, p)))
    interp = GeomAPI_Interpolate(arr, False, tolerance)
    interp.Perform()
    if not interp.IsDone():
        raise ValidationError("B-spline curve interpolation failed")
    return interp.Curve()


def chart_frame(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Right-handed (e1, e2, w) with w the chart normal."""
    w = normal / np.linalg.norm(normal)
    helper = np.eye(3)[int(np.argmin(np.abs(w)))]
    e1 = np.cross(helper, w)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(w, e1)
    return e1, e2, w


def fit_chart_surface(sk: CellSkeleton, chart: Chart, grid: int) -> tuple[Geom_BSplineSurface, np.ndarray]:
    """Height-field B-spline of one chart, in template coordinates; also the frame origin/axes."""
    surf, L = sk.spec.surface, sk.spec.cell_size
    level = sk.levels[chart.level]
    e1, e2, w = chart_frame(chart.normal)
    boundary = loop_points(sk, chart.loop)
    cloud = np.concatenate([chart.mesh_vertices, boundary])
    origin = cloud.mean(axis=0)
    uv = np.stack([(cloud - origin) @ e1, (cloud - origin) @ e2], axis=1)
    heights = (cloud - origin) @ w
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    margin = 0.06 * (hi - lo) + 1e-3 * sk.box_size
    lo, hi = lo - margin, hi + margin
    us = np.linspace(lo[0], hi[0], grid)
    vs = np.linspace(lo[1], hi[1], grid)
    U, V = np.meshgrid(us, vs, indexing="ij")
    tree = cKDTree(uv)
    _, near = tree.query(np.stack([U.ravel(), V.ravel()], axis=1))
    t = heights[near].reshape(U.shape)
    base = origin + U[..., None] * e1 + V[..., None] * e2
    step_cap = 0.1 * sk.box_size
    for _ in range(12):
        p = base + t[..., None] * w
        f = surf.field(p, L) - level
        fw = surf.field_gradient(p, L) @ w
        step = np.divide(f, fw, out=np.zeros_like(f), where=np.abs(fw) > 1e-12)
        t = t - np.clip(step, -step_cap, step_cap)
    p = base + t[..., None] * w
    residual = np.abs(surf.field(p, L) - level)
    bad = residual > 1e-9 * max(1.0, float(np.abs(surf.field_gradient(p, L)).max()) * L)
    if bad.any():
        t = _fill(t, bad)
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
    return bs, bad


def _fill(t: np.ndarray, bad: np.ndarray) -> np.ndarray:
    """Replace unconverged heights (only ever in the margin) by averages of good neighbours."""
    t = t.copy()
    good = ~bad
    for _ in range(t.size):
        if good.all():
            break
        for i, j in zip(*np.nonzero(~good)):
            nb = [(i + di, j + dj) for di in (-1, 0, 1) for dj in (-1, 0, 1)
                  if 0 <= i + di < t.shape[0] and 0 <= j + dj < t.shape[1] and good[i + di, j + dj]]
            if nb:
                # linear extrapolation from the good neighbours' mean
                t[i, j] = float(np.mean([t[a, b] for a, b in nb]))
                good[i, j] = True
    return t
