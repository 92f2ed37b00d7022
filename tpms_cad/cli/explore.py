"""Commands that measure and compare designs: report, study, calibrate, types."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from ..errors import InputError
from ..field.network import Network
from ..field.surfaces import BUILTIN_SURFACES
from ..io.files import check_outputs, check_writable, staged_outputs
from .options import progress_for, spec_from


# --- report -------------------------------------------------------------------------------
def cmd_report(args: argparse.Namespace) -> int:
    from ..analysis.morphology import morphology

    progress = progress_for(args)
    spec = spec_from(args)
    progress.step("measuring areas, curvatures, walls and pores")
    m = morphology(spec)
    if args.json:
        print(json.dumps({"parameters": spec.describe(), **m.as_dict()}, indent=2))
        return 0
    um = 1000.0
    print(f"{spec.network} {spec.surface.name}, level c = {spec.level:.6f}, {spec.cells_label} "
          f"cells of {spec.cell_size:g} mm")
    print(f"  porosity            {m.porosity:.4f}   solid volume {m.solid_volume_mm3:.6g} mm^3")
    print(f"  surface area        {m.surface_area_mm2:.6g} mm^2 (level surfaces, no box caps); "
          f"S/V {m.surface_to_volume_per_mm:.4g} 1/mm")
    print(f"  wall thickness      min {um * m.wall_thickness_min_mm:.0f} um, mean {um * m.wall_thickness_mean_mm:.0f} um, "
          f"max {um * m.wall_thickness_max_mm:.0f} um")
    print(f"  pore size           largest sphere {um * m.pore_size_max_mm:.0f} um, mean {um * m.pore_size_mean_mm:.0f} um")
    print(f"  interconnectivity   {m.void_networks} void network(s), "
          f"{'all open through x, y, z' if m.void_interconnected else 'NOT all open'}")
    print(f"  mean curvature      mean {m.mean_curvature_mean:.3g} 1/mm, rms {m.mean_curvature_rms:.3g} 1/mm")
    print(f"  Gaussian curvature  mean {m.gaussian_curvature_mean:.3g}, min {m.gaussian_curvature_min:.3g}, "
          f"max {m.gaussian_curvature_max:.3g} 1/mm^2")
    lo, hi = m.cell_size_for_window_mm
    print(f"  biomedical          {m.biomedical_verdict}; cell sizes {lo:.3g}-{hi:.3g} mm give mean pores "
          "of 100-700 um")
    return 0


# --- study --------------------------------------------------------------------------------
MAX_STUDY_CASES = 1000  # each case is a build of seconds to minutes; more is a typo, not a study


def _porosities(text: list[str]) -> list[float]:
    """'0.5:0.9:0.1' (start:stop:step, stop included) or a list of values; the count is
    checked before any list is made (0.1:0.9:1e-9 would be 8e8 values)."""
    values: list[float] = []
    for item in text:
        if ":" in item:
            parts = item.split(":")
            if len(parts) not in (2, 3):
                raise InputError(f"--porosity range must be start:stop or start:stop:step, got '{item}'")
            try:
                start, stop, step = (float(x) for x in parts) if len(parts) == 3 else (float(parts[0]), float(parts[1]), 0.1)
            except ValueError:
                raise InputError(f"--porosity range must be start:stop:step, got '{item}'") from None
            if not (step > 0 and stop >= start and math.isfinite(stop - start) and math.isfinite(step)):
                raise InputError(f"--porosity range needs step > 0 and stop >= start, got '{item}'")
            count = int(round((stop - start) / step)) + 1
            if len(values) + count > MAX_STUDY_CASES:
                raise InputError(f"--porosity '{item}' gives {count:g} values; a study takes at most "
                                 f"{MAX_STUDY_CASES} cases")
            values += [round(start + k * step, 10) for k in range(count)]
        else:
            try:
                values.append(float(item))
            except ValueError:
                raise InputError(f"--porosity must be numbers or start:stop:step, got '{item}'") from None
    bad = [v for v in values if not 0 < v < 1]
    if bad:
        raise InputError(f"--porosity values must be between 0 and 1, got {bad[0]:g}")
    return values


def cmd_study(args: argparse.Namespace) -> int:
    import shlex

    from ..field.surfaces import get_surface
    from ..spec import check_cell_size
    from ..study import Case, check_scheduler, run_study

    names = [get_surface(t).name for t in args.types]
    porosities = _porosities(args.porosity)
    if not 1 <= args.cells <= 4:
        raise InputError(f"--cells must be from 1 to 4 for a study, got {args.cells}")
    if not 1 <= args.jobs <= 64:
        raise InputError(f"--jobs must be from 1 to 64, got {args.jobs}")
    check_cell_size(args.cell_size)
    if args.scheduler is not None:
        check_scheduler(args.scheduler)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out '{out}' is a file; give a folder")
    check_writable((out if out.exists() else (out.parent if str(out.parent) else Path("."))) / "study.csv")
    if len(names) * len(porosities) > MAX_STUDY_CASES:
        raise InputError(f"{len(names)} types x {len(porosities)} porosities is {len(names) * len(porosities)} "
                         f"cases; a study takes at most {MAX_STUDY_CASES}")
    cases = [Case(t, p, args.cells, args.cell_size, args.network, args.stl, args.fea) for t in names for p in porosities]
    progress = progress_for(args)
    command = "tpms-cad " + " ".join(shlex.quote(a) for a in args.argv)
    if args.scheduler:
        from importlib.util import find_spec

        if find_spec("distributed") is None:
            raise InputError("--scheduler needs Dask: pip install distributed")
    rows = run_study(cases, out, jobs=args.jobs, progress=progress, command=command, scheduler=args.scheduler)
    failed = [r for r in rows if r.get("status") != "ok"]
    for r in rows:
        state = "skipped (complete)" if r.get("skipped") else r.get("status")
        extra = r.get("error") or (f"pore {1000 * r['pore_size_mean_mm']:.0f} um, S/V {r['surface_to_volume_per_mm']:.3g} 1/mm"
                                   if r.get("status") == "ok" else "")
        print(f"  {r['type']:10} {r['porosity']:.2f}  {state:18} {extra}")
    print(f"wrote {out}/study.csv, study.md, study.png, montage.png: {len(rows) - len(failed)} of {len(rows)} cases ok")
    return 1 if failed else 0


# --- calibrate ------------------------------------------------------------------------------
def cmd_calibrate(args: argparse.Namespace) -> int:
    from ..analysis.calibrate import calibrate, plot_curves, table_csv, table_text
    from ..field.surfaces import get_surface
    from ..io.files import atomic_output

    check_outputs(csv=args.csv, preview=args.plot)
    surfaces = [get_surface(t) for t in (args.type or ["iwp", "diamond", "primitive", "gyroid"])]
    progress = progress_for(args)
    cals = []
    with progress.bar("calibrating", total=len(surfaces)) as bar:
        for s in surfaces:
            cals.append(calibrate(s, args.network))
            bar.update()
    with staged_outputs():  # the table and the plot appear together or not at all
        if args.csv:
            with atomic_output(args.csv, "w") as fh:
                fh.write(table_csv(cals))
        if args.plot:
            plot_curves(cals, args.plot)
    if args.json:
        print(json.dumps([{
            "type": c.surface.name, "network": c.network,
            "table": [{"volume_fraction": vf, "level": lv} for vf, lv in zip(c.fractions, c.levels)],
            "polynomial_c_of_vf": c.coefficients, "fit_max_error": c.fit_max_error,
            "valid_volume_fraction": list(c.fraction_range), "valid_level": list(c.level_range),
        } for c in cals], indent=2))
    else:
        print(f"{args.network} network: level constant c per volume fraction (— = outside the valid range)")
        print(table_text(cals))
        for out in (args.csv, args.plot):
            if out:
                print(f"wrote {out}")
    return 0


# --- types ----------------------------------------------------------------------------------
def cmd_types(args: argparse.Namespace) -> int:
    from ..spec import level_range, porosity_range

    from ..errors import InputError
    from ..field.walls import mid_surface

    for s in BUILTIN_SURFACES.values():
        print(f"{s.name:10} {s.label:5} F = {s.expression}")
        for net in Network:
            lo, hi = porosity_range(s, net)
            r = level_range(s, net)
            print(f"{'':17}{net:6}: {r.low:.4f} < c < {r.high:.4f},  {lo:.4f} < porosity < {hi:.4f}")
        try:
            mid = mid_surface(s)
        except InputError:
            print(f"{'':17}constant walls: not offered (F = 0 is not a smooth closed surface)")
            continue
        lo, hi = mid.porosity_range()
        print(f"{'':17}constant walls: 0 < thickness < {mid.thickness_range[1]:.4f} x cell size,  "
              f"{lo:.4f} < porosity < {hi:.4f}")
    return 0
