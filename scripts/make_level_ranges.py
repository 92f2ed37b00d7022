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


def write_or_check(doc: str, path: Path, compute_data) -> int:
    """The generators' command line: write path from compute_data(), or with --check exit 1
    when the file differs from a recomputation (scripts/make_mid_surfaces.py uses it too)."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="compare with the file instead of writing it")
    args = ap.parse_args()
    text = json.dumps(compute_data(), indent=2) + "\n"
    if args.check:
        same = path.exists() and path.read_text(encoding="utf-8") == text
        print("up to date" if same else f"{path} differs from a recomputation")
        return 0 if same else 1
    path.write_text(text, encoding="utf-8")
    print(f"wrote {path}")
    return 0


def main() -> int:
    return write_or_check(__doc__, PATH, compute)


if __name__ == "__main__":
    raise SystemExit(main())
