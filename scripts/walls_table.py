"""Write docs/walls_table.md: each built-in type's mid-surface F = 0 as field/walls.py measures
it (area and Euler characteristic per cell, largest curvature, nearest approach, the range of
constant walls) and the wall thickness Steiner's formula gives at porosities 0.5 to 0.9."""

from __future__ import annotations

import subprocess
import time
from pathlib import Path

from tpms_cad.errors import InputError
from tpms_cad.field.surfaces import get_surface
from tpms_cad.field.walls import constant_walls, measure_mid_surface, mid_surface

OUT = Path(__file__).resolve().parents[1] / "docs" / "walls_table.md"
TYPES = ["primitive", "gyroid", "diamond", "iwp", "frd", "lidinoid"]
POROSITIES = [0.5, 0.6, 0.7, 0.8, 0.9]


def main() -> None:
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    rows, walls = [], []
    for name in TYPES:
        surface = get_surface(name)
        t0 = time.perf_counter()
        measure_mid_surface(surface)  # what data/mid_surfaces.json saves a command: the measure's seconds
        seconds = time.perf_counter() - t0
        try:
            mid = mid_surface(surface)
        except InputError as exc:
            rows.append(f"| {name} | {exc} | | | | | | |")
            continue
        lo, _ = mid.porosity_range()
        rows.append(f"| {name} | {mid.area:.5f} | {mid.euler} ({mid.euler_measured:.4f}) | {mid.kappa_max:.3f} | "
                    f"{mid.approach:.4f} | {mid.thickness_range[1]:.4f} | {lo:.4f} | {seconds:.1f} |")
        cells = []
        for p in POROSITIES:
            try:
                cells.append(f"{constant_walls(surface, porosity=p)[0]:.5f}")
            except InputError:
                cells.append("out of range")
        walls.append(f"| {name} | " + " | ".join(cells) + " |")
    text = [
        "# Constant walls: the mid-surfaces, measured",
        "",
        f"Made by `scripts/walls_table.py` on {commit} (field/walls.py; lengths in cell edges L).",
        "A: area of F = 0 per cell; chi: its Euler characteristic per cell (Gauss-Bonnet over the",
        "line-integral samples, the measured value in brackets); kappa_max: the largest principal",
        "curvature; approach: the nearest approach of two distant parts along a normal; T max: the",
        "thickest wall offered, 2 x 0.8 min(1 / kappa_max, approach / 2) (and the band still growing with T);",
        "P min: the lowest porosity of constant walls; s: seconds to measure (one process).",
        "",
        "| type | A | chi | kappa_max | approach | T max | P min | s |",
        "|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        "Wall thickness T / L for a porosity (Steiner: V = A T + (pi / 6) chi T^3 per cell):",
        "",
        "| type | " + " | ".join(f"P {p:g}" for p in POROSITIES) + " |",
        "|---|" + "---|" * len(POROSITIES),
        *walls,
        "",
    ]
    OUT.write_text("\n".join(text), encoding="utf-8")
    print(OUT.read_text(encoding="utf-8"))


if __name__ == "__main__":
    main()
