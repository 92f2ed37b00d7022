"""One cell's fitted geometry: its level curves, chart surfaces and the pcurves of the curves
on the charts, fitted once and shared by every cell of a lattice (assemble.py builds the B-rep
of it).

Numpy and scipy only, no OCC: a command's first fit runs in a forked child while the command
imports OCP (build._build_brep).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..progress import Progress
from .chart_symmetry import cell_maps, chart_images, curve_images, mapped_curve, mapped_pcurves, mapped_surface
from .fit import SplineCurve
from .geometry import ChartSurface, fit_chart, fit_level_curve
from ..parallel import ordered_map
from .topology import CellSkeleton


@dataclass
class TemplateFit:
    """The cell's fitted geometry, shared by every cell of a lattice."""

    curves: dict[tuple, SplineCurve]
    surfaces: list[ChartSurface]
    pcurves: dict[tuple, SplineCurve]  # (chart, curve key, offset) -> (u, v) curve
    edge_gap: dict[tuple, float]  # curve key -> largest curve-surface gap over its charts
    curve_target: float  # what each level curve keeps (runs on the caps are fitted to it)
    share: float = 1.0  # of the tolerance's shares, what the fits kept (build's refits cut it)
    fits: int = 1  # how many fits of the cell it took to get here, this one included

    @property
    def volume_bias(self) -> float:
        """The cell's material volume (mm^3) the chart fits add, by their own estimate
        (ChartSurface.bias; a part of the checked one where it matters, docs/brep.md):
        divided by the cell's volume, the volume fraction's bias."""
        return sum(cs.bias for cs in self.surfaces)


def fit_template(sk: CellSkeleton, curve_target: float, surface_target: float,
                 progress: Progress | None = None) -> TemplateFit:
    """Curves, chart surfaces and the pcurves of the curves on the charts (the curves, then the
    charts, on every core: see parallel.py). A curve or chart that is a symmetric image of an earlier
    one takes that one's fit, mapped (chart_symmetry.py): a chart's pcurves too, where every
    curve of its loop is the image of one of the source's; otherwise its pcurves are fitted."""
    progress = progress or Progress.quiet()
    maps = cell_maps(sk)
    curve_maps = curve_images(sk, maps)
    own = [key for key in sk.curves if key not in curve_maps]
    fitted_curves = dict(zip(own, ordered_map(lambda i: fit_level_curve(sk, sk.curves[own[i]], curve_target)[0],
                                              len(own))))
    curves: dict[tuple, SplineCurve] = {}
    for key, curve in sk.curves.items():  # an image's source comes before it
        image = curve_maps.get(key)
        curves[key] = fitted_curves[key] if image is None else mapped_curve(curves[image.source], image, curve)
    L = sk.spec.cell_size

    def pcurves_on(index: int, cs: ChartSurface) -> list[tuple[SplineCurve, float]]:
        found = cs.pcurves([(curves[use.key], np.array(use.offset, dtype=float) * L) for use in sk.charts[index].loop])
        cs.height.__dict__.pop("_spline", None)  # a cached evaluator: rebuilt on use, not shipped
        return found

    def fit_one(index: int) -> tuple[ChartSurface, list[tuple[SplineCurve, float]]]:
        cs = fit_chart(sk, sk.charts[index], surface_target)
        return cs, pcurves_on(index, cs)

    chart_maps = chart_images(sk, maps)
    sources = [i for i in range(len(sk.charts)) if i not in chart_maps]
    done: dict[int, tuple[ChartSurface, list]] = {}
    with progress.bar("fitting B-spline surfaces", total=len(sk.charts)) as bar:
        for index, result in zip(sources, ordered_map(lambda k: fit_one(sources[k]), len(sources))):
            done[index] = result
            bar.update()
        for index, image in chart_maps.items():
            cs = mapped_surface(done[image.source][0], image)
            found = mapped_pcurves(sk, curves, image, index, done[image.source][1])
            done[index] = cs, found if found is not None else pcurves_on(index, cs)
            bar.update()
    surfaces = []
    pcurves: dict[tuple, SplineCurve] = {}
    gap: dict[tuple, float] = {key: 0.0 for key in curves}
    for index in range(len(sk.charts)):
        cs, found = done[index]
        surfaces.append(cs)
        for use, (pcurve, distance) in zip(sk.charts[index].loop, found):
            pcurves[(index, use.key, use.offset)] = pcurve
            gap[use.key] = max(gap[use.key], distance)
    return TemplateFit(curves, surfaces, pcurves, gap, curve_target)
