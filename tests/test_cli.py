"""The command line: results on success, one-line errors with exit 2 and no file on bad input."""

import json

import pytest
import trimesh

from helpers import run_cli as run
from helpers import occ_count, occ_free_edges, occ_read_step, occ_valid, occ_volume, run_process


def test_stl_command_writes_a_watertight_file(tmp_path):
    out = tmp_path / "cell.stl"
    r = run_process("stl", "--type", "P", "--porosity", "0.7", "-o", str(out), "--json")
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert report["watertight"] and report["bodies"] == 1
    # the file itself, read by trimesh: closed, one body, within the README's 0.3 % of 0.3 mm^3
    mesh = trimesh.load(str(out))
    assert mesh.is_watertight and len(mesh.split(only_watertight=False)) == 1
    assert abs(mesh.volume / 0.3 - 1) < 0.003
    assert [p.name for p in tmp_path.iterdir()] == ["cell.stl"]  # no temp file left behind


def test_stl_preview_png(tmp_path):
    import matplotlib.pyplot as plt

    out, png = tmp_path / "cell.stl", tmp_path / "cell.png"
    r = run("stl", "--type", "D", "--porosity", "0.7", "--resolution", "16", "-o", str(out), "--preview", str(png))
    assert r.returncode == 0, r.stderr
    image = plt.imread(png)
    assert image.shape[:2] == (800, 800) and image[..., :3].std() > 0.05


def test_ascii_stl(tmp_path):
    out = tmp_path / "cell.stl"
    r = run("stl", "-t", "d", "--porosity", "0.6", "--resolution", "16", "--ascii", "-o", str(out))
    assert r.returncode == 0, r.stderr
    assert out.read_text().startswith("solid")


BAD = [
    (["--type", "foo", "--porosity", "0.5"], "unknown --type 'foo'"),
    (["--type", "G", "--porosity", "0"], "< porosity <"),
    (["--type", "G", "--porosity", "1"], "< porosity <"),
    (["--type", "G", "--porosity", "1.5"], "< porosity <"),
    (["--type", "G", "--porosity", "nan"], "finite"),
    (["--type", "P", "--porosity", "0.3"], "one piece with open pores"),
    (["--type", "G", "--porosity", "0.5", "--cell-size", "-1"], "--cell-size must be from 0.001 to 10000 mm"),
    (["--type", "G", "--porosity", "0.5", "--cell-size", "0"], "--cell-size must be from 0.001 to 10000 mm"),
    (["--type", "G", "--porosity", "0.5", "--cell-size", "-1e-3"], "--cell-size must be from 0.001 to 10000 mm"),
    (["--type", "G", "--porosity", "0.5", "--cells", "0"], "--cells must be whole numbers from 1"),
    (["--equation", "cos(X", "--porosity", "0.5"], "not a valid expression"),
    (["--equation", "os.system('x')", "--porosity", "0.5"], "not allowed"),
    (["--type", "G", "--porosity", "abc"], "invalid float value"),
    (["--type", "G", "--porosity", "0.5", "--resolution", "2"], "--resolution must be from 8 to 400"),
]


@pytest.mark.parametrize("args,message", BAD)
def test_bad_input_is_one_line_exit_2_no_file(args, message, tmp_path):
    out = tmp_path / "x.stl"
    r = run("stl", *args, "-o", str(out))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], r.stderr
    assert "Traceback" not in r.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("target,message", [("missing/x.stl", "does not exist"), (".", "is a folder"),
                                            ("x.obj", "must end in .stl")])
def test_unwritable_output_is_refused_before_work(target, message, tmp_path):
    r = run("stl", "-t", "G", "--porosity", "0.5", "-o", target, cwd=tmp_path)
    assert r.returncode == 2 and message in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_calibrate_writes_table_fit_and_plot(tmp_path):
    csv_path, png_path = tmp_path / "t.csv", tmp_path / "t.png"
    r = run("calibrate", "--type", "primitive", "--csv", str(csv_path), "--plot", str(png_path), "--json")
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)[0]
    assert data["type"] == "primitive" and data["fit_max_error"] < 1e-3
    table = dict((row["volume_fraction"], row["level"]) for row in data["table"])
    assert table[0.5] == pytest.approx(0.8731, abs=2e-3)  # the chapter: 0.873
    assert table[0.6] is None  # beyond the connected range of the P sheet (VF < 0.5735)
    rows = csv_path.read_text().splitlines()
    assert rows[0] == "volume_fraction,c_primitive" and len(rows) == 10
    assert png_path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_help_names_units_and_defaults():
    r = run("stl", "--help")
    assert r.returncode == 0 and "mm" in r.stdout and "default 1" in r.stdout


def test_types_lists_ranges():
    r = run("types")
    assert r.returncode == 0 and "I-WP" in r.stdout and "< porosity <" in r.stdout


def test_unitcell_command_writes_step_and_report(tmp_path):
    out, rep = tmp_path / "cell.step", tmp_path / "cell.json"
    r = run_process("unitcell", "--type", "primitive", "--porosity", "0.6", "-o", str(out), "--report", str(rep))
    assert r.returncode == 0, r.stderr
    report = json.loads(rep.read_text())
    assert report["step_bytes"] == out.stat().st_size
    # the written file, re-read and measured by OCCT directly (not the command's own check)
    shape = occ_read_step(out)
    assert occ_valid(shape) and occ_count(shape, "solid") == 1 and occ_free_edges(shape) == 0
    assert occ_volume(shape) == pytest.approx(0.4, abs=0.001)
    assert report["volume_fraction"] == pytest.approx(occ_volume(shape), abs=1e-6)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cell.json", "cell.step"]


@pytest.mark.parametrize("args,message", [
    (["unitcell", "--type", "P", "--porosity", "0.2"], "< porosity <"),
    (["unitcell", "--type", "P", "--porosity", "0.6", "--tolerance", "0"], "--tolerance must be from"),
    (["unitcell", "--type", "P", "--porosity", "0.6", "--cells", "2"], "use 'tpms-cad lattice"),
    (["lattice", "--type", "P", "--porosity", "0.6", "--cells", "2", "3"], "one number or three"),
    (["lattice", "--type", "P", "--porosity", "0.6", "--cells", "0"], "from 1 to 50"),
])
def test_brep_bad_input(args, message, tmp_path):
    out = tmp_path / "x.step"
    r = run(*args, "-o", str(out))
    assert r.returncode == 2 and message in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_stl_runs_without_loading_occ(tmp_path):
    """OCC costs ~2 s of start-up; the STL path (CLI -> api.build_stl -> write_outputs) needs none of it."""
    import subprocess
    import sys

    out = tmp_path / "cell.stl"
    code = ("import sys; from tpms_cad.cli import main; "
            f"rc = main(['stl', '--type', 'gyroid', '--porosity', '0.7', '--resolution', '12', '-o', {str(out)!r}, '-q']); "
            "print(rc, sorted({m.split('.')[0] for m in sys.modules} & {'OCP', 'build123d', 'gmsh'}))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.split("\n")[-2] == "0 []" and out.stat().st_size > 84
