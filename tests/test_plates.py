"""Compression plates (lattice --plates T): one valid solid, the lattice's volume plus exactly
the plates', a STEP that re-reads and checks, and bottom/top mesh sets on the plates' faces."""

from __future__ import annotations

import json

import meshio
import numpy as np
import pytest
from helpers import built, occ_read_step, occ_valid, occ_volume, run_cli

from tpms_cad import build_brep, build_stl, make_spec
from tpms_cad.analysis.stepcheck import check_step, spec_for_file
from tpms_cad.errors import InputError

T = 0.5


@pytest.fixture(scope="module")
def plated():
    """The 1x1x2 primitive at porosity 0.7 with 0.5 mm plates, and the same lattice without."""
    spec = make_spec("primitive", porosity=0.7, cells=(1, 1, 2), plates=T)
    return spec, build_brep(spec), built("primitive", 0.7, (1, 1, 2))[1]


def test_plates_fuse_into_one_valid_solid_of_the_summed_volume(plated):
    spec, result, bare = plated
    c = result.check
    assert result.failures() == []
    assert c.valid and c.solids == 1 and c.shells == 1 and c.free_edges == 0
    # the lattice's volume (built without plates) plus two 1 x 1 x 0.5 mm slabs
    assert spec.plates_volume == pytest.approx(1.0)
    assert c.volume == pytest.approx(bare.check.volume + 1.0, rel=1e-6)
    assert abs(result.fuse_volume_error) < 1e-6
    assert result.volume_fraction == pytest.approx(bare.volume_fraction, abs=1e-6)
    # the plates' faces are not measured as level surfaces, the lattice's faces are
    assert c.deviation_points > 1000 and c.deviation_max <= 0.5 * spec.tolerance
    assert c.faces > bare.check.faces  # the plates' sides and outer faces


def test_plated_step_reads_back_and_checks_from_its_header(plated, tmp_path):
    spec, result, _ = plated
    out = tmp_path / "plated.step"
    r = run_cli("lattice", "--type", "primitive", "--porosity", "0.7", "--cells", "1", "1", "2",
                "--plates", T, "-o", out, "--json", "-q")
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    assert rep["parameters"]["plates"] == T and rep["failures"] == []
    shape = occ_read_step(out)
    assert occ_valid(shape)
    assert occ_volume(shape) == pytest.approx(result.check.volume, rel=1e-6)
    from_header = spec_for_file(out)
    assert from_header.plates == T
    checked = check_step(out, from_header)
    assert checked.failures == [], checked.failures
    assert checked.box[0][2] == pytest.approx(-T, abs=1e-6) and checked.box[1][2] == pytest.approx(2 + T, abs=1e-6)
    assert checked.volume_fraction == pytest.approx(spec.volume_fraction, abs=1e-3)
    # checked as a plain lattice, the same file fails on its box and its volume fraction
    plain = check_step(out, make_spec("primitive", porosity=0.7, cells=(1, 1, 2)))
    assert any("bounding box z" in f and "--plates" in f for f in plain.failures), plain.failures
    assert any("volume fraction" in f for f in plain.failures), plain.failures


def test_mesh_sets_are_the_plates_outer_faces(tmp_path):
    out = tmp_path / "plated.step"
    inp = tmp_path / "plated.inp"
    r = run_cli("lattice", "--type", "gyroid", "--porosity", "0.7", "--cells", "1", "--plates", "0.3",
                "-o", out, "--mesh", inp, "--json", "-q")
    assert r.returncode == 0, r.stderr
    mesh = meshio.read(inp)
    z = mesh.points[:, 2]
    top, bottom = mesh.point_sets["top"], mesh.point_sets["bottom"]
    assert len(top) > 20 and len(bottom) > 20
    assert np.allclose(z[bottom], -0.3, atol=1e-6) and np.allclose(z[top], 1.3, atol=1e-6)
    assert set(np.flatnonzero(np.abs(z + 0.3) < 1e-9)) <= set(bottom)
    assert set(np.flatnonzero(np.abs(z - 1.3) < 1e-9)) <= set(top)


@pytest.mark.parametrize("args, message", [
    (["--plates", "0.001"], "--plates must be 0 (none) or from 0.01 to 100 mm"),
    (["--plates", "-1"], "--plates must be 0 (none) or from 0.01 to 100 mm"),
    (["--plates", "inf"], "--plates must be a finite number"),
    (["--plates", "0.5", "--keep-fragments"], "plates and --keep-fragments do not go together"),
])
def test_bad_plates_are_one_line_and_write_nothing(args, message, tmp_path):
    out = tmp_path / "x.step"
    r = run_cli("lattice", "--cells", "1", *args, "-o", out)
    assert r.returncode == 2
    assert message in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert list(tmp_path.iterdir()) == []


def test_an_stl_has_no_plates():
    with pytest.raises(InputError, match="plates are fused onto the B-rep"):
        build_stl(make_spec("gyroid", porosity=0.7, plates=0.5), 24)
