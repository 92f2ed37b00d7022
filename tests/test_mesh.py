"""Capped STL: closed, one body, outward, and the volume the porosity asks for."""

import numpy as np
import pytest
import trimesh

from tpms_cad.io.stl import write_stl
from tpms_cad.mesh.capped import capped_mesh, implicit_solid
from tpms_cad.mesh.optimize import optimize_mesh, triangle_quality
from tpms_cad.spec import make_spec

CASES = [(t, p, n) for t in ("primitive", "gyroid", "diamond", "iwp") for p in (0.5, 0.9) for n in (1, 2)]


def assert_outward(spec, mesh, samples=400):
    """Step off the body along vertex normals (vertices lie on the level sets): out is outside."""
    rng = np.random.default_rng(0)
    v = mesh.vertices
    box = np.array(spec.box_size)
    interior = np.all((v > 1e-3 * box) & (v < box * (1 - 1e-3)), axis=1)
    idx = rng.choice(np.nonzero(interior)[0], size=min(samples, int(interior.sum())), replace=False)
    h = 0.05 * spec.cell_size / 48
    out = implicit_solid(spec, v[idx] + h * mesh.vertex_normals[idx])
    inside = implicit_solid(spec, v[idx] - h * mesh.vertex_normals[idx])
    assert np.mean(out > 0) > 0.99 and np.mean(inside < 0) > 0.99


@pytest.mark.parametrize("name,porosity,cells", CASES)
def test_capped_stl_is_one_closed_outward_body_of_target_volume(name, porosity, cells, tmp_path):
    spec = make_spec(name, porosity=porosity, cells=cells)
    result = capped_mesh(spec)
    mesh = result.mesh
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert len(mesh.split(only_watertight=False)) == 1
    assert mesh.volume > 0
    assert_outward(spec, mesh)
    target = spec.volume_fraction * spec.box_volume
    assert abs(mesh.volume / target - 1) < 0.003  # the README's figure at the default resolution
    # and it survives a write / re-read as STL
    path = tmp_path / "cell.stl"
    write_stl(mesh, str(path))
    again = trimesh.load(str(path))
    assert again.is_watertight and abs(again.volume - mesh.volume) < 1e-6 * mesh.volume


def test_caps_lie_on_the_box_planes():
    spec = make_spec("diamond", porosity=0.6)
    mesh = capped_mesh(spec).mesh
    v = mesh.vertices
    assert v.min() == 0.0 and v.max() == spec.cell_size
    on_plane = np.any((v == 0.0) | (v == spec.cell_size), axis=1)
    assert on_plane.sum() > 100


def test_gyroid_corner_fragments_are_reported_and_optional():
    spec = make_spec("gyroid", porosity=0.5)
    dropped = capped_mesh(spec)
    assert dropped.dropped_fragments == 2 and "fragment" in dropped.notes[0]
    kept = capped_mesh(spec, keep_fragments=True)
    assert len(kept.mesh.split(only_watertight=False)) == 3
    assert kept.mesh.volume > dropped.mesh.volume


def test_optimize_improves_triangles_and_keeps_the_body():
    spec = make_spec("diamond", porosity=0.7)
    mesh = capped_mesh(spec).mesh
    before = triangle_quality(mesh)
    opt = optimize_mesh(mesh, edge_length=spec.cell_size / 40, max_deviation=spec.tolerance)
    after = triangle_quality(opt)
    assert opt.is_watertight and len(opt.split(only_watertight=False)) == 1
    assert after.min_angle > max(10.0, before.min_angle)
    assert np.isfinite(after.max_aspect) and after.max_aspect < min(before.max_aspect, 5.0)  # measured 2.8
    assert abs(opt.volume / (spec.volume_fraction * spec.box_volume) - 1) < 0.005
