"""Constant-thickness sheets (the chapter's bilayer, walls "constant"): the B-rep of the two
parallel surfaces at +-T/2 from F = 0, its STEP file, check of it, the STL, and the inputs
refused. The deviation is measured by verify's own closest points to F = 0, not the code that
built the walls; the volume fraction against Steiner's formula."""

from __future__ import annotations

import numpy as np
import pytest

from helpers import occ_free_edges, occ_read_step, occ_valid, occ_volume, run_cli
from tpms_cad import InputError, make_spec


@pytest.fixture(scope="module")
def gyroid_walls():
    from tpms_cad.api import build_brep

    spec = make_spec("gyroid", walls="constant", porosity=0.7)
    return spec, build_brep(spec)


def test_a_constant_wall_gyroid_is_one_valid_solid_with_its_wall_everywhere(gyroid_walls):
    spec, result = gyroid_walls
    c = result.check
    assert spec.walls == "constant" and spec.level == pytest.approx(spec.thickness / 2)
    assert result.failures() == []
    assert c.valid and c.solids == 1 and c.free_edges == 0
    assert result.volume_fraction == pytest.approx(0.3, abs=1e-3)
    assert c.deviation_points > 1000 and c.deviation_max <= spec.tolerance
    assert spec.thickness - 2 * spec.tolerance <= c.wall_min <= c.wall_max <= spec.thickness + 2 * spec.tolerance
    report = result.report()
    assert report["parameters"]["walls"] == "constant" and report["wall_max_mm"] == c.wall_max


def test_its_walls_are_constant_where_the_level_set_sheets_vary(gyroid_walls):
    """The same porosity as a level-set sheet: that one's walls (2 x the distance to F = 0 at
    its faces) spread far wider than the tolerance; the constant ones do not."""
    from tpms_cad.analysis.verify import face_sample_points, mid_surface_distance
    from tpms_cad.api import build_brep
    from tpms_cad.field.surfaces import get_surface

    spec, result = gyroid_walls
    levelset = build_brep(make_spec("gyroid", porosity=0.7))
    pts = np.concatenate(face_sample_points(levelset.occ, 0.02, make_spec("gyroid", porosity=0.7).cap_planes))
    walls = 2 * mid_surface_distance(get_surface("gyroid"), 1.0, pts)
    assert walls.max() - walls.min() > 10 * spec.tolerance
    assert result.check.wall_max - result.check.wall_min < 2 * spec.tolerance


def test_the_step_file_reads_back_and_check_takes_the_walls_from_its_header(gyroid_walls, tmp_path):
    from tpms_cad import check_step
    from tpms_cad.analysis.stepcheck import spec_for_file
    from tpms_cad.api import write_outputs

    spec, result = gyroid_walls
    out = tmp_path / "walls.step"
    write_outputs(result, step=out)
    again = occ_read_step(out)
    assert occ_valid(again) and occ_free_edges(again) == 0
    assert occ_volume(again) == pytest.approx(result.check.volume, rel=1e-6)
    read = spec_for_file(out)
    assert read.walls == "constant" and read.thickness == pytest.approx(spec.thickness, rel=1e-9)  # the header's digits
    assert check_step(out, read).failures == []
    thicker = check_step(out, spec_for_file(out, thickness=1.2 * spec.thickness))
    assert any("walls measured at the faces" in f for f in thicker.failures)
    r = run_cli("check", str(out), "--json")
    assert r.returncode == 0, r.stderr


def test_a_constant_wall_stl_is_watertight_at_its_volume():
    from tpms_cad.api import build_stl

    spec = make_spec("primitive", thickness=0.1)
    mesh = build_stl(spec, resolution=32)
    assert mesh.failures() == []
    assert float(mesh.mesh.volume) == pytest.approx(spec.volume_fraction, rel=5e-3)


@pytest.mark.parametrize("kwargs,match", [
    (dict(network="solid", walls="constant", porosity=0.7), "walls constant are a sheet's"),
    (dict(thickness=0.5), r"thickness 0.5 mm is outside the range of constant walls .* 0 < thickness < 0.2942 mm"),
    (dict(walls="constant", porosity=0.15), r"porosity 0.15 is outside the range of constant walls .* 0.197\d+ < porosity"),
    (dict(walls="constant", level=0.1), "constant walls take a thickness or a porosity"),
    (dict(walls="levelset", thickness=0.1), "a thickness makes constant walls, not level-set ones"),
    (dict(walls="thin", porosity=0.7), "walls must be one of levelset, constant"),
    (dict(thickness=0.005, tolerance=0.001), r"thinner than 10 x the tolerance"),
])
def test_inputs_constant_walls_cannot_take_are_refused_in_one_line(kwargs, match):
    with pytest.raises(InputError, match=match) as raised:
        make_spec("gyroid", **kwargs)
    assert "\n" not in str(raised.value)


def test_the_command_line_refuses_a_wall_past_the_reach(tmp_path):
    r = run_cli("unitcell", "--type", "diamond", "--thickness", "0.9", "-o", str(tmp_path / "x.step"))
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "0 < thickness < 0.249" in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_level_set_files_keep_their_headers():
    """A level-set sheet's description has no walls or thickness: existing files mean what they did."""
    d = make_spec("gyroid", porosity=0.7).describe()
    assert "walls" not in d and "thickness" not in d


@pytest.mark.slow
@pytest.mark.parametrize("cells", [1, 2])
@pytest.mark.parametrize("name,porosity", [(n, p) for n in ("primitive", "gyroid", "diamond")
                                           for p in (0.5, 0.7, 0.9)])
def test_the_grid_of_constant_walls(name, porosity, cells, tmp_path):
    from tpms_cad.api import build_brep, write_outputs

    spec = make_spec(name, walls="constant", porosity=porosity, cells=cells)
    result = build_brep(spec)
    c = result.check
    assert result.failures() == [], result.failures()
    assert c.valid and c.solids == 1 and c.free_edges == 0 and c.deviation_max <= spec.tolerance
    assert spec.thickness - 2 * spec.tolerance <= c.wall_min <= c.wall_max <= spec.thickness + 2 * spec.tolerance
    write_outputs(result, step=tmp_path / "c.step")
    again = occ_read_step(tmp_path / "c.step")
    assert occ_valid(again) and occ_free_edges(again) == 0
    assert occ_volume(again) == pytest.approx(c.volume, rel=1e-6)
