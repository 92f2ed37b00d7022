"""The chapter's parametric study in one command: types x porosities -> STEP, table, plots.

Each case is independent and runs in its own process (gmsh/OCC state is per process). A
case's outputs are complete when its JSON record exists: it is written last, atomically,
so a re-run skips finished cases and redoes interrupted ones. A failed case is recorded
with its error and does not stop the others.
"""

from __future__ import annotations

import csv
import io
import json
import os
import re
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path

from .errors import InputError
from .io.files import atomic_output
from .progress import Progress

COLUMNS = ["type", "porosity", "level", "status", "valid", "faces", "volume_fraction", "deviation_max_mm",
           "step_mb", "surface_area_mm2", "surface_to_volume_per_mm", "wall_thickness_min_mm",
           "wall_thickness_mean_mm", "pore_size_max_mm", "pore_size_mean_mm", "void_interconnected",
           "biomedical_verdict", "relative_density", "e_eff_mpa", "e_ratio", "von_mises_max_mpa",
           "von_mises_p99_mpa", "seconds", "error"]
# a Dask scheduler's address: [scheme://]host:port (distributed's comm schemes a command line can reach)
SCHEDULER_ADDRESS = re.compile(r"^(?:(?:tcp|tls|ucx|ws|wss)://)?(?:\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9._-]+):(\d{1,5})$")
SCHEDULER_TIMEOUT = 5.0  # s to connect; distributed's default of 30 s made a wrong address look like a hang
PLOTTED = [("surface_to_volume_per_mm", "surface / volume (1/mm)"), ("wall_thickness_mean_mm", "mean wall (mm)"),
           ("pore_size_mean_mm", "mean pore (mm)"), ("level", "level constant c")]


@dataclass(frozen=True)
class Case:
    type: str
    porosity: float
    cells: int
    cell_size: float
    network: str
    stl: bool
    fea: bool = False  # also compress it between plates (analysis/fea.py): E_eff, E_eff / E_s, von Mises

    @property
    def stem(self) -> str:
        return f"{self.type}_p{round(100 * self.porosity):02d}"


def run_case(case: Case, out: str) -> dict:
    """Build, check, write and measure one case; never raises (errors go in the record)."""
    import time

    from .analysis.morphology import morphology
    from .api import build_brep, build_stl, write_outputs
    from .spec import make_spec

    folder = Path(out)
    record: dict = {"type": case.type, "porosity": case.porosity, "status": "failed"}
    t0 = time.perf_counter()
    try:
        spec = make_spec(case.type, porosity=case.porosity, cells=case.cells, cell_size=case.cell_size,
                         network=case.network)
        record["level"] = spec.level
        result = build_brep(spec)
        rep = result.report()
        record.update(valid=rep["valid"] and rep["free_edges"] == 0, faces=rep["faces"],
                      volume_fraction=rep["volume_fraction"], deviation_max_mm=rep["deviation_max_mm"])
        if rep["failures"]:
            raise RuntimeError("B-rep failed its checks: " + "; ".join(rep["failures"]))
        written = write_outputs(result, step=folder / f"{case.stem}.step", preview=folder / f"{case.stem}.png",
                                preview_title=f"{case.type} {case.porosity:.2f}", preview_px=400)
        record["step_mb"] = written["step_bytes"] / 1e6
        if case.stl:
            write_outputs(build_stl(spec), stl=folder / f"{case.stem}.stl")
        # the row keeps the porosity asked for (morphology's is 1 - VF, with float noise: 0.30000000000000004)
        record.update({k: v for k, v in morphology(spec).as_dict().items() if k in COLUMNS and k != "porosity"})
        if case.fea:
            from .analysis.fea import MATERIALS, compress_step

            fea = compress_step(folder / f"{case.stem}.step", *MATERIALS["ti6al4v"], 0.01, cell_size=spec.cell_size)
            record.update(relative_density=fea.relative_density, e_eff_mpa=fea.e_eff, e_ratio=fea.e_ratio,
                          von_mises_max_mpa=fea.von_mises_max, von_mises_p99_mpa=fea.von_mises_p99)
        record["status"] = "ok"
    except Exception as exc:  # recorded, the study goes on
        record["error"] = f"{type(exc).__name__}: {exc}"
    record["seconds"] = time.perf_counter() - t0
    with atomic_output(folder / f"{case.stem}.json", "w") as fh:
        json.dump(record, fh, indent=2)
    return record


def _done(case: Case, out: Path) -> dict | None:
    """The finished record of a case whose files are all there, else None."""
    rec_path = out / f"{case.stem}.json"
    try:
        record = json.loads(rec_path.read_text())
    except (OSError, ValueError):  # missing, unreadable, truncated or edited: redo the case
        return None
    if not isinstance(record, dict):
        return None
    wanted = [".step", ".png"] + ([".stl"] if case.stl else [])
    if record.get("status") != "ok" or not all((out / f"{case.stem}{ext}").exists() for ext in wanted):
        return None
    if case.fea and record.get("e_ratio") is None:
        return None
    return record


def _one_process_per_case() -> None:
    """Study workers already fill the cores with cases: no chart-fit pools inside them."""
    os.environ["TPMS_CAD_WORKERS"] = "1"


def run_study(cases: list[Case], out: str | os.PathLike, jobs: int = 1,
              progress: Progress | None = None, command: str | None = None,
              scheduler: str | None = None) -> list[dict]:
    """Run (or resume) every case; write study.csv, study.md, plots and a montage. Returns the rows.

    Cases run on a local process pool of `jobs` workers, or on the Dask cluster whose scheduler
    is at `scheduler` (its workers need tpms-cad installed and `out` on a shared file system).
    command: how the study was run, written at the top of study.md so the table says where it
    came from."""
    progress = progress or Progress.quiet()
    folder = Path(out)
    records: dict[Case, dict] = {}
    todo = []
    for case in cases:
        done = _done(case, folder)
        if done is not None:
            records[case] = {**done, "skipped": True}
        else:
            todo.append(case)
    with ExitStack() as stack:
        # connected before the folder is made: a scheduler nobody answers leaves nothing behind
        client = stack.enter_context(connect(scheduler)) if scheduler is not None and todo else None
        folder.mkdir(parents=True, exist_ok=True)
        bar = stack.enter_context(progress.bar(f"study ({len(records)} done before)", total=len(todo)))
        if client is not None:
            for case, record in _on_dask(client, todo, folder):
                records[case] = record
                bar.update()
        elif jobs > 1 and len(todo) > 1:
            with ProcessPoolExecutor(max_workers=jobs, initializer=_one_process_per_case) as pool:
                futures = {pool.submit(run_case, c, str(folder)): c for c in todo}
                for fut in as_completed(futures):
                    records[futures[fut]] = fut.result()
                    bar.update()
        else:
            for c in todo:
                records[c] = run_case(c, str(folder))
                bar.update()
    rows = [records[c] for c in cases]
    _write_tables(rows, folder, command)
    _plot(rows, folder / "study.png")
    _montage(cases, rows, folder / "montage.png")
    if any(c.fea for c in cases):
        fits = gibson_ashby(rows)
        _plot_modulus(rows, fits, folder / "modulus.png")
        with atomic_output(folder / "gibson_ashby.json", "w") as fh:
            json.dump(fit_record(rows, fits), fh, indent=2)
    return rows


def check_scheduler(address: str) -> str:
    """A Dask scheduler's address as given, refused (InputError) unless it is [scheme://]host:port."""
    m = SCHEDULER_ADDRESS.match(address) if isinstance(address, str) else None
    if m is None or not 1 <= int(m.group(1)) <= 65535:
        raise InputError(f"scheduler must be a Dask scheduler's address, tcp://host:port (or tls://, ucx://, ws://, "
                         f"wss://; port 1 to 65535), got {address!r}", param="scheduler")
    return address


def connect(address: str, timeout: float = SCHEDULER_TIMEOUT):
    """A distributed.Client of the scheduler at address; an InputError if none answers within timeout s."""
    from distributed import Client

    check_scheduler(address)
    try:
        return Client(address, timeout=timeout)
    except OSError:  # distributed's "Timed out trying to connect", refused connections included
        raise InputError(f"scheduler {address}: no Dask scheduler answered within {timeout:g} s (is it running, "
                         "and is the address its own?)", param="scheduler") from None


def _on_dask(client, todo: list[Case], folder: Path):
    """(case, record) as the cluster finishes them; run_case never raises, so neither does this
    for a failed case (a lost worker is Dask's to retry)."""
    from distributed import as_completed as finished

    futures = {client.submit(run_case, c, str(folder), pure=False): c for c in todo}
    for fut in finished(list(futures)):
        yield futures[fut], fut.result()


def gibson_ashby(rows: list[dict]) -> dict[str, dict[str, float]]:
    """Per type, the least-squares fit of log(E / E_s) = log C + n log(rho): {type: {C, n, cases}}
    (types with fewer than two FEA cases are left out)."""
    import numpy as np

    fits = {}
    for name in dict.fromkeys(r["type"] for r in rows):
        pts = [(r["relative_density"], r["e_ratio"]) for r in rows
               if r["type"] == name and r.get("e_ratio") and r.get("relative_density")]
        if len(pts) >= 2:
            rho, e = np.log(np.array(pts)).T
            n, log_c = np.polyfit(rho, e, 1)
            fits[name] = {"C": float(np.exp(log_c)), "n": float(n), "cases": len(pts)}
    return fits


def fit_record(rows: list[dict], fits: dict[str, dict[str, float]]) -> dict[str, dict]:
    """gibson_ashby.json: every type's fit, or for a type without one its cases and why not."""
    out: dict[str, dict] = {}
    for name in dict.fromkeys(r["type"] for r in rows):
        if name in fits:
            out[name] = fits[name]
        else:
            n = sum(1 for r in rows if r["type"] == name and r.get("e_ratio") and r.get("relative_density"))
            note = f"no fit: E / E_s = C rho^n needs FEA results for at least two porosities; {name} has {n}"
            out[name] = {"cases": n, "note": note}
    return out


def _plot_modulus(rows: list[dict], fits: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(5.2, 4.0), dpi=100)
    for name in dict.fromkeys(r["type"] for r in rows):
        pts = sorted((r["relative_density"], r["e_ratio"]) for r in rows
                     if r["type"] == name and r.get("e_ratio") and r.get("relative_density"))
        if not pts:
            continue
        line = ax.loglog(*zip(*pts), "o", label=name)[0]
        if name in fits:
            f = fits[name]
            rho = np.linspace(pts[0][0], pts[-1][0], 50)
            ax.loglog(rho, f["C"] * rho ** f["n"], "-", color=line.get_color(),
                      label=f"{name}: {f['C']:.3g} rho^{f['n']:.2f}")
    ax.set_xlabel("relative density rho")
    ax.set_ylabel("E_eff / E_s")
    ax.set_title("compression FEA, Ti-6Al-4V, Gibson-Ashby fits")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    fig.tight_layout()
    with atomic_output(path, "wb") as fh:
        fig.savefig(fh, format="png")
    plt.close(fig)


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return "" if v is None else str(v)


def _write_tables(rows: list[dict], folder: Path, command: str | None = None) -> None:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=COLUMNS, extrasaction="ignore")
    writer.writeheader()
    writer.writerows(rows)
    with atomic_output(folder / "study.csv", "w") as fh:
        fh.write(buf.getvalue())
    from datetime import datetime, timezone

    from . import __version__

    ok = sum(r.get("status") == "ok" for r in rows)
    made = f"Made by `{command}`" if command else "Made by tpms-cad study"
    md = ["# TPMS study", "",
          f"{made} (tpms-cad {__version__}, {datetime.now(timezone.utc):%Y-%m-%d}): {ok} of {len(rows)} cases ok.",
          "Lengths in mm; each case's STEP passed every B-rep check (validity, free edges, volume,",
          "deviation) before its morphology was measured. Plots: `study.png`; cells: `montage.png`.", "",
          "![properties against porosity](study.png)", "", "![the cells](montage.png)", "",
          "| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    md += ["| " + " | ".join(_fmt(r.get(k)) for k in COLUMNS) + " |" for r in rows]
    with atomic_output(folder / "study.md", "w") as fh:
        fh.write("\n".join(md) + "\n")


def _plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(PLOTTED), figsize=(4.2 * len(PLOTTED), 3.6), dpi=100)
    for ax, (key, label) in zip(axes, PLOTTED):
        for name in dict.fromkeys(r["type"] for r in rows):
            pts = sorted((r["porosity"], r[key]) for r in rows if r["type"] == name and r.get(key) is not None)
            if pts:
                ax.plot(*zip(*pts), marker="o", label=name)
        ax.set_xlabel("porosity")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend()
    fig.tight_layout()
    with atomic_output(path, "wb") as fh:
        fig.savefig(fh, format="png")
    plt.close(fig)


def _montage(cases: list[Case], rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    types = list(dict.fromkeys(c.type for c in cases))
    porosities = sorted(dict.fromkeys(c.porosity for c in cases))
    fig, axes = plt.subplots(len(types), len(porosities), figsize=(2.2 * len(porosities), 2.2 * len(types)),
                             dpi=100, squeeze=False)
    by_key = {(c.type, c.porosity): (c, r) for c, r in zip(cases, rows)}
    for i, t in enumerate(types):
        for j, p in enumerate(porosities):
            ax = axes[i][j]
            ax.set_axis_off()
            c, r = by_key.get((t, p), (None, None))
            png = path.parent / f"{c.stem}.png" if c else None
            if r and r.get("status") == "ok" and png and png.exists():
                ax.imshow(plt.imread(png))
            else:
                ax.text(0.5, 0.5, "failed" if c else "", ha="center", va="center")
            ax.set_title(f"{t} {p:.1f}", fontsize=8)
    fig.tight_layout()
    with atomic_output(path, "wb") as fh:
        fig.savefig(fh, format="png")
    plt.close(fig)
