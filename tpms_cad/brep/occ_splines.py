"""The fitted splines as OCC geometry: curves, pcurves and chart surfaces.

Kept apart from geometry.py, which fits them with numpy and scipy alone: a command's first
fit runs in a forked child while the command imports OCP (build._build_brep), and nothing it
imports may pull OCP in.
"""

from __future__ import annotations

import numpy as np
from OCP.collections import Array1_double, Array1_gp_Pnt, Array1_gp_Pnt2d, Array1_int, Array2_gp_Pnt
from OCP.Geom import Geom_BSplineCurve, Geom_BSplineSurface
from OCP.Geom2d import Geom2d_BSplineCurve
from OCP.gp import gp_Pnt, gp_Pnt2d

from .fit import DEGREE, SplineCurve, greville
from .geometry import ChartSurface


def _knots(knots: np.ndarray) -> tuple[Array1_double, Array1_int]:
    """(distinct knots, multiplicities) as OCC arrays. A knot vector is sorted, so its runs
    are counted in one pass over a Python list: on vectors this short np.unique's sort and
    numpy's per-call cost outweigh the work, and a cell converts thousands. OCC copies the arrays."""
    values: list[float] = []
    mults: list[int] = []
    for v in knots.tolist():
        if values and v == values[-1]:
            mults[-1] += 1
        else:
            values.append(v)
            mults.append(1)
    k, m = Array1_double(1, len(values)), Array1_int(1, len(values))
    for i, (v, c) in enumerate(zip(values, mults), start=1):
        k.SetValue(i, v)
        m.SetValue(i, c)
    return k, m


def occ_curve(curve: SplineCurve) -> Geom_BSplineCurve:
    arr = Array1_gp_Pnt(1, len(curve.poles))
    for i, (x, y, z) in enumerate(curve.poles.tolist(), start=1):
        arr.SetValue(i, gp_Pnt(x, y, z))
    k, m = _knots(curve.knots)
    return Geom_BSplineCurve(arr, k, m, curve.degree)


def occ_pcurve(curve: SplineCurve) -> Geom2d_BSplineCurve:
    arr = Array1_gp_Pnt2d(1, len(curve.poles))
    for i, (u, v) in enumerate(curve.poles.tolist(), start=1):
        arr.SetValue(i, gp_Pnt2d(u, v))
    k, m = _knots(curve.knots)
    return Geom2d_BSplineCurve(arr, k, m, curve.degree)


def occ_surface(cs: ChartSurface) -> Geom_BSplineSurface:
    """The height field as a 3-D B-spline surface whose (u, v) are the frame's (u, v): pole
    (i, j) = origin + g_i e1 + g_j e2 + c_ij w at the Greville abscissae g (the same
    elementwise operations in the same order as one pole at a time, so the same numbers)."""
    hs = cs.height
    gu, gv = greville(hs.uknots), greville(hs.vknots)
    nu, nv = hs.coef.shape
    poles = (cs.origin + gu[:, None, None] * cs.e1 + gv[None, :, None] * cs.e2
             + hs.coef[:, :, None] * cs.w)
    arr = Array2_gp_Pnt(1, nu, 1, nv)
    for i, row in enumerate(poles.tolist(), start=1):
        for j, (x, y, z) in enumerate(row, start=1):
            arr.SetValue(i, j, gp_Pnt(x, y, z))
    uk, um = _knots(hs.uknots)
    vk, vm = _knots(hs.vknots)
    return Geom_BSplineSurface(arr, uk, vk, um, vm, DEGREE, DEGREE)
