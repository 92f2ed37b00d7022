"""The chapter's grid through compression FEA: E_eff / E_s of P, G, D, I-WP at porosity 0.5-0.9.

    nice -n 10 python scripts/fea_grid.py                       # 2x2x2 cells of 1 mm, default mesh
    nice -n 10 python scripts/fea_grid.py --cells 1 --out /tmp/grid.md --cache /tmp/grid

Every case is `tpms-cad fea --type T --porosity P --cells N` (build, check, mesh, solve) in a
process of its own, one at a time, timed and measured as a whole command. A case that refuses
to mesh (an element below SICN 0.1) or fails is a row of the table with its error. Writes
docs/fea_grid.md and docs/fea_grid.png, then checks (exit 1, loudly, after writing) that every
E_eff lies below the Hashin-Shtrikman upper bound for its relative density and that E_eff rises
with relative density within every type. --cache keeps each case's record so a re-run resumes.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from fea_runs import ROOT, TITLE, cost, edges, failed_row, machine, provenance, run, save_png, write

from tpms_cad.analysis.fea import MATERIALS, hashin_shtrikman_upper
from tpms_cad.study import gibson_ashby

TYPES = {"primitive": "P", "gyroid": "G", "diamond": "D", "iwp": "I-WP"}
E_S, NU = MATERIALS["ti6al4v"]


def run_grid(types: list[str], porosities: list[float], cells: int, extra: list[str], cache: Path | None,
             stop: float | None = None) -> list[dict]:
    """Every case in order; after `stop` (time.time()) the cases not recorded yet are rows that
    say they were not run, so a page with a deadline still shows the whole grid."""
    rows = []
    for name in types:
        for p in porosities:
            record = cache / f"{name}_{p:g}_{cells}.json" if cache else None
            if record and record.is_file():
                row = json.loads(record.read_text())
            elif stop is not None and time.time() > stop:
                row = {"type": name, "porosity": p, "ok": False, "error": "not run: the run's time was up (--stop-at)",
                       "wall_s": 0.0, "peak_mb": 0.0}
            else:
                row = run(["fea", "--type", name, "--porosity", f"{p:g}", "--cells", str(cells), *extra])
                row.update(type=name, porosity=p)
                if record:
                    write(record, json.dumps(row, default=str))
            print(f"{name:9} {p:.1f}: " + (f"E/Es {row['e_ratio']:.4f} rho {row['relative_density']:.4f} "
                                           f"{row['wall_s']:.0f} s {row['peak_mb']:.0f} MB" if row["ok"] else row["error"]),
                  flush=True)
            rows.append(row)
    return rows


def checks(rows: list[dict]) -> list[str]:
    """What is wrong with the results (empty when all is well): the bound and the ordering."""
    bad = []
    for r in rows:
        if r["ok"]:
            r["hs_upper"] = hashin_shtrikman_upper(r["relative_density"], E_S, NU)
            if not r["e_ratio"] < r["hs_upper"]:
                bad.append(f"{r['type']} {r['porosity']:g}: E/Es {r['e_ratio']:.4f} is not below the "
                           f"Hashin-Shtrikman bound {r['hs_upper']:.4f}")
    for name in dict.fromkeys(r["type"] for r in rows):
        pts = sorted((r["relative_density"], r["e_ratio"], r["porosity"]) for r in rows if r["type"] == name and r["ok"])
        for (_, e0, p0), (_, e1, p1) in zip(pts, pts[1:]):
            if not e1 > e0:
                bad.append(f"{name}: E/Es does not rise with relative density (porosity {p1:g}: {e1:.4f}, "
                           f"porosity {p0:g}: {e0:.4f})")
    return bad


def plot(rows: list[dict], fits: dict, path: Path, cells: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(6.0, 4.5), dpi=100)
    rho = np.linspace(0.08, 0.55, 100)
    ax.loglog(rho, [hashin_shtrikman_upper(x, E_S, NU) for x in rho], "k--", lw=1, label="Hashin–Shtrikman upper bound")
    for name in dict.fromkeys(r["type"] for r in rows):
        pts = sorted((r["relative_density"], r["e_ratio"]) for r in rows if r["type"] == name and r["ok"])
        if not pts:
            continue
        line = ax.loglog(*zip(*pts), "o", label=TYPES.get(name, name))[0]
        if name in fits:
            f = fits[name]
            x = np.linspace(pts[0][0], pts[-1][0], 50)
            ax.loglog(x, f["C"] * x ** f["n"], "-", color=line.get_color(), lw=1,
                      label=f"{TYPES.get(name, name)}: {f['C']:.3g} ρ^{f['n']:.2f}")
    ax.set_xlabel("relative density ρ (solid volume / box volume)")
    ax.set_ylabel("E_eff / E_s")
    ax.set_title(f"compression FEA, {cells}×{cells}×{cells} cells of 1 mm, Ti-6Al-4V", fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_png(fig, path)
    plt.close(fig)


def page(rows: list[dict], fits: dict, bad: list[str], header: list[str], png: str, cells: int, extra: list[str]) -> str:
    ok = [r for r in rows if r["ok"]]
    n = cells
    lines = [f"# Compression moduli of the chapter's grid ({n}×{n}×{n} cells)", "", *header, "",
             f"The grid of the chapter \"{TITLE}\" (sections 3.8–3.9): P, G, D and I-WP sheets at porosity "
             f"0.5–0.9, {n}×{n}×{n} cells of 1 mm, each compressed by 1 % between frictionless plates "
             f"(Ti-6Al-4V, E_s 110 GPa, ν 0.3; `tpms-cad fea` defaults{': ' + ' '.join(extra) if extra else ''}). "
             "Relative density ρ is the meshed solid's volume over the box's; the Hashin–Shtrikman (HS) upper "
             "bound is the stiffest any isotropic porous solid of that ρ can be (`fea.hashin_shtrikman_upper`). "
             f"{len(ok)} of {len(rows)} cases ran; a case that refused to mesh or failed says why. *edges*: "
             "quadratic tets curved onto the geometry, or straight where gmsh's curved ones fail SICN 0.1 "
             "(`fea` then straightens every mid-edge node; the same tets; on the gyroid 0.7 cell that raises E_eff "
             "by 1.2 %: `test_fea_straight_sided_quadratic_tets_cost_little`).", "",
             f"![E_eff / E_s against relative density]({png})", "",
             "| type | porosity | E_eff / E_s | E_eff (MPa) | ρ | HS bound | E / HS | von Mises max / p99 (MPa) "
             "| tets | edges | unknowns | SICN min | wall (s) | peak memory (GB) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        head = f"| {TYPES.get(r['type'], r['type'])} | {r['porosity']:.1f} "
        if not r["ok"]:
            lines.append(failed_row(head, r, 9))
            continue
        lines.append(head + f"| {r['e_ratio']:.4f} | {r['e_eff']:.0f} | {r['relative_density']:.4f} | {r['hs_upper']:.4f} "
                     f"| {r['e_ratio'] / r['hs_upper']:.2f} | {r['von_mises_max']:.0f} / {r['von_mises_p99']:.0f} "
                     f"| {r['elements']} | {edges(r)} | {r['dofs']} | {r['sicn_min']:.3f} " + cost(r))
    lines += ["", "Gibson–Ashby fits E / E_s = C ρⁿ (least squares in log–log over the cases that ran, "
              "`study.gibson_ashby`):", "", "| type | C | n | cases |", "|---|---|---|---|"]
    lines += [f"| {TYPES.get(k, k)} | {f['C']:.3f} | {f['n']:.2f} | {f['cases']} |" for k, f in fits.items()]
    lines += ["", "Checks: " + ("every E_eff below the HS bound, and E_eff rising with ρ within every type."
                                if not bad else "**FAILED**: " + "; ".join(bad)), ""]
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--types", nargs="+", default=list(TYPES))
    ap.add_argument("--porosity", type=float, nargs="+", default=[0.5, 0.6, 0.7, 0.8, 0.9])
    ap.add_argument("--cells", type=int, default=2)
    ap.add_argument("--size", type=float, help="element size in mm (default: fea's, 0.1 x cell size)")
    ap.add_argument("--out", default=str(ROOT / "docs" / "fea_grid.md"))
    ap.add_argument("--cache", help="folder for each case's record (a re-run skips recorded cases)")
    ap.add_argument("--stop-at", help="UTC time HH:MM after which no new case starts (the rest: 'not run')")
    args = ap.parse_args()
    if args.cells < 1 or any(not 0 < p < 1 for p in args.porosity):
        print("error: --cells must be >= 1 and porosities in (0, 1)", file=sys.stderr)
        return 2
    stop = None
    if args.stop_at:
        from datetime import datetime, timezone

        try:
            hh, mm = (int(x) for x in args.stop_at.split(":"))
            stop = datetime.now(timezone.utc).replace(hour=hh, minute=mm, second=0, microsecond=0).timestamp()
        except ValueError:
            print(f"error: --stop-at must be HH:MM (UTC), got {args.stop_at!r}", file=sys.stderr)
            return 2
    cache = Path(args.cache) if args.cache else None
    if cache:
        cache.mkdir(parents=True, exist_ok=True)
    extra = ["--size", f"{args.size:g}"] if args.size else []
    state, t0 = machine(), time.perf_counter()
    rows = run_grid(args.types, args.porosity, args.cells, extra, cache, stop)
    bad = checks(rows)
    fits = gibson_ashby([r for r in rows if r["ok"]])
    out = Path(args.out)
    png = out.with_suffix(".png")
    plot(rows, fits, png, args.cells)
    head = provenance("fea_grid.py", sys.argv[1:], state, time.perf_counter() - t0)
    write(out, page(rows, fits, bad, head, png.name, args.cells, extra))
    print(f"wrote {out} and {png}")
    if bad:
        print("error: " + "; ".join(bad), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
