"""gmsh volume meshes: our STEP files mesh with good tetrahedra, and the .inp / .msh / .vtu
files read back with an independent reader (meshio) with the right elements and node sets.

The chapter's full grid (D, G, I-WP, P x 0.5..0.9 x 2x2x2) runs in scripts/mesh_grid.py, table in
docs/meshing.md; here a subset of types and porosities as unit cells plus one 2x2x2 lattice.
"""

import json

import matplotlib.pyplot as plt
import meshio
import numpy as np
import pytest

from tpms_cad.errors import InputError, ValidationError
from tpms_cad.mesh.tets import tet_mesh

from helpers import run_cli as run


def _step(step_file, name, porosity, cells=1):
    spec, _, path = step_file(name, porosity, cells)
    return spec, path


def independent_sicn(points, tets):
    """SICN of linear tetrahedra from their corners: the sign of the Jacobian over the condition
    number of the map from the regular tetrahedron, 3 / (|S|_F |S^-1|_F) (gmsh's definition)."""
    edges = np.stack([points[tets[:, k]] - points[tets[:, 0]] for k in (1, 2, 3)], axis=-1)
    regular = np.array([[1, 0.5, 0.5], [0, np.sqrt(3) / 2, np.sqrt(3) / 6], [0, 0, np.sqrt(2 / 3)]])
    S = edges @ np.linalg.inv(regular)
    cond = np.linalg.norm(S, axis=(1, 2)) * np.linalg.norm(np.linalg.inv(S), axis=(1, 2)) / 3
    return np.sign(np.linalg.det(S)) / cond


# worst SICN as measured on 2026-12-14 (gmsh 4.15), less ~15 %: a mesher or B-rep change that
# makes worse tetrahedra fails here long before the product's own bar of 0.1.
# I-WP 0.6 is the case whose k/8 cut planes left a 4 um B-rep edge (min SICN 0.09). P 0.6
# measured 0.343 until the caps' runs of curves became one edge each (runs.py, 2026-12-15):
# 0.233, the worst tet next to a cap where a vertex used to hold a node; the 2x2x2 grid's
# worst case stayed 0.18 (docs/meshing.md)
@pytest.mark.parametrize("name,porosity,sicn", [("diamond", 0.9, 0.17), ("iwp", 0.6, 0.24),
                                                ("primitive", 0.6, 0.20)])
def test_cells_mesh_with_good_tetrahedra(name, porosity, sicn, tmp_path, step_file):
    spec, step = _step(step_file, name, porosity)
    out = tmp_path / "cell.inp"
    m = tet_mesh(step, out, cell_size=spec.cell_size)
    assert m.sicn_min >= sicn and m.gamma_min > 0
    assert m.elements > 1000 and m.volumes == 1
    # straight-sided tets on curved sheets: the volume within a few % of the B-rep's
    assert m.mesh_volume == pytest.approx(spec.volume_fraction * spec.box_volume, rel=0.04)
    read = meshio.read(out)
    assert [c.type for c in read.cells] == ["tetra"]
    assert len(read.cells[0].data) == m.elements


def test_inp_reads_back_with_plate_node_sets(tmp_path, step_file):
    """The .inp holds only C3D4 tets and the TOP / BOTTOM node sets lie on z = N L and z = 0."""
    spec, step = _step(step_file, "gyroid", 0.7)
    out = tmp_path / "cell.inp"
    r = run("mesh", str(step), "-o", str(out), "--json")
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    text = out.read_text()
    assert "type=C3D4" in text and "CPS3" not in text  # no stray surface elements for Abaqus
    mesh = meshio.read(out)
    assert len(mesh.cells) == 1 and mesh.cells[0].type == "tetra"
    assert len(mesh.cells[0].data) == rep["elements"]
    assert len(mesh.points) == rep["nodes"]
    z = mesh.points[:, 2]
    top, bottom = mesh.point_sets["top"], mesh.point_sets["bottom"]
    assert len(top) == rep["groups"]["top"] > 20 and len(bottom) == rep["groups"]["bottom"] > 20
    assert np.allclose(z[top], 1.0, atol=1e-6) and np.allclose(z[bottom], 0.0, atol=1e-6)
    # and every node on the planes z = 0 / z = 1 is in the sets (nothing missed)
    assert set(np.flatnonzero(np.abs(z - 1.0) < 1e-9)) <= set(top)
    assert set(np.flatnonzero(np.abs(z) < 1e-9)) <= set(bottom)
    assert rep["sicn_min"] >= 0.2  # measured 0.235
    assert independent_sicn(mesh.points, mesh.cells[0].data).min() == pytest.approx(rep["sicn_min"], rel=1e-9)


def test_second_order_and_vtu(tmp_path, step_file):
    spec, step = _step(step_file, "primitive", 0.8)
    inp = tmp_path / "p2.inp"
    m2 = tet_mesh(step, inp, order=2, cell_size=1.0)
    read = meshio.read(inp)
    assert read.cells[0].type == "tetra10" and len(read.cells[0].data) == m2.elements
    assert "type=C3D10" in inp.read_text()
    assert m2.sicn_min >= 0.25  # measured 0.294 (curved P2 tets)
    vtu = tmp_path / "p.vtu"
    m1 = tet_mesh(step, vtu, cell_size=1.0)
    v = meshio.read(vtu)
    sicn = v.cell_data["sicn"][0]
    assert len(sicn) == m1.elements and m1.sicn_min >= 0.3  # measured 0.355
    # the per-element SICN written to the .vtu is each tetrahedron's, recomputed from its corners
    assert sicn == pytest.approx(independent_sicn(v.points, v.cells[0].data), abs=1e-9)


def test_lattice_mesh_shortcut(tmp_path):
    """unitcell/lattice --mesh: STEP and mesh in one command, 1x1x2 cells, plates at z = 0, 2."""
    step, msh, png = tmp_path / "l.step", tmp_path / "l.msh", tmp_path / "l.png"
    r = run("lattice", "--type", "primitive", "--porosity", "0.9", "--cells", "1", "1", "2", "-o", str(step),
            "--mesh", str(msh), "--preview", str(png), "--json")
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    image = plt.imread(png)
    assert image.shape[:2] == (800, 800) and image[..., :3].std() > 0.05  # a picture, not a blank
    assert rep["mesh"]["sicn_min"] >= 0.27  # P 0.9 2x2x2 in docs/meshing.md: 0.314
    mesh = meshio.read(msh)
    tets = sum(len(c.data) for c in mesh.cells if c.type == "tetra")
    assert tets == rep["mesh"]["elements"]
    assert mesh.points[:, 2].max() == pytest.approx(2.0, abs=1e-6)
    assert set(mesh.field_data) >= {"top", "bottom", "lattice"}


def test_a_mesh_below_the_quality_bar_is_not_written(tmp_path, step_file):
    _, step = _step(step_file, "gyroid", 0.7)
    out = tmp_path / "bad.inp"
    with pytest.raises(ValidationError, match="SICN below 0.99"):
        tet_mesh(step, out, cell_size=1.0, min_sicn=0.99)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(InputError, match="must end in"):
        tet_mesh(step, tmp_path / "x.stl")


def test_a_few_poor_tets_are_meshed_again_finer_round_them(tmp_path, step_file):
    """The gyroid 0.7 cell's first mesh has one tet below SICN 0.29 (0.274 of 6,517): meshed
    again with size / 3 round it, none is, and the note gives the counts. With the bar at 0.36
    the 11 below it are more than REFINE_MAX_SHARE of the tets: refused as before."""
    from tpms_cad.mesh.tets import REFINE_MAX_SHARE

    _, step = _step(step_file, "gyroid", 0.7)
    m = tet_mesh(step, tmp_path / "g.msh", cell_size=1.0, min_sicn=0.29)
    assert m.sicn_min >= 0.29 and m.poor_elements == 0
    refined = [n for n in m.notes if "meshed again finer round them" in n]
    assert refined and refined[0].endswith("1 -> 0 poor tets"), m.notes
    with pytest.raises(ValidationError, match=r"elements with SICN below 0.36") as failed:
        tet_mesh(step, tmp_path / "h.msh", cell_size=1.0, min_sicn=0.36)
    poor = int(str(failed.value).split("(")[1].split()[0])
    assert poor > REFINE_MAX_SHARE * 6517 and not (tmp_path / "h.msh").exists()
    assert "meshed again" not in str(failed.value)  # not tried: too many


def test_a_refusal_after_refining_says_it_was_tried(tmp_path, step_file, monkeypatch):
    """With the refinement made powerless (size / 1 round the poor tet), the one tet below 0.29
    stays through every round, and the refusal gives the counts."""
    import tpms_cad.mesh.tets as tets

    monkeypatch.setattr(tets, "REFINE_FACTOR", 1.0)
    _, step = _step(step_file, "gyroid", 0.7)
    with pytest.raises(ValidationError, match=r"meshed again finer round them: 1 -> 1 -> 1 -> 1 poor tets\); "
                                              r"nothing written"):
        tet_mesh(step, tmp_path / "g.msh", cell_size=1.0, min_sicn=0.29)
    assert list(tmp_path.iterdir()) == []


def _refusing_gmsh(monkeypatch, refused_call: int) -> None:
    """gmsh refuses the refused_call-th mesh again (1: the first round's finer mesh)."""
    import tpms_cad.mesh.tets as tets

    real, calls = getattr(tets._mesh_again, "real", tets._mesh_again), []

    def mesh_again(gmsh):
        calls.append(1)
        if len(calls) == refused_call:
            raise ValidationError("gmsh could not mesh the volume (PLC Error: a segment and a facet intersect)")
        real(gmsh)

    mesh_again.real = real  # a second use wraps gmsh's own, not the first wrapper
    monkeypatch.setattr(tets, "_mesh_again", mesh_again)


def _mesh_refused_at(tmp_path, step_file, monkeypatch, bar: float, refused_call: int, name: str):
    """The gyroid 0.7 cell meshed (forced) at `bar`, more poor tets allowed than by default,
    with gmsh refusing its refused_call-th mesh again."""
    import tpms_cad.mesh.tets as tets

    monkeypatch.setattr(tets, "REFINE_MAX_SHARE", 0.01)
    _, step = _step(step_file, "gyroid", 0.7)
    _refusing_gmsh(monkeypatch, refused_call)
    return tet_mesh(step, tmp_path / name, cell_size=1.0, min_sicn=bar, force=True)


def test_a_refused_finer_mesh_keeps_the_better_mesh_gmsh_made(tmp_path, step_file, monkeypatch):
    """The gyroid 0.7 cell at bar 0.34 refines 7 -> 3 -> 1 -> 2. If gmsh refuses the second
    round's mesh, the first round's (3 poor tets) is made again and judged, not the first mesh
    (7); if it refuses the first round's, the first."""
    m = _mesh_refused_at(tmp_path, step_file, monkeypatch, 0.34, 2, "a.msh")
    assert m.poor_elements == 3, m.notes
    assert any(n.endswith("7 -> 3 poor tets; gmsh could not mesh finer again, so the mesh with 3 is kept")
               for n in m.notes), m.notes
    m = _mesh_refused_at(tmp_path, step_file, monkeypatch, 0.34, 1, "b.msh")
    assert m.poor_elements == 7 and any("so the first mesh is kept" in n for n in m.notes), m.notes


@pytest.mark.slow
def test_a_refused_finer_mesh_keeps_the_best_mesh_not_the_last(tmp_path, step_file, monkeypatch):
    """At bar 0.36 the rounds go 11 -> 9 -> 14 (-> 38): a round can make more poor tets than the
    one before. gmsh refusing the third finer mesh leaves the mesh with 9, not the one with 14."""
    m = _mesh_refused_at(tmp_path, step_file, monkeypatch, 0.36, 3, "a.msh")
    assert m.poor_elements == 9, m.notes
    assert any(n.endswith("11 -> 9 -> 14 poor tets; gmsh could not mesh finer again, so the mesh with 9 is kept")
               for n in m.notes), m.notes


@pytest.mark.parametrize("args,message", [
    (["-o", "x.stl"], "must end in .msh or .inp or .vtu"),
    (["-o", "x.inp", "--size", "0"], "--size must be a positive length"),
    (["-o", "x.inp", "--curvature", "-1"], "--curvature must be from 0"),
])
def test_mesh_bad_input_is_one_line(args, message, tmp_path):
    step = tmp_path / "in.step"
    step.write_text("not a step file")
    r = run("mesh", str(step), *[a if not a.startswith("x.") else str(tmp_path / a) for a in args])
    assert r.returncode == 2 and message in r.stderr and r.stderr.strip().count("\n") == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.step"]


def test_mesh_refuses_the_faceted_gyroid(tmp_path):
    """The same gyroid cell as a triangle-soup STEP (as other tools export it): gmsh's tets on
    the facets fall below SICN 0.1, so `mesh` says so, exits 1 and writes nothing."""
    from build123d import Solid

    from tpms_cad import export_step, make_spec
    from tpms_cad.mesh.faceted import faceted_solid
    from tpms_cad.io.stl import write_stl
    from tpms_cad.mesh.capped import capped_mesh

    spec = make_spec("gyroid", porosity=0.7)
    write_stl(capped_mesh(spec, 12).mesh, tmp_path / "g.stl")
    step = tmp_path / "faceted.step"
    export_step(Solid(faceted_solid(tmp_path / "g.stl")), step, spec.describe())
    r = run("mesh", str(step), "-o", str(tmp_path / "g.inp"))
    assert r.returncode == 1 and "elements with SICN below 0.1" in r.stderr and "nothing written" in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["faceted.step", "g.stl"]


def test_a_gmsh_failure_is_one_line_and_writes_nothing(tmp_path, step_file, monkeypatch, capsys):
    """gmsh raises a bare Exception when its volume mesher gives up (the diamond tube fill:
    "PLC Error: A segment and a facet intersect at point"); `mesh` said it in a traceback."""
    import gmsh

    from tpms_cad.cli import main

    _, step = _step(step_file, "gyroid", 0.7)
    generate = gmsh.model.mesh.generate

    def failing(dim=3):
        if dim == 3:
            raise Exception("PLC Error:  A segment and a facet intersect at point")
        generate(dim)

    monkeypatch.setattr(gmsh.model.mesh, "generate", failing)
    out = tmp_path / "cell.inp"
    assert main(["mesh", str(step), "-o", str(out), "-q"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "gmsh could not mesh the volume (PLC Error: A segment and a facet" in err
    assert err.rstrip().endswith("nothing written") and not out.exists()
