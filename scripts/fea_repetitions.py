"""The chapter's lattice-size study (its Fig. 3.20): E_eff of N x N x N cells, N = 1 ... 5.

    nice -n 10 python scripts/fea_repetitions.py                 # gyroid 0.7, cells of 1 mm
    nice -n 10 python scripts/fea_repetitions.py --max-n 3 --out /tmp/rep.md

As in the chapter's 3.9, porosity and cell size stay fixed while the cells are repeated, so the
specimen grows with N (N mm a side). Every case is `tpms-cad fea --type T --porosity P --cells N
--order K` in its own process. Quadratic tets (the default) run for N <= --p2-max-n (N = 3 is
~1 M unknowns, past this machine's 10 GB budget); linear tets run for every N, and the cost of
that is measured where both ran: the P1 / P2 ratio at the same N. Writes docs/fea_repetitions.md
and .png.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from fea_runs import ROOT, TITLE, cost, edges, failed_row, machine, provenance, run, save_png, write


def run_study(name: str, porosity: float, max_n: int, p2_max_n: int) -> list[dict]:
    rows = []
    for order, top in ((2, min(p2_max_n, max_n)), (1, max_n)):
        for n in range(1, top + 1):
            row = run(["fea", "--type", name, "--porosity", f"{porosity:g}", "--cells", str(n), "--order", str(order)])
            row.update(n=n, order=order)
            rows.append(row)
            print(f"N {n} P{order}: " + (f"E/Es {row['e_ratio']:.5f} {row['elements']} tets {row['wall_s']:.0f} s "
                                         f"{row['peak_mb']:.0f} MB" if row["ok"] else row["error"]), flush=True)
    return rows


def plot(rows: list[dict], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.2, 3.8), dpi=100)
    for order, style in ((2, "o-"), (1, "s--")):
        pts = [(r["n"], r["e_eff"]) for r in rows if r["order"] == order and r["ok"]]
        if pts:
            ax.plot(*zip(*pts), style, label=f"P{order} ({'quadratic' if order == 2 else 'linear'} tets)")
    ax.set_xlabel("N (N × N × N cells of 1 mm)")
    ax.set_ylabel("E_eff (MPa)")
    ax.set_xticks(range(1, max(r["n"] for r in rows) + 1))
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_png(fig, path)
    plt.close(fig)


def page(rows: list[dict], header: list[str], png: str, name: str, porosity: float) -> str:
    by = {(r["n"], r["order"]): r for r in rows if r["ok"]}
    lines = [f"# E_eff against the number of repeated cells ({name} {porosity:g})", "", *header, "",
             f"The lattice-size study of the chapter \"{TITLE}\" (section 3.9, Fig. 3.20): the {name} sheet at "
             f"porosity {porosity:g} in cells of 1 mm, repeated N × N × N times with porosity and cell size kept, "
             "so the specimen is N mm a side; compressed by 1 % between frictionless plates (Ti-6Al-4V), default "
             "element size 0.1 mm. Change: E_eff against the N − 1 row of the same order.", "",
             f"![E_eff against N]({png})", "",
             "| N | order | command | E_eff (MPa) | E_eff / E_s | change | P1 / P2 | relative density | tets | unknowns "
             "| von Mises max / p99 (MPa) | wall (s) | peak memory (GB) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        head = f"| {r['n']} | P{r['order']}{' (' + edges(r) + ' edges)' if r['ok'] and r['order'] == 2 else ''} | `{r['command']}` "
        if not r["ok"]:
            lines.append(failed_row(head, r, 7))
            continue
        prev = by.get((r["n"] - 1, r["order"]))
        change = f"{100 * (r['e_eff'] / prev['e_eff'] - 1):+.2f} %" if prev else "—"
        p2 = by.get((r["n"], 2))
        ratio = f"{r['e_eff'] / p2['e_eff']:.3f}" if r["order"] == 1 and p2 else "—"
        lines.append(head + f"| {r['e_eff']:.1f} | {r['e_ratio']:.5f} | {change} | {ratio} | {r['relative_density']:.4f} "
                     f"| {r['elements']} | {r['dofs']} | {r['von_mises_max']:.0f} / {r['von_mises_p99']:.0f} "
                     + cost(r))
    ratios = [by[(n, 1)]["e_eff"] / by[(n, 2)]["e_eff"] for n in range(1, 6) if (n, 1) in by and (n, 2) in by]
    if ratios:
        lines += ["", "P1 / P2 where both orders ran: " + ", ".join(f"{x:.3f}" for x in ratios)
                  + f" (N = 1…{len(ratios)}); that is the error of the linear rows, which is why the P1 column is "
                  f"read as a trend, not as moduli: the ratio moves by {100 * (max(ratios) - min(ratios)):.1f} "
                  "percentage points over those N, against the change of E_eff with N it is meant to show."]
    lines.append("")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--type", default="gyroid")
    ap.add_argument("--porosity", type=float, default=0.7)
    ap.add_argument("--max-n", type=int, default=5)
    ap.add_argument("--p2-max-n", type=int, default=2, help="largest N run with quadratic tets (default 2)")
    ap.add_argument("--out", default=str(ROOT / "docs" / "fea_repetitions.md"))
    args = ap.parse_args()
    if not 1 <= args.max_n <= 8 or args.p2_max_n < 0:
        print("error: --max-n must be 1 to 8 and --p2-max-n >= 0", file=sys.stderr)
        return 2
    state, t0 = machine(), time.perf_counter()
    rows = run_study(args.type, args.porosity, args.max_n, args.p2_max_n)
    out = Path(args.out)
    png = out.with_suffix(".png")
    plot(rows, png, f"{args.type} {args.porosity:g}, N × N × N cells of 1 mm, 1 % strain")
    write(out, page(rows, provenance("fea_repetitions.py", sys.argv[1:], state, time.perf_counter() - t0),
                    png.name, args.type, args.porosity))
    print(f"wrote {out} and {png}")
    return 0 if all(r["ok"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
