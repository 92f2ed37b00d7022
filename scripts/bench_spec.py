"""Benchmark: make_spec time for every built-in type and network, porosity or level given.

    python scripts/bench_spec.py            # porosity 0.6 (lidinoid sheet 0.85) or the mid-range level
    python scripts/bench_spec.py --repeat 3

Each case runs in a fresh process and times the first make_spec call after the import (the
level ranges, the volume fractions and the level solve all start cold). Prints a Markdown table.
The mid-range levels are read from tpms_cad/data/level_ranges.json by this script, not by the case.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CASE = """
import sys, time
sys.path.insert(0, {root!r})
from tpms_cad.spec import make_spec
t0 = time.perf_counter()
spec = make_spec({name!r}, network={network!r}, **{kwargs!r})
print(time.perf_counter() - t0, spec.level, spec.volume_fraction)
"""


RANGES = json.loads((ROOT / "tpms_cad" / "data" / "level_ranges.json").read_text())["surfaces"]


def case_arguments(name: str, network: str, kind: str) -> dict:
    if kind == "level":
        low, high = RANGES[name]["ranges"][network]
        return {"level": 0.5 * (low + high)}
    return {"porosity": 0.85 if (name, network) == ("lidinoid", "sheet") else 0.6}


def run(name: str, network: str, kind: str) -> tuple[float, float, float]:
    kwargs = case_arguments(name, network, kind)
    code = CASE.format(root=str(ROOT), name=name, network=network, kwargs=kwargs)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    t, c, vf = (float(v) for v in out.split())
    return t, c, vf


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1, help="fresh processes per case (the median is shown)")
    ap.add_argument("--types", nargs="*", default=["primitive", "gyroid", "diamond", "iwp", "frd", "lidinoid"])
    args = ap.parse_args()
    print("| type | network | given | make_spec s | level | volume fraction |")
    print("|---|---|---|---|---|---|")  # given: the porosity or level asked for
    for name in args.types:
        for network in ("sheet", "solid"):
            for kind in ("porosity", "level"):
                runs = [run(name, network, kind) for _ in range(args.repeat)]
                t = statistics.median(r[0] for r in runs)
                _, c, vf = runs[0]
                given = f"{kind} {case_arguments(name, network, kind)[kind]:.4g}"
                print(f"| {name} | {network} | {given} | {t:.3f} | {c:.12f} | {vf:.12f} |", flush=True)


if __name__ == "__main__":
    main()
