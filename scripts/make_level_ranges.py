"""Write tpms_cad/data/level_ranges.json: the valid level range of every built-in type and network.

    python scripts/make_level_ranges.py          # rewrite the file
    python scripts/make_level_ranges.py --check  # exit 1 if the file differs from a recomputation

The ranges come from connectivity.valid_level_range (critical values + percolation, about a
second per surface); make_spec reads the file instead. tests/test_levelset.py recomputes it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tpms_cad.field.connectivity import RANGES_FILE, valid_level_range  # noqa: E402
from tpms_cad.field.levelset import NETWORKS  # noqa: E402
from tpms_cad.field.surfaces import BUILTIN_SURFACES  # noqa: E402

PATH = Path(__file__).resolve().parents[1] / "tpms_cad" / RANGES_FILE


def compute() -> dict:
    """The file's content, from the general code path."""
    surfaces = {}
    for name, surface in BUILTIN_SURFACES.items():
        ranges = {}
        for net in NETWORKS:
            r = valid_level_range(surface, net)
            ranges[net] = [r.low, r.high]
        surfaces[name] = {"expression": surface.expression, "ranges": ranges}
    return {"generated_by": "scripts/make_level_ranges.py (connectivity.valid_level_range)", "surfaces": surfaces}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="compare with the file instead of writing it")
    args = ap.parse_args()
    data = compute()
    text = json.dumps(data, indent=2) + "\n"
    if args.check:
        same = PATH.exists() and PATH.read_text(encoding="utf-8") == text
        print("up to date" if same else f"{PATH} differs from a recomputation")
        return 0 if same else 1
    PATH.write_text(text, encoding="utf-8")
    print(f"wrote {PATH}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
