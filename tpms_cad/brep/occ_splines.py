"""The fitted splines as OCC geometry: curves, pcurves and chart surfaces.

Kept apart from geometry.py, which fits them with numpy and scipy alone: a command's first
fit runs in a forked child while the command imports OCP (api._build_brep), and nothing it
imports may pull OCP in.
"""

from __future__ import annotations

import numpy as np
from OCP.collections import Array1_double, Array1_gp_Pnt, Array1_gp_Pnt2d, Array1_int, Array2_gp_Pnt
from OCP.Geom import Geom_BSplineCurve, Geom_BSplineSurface
from OCP.Geom2d import Geom2d_BSplineCurve
from OCP.gp import gp_Pnt, gp_Pnt2d

from .fit import DEGREE, SplineCurve, greville, unique_knots
from .geometry import ChartSurface


def _knots(knots: np.ndarray) -> tuple[Array1_double, Array1_int]:
    values, mults = unique_knots(knots)
    k, m = Array1_double(1, len(values)), Array1_int(1, len(values))
    for i, (v, c) in enumerate(zip(values, mults)):
        k.SetValue(i + 1, float(v))
        m.SetValue(i + 1, int(c))
    return k, m


def occ_curve(curve: SplineCurve) -> Geom_BSplineCurve:
    arr = Array1_gp_Pnt(1, len(curve.poles))
    for i, p in enumerate(curve.poles):
        arr.SetValue(i + 1, gp_Pnt(float(p[0]), float(p[1]), float(p[2])))
    k, m = _knots(curve.knots)
    return Geom_BSplineCurve(arr, k, m, curve.degree)


def occ_pcurve(curve: SplineCurve) -> Geom2d_BSplineCurve:
    arr = Array1_gp_Pnt2d(1, len(curve.poles))
    for i, p in enumerate(curve.poles):
        arr.SetValue(i + 1, gp_Pnt2d(float(p[0]), float(p[1])))
    k, m = _knots(curve.knots)
    return Geom2d_BSplineCurve(arr, k, m, curve.degree)


def occ_surface(cs: ChartSurface) -> Geom_BSplineSurface:
    """The height field as a 3-D B-spline surface whose (u, v) are the frame's (u, v)."""
    hs = cs.height
    gu, gv = greville(hs.uknots), greville(hs.vknots)
    nu, nv = hs.coef.shape
    arr = Array2_gp_Pnt(1, nu, 1, nv)
    for i in range(nu):
        for j in range(nv):
            p = cs.origin + gu[i] * cs.e1 + gv[j] * cs.e2 + hs.coef[i, j] * cs.w
            arr.SetValue(i + 1, j + 1, gp_Pnt(float(p[0]), float(p[1]), float(p[2])))
    uk, um = _knots(hs.uknots)
    vk, vm = _knots(hs.vknots)
    return Geom_BSplineSurface(arr, uk, vk, um, vm, DEGREE, DEGREE)
