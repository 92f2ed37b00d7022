"""`tpms-cad check` catches what it claims: a good file passes; a removed face, a wrong
porosity, a shifted level, a wrong cell size and a faceted export each fail for their reason."""

import json
from pathlib import Path

import pytest
from build123d import Solid
from OCP.BRep import BRep_Builder
from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeSolid
from OCP.TopoDS import TopoDS_Shell

from tpms_cad import export_step, make_spec
from tpms_cad.mesh.faceted import faceted_solid
from tpms_cad.io.stl import write_stl
from tpms_cad.mesh.capped import capped_mesh
from tpms_cad.analysis.stepcheck import check_step, read_step, spec_for_file
from tpms_cad.occtools import faces as _faces

from helpers import run_cli as run
from helpers import run_process


@pytest.fixture
def gyroid(step_file):
    return step_file("gyroid", 0.7)


def test_a_good_file_passes_with_parameters_from_its_header(gyroid):
    spec, result, path = gyroid
    r = run("check", str(path), "--json")
    assert r.returncode == 0, r.stdout + r.stderr
    rep = json.loads(r.stdout)
    assert rep["passed"] and rep["failures"] == []
    assert rep["valid"] and rep["solids"] == 1 and rep["free_edges"] == 0
    assert rep["faces_by_kind"] == result.check.faces_by_kind
    assert rep["volume_fraction"] == pytest.approx(spec.volume_fraction, abs=0.002)
    assert rep["deviation_max_mm"] < spec.tolerance and rep["deviation_points"] > 5000
    assert rep["bounding_box_mm"] == [pytest.approx([0, 0, 0], abs=1e-6), pytest.approx([1, 1, 1], abs=1e-6)]


def test_the_committed_sample_step_passes_and_matches_todays_build(gyroid):
    """samples/gyroid_p70_cell.step is what `unitcell --type gyroid --porosity 0.7` makes: it
    passes check, and it has today's faces and volume (a stale sample fails here)."""
    spec, result, _ = gyroid
    sample = Path(__file__).resolve().parents[1] / "samples" / "gyroid_p70_cell.step"
    r = run("check", str(sample), "--json")
    assert r.returncode == 0, r.stdout + r.stderr
    rep = json.loads(r.stdout)
    assert rep["passed"] and rep["faces_by_kind"] == result.check.faces_by_kind
    assert rep["volume_fraction"] == pytest.approx(result.volume_fraction, abs=1e-9)


def test_a_removed_face_leaves_free_edges(gyroid, tmp_path):
    spec, result, _ = gyroid
    shell = TopoDS_Shell()
    builder = BRep_Builder()
    builder.MakeShell(shell)
    for i, face in enumerate(_faces(result.shape.wrapped)):
        if i != 0:
            builder.Add(shell, face)
    shell.Closed(False)
    holed = tmp_path / "holed.step"
    export_step(Solid(BRepBuilderAPI_MakeSolid(shell).Solid()), holed, spec.describe())
    r = run("check", str(holed), "--json")
    assert r.returncode == 1
    rep = json.loads(r.stdout)
    assert rep["free_edges"] >= 3
    assert any("free edges" in f for f in rep["failures"])
    assert "free edges" in r.stderr  # the one-line reason


def test_a_wrong_porosity_is_reported(gyroid):
    _, result, path = gyroid
    r = run("check", str(path), "--porosity", "0.6", "--json")
    assert r.returncode == 1
    rep = json.loads(r.stdout)
    assert rep["volume_fraction_target"] == pytest.approx(0.4)
    assert any(f.startswith(f"volume fraction {result.volume_fraction:.4f} vs target 0.4000") for f in rep["failures"])


def test_a_shifted_level_shows_as_deviation(gyroid):
    spec, _, path = gyroid
    shifted = spec_for_file(path, level=spec.level + 0.03)
    res = check_step(path, shifted)
    # the surfaces sit 0.03 / |grad F| off the requested level sets: about 4e-3 mm here
    assert res.check.deviation_max > 3 * spec.tolerance
    assert any(f.startswith("deviation") for f in res.failures)
    assert check_step(path, spec_for_file(path)).failures == []


def test_a_wrong_cell_size_is_caught_by_the_box(gyroid):
    _, _, path = gyroid
    res = check_step(path, spec_for_file(path, cell_size=1.25))
    assert any("bounding box" in f and "--cell-size" in f for f in res.failures)


def test_a_faceted_export_is_measured_on_its_facets(tmp_path):
    """A triangle-soup STEP, like other tools export: facets count as faces, and the deviation
    is measured at the facet centres, where the chords are farthest from the surface."""
    spec = make_spec("primitive", porosity=0.7)
    stl = tmp_path / "p.stl"
    write_stl(capped_mesh(spec, 12).mesh, stl)  # 12 samples per cell: ~1500 facets
    step = tmp_path / "faceted.step"
    export_step(Solid(faceted_solid(stl)), step)
    assert read_step(step) is not None
    r = run("check", str(step), "--type", "P", "--porosity", "0.7", "--json")
    rep = json.loads(r.stdout)
    assert r.returncode == 1
    assert set(rep["faces_by_kind"]) == {"plane"} and rep["faces"] > 1000
    assert rep["valid"] and rep["free_edges"] == 0 and rep["solids"] == 1
    assert rep["deviation_max_mm"] > 2 * spec.tolerance  # chords far off
    assert any(f.startswith("deviation") for f in rep["failures"])


def test_check_bad_input_is_one_line():
    r = run("check", "no-such.step", "--type", "G", "--porosity", "0.7")
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0
    assert "no such file" in r.stderr


def test_a_file_that_is_not_step_gets_our_one_line_and_nothing_else(tmp_path):
    bad = tmp_path / "notes.step"
    bad.write_text("these are notes, not ISO 10303-21\n")
    r = run_process("check", str(bad), "--type", "G", "--porosity", "0.7")
    assert r.returncode == 2 and "is not a readable STEP file" in r.stderr
    assert r.stdout == ""  # OCCT's own parse errors are kept off stdout
    assert r.stderr.strip().count("\n") == 0


def test_api_messages_about_a_foreign_file_name_no_cli_flags(tmp_path):
    from build123d import Box

    from tpms_cad.errors import InputError
    from tpms_cad.analysis.stepcheck import spec_for_file

    export_step(Box(1, 1, 1), tmp_path / "box.step", {"body": "box"})
    with pytest.raises(InputError) as got:
        spec_for_file(tmp_path / "box.step")
    assert "no tpms-cad header" in str(got.value) and "--" not in str(got.value)
    with pytest.raises(InputError) as got:
        spec_for_file(tmp_path / "box.step", type="gyroid")
    assert "porosity or level" in str(got.value) and "--" not in str(got.value)


def test_a_shifted_body_fails_on_its_box(gyroid, tmp_path):
    from build123d import Location

    spec, result, _ = gyroid
    shifted = tmp_path / "shifted.step"
    export_step(result.shape.moved(Location((0.05, 0, 0))), shifted, spec.describe())
    r = run("check", str(shifted), "--json")
    assert r.returncode == 1
    assert any(f.startswith("bounding box x 0.05..1.05 mm") for f in json.loads(r.stdout)["failures"])


def test_a_wrong_cells_count_is_caught(gyroid):
    _, _, path = gyroid
    r = run("check", str(path), "--cells", "2", "--json")
    assert r.returncode == 1
    failures = json.loads(r.stdout)["failures"]
    assert any("lattice box 0..2 mm" in f and "--cells" in f for f in failures)
    assert any(f.startswith("volume fraction 0.03") for f in failures)  # 1 cell of 8


def test_a_sliver_face_is_reported(tmp_path):
    from build123d import Axis, Box, chamfer

    sliver = chamfer(Box(1, 1, 1).edges().sort_by(Axis.Z)[0], 5e-7)  # a 5e-7 mm wide face
    path = tmp_path / "sliver.step"
    export_step(sliver, path, {"body": "box"})
    r = run("check", str(path), "--type", "G", "--porosity", "0.7", "--json")
    assert r.returncode == 1
    assert any(f.startswith("sliver face: smallest face area 7.07e-07") for f in json.loads(r.stdout)["failures"])


def _check_shape(shape, spec):
    from tpms_cad.analysis.verify import check_brep, judge

    c = check_brep(shape, spec.boundaries, caps=spec.cap_planes)
    return c, judge(c, spec.tolerance, spec.box_volume, spec.volume_fraction)


def test_a_large_edge_tolerance_is_reported(gyroid):
    """STEP carries no edge tolerances (a re-read file gets the reader's), so this is the check
    `check` runs on the shape it read, given a shape with one edge at 10 x the tolerance."""
    from OCP.BRepBuilderAPI import BRepBuilderAPI_Copy
    from OCP.TopAbs import TopAbs_EDGE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    spec, result, _ = gyroid
    copy = BRepBuilderAPI_Copy(result.shape.wrapped).Shape()
    BRep_Builder().UpdateEdge(TopoDS.Edge(TopExp_Explorer(copy, TopAbs_EDGE).Current()), 10 * spec.tolerance)
    check, failures = _check_shape(copy, spec)
    assert check.max_edge_tolerance == pytest.approx(10 * spec.tolerance)
    assert failures == ["edge tolerance 0.01 mm > tolerance 0.001 mm"]


def test_an_invalid_brep_is_reported(gyroid):
    """One face turned inside out: BRepCheck finds the shell's orientation broken. (OCCT's STEP
    reader repairs this one on reading, so the shape is checked as read, not through a file.)"""
    spec, result, _ = gyroid
    shell = TopoDS_Shell()
    builder = BRep_Builder()
    builder.MakeShell(shell)
    for i, face in enumerate(_faces(result.shape.wrapped)):
        builder.Add(shell, face.Reversed() if i == 0 else face)
    shell.Closed(True)
    check, failures = _check_shape(BRepBuilderAPI_MakeSolid(shell).Solid(), spec)
    assert not check.valid and failures[0] == "BRepCheck invalid"
    assert _check_shape(result.shape.wrapped, spec)[1] == []


def test_two_solids_are_a_failure_named_by_their_count(gyroid, tmp_path):
    """Issue 40 item 12: a file of two solids printed a porosity of -95 and did not list the
    solid count among the failures. Here the cell and a copy of it in the same place."""
    from OCP.TopoDS import TopoDS_Compound

    spec, result, _ = gyroid
    compound = TopoDS_Compound()
    builder = BRep_Builder()
    builder.MakeCompound(compound)
    builder.Add(compound, result.shape.wrapped)
    builder.Add(compound, result.shape.wrapped.Reversed().Reversed())
    path = tmp_path / "two.step"
    export_step(compound, path, spec.describe())
    rep = check_step(path, spec_for_file(path)).report()
    assert rep["solids"] == 2 and "2 solids, not 1" in rep["failures"]
