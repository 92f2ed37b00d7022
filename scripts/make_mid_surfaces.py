"""Write tpms_cad/data/mid_surfaces.json: every built-in type's F = 0 measured for constant walls.

    python scripts/make_mid_surfaces.py          # rewrite the file
    python scripts/make_mid_surfaces.py --check  # exit 1 if the file differs from a recomputation

The measures come from field/walls.measure_mid_surface (area, Euler characteristic, largest
curvature, nearest approach: seconds per surface); make_spec reads the file instead.
tests/test_walls.py recomputes entries of it.
"""

from __future__ import annotations

import sys
from dataclasses import asdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

sys.path.insert(0, str(Path(__file__).resolve().parent))

from make_level_ranges import write_or_check  # noqa: E402
from tpms_cad.field.surfaces import BUILTIN_SURFACES  # noqa: E402
from tpms_cad.field.walls import MID_SURFACES_FILE, measure_mid_surface  # noqa: E402

PATH = Path(__file__).resolve().parents[1] / "tpms_cad" / MID_SURFACES_FILE


def compute() -> dict:
    surfaces = {name: {"expression": s.expression, "measured": asdict(measure_mid_surface(s))}
                for name, s in BUILTIN_SURFACES.items()}
    return {"generated_by": "scripts/make_mid_surfaces.py (field/walls.measure_mid_surface)", "surfaces": surfaces}


def main() -> int:
    return write_or_check(__doc__, PATH, compute)


if __name__ == "__main__":
    raise SystemExit(main())
