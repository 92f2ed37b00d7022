"""Level-set against constant walls at the same porosity, for P, G and D: the walls measured at
each B-rep's faces (2 x the distance to F = 0, by analysis/verify.mid_surface_distance) as
histograms, and E_eff / E_s of one cell from `tpms-cad fea` on each file. Writes
docs/walls_comparison.md and docs/walls_comparison.png.

    python scripts/walls_comparison.py [--porosity 0.7] [--cells 1]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tpms_cad import make_spec  # noqa: E402
from tpms_cad.analysis.verify import face_sample_points, mid_surface_distance  # noqa: E402
from tpms_cad.api import build_brep, write_outputs  # noqa: E402

TYPES = ["primitive", "gyroid", "diamond"]


def walls_of(spec, result) -> np.ndarray:
    """2 x each face sample point's distance to F = 0 (the wall through it), mm."""
    surface = spec.wall_surface if spec.walls == "constant" else spec.surface
    points = np.concatenate(face_sample_points(result.occ, 0.02 * spec.cell_size, spec.cap_planes))
    return 2 * mid_surface_distance(surface, spec.cell_size, points)


def fea(path: Path, cells: int) -> dict:
    out = subprocess.run([sys.executable, "-m", "tpms_cad.cli", "fea", str(path), "--json", "--quiet"],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--porosity", type=float, default=0.7)
    ap.add_argument("--cells", type=int, default=1)
    args = ap.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                            cwd=ROOT).stdout.strip()
    fig, axes = plt.subplots(1, len(TYPES), figsize=(4.2 * len(TYPES), 3.4))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for ax, name in zip(axes, TYPES):
            measured = {}
            for walls in ("levelset", "constant"):
                t0 = time.perf_counter()
                spec = make_spec(name, porosity=args.porosity, cells=args.cells,
                                 walls=None if walls == "levelset" else "constant")
                result = build_brep(spec)
                seconds = time.perf_counter() - t0
                path = Path(tmp) / f"{name}_{walls}.step"
                report = write_outputs(result, step=path)
                w = walls_of(spec, result)
                modulus = fea(path, args.cells)
                measured[walls] = w
                rows.append((name, walls, w.min(), w.mean(), w.max(), result.volume_fraction,
                             modulus["e_ratio"], modulus["relative_density"], seconds, report["step_bytes"] / 1e6))
            bins = np.linspace(min(w.min() for w in measured.values()), max(w.max() for w in measured.values()), 80)
            for (walls, w), colour in zip(measured.items(), ("tab:orange", "tab:blue")):
                ax.hist(w, bins=bins, color=colour, alpha=0.7, weights=np.full(len(w), 1.0 / len(w)), log=True,
                        label=f"{walls}: {w.min():.3f}-{w.max():.3f} mm")
            ax.set_title(f"{name}, porosity {args.porosity:g}")
            ax.set_xlabel("wall through a face point (mm), 1 mm cell")
            ax.legend(fontsize=8)
    axes[0].set_ylabel("share of face points (log)")
    fig.tight_layout()
    fig.savefig(ROOT / "docs" / "walls_comparison.png", dpi=110)
    lines = [
        "# Level-set against constant walls",
        "",
        f"Made by `scripts/walls_comparison.py --porosity {args.porosity:g} --cells {args.cells}` on {commit}: "
        "each type's sheet at the same porosity, 1 mm cells, default tolerance; walls measured at the "
        "B-rep's face sample points as 2 x their distance to F = 0 (analysis/verify.mid_surface_distance); "
        "E_eff / E_s from `tpms-cad fea` on the written file (P2 tets, Ti-6Al-4V, compression along z, "
        "a block of the cells; the relative density is the mesh's).",
        "",
        "![wall histograms](walls_comparison.png)",
        "",
        "| type | walls | wall min | mean | max (mm) | volume fraction | E_eff / E_s | relative density | build s | STEP MB |",
        "|---|---|---|---|---|---|---|---|---|---|",
        *[f"| {n} | {k} | {a:.4f} | {b:.4f} | {c:.4f} | {vf:.4f} | {e:.4f} | {rd:.4f} | {s:.1f} | {mb:.2f} |"
          for n, k, a, b, c, vf, e, rd, s, mb in rows],
        "",
    ]
    (ROOT / "docs" / "walls_comparison.md").write_text("\n".join(lines), encoding="utf-8")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
