"""The chapter's cell-size study (its Fig. 3.18): cells of 1 ... 5 mm at constant porosity.

    nice -n 10 python scripts/fea_cell_size.py                    # gyroid 0.7, one cell of L mm
    nice -n 10 python scripts/fea_cell_size.py --fixed-max 2 --out /tmp/cs.md

What the chapter varies (section 3.8): the edge L of one cubic unit cell, 1 to 5 mm, at constant
porosity (volume fraction), so wall thickness and pore size scale with L and the specimen is the
cell itself (L mm a side); it records the maximum von Mises stress. Linear elasticity has no
length scale, so under a prescribed *strain* such a cell's E_eff and stresses cannot depend on L,
except through the mesh. Two mesh policies are run, each case `tpms-cad fea --type T --porosity P
--cells 1 --cell-size L [--size h]` in its own process:
- mesh proportional to the cell (fea's default, 0.1 L): the same mesh scaled; E_eff / E_s must
  agree to 1 % over L (checked: exit 1 otherwise) — a test of the code, not of the lattice;
- one absolute size for every L (--fixed-size, 0.1 mm), as one global mesh setting would do:
  larger cells are meshed more finely relative to themselves, so what changes with L is the
  discretisation, up to --fixed-max mm (a 4 mm cell at 0.1 mm is ~0.6 M quadratic unknowns).
Under a prescribed *force* instead, stress scales as 1 / L² (the load spreads over L² of box):
the table gives that too, from the same solution (linearity), which is the only way the stress
can fall as the cell grows, as the chapter's Fig. 3.18 reports.
Writes docs/fea_cell_size.md and .png.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from fea_runs import ROOT, TITLE, cost, edges, failed_row, machine, provenance, run, save_png, write

SPREAD = 0.01  # E_eff / E_s of a scaled cell with a scaled mesh: the same to this


def run_study(name: str, porosity: float, sizes: list[float], fixed: float, fixed_max: float) -> list[dict]:
    rows = []
    for policy in ("scaled", "fixed"):
        for L in sizes:
            if policy == "fixed" and L > fixed_max:
                continue
            args = ["fea", "--type", name, "--porosity", f"{porosity:g}", "--cells", "1", "--cell-size", f"{L:g}"]
            if policy == "fixed":
                args += ["--size", f"{fixed:g}"]
            row = run(args)
            row.update(cell=L, policy=policy)
            rows.append(row)
            print(f"L {L:g} {policy}: " + (f"E/Es {row['e_ratio']:.5f} VM {row['von_mises_max']:.0f} "
                                           f"{row['elements']} tets {row['wall_s']:.0f} s" if row["ok"] else row["error"]),
                  flush=True)
    ref = next((r for r in rows if r["ok"] and r["policy"] == "scaled"), None)
    for r in rows:
        if r["ok"] and ref:
            r["vm_same_force"] = r["von_mises_max"] * ref["reaction"] / r["reaction"]
    return rows


def spread(rows: list[dict]) -> float | None:
    e = [r["e_ratio"] for r in rows if r["ok"] and r["policy"] == "scaled"]
    return (max(e) - min(e)) / min(e) if len(e) >= 2 else None


def plot(rows: list[dict], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(9.0, 3.6), dpi=100)
    for policy, style, label in (("scaled", "o-", "mesh 0.1 L"), ("fixed", "s--", "mesh 0.1 mm")):
        pts = [r for r in rows if r["policy"] == policy and r["ok"]]
        if pts:
            a.plot([r["cell"] for r in pts], [r["e_ratio"] for r in pts], style, label=label)
            b.plot([r["cell"] for r in pts], [r["von_mises_max"] for r in pts], style, label=f"{label}, 1 % strain")
            b.plot([r["cell"] for r in pts], [r["vm_same_force"] for r in pts], style, alpha=0.5,
                   label=f"{label}, force of the 1 mm cell")
    a.set_ylabel("E_eff / E_s")
    b.set_ylabel("max von Mises (MPa)")
    b.set_yscale("log")
    for ax in (a, b):
        ax.set_xlabel("cell size L (mm)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    save_png(fig, path)
    plt.close(fig)


def page(rows: list[dict], header: list[str], png: str, name: str, porosity: float, fixed: float) -> str:
    s = spread(rows)
    lines = [f"# E_eff and stress against the cell size ({name} {porosity:g}, one cell)", "", *header, "",
             f"The cell-size study of the chapter \"{TITLE}\" (section 3.8, Fig. 3.18): one {name} cell at "
             f"porosity {porosity:g} of edge L = 1…5 mm (walls and pores scale with L; the specimen is the cell), "
             "compressed by 1 % between frictionless plates (Ti-6Al-4V). *scaled*: fea's default mesh, 0.1 L; "
             f"*fixed*: `--size {fixed:g}` mm for every L. The last column is the largest von Mises stress "
             "under the force the 1 mm cell carries at 1 % strain (linear: stress × that force / this reaction).", "",
             f"![E_eff and stress against L]({png})", "",
             "| L (mm) | mesh | command | E_eff / E_s | E_eff (MPa) | reaction (N) | tets | unknowns "
             "| von Mises max / p99 at 1 % strain (MPa) | max von Mises at the 1 mm cell's force (MPa) "
             "| wall (s) | peak memory (GB) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        head = f"| {r['cell']:g} | {r['policy']}{', ' + edges(r) + ' edges' if r['ok'] else ''} | `{r['command']}` "
        if not r["ok"]:
            lines.append(failed_row(head, r, 6))
            continue
        lines.append(head + f"| {r['e_ratio']:.5f} | {r['e_eff']:.1f} | {r['reaction']:.4g} | {r['elements']} | {r['dofs']} "
                     f"| {r['von_mises_max']:.0f} / {r['von_mises_p99']:.0f} | {r['vm_same_force']:.4g} "
                     + cost(r))
    lines += ["", (f"Scaled meshes: E_eff / E_s spreads by {100 * s:.3f} % over L (bar: {100 * SPREAD:g} %)." if s is not None
                   else "Scaled meshes: fewer than two cases ran."), ""]
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--type", default="gyroid")
    ap.add_argument("--porosity", type=float, default=0.7)
    ap.add_argument("--cell-sizes", type=float, nargs="+", default=[1, 2, 3, 4, 5])
    ap.add_argument("--fixed-size", type=float, default=0.1, help="the absolute element size, mm (default 0.1)")
    ap.add_argument("--fixed-max", type=float, default=3, help="largest L meshed at the fixed size (default 3)")
    ap.add_argument("--out", default=str(ROOT / "docs" / "fea_cell_size.md"))
    args = ap.parse_args()
    if any(not 0 < L <= 100 for L in args.cell_sizes) or not args.fixed_size > 0:
        print("error: cell sizes must be in (0, 100] mm and --fixed-size > 0", file=sys.stderr)
        return 2
    state, t0 = machine(), time.perf_counter()
    rows = run_study(args.type, args.porosity, args.cell_sizes, args.fixed_size, args.fixed_max)
    out = Path(args.out)
    png = out.with_suffix(".png")
    plot(rows, png, f"{args.type} {args.porosity:g}, one cell of L mm")
    write(out, page(rows, provenance("fea_cell_size.py", sys.argv[1:], state, time.perf_counter() - t0),
                    png.name, args.type, args.porosity, args.fixed_size))
    print(f"wrote {out} and {png}")
    s = spread(rows)
    if s is None or s >= SPREAD:
        print(f"error: a scaled cell's E_eff / E_s changed with L ({s}); see {out}", file=sys.stderr)
        return 1
    return 0 if all(r["ok"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
