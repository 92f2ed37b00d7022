"""`tpms-cad study`: every case written and measured, a bad case reported without stopping
the rest, tables and plots written, and a re-run skipping what is complete."""

import csv
import json

import matplotlib.pyplot as plt
import pytest

from helpers import run_cli as run
from helpers import run_process


def test_study_runs_reports_failures_and_resumes(tmp_path):
    out = tmp_path / "study"
    args = ["study", "--types", "P", "G", "--porosity", "0.4", "0.8", "--jobs", "2", "--out", str(out)]
    r = run_process(*args, timeout=1200)
    assert r.returncode == 1, r.stderr  # P at porosity 0.4 is outside its range: one failed case
    rows = list(csv.DictReader((out / "study.csv").open()))
    assert [(x["type"], float(x["porosity"]), x["status"]) for x in rows] == [
        ("primitive", 0.4, "failed"), ("primitive", 0.8, "ok"), ("gyroid", 0.4, "ok"), ("gyroid", 0.8, "ok")]
    assert "< porosity <" in rows[0]["error"]
    for x in rows[1:]:
        stem = f"{x['type']}_p{round(100 * float(x['porosity'])):02d}"
        assert (out / f"{stem}.step").stat().st_size > 100_000
        assert x["valid"] == "True" and float(x["pore_size_mean_mm"]) > 0
    table = (out / "study.md").read_text()
    assert "| primitive | 0.8 |" in table
    assert "Made by `tpms-cad study --types P G --porosity 0.4 0.8" in table
    assert "3 of 4 cases ok" in table and r.stdout.rstrip().endswith("3 of 4 cases ok")
    for png in ("study.png", "montage.png"):
        assert plt.imread(out / png)[..., :3].std() > 0.01
    # a case killed before its record was written, and one whose record is truncated, are redone;
    # the finished one is left as it was (same files, same times)
    (out / "primitive_p80.json").unlink()
    (out / "gyroid_p80.json").write_text('{"type": "gyroid", "status": "o')
    kept = {p.name: p.stat().st_mtime_ns for p in out.glob("gyroid_p40.*")}
    assert len(kept) == 3  # .step, .png, .json
    again = run(*args)
    assert again.returncode == 1, again.stderr
    assert again.stdout.count("skipped (complete)") == 1 and "gyroid     0.40  skipped (complete)" in again.stdout
    assert {p.name: p.stat().st_mtime_ns for p in out.glob("gyroid_p40.*")} == kept
    redone = [json.loads((out / f"{stem}.json").read_text()) for stem in ("primitive_p80", "gyroid_p80")]
    assert [rec["status"] for rec in redone] == ["ok", "ok"]
    assert "Made by `tpms-cad study --types P G --porosity 0.4 0.8" in (out / "study.md").read_text()


def test_study_bad_input_is_one_line(tmp_path):
    r = run("study", "--porosity", "0.5:0.9:0", "--out", tmp_path / "s")
    assert r.returncode == 2 and "step > 0" in r.stderr and r.stderr.strip().count("\n") == 0


def test_gibson_ashby_fit_recovers_a_power_law():
    from tpms_cad.study import gibson_ashby

    rows = [{"type": "gyroid", "relative_density": rho, "e_ratio": 0.3 * rho ** 2.1} for rho in (0.1, 0.2, 0.4)]
    rows += [{"type": "diamond", "relative_density": 0.3, "e_ratio": 0.05}]  # one case: no fit
    fits = gibson_ashby(rows)
    assert set(fits) == {"gyroid"}
    assert abs(fits["gyroid"]["C"] - 0.3) < 1e-9 and abs(fits["gyroid"]["n"] - 2.1) < 1e-9


def test_study_runs_on_a_dask_cluster(tmp_path):
    """The --scheduler path on a Dask LocalCluster: the case runs on the worker, its files land."""
    from distributed import LocalCluster

    from tpms_cad.study import Case, run_study

    case = Case("primitive", 0.8, 1, 1.0, "sheet", False)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        rows = run_study([case], tmp_path, scheduler=cluster.scheduler_address)
    assert rows[0]["status"] == "ok" and rows[0]["valid"] and "e_ratio" not in rows[0]
    assert (tmp_path / "primitive_p80.step").stat().st_size > 100_000 and not (tmp_path / "modulus.png").exists()


@pytest.mark.slow
def test_study_fea_on_a_dask_cluster(tmp_path):
    """Two cases with FEA on a Dask LocalCluster (the --scheduler path): moduli in the table, the
    fit and its plot written, and the stiffer case the denser one."""
    import json

    from distributed import LocalCluster

    from tpms_cad.study import Case, run_study

    cases = [Case("gyroid", p, 1, 1.0, "sheet", False, fea=True) for p in (0.7, 0.8)]
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        rows = run_study(cases, tmp_path, scheduler=cluster.scheduler_address)
    assert [r["status"] for r in rows] == ["ok", "ok"], rows
    assert rows[0]["e_ratio"] > rows[1]["e_ratio"] > 0
    assert abs(rows[0]["relative_density"] - 0.3) < 0.005 and abs(rows[1]["relative_density"] - 0.2) < 0.005
    fit = json.loads((tmp_path / "gibson_ashby.json").read_text())["gyroid"]
    assert fit["cases"] == 2 and 1.0 < fit["n"] < 3.5
    assert plt.imread(tmp_path / "modulus.png")[..., :3].std() > 0.01
    header = (tmp_path / "study.csv").read_text().splitlines()[0]
    assert "e_ratio" in header and "von_mises_max_mpa" in header


def test_a_study_with_one_porosity_says_why_it_has_no_fit(tmp_path, monkeypatch):
    """Issue 40 item 13: gibson_ashby.json was {} with no word of why."""
    from tpms_cad import study

    def fake_case(case, out):  # the FEA itself is tested elsewhere: here only what the study writes of it
        return {"type": case.type, "porosity": case.porosity, "status": "ok", "relative_density": 0.3,
                "e_ratio": 0.08, "level": 0.46, "surface_to_volume_per_mm": 5.0}

    monkeypatch.setattr(study, "run_case", fake_case)
    study.run_study([study.Case("gyroid", 0.7, 1, 1.0, "sheet", False, fea=True)], tmp_path)
    record = json.loads((tmp_path / "gibson_ashby.json").read_text())
    assert record["gyroid"]["cases"] == 1 and "C" not in record["gyroid"]
    assert "at least two porosities" in record["gyroid"]["note"]
