"""What the README promises and no other test held it to: a failed check writes nothing (exit 1)
and --force writes it flagged; progress on a terminal and none with --quiet; the fragment note
and --keep-fragments; the STEP header and units; STL vertices on the level surfaces; F-RD,
lidinoid and --equation through STL and B-rep."""

import json
import os
import pty
import re
import subprocess

import numpy as np
import pytest
import trimesh

from tpms_cad import api, build, make_spec

from helpers import EXE, built, occ_read_step, occ_volume, run_cli, run_process


@pytest.mark.parametrize("command,cells", [("unitcell", []), ("lattice", ["--cells", "2", "1", "1"])])
def test_a_failed_check_writes_nothing_and_force_writes_it_flagged(command, cells, tmp_path, monkeypatch):
    """With the surface share at 1e4 x the tolerance, even the third fit stays far outside it:
    a real failure of the real check (deviation 0.016 mm on a P cell)."""
    monkeypatch.setattr(build, "SURFACE_SHARE", 1e4)
    out, rep = tmp_path / "x.step", tmp_path / "x.json"
    args = [command, "--type", "P", "--porosity", "0.7", *cells, "-o", out, "--report", rep]
    r = run_cli(*args)
    assert r.returncode == 1 and "failed its checks (" in r.stderr and "nothing written" in r.stderr
    assert r.stderr.count("\n") == 1 and list(tmp_path.iterdir()) == []
    r = run_cli(*args, "--force")
    assert r.returncode == 0 and "FLAGGED: written with --force although it failed: " in r.stdout
    text = out.read_text()
    assert re.search(r"'FLAGGED=[^']*deviation", text)
    assert json.loads(rep.read_text())["failures"]
    monkeypatch.undo()
    r = run_cli("check", out)  # the file is what it is: check finds the same failure
    assert r.returncode == 1 and "deviation" in r.stderr


def test_the_step_made_beside_the_checks_is_the_file_written(tmp_path, monkeypatch):
    """build_brep(prepare_step=True), as the command does: the STEP file is made in a forked
    child while the checks run. What is written is the file made after the checks; a failed
    check stops the child and writes nothing; --force writes the flagged header, which the
    file made beside does not have."""
    import gc
    import multiprocessing

    from tpms_cad import occtools
    import tpms_cad.parallel as pool

    monkeypatch.setenv("TPMS_CAD_WORKERS", "2")
    monkeypatch.setattr(pool.threading, "active_count", lambda: 1)  # pytest-xdist runs threads here
    monkeypatch.setattr(occtools, "occt_threads", lambda: False)  # OCCT's thread pool stays unstarted
    monkeypatch.setattr(occtools, "_THREADS_STARTED_IN", None)
    spec = make_spec("primitive", porosity=0.7)
    result = api.build_brep(spec, prepare_step=True)
    assert result.prepared_step is not None and result.prepared_step._process is not None  # made beside
    api.write_outputs(result, step=tmp_path / "beside.step")
    assert result.prepared_step is None and multiprocessing.active_children() == []
    api.write_outputs(api.build_brep(spec), step=tmp_path / "after.step")
    assert (tmp_path / "beside.step").read_bytes() == (tmp_path / "after.step").read_bytes()

    share = build.SURFACE_SHARE
    monkeypatch.setattr(build, "SURFACE_SHARE", 1e4)  # the check fails, on every fit
    failed = api.build_brep(spec, prepare_step=True)
    assert failed.failures() and failed.prepared_step is not None
    with pytest.raises(api.ValidationError, match="nothing written"):
        api.write_outputs(failed, step=tmp_path / "failed.step")
    assert not (tmp_path / "failed.step").exists() and multiprocessing.active_children() == []
    forced = api.build_brep(spec, prepare_step=True)
    api.write_outputs(forced, step=tmp_path / "forced.step", force=True)
    assert "FLAGGED=" in (tmp_path / "forced.step").read_text() and multiprocessing.active_children() == []
    # an output that does not fit, or a result dropped unwritten: the child is stopped
    monkeypatch.setattr(build, "SURFACE_SHARE", share)
    with pytest.raises(api.InputError):
        api.write_outputs(api.build_brep(spec, prepare_step=True), stl=tmp_path / "x.stl")
    assert multiprocessing.active_children() == []
    dropped = api.build_brep(spec, prepare_step=True)
    assert dropped.prepared_step._process is not None
    del dropped
    gc.collect()
    assert multiprocessing.active_children() == []
    # where OCCT may have started its thread pool (a mesh or a boolean on several cores earlier in
    # the process), no child is forked
    monkeypatch.undo()
    monkeypatch.setattr(occtools, "_THREADS_STARTED_IN", os.getpid())
    assert api.build_brep(spec, prepare_step=True).prepared_step is None


def test_stl_whose_mesh_fails_its_check_writes_nothing(tmp_path, monkeypatch):
    """A capped mesh with triangles missing (not watertight): exit 1, nothing written."""
    from tpms_cad.mesh import capped as mesh_module

    real = mesh_module.capped_mesh

    def holed(*a, **k):
        result = real(*a, **k)
        keep = np.ones(len(result.mesh.faces), bool)
        keep[:10] = False
        result.mesh.update_faces(keep)
        return result

    monkeypatch.setattr(mesh_module, "capped_mesh", holed)
    out = tmp_path / "x.stl"
    r = run_cli("stl", "--type", "G", "--porosity", "0.7", "--resolution", "16", "-o", out)
    assert r.returncode == 1 and "watertight" in r.stderr and list(tmp_path.iterdir()) == []
    r = run_cli("stl", "--type", "G", "--porosity", "0.7", "--resolution", "16", "-o", out, "--force")
    assert r.returncode == 0 and "FLAGGED" in r.stdout and not trimesh.load(out).is_watertight


def _stderr_on_a_terminal(*args):
    leader, follower = pty.openpty()
    proc = subprocess.Popen([*EXE, *map(str, args)], stdout=subprocess.DEVNULL, stderr=follower)
    os.close(follower)
    chunks = []
    while True:
        try:
            data = os.read(leader, 4096)
        except OSError:  # the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    os.close(leader)
    assert proc.wait(timeout=300) == 0
    return b"".join(chunks).decode(errors="replace")


def test_progress_on_a_terminal_and_none_with_quiet(tmp_path):
    args = ["stl", "--type", "G", "--porosity", "0.7", "--resolution", "24", "-o", tmp_path / "g.stl"]
    shown = _stderr_on_a_terminal(*args)
    assert "marching" in shown.lower() or "\r" in shown, shown
    assert _stderr_on_a_terminal(*args, "--quiet") == ""
    piped = subprocess.run([*EXE, *map(str, args)], capture_output=True, text=True, timeout=300)
    assert piped.returncode == 0 and piped.stderr == ""  # quiet when piped


def test_fragment_note_and_keep_fragments(tmp_path):
    """The gyroid cell's two corner fragments: dropped with a note, kept with --keep-fragments."""
    spec, dropped = built("gyroid", 0.5)
    r = run_cli("stl", "--type", "G", "--porosity", "0.5", "--resolution", "32", "-o", tmp_path / "g.stl")
    assert r.returncode == 0 and "note: dropped 2" in r.stdout, r.stdout
    r = run_cli("unitcell", "--type", "G", "--porosity", "0.5", "--keep-fragments", "-o", tmp_path / "g.step", "--json")
    rep = json.loads(r.stdout)
    assert r.returncode == 0 and rep["solids"] == 3 and rep["dropped_fragments"] == 0
    assert occ_volume(occ_read_step(tmp_path / "g.step")) == pytest.approx(
        dropped.check.volume + sum(dropped.dropped_fragments), rel=1e-6)


def test_step_header_holds_every_design_parameter_and_mm(step_file):
    spec, result, path = step_file("gyroid", 0.7)
    text = path.read_text()
    header = text[:text.index("ENDSEC;")]
    desc = dict(re.findall(r"'(\w+)=([^']*)'", header))
    assert set(desc) >= {"surface", "network", "level", "volume_fraction", "porosity", "cell_size", "cells",
                         "tolerance", "equation"}
    assert desc["surface"] == "gyroid" and desc["network"] == "sheet" and float(desc["porosity"]) == 0.7
    assert float(desc["level"]) == pytest.approx(spec.level, rel=1e-9) and float(desc["cell_size"]) == 1.0
    assert desc["cells"] == "[1, 1, 1]" and float(desc["tolerance"]) == 1e-3
    assert re.search(r"FILE_DESCRIPTION\(\('tpms-cad \d+\.\d+\.\d+'", header)
    assert "/" not in re.search(r"FILE_NAME\('([^']*)'", header).group(1)  # a name, not a path
    assert re.search(r"SI_UNIT\(\s*\.MILLI\.\s*,\s*\.METRE\.\s*\)", text)  # lengths in mm
    assert "UNCERTAINTY_MEASURE_WITH_UNIT" in text


def test_stl_vertices_lie_on_the_level_surfaces():
    """Every vertex off the box faces is on F = +-c to 1e-9 L (projected, not interpolated)."""
    from tpms_cad.mesh.capped import capped_mesh
    from tpms_cad.analysis.verify import level_set_distance

    spec = make_spec("gyroid", porosity=0.7)
    v = capped_mesh(spec, 24).mesh.vertices
    inner = v[np.all((v > 1e-9) & (v < 1 - 1e-9), axis=1)]
    d = level_set_distance(spec.boundaries, inner)
    assert len(inner) > 1000 and d.max() < 1e-9


# the lidinoid (2X terms) needs twice the default resolution: at 48 its STL is 4.5 % short
@pytest.mark.parametrize("args,resolution", [
    (["--type", "frd", "--porosity", "0.7"], 48), (["--type", "lidinoid", "--porosity", "0.8"], 96),
    (["--equation", "cos(X)*cos(Y)*cos(Z) - sin(X)*sin(Y)*sin(Z)", "--porosity", "0.7"], 48)])
def test_other_types_and_equations_make_closed_stl(args, resolution, tmp_path):
    r = run_cli("stl", *args, "--resolution", resolution, "-o", tmp_path / "x.stl", "--json")
    assert r.returncode == 0, r.stderr
    mesh = trimesh.load(tmp_path / "x.stl")
    assert mesh.is_watertight and len(mesh.split(only_watertight=False)) == 1
    spec = make_spec(args[1] if args[0] == "--type" else None, porosity=float(args[3]),
                     **({"equation": args[1]} if args[0] == "--equation" else {}))
    assert mesh.volume == pytest.approx(spec.volume_fraction, rel=0.005)


def test_an_equation_builds_the_same_brep_as_its_builtin(tmp_path):
    """--equation P goes through the parser and sympy. It is cut at k/8 planes (the built-in P
    at quarters: 36 faces), so it has other faces but the same body within the budget. As its
    own process, the command builds the skeleton in a forked child (pool.Beside), whose spec of
    a generated function does not pickle: the child must send the skeleton without it."""
    r = run_process("unitcell", "--equation", "cos(X) + cos(Y) + cos(Z)", "--porosity", "0.7", "-o", tmp_path / "e.step",
                "--json")
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    _, builtin = built("primitive", 0.7)
    assert rep["valid"] and rep["free_edges"] == 0 and rep["deviation_max_mm"] <= build.DEVIATION_SHARE * 1e-3
    assert occ_volume(occ_read_step(tmp_path / "e.step")) == pytest.approx(builtin.check.volume, abs=2 * build.FIT_FRACTION_ERROR)


# the lidinoid at 0.8 does not build as a B-rep (a chart turns 94 deg inside one of its boxes,
# also with 12 or 16 boxes per cell); at 0.9 it does (38 s)
@pytest.mark.slow
@pytest.mark.parametrize("name,porosity", [("frd", 0.7), ("lidinoid", 0.9)])
def test_other_types_build_valid_breps(name, porosity, tmp_path):
    r = run_cli("unitcell", "--type", name, "--porosity", porosity, "-o", tmp_path / "x.step", "--json")
    assert r.returncode == 0, r.stderr
    shape = occ_read_step(tmp_path / "x.step")
    from helpers import occ_free_edges, occ_valid

    assert occ_valid(shape) and occ_free_edges(shape) == 0
    assert occ_volume(shape) == pytest.approx(1 - porosity, abs=0.001)


def test_a_reader_that_leaves_early_gets_no_traceback():
    """`tpms-cad types | head -1`: the pipe closes before the output is written (BrokenPipeError
    printed a traceback)."""
    proc = subprocess.Popen([*EXE, "types"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # no reader at all: the first write fails
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 141 and err == "", err
