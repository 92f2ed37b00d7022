"""Issue 12's studies on real runs: mesh convergence, the Hashin-Shtrikman bound and the rise of
E_eff with density over the types, and scale invariance (scripts/fea_*.py make the docs' tables;
these check the same claims on cheaper versions: one cell instead of 2x2x2)."""

import pytest

from tpms_cad.analysis.fea import MATERIALS, compress_step, curvature_elements, hashin_shtrikman_upper
from tpms_cad.mesh.tets import CURVATURE_ELEMENTS

E_TI, NU_TI = MATERIALS["ti6al4v"]


def test_hashin_shtrikman_bound():
    assert hashin_shtrikman_upper(0.3, E_TI, NU_TI) == pytest.approx(0.176, abs=5e-4)  # the bounds' K and G worked by hand: 0.17614
    assert hashin_shtrikman_upper(1.0, E_TI, NU_TI) == pytest.approx(1.0)
    values = [hashin_shtrikman_upper(r, E_TI, NU_TI) for r in (0.1, 0.2, 0.4, 0.8)]
    assert values == sorted(values) and all(0 < v < r for v, r in zip(values, (0.1, 0.2, 0.4, 0.8)))


def test_a_smaller_size_refines_the_curvature_sizing_too():
    assert curvature_elements(None, 1.0) == CURVATURE_ELEMENTS == curvature_elements(0.1, 1.0)
    assert curvature_elements(0.05, 1.0) == 2 * CURVATURE_ELEMENTS
    assert curvature_elements(0.3, 3.0) == CURVATURE_ELEMENTS  # the default of a 3 mm cell
    assert curvature_elements(0.2, None) == CURVATURE_ELEMENTS  # no cell size: nothing to scale from
    assert curvature_elements(100.0, 1.0) == 1  # never 0 (gmsh: curvature sizing off)


def _cell_step(folder, name, porosity, cell_size=1.0):
    from tpms_cad import build_brep, export_step, make_spec

    spec = make_spec(name, porosity=porosity, cell_size=cell_size)
    path = folder / f"{name}_{porosity:g}_{cell_size:g}.step"
    export_step(build_brep(spec).occ, path, spec.describe())
    return path


@pytest.mark.slow
def test_fea_mesh_convergence_on_a_gyroid_cell(tmp_path):
    """The 1-cell analogue of docs/fea_convergence.md (the 2x2x2 takes ~15 min and ~6 GB): the
    default size and the next finer one of the script's ladder give E_eff within 2 %, and the
    finer one is a real refinement (more tets), not the same mesh."""
    step = _cell_step(tmp_path, "gyroid", 0.7)
    default = compress_step(step, E_TI, NU_TI, 0.01, cell_size=1.0)
    finer = compress_step(step, E_TI, NU_TI, 0.01, size=0.07, cell_size=1.0)
    assert finer.elements > 1.3 * default.elements
    assert abs(default.e_ratio - finer.e_ratio) / finer.e_ratio < 0.02


@pytest.mark.slow
def test_fea_grid_of_cells_below_the_bound_and_rising_with_density(tmp_path):
    """The cheap version of docs/fea_grid.md: P, G, D, I-WP cells of 1 mm at porosity 0.5, 0.7,
    0.9, default mesh. Every E_eff below the Hashin-Shtrikman bound of its relative density, and
    rising with it within each type (a case that refuses to mesh drops out; two must remain)."""
    from tpms_cad.errors import ValidationError

    for name in ("primitive", "gyroid", "diamond", "iwp"):
        points = []
        for porosity in (0.5, 0.7, 0.9):
            try:
                r = compress_step(_cell_step(tmp_path, name, porosity), E_TI, NU_TI, 0.01, cell_size=1.0)
            except ValidationError:  # a mesh below SICN 0.1: refused, as fea refuses it
                continue
            assert 0 < r.e_ratio < hashin_shtrikman_upper(r.relative_density, E_TI, NU_TI), (name, porosity)
            points.append((r.relative_density, r.e_ratio))
        assert len(points) >= 2, name
        moduli = [e for _, e in sorted(points)]
        assert moduli == sorted(moduli) and len(set(moduli)) == len(moduli), (name, points)


@pytest.mark.slow
def test_fea_a_scaled_cell_with_a_scaled_mesh_has_the_same_modulus(tmp_path):
    """Linear elasticity has no length scale: a 3 mm gyroid cell (default mesh 0.3 mm) has the
    E_eff / E_s of the 1 mm cell (docs/fea_cell_size.md); its reaction is 9x (force ~ L^2)."""
    one = compress_step(_cell_step(tmp_path, "gyroid", 0.7, 1.0), E_TI, NU_TI, 0.01, cell_size=1.0)
    three = compress_step(_cell_step(tmp_path, "gyroid", 0.7, 3.0), E_TI, NU_TI, 0.01, cell_size=3.0)
    assert three.e_ratio == pytest.approx(one.e_ratio, rel=0.01)
    assert three.reaction == pytest.approx(9 * one.reaction, rel=0.01)


def test_fea_refuses_a_solve_past_the_memory_limit(monkeypatch):
    """Like the mesh guard: an estimate above the limit is a one-line InputError before any
    assembly; memory_force runs it (a unit cube of six linear tets, so the run is instant)."""
    import numpy as np

    from tpms_cad.budget import LIMIT_ENV, fea_memory
    from tpms_cad.errors import InputError
    from tpms_cad.analysis.fea import compress

    points = np.array([[v & 1, v >> 1 & 1, v >> 2 & 1] for v in range(8)], dtype=float)
    tets = np.array([[0, 1, 3, 7], [0, 1, 5, 7], [0, 2, 3, 7], [0, 2, 6, 7], [0, 4, 5, 7], [0, 4, 6, 7]])
    monkeypatch.setenv(LIMIT_ENV, str(fea_memory(24, 1) / 2))
    with pytest.raises(InputError, match="a compression solve of 24 unknowns needs about"):
        compress(points, tets, E_TI, NU_TI)
    assert compress(points, tets, E_TI, NU_TI, memory_force=True).dofs == 24
    monkeypatch.setenv(LIMIT_ENV, str(fea_memory(24, 1) * 2))
    assert compress(points, tets, E_TI, NU_TI).e_ratio == pytest.approx(1.0)  # a solid cube is the material


@pytest.mark.slow
def test_fea_straight_sided_quadratic_tets_cost_little(tmp_path):
    """fea falls back to straight-sided quadratic tets where gmsh's curved ones fail SICN 0.1 (most
    of the 2x2x2 grid): on the gyroid 0.7 cell, whose curved mesh passes, the straight-sided one
    (the same tets) passes the bar and gives E_eff within the convergence bar, 2 % (measured
    +1.24 %: 0.08294 against 0.08192; a first version of this test asked 1 % and failed)."""
    from tpms_cad.analysis.fea import compress, read_tets
    from tpms_cad.mesh.tets import tet_mesh

    step = _cell_step(tmp_path, "gyroid", 0.7)
    curved = compress_step(step, E_TI, NU_TI, 0.01, cell_size=1.0)
    assert not curved.straight_sided
    mesh = tet_mesh(step, tmp_path / "s.msh", order=2, cell_size=1.0, straighten=True, min_sicn=1.0, force=True)
    assert mesh.straight_sided and mesh.sicn_min > 0.1 and mesh.elements == curved.elements
    straight = compress(*read_tets(tmp_path / "s.msh", ("tetra10",)), E_TI, NU_TI, 0.01)
    print(f"curved {curved.e_ratio:.5f} straight {straight.e_ratio:.5f}")
    assert straight.e_ratio == pytest.approx(curved.e_ratio, rel=0.02)
