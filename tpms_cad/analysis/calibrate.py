"""The level-constant table (the chapter's Table 3.2), a polynomial fit c(VF) and Fig. 3.9's plot."""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass

import numpy as np

from ..field.levelset import solve_level, volume_fraction
from ..field.network import Network
from ..field.surfaces import Surface
from ..spec import level_range

TABLE_FRACTIONS = tuple(round(0.1 * k, 1) for k in range(1, 10))  # 10 % ... 90 %


@dataclass
class Calibration:
    """c per volume fraction for one surface and network, and a fitted polynomial c(VF)."""

    surface: Surface
    network: Network
    fractions: list[float]
    levels: list[float | None]  # None where the fraction is outside the valid range
    coefficients: list[float]  # highest power first (numpy.polyval order)
    fit_max_error: float  # max |c_fit - c| at check points between the fit nodes
    fraction_range: tuple[float, float]
    level_range: tuple[float, float]
    curve: list[tuple[float, float]]  # exact (c, VF) samples behind the fit and the plot


def calibrate(surface: Surface, network: str | Network = "sheet", degree: int = 7, samples: int = 48) -> Calibration:
    """Solve the table's levels exactly; fit c(VF) to exact (VF(c), c) samples of the valid range.

    Half the samples are fit nodes, the other half (between them) measure the fit's error.
    """
    network = Network.parse(network)
    rng = level_range(surface, network)
    lo = rng.low if network is Network.SOLID else 0.0
    cs = np.linspace(lo, rng.high, samples + 2)[1:-1]
    vfs = np.array([volume_fraction(surface, c, network) for c in cs])
    vf_lo = volume_fraction(surface, rng.low, network) if network is Network.SOLID else 0.0
    vf_hi = volume_fraction(surface, rng.high, network)
    levels: list[float | None] = []
    for vf in TABLE_FRACTIONS:
        levels.append(solve_level(surface, vf, network, (rng.low, rng.high)) if vf_lo < vf < vf_hi else None)
    nodes, checks = slice(0, None, 2), slice(1, None, 2)
    coeffs = np.polyfit(vfs[nodes], cs[nodes], min(degree, cs[nodes].size - 1))
    err = float(np.max(np.abs(np.polyval(coeffs, vfs[checks]) - cs[checks])))
    return Calibration(surface, network, list(TABLE_FRACTIONS), levels, coeffs.tolist(), err,
                       (vf_lo, vf_hi), (rng.low, rng.high), list(zip(cs.tolist(), vfs.tolist())))


def table_csv(calibrations: list[Calibration]) -> str:
    """One row per volume fraction, one column of c per surface (empty outside the range)."""
    out = io.StringIO()
    w = csv.writer(out)
    w.writerow(["volume_fraction"] + [f"c_{cal.surface.name}" for cal in calibrations])
    for k, vf in enumerate(TABLE_FRACTIONS):
        row = [f"{vf:.2f}"]
        for cal in calibrations:
            c = cal.levels[k]
            row.append("" if c is None else f"{c:.6f}")
        w.writerow(row)
    return out.getvalue()


def table_text(calibrations: list[Calibration]) -> str:
    """The table and fits as text for the terminal."""
    head = ["VF %"] + [cal.surface.label for cal in calibrations]
    lines = ["  ".join(f"{h:>10}" for h in head)]
    for k, vf in enumerate(TABLE_FRACTIONS):
        cells = [f"{100 * vf:>10.0f}"]
        for cal in calibrations:
            c = cal.levels[k]
            cells.append(f"{'—' if c is None else f'{c:.4f}':>10}")
        lines.append("  ".join(cells))
    lines.append("")
    for cal in calibrations:
        terms = " ".join(f"{a:+.5g}" for a in cal.coefficients)
        lines.append(
            f"{cal.surface.label}: c(VF) polynomial (highest power first) {terms}; "
            f"max error {cal.fit_max_error:.2e}; valid VF {cal.fraction_range[0]:.4f}..{cal.fraction_range[1]:.4f}"
        )
    return "\n".join(lines)


def plot_curves(calibrations: list[Calibration], path: str) -> None:
    """PNG of volume fraction against c for each surface (the chapter's Fig. 3.9)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..io.files import atomic_output

    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=120)
    for cal in calibrations:
        cs, vfs = zip(*cal.curve)
        lo, hi = cal.level_range
        ax.plot(cs, vfs, label=f"{cal.surface.label}  (valid {lo:.3g} < c < {hi:.4g})")
    for cal in calibrations:
        table = [(c, vf) for c, vf in zip(cal.levels, cal.fractions) if c is not None]
        if table:
            ax.plot(*zip(*table), "k.", ms=4)
    ax.set_xlabel("level constant c")
    ax.set_ylabel("volume fraction")
    ax.set_title(f"{calibrations[0].network} network: volume fraction vs level constant (dots: table)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    with atomic_output(path, "wb") as fh:
        fig.savefig(fh, format="png")
    plt.close(fig)
