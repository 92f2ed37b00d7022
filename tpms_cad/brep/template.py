"""One cell's fitted geometry: its level curves, chart surfaces and the pcurves of the curves
on the charts, fitted once and shared by every cell of a lattice (assemble.py builds the B-rep
of it).

Numpy and scipy only, no OCC: a command's first fit runs in a forked child while the command
imports OCP (api._build_brep).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..progress import Progress
from .fit import SplineCurve
from .geometry import ChartSurface, fit_chart, fit_level_curve
from .pool import ordered_map
from .topology import CellSkeleton


@dataclass
class TemplateFit:
    """The cell's fitted geometry, shared by every cell of a lattice."""

    curves: dict[tuple, SplineCurve]
    surfaces: list[ChartSurface]
    pcurves: dict[tuple, SplineCurve]  # (chart, curve key, offset) -> (u, v) curve
    edge_gap: dict[tuple, float]  # curve key -> largest curve-surface gap over its charts
    curve_target: float  # what each level curve keeps (runs on the caps are fitted to it)
    share: float = 1.0  # of the tolerance's shares, what the fits kept (api's refits cut it)
    fits: int = 1  # how many fits of the cell it took to get here, this one included

    @property
    def volume_bias(self) -> float:
        """The cell's material volume (mm^3) the chart fits add, by their own estimate
        (ChartSurface.bias; about 0.34-0.47 of the checked one where it matters, docs/brep.md):
        divided by the cell's volume, the volume fraction's bias."""
        return sum(cs.bias for cs in self.surfaces)


def fit_template(sk: CellSkeleton, curve_target: float, surface_target: float,
                 progress: Progress | None = None) -> TemplateFit:
    """Curves, chart surfaces and the pcurves of the curves on the charts (the curves, then the
    charts, on every core: see pool.py)."""
    progress = progress or Progress.quiet()
    keys = list(sk.curves)
    curves = dict(zip(keys, ordered_map(lambda i: fit_level_curve(sk, sk.curves[keys[i]], curve_target)[0],
                                        len(keys))))
    L = sk.spec.cell_size

    def fit_one(index: int) -> tuple[ChartSurface, list[tuple[SplineCurve, float]]]:
        chart = sk.charts[index]
        cs = fit_chart(sk, chart, surface_target)
        batch = [(curves[use.key], np.array(use.offset, dtype=float) * L) for use in chart.loop]
        found = cs.pcurves(batch)
        cs.height.__dict__.pop("_spline", None)  # a cached evaluator: rebuilt on use, not shipped
        return cs, found

    surfaces = []
    pcurves: dict[tuple, SplineCurve] = {}
    gap: dict[tuple, float] = {key: 0.0 for key in curves}
    with progress.bar("fitting B-spline surfaces", total=len(sk.charts)) as bar:
        for index, (cs, found) in enumerate(ordered_map(fit_one, len(sk.charts))):
            surfaces.append(cs)
            for use, (pcurve, distance) in zip(sk.charts[index].loop, found):
                pcurves[(index, use.key, use.offset)] = pcurve
                gap[use.key] = max(gap[use.key], distance)
            bar.update()
    return TemplateFit(curves, surfaces, pcurves, gap, curve_target)
