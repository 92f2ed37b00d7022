"""How the I-WP's candidate cut-plane sets in tpms_cad/brep/planes.py were chosen.

    python scripts/iwp_plane_search.py          # ~9 min on one core

Any fixed set of I-WP planes off its mirror planes (0 and 1/2) meets some level surface nearly
tangentially, leaving a box-edge crossing a few µm from a box corner (a short B-rep edge; gmsh
makes slivers of it). This scores mirror-symmetric sets (0, a, b, c, 1/2, 1-c, 1-b, 1-a on the
1/192 grid, neighbours >= 16 samples apart) by the smallest gap between a crossing and the next
crossing or box corner on any box edge, over sheet porosities 0.30-0.97 and solid 0.15-0.89,
then greedily adds the set that most raises the per-level best (gaps capped at 0.015 L, where
meshing is no longer affected) to k/8. build_skeleton does the per-level choice at run time.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tpms_cad import make_spec  # noqa: E402
from tpms_cad.brep.planes import crossing_clearance  # noqa: E402

N, REFINE = 192, 4  # plane grid, and samples per plane-grid step along each box edge


def levels() -> list[tuple[str, float, float]]:
    out = [("sheet", p, make_spec("iwp", porosity=p).level) for p in np.round(np.arange(0.30, 0.971, 0.01), 2)]
    out += [("solid", p, make_spec("iwp", porosity=p, network="solid").level)
            for p in np.round(np.arange(0.15, 0.891, 0.01), 2)]
    return out


def min_gaps(planes: tuple[int, ...], lines: dict, x: np.ndarray, lv: list) -> np.ndarray:
    """Per level: the smallest crossing-to-neighbour gap (fraction of L) on lines along x at
    (y, z) = any two planes (the I-WP is symmetric under axis permutations)."""
    corners = np.array(planes + (N,)) / N
    out = np.full(len(lv), 9.0)
    for yi in planes:
        for zi in planes:
            f = lines[(min(yi, zi), max(yi, zi))]
            for j, (net, _, c) in enumerate(lv):
                for s in ((-c, c) if net == "sheet" else (c,)):
                    out[j] = min(out[j], crossing_clearance(f, x, s, corners))
    return out


def main() -> None:
    lv = levels()
    surf = make_spec("iwp", porosity=0.6).surface
    x = np.arange(N * REFINE + 1) / (N * REFINE)
    base = tuple(k * 24 for k in range(8))
    cands = [(0, a, b, c, 96, N - c, N - b, N - a)
             for a in range(12, 37, 4) for b in range(38, 59, 4) for c in range(60, 85, 4)] + [base]
    cands = [c for c in cands if min(np.diff(c[:5])) >= 16]
    idx = sorted({i for c in cands for i in c})
    lines = {}
    for yi in idx:
        for zi in idx:
            if zi >= yi:
                pts = np.stack([x, np.full_like(x, yi / N), np.full_like(x, zi / N)], -1)
                lines[(yi, zi)] = surf.field(pts, 1.0)
    score = {c: min_gaps(c, lines, x, lv) for c in cands}
    print(f"{len(cands)} candidate sets; k/8 alone: worst gap {score[base].min():.2e} L")
    chosen = [base]
    for _ in range(3):
        cur = np.max([score[c] for c in chosen], axis=0)
        best = max(cands, key=lambda c: np.minimum(np.maximum(cur, score[c]), 0.015).sum())
        chosen.append(best)
        cur = np.max([score[c] for c in chosen], axis=0)
        print(f"add {best}: worst gap over all levels {cur.min():.4f} L at {lv[int(cur.argmin())][:2]}")


if __name__ == "__main__":
    main()
