"""`tpms-cad study`: every case written and measured, a bad case reported without stopping
the rest, tables and plots written, and a re-run skipping what is complete."""

import csv
import subprocess
import sys

import matplotlib.pyplot as plt

EXE = [sys.executable, "-m", "tpms_cad.cli"]


def test_study_runs_reports_failures_and_resumes(tmp_path):
    out = tmp_path / "study"
    args = [*EXE, "study", "--types", "P", "G", "--porosity", "0.3", "0.8", "--jobs", "2", "--out", str(out)]
    r = subprocess.run(args, capture_output=True, text=True, timeout=1200)
    assert r.returncode == 1, r.stderr  # P at porosity 0.3 is outside its range: one failed case
    rows = list(csv.DictReader((out / "study.csv").open()))
    assert [(x["type"], float(x["porosity"])) for x in rows] == [
        ("primitive", 0.3), ("primitive", 0.8), ("gyroid", 0.3), ("gyroid", 0.8)]
    status = {(x["type"], float(x["porosity"])): x["status"] for x in rows}
    assert status[("primitive", 0.3)] == "failed" and "< porosity <" in rows[0]["error"]
    assert status[("primitive", 0.8)] == "ok" and status[("gyroid", 0.8)] == "ok"
    ok = [x for x in rows if x["status"] == "ok"]
    for x in ok:
        stem = f"{x['type']}_p{round(100 * float(x['porosity'])):02d}"
        assert (out / f"{stem}.step").stat().st_size > 100_000
        assert x["valid"] == "True" and float(x["pore_size_mean_mm"]) > 0
    table = (out / "study.md").read_text()
    assert "| primitive | 0.8 |" in table
    assert "Made by `tpms-cad study --types P G --porosity 0.3 0.8" in table
    assert f"{len(ok)} of 4 cases ok" in table
    for png in ("study.png", "montage.png"):
        assert plt.imread(out / png)[..., :3].std() > 0.01
    again = subprocess.run(args, capture_output=True, text=True, timeout=1200)
    assert again.stdout.count("skipped (complete)") == len(ok)  # done cases are not redone


def test_study_bad_input_is_one_line(tmp_path):
    r = subprocess.run([*EXE, "study", "--porosity", "0.5:0.9:0", "--out", str(tmp_path / "s")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "step > 0" in r.stderr and r.stderr.strip().count("\n") == 0
