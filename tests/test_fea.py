"""Compression FEA (fea.py): exact answers on a prism, solver cross-checks, bounds, the CLI."""

import json
import subprocess
import sys

import numpy as np
import pytest

from tpms_cad import export_step
from tpms_cad.analysis.fea import compress, compress_step

from helpers import run_cli

E_TI, NU_TI = 110e3, 0.3


@pytest.fixture(scope="module")
def prism(tmp_path_factory):
    """A 2 x 2 x 1 mm box with a z-hole of radius 0.4: constant cross-section, so uniaxial
    stress is exact and E_eff = E_s * A_solid / A_box whatever nu is."""
    from build123d import Align, Box, Cylinder, Pos

    path = tmp_path_factory.mktemp("fea") / "prism.step"
    body = Box(2, 2, 1, align=(Align.MIN, Align.MIN, Align.MIN)) - Pos(1, 1, 0.5) * Cylinder(0.4, 1.0)
    export_step(body, path, {"body": "prism"})
    return path, (4 - np.pi * 0.4 ** 2) / 4


@pytest.mark.parametrize("order,within", [(2, 1e-4), (1, 1e-2)])
def test_prism_modulus_is_the_area_fraction(prism, order, within):
    path, exact = prism
    r = compress_step(path, E_TI, NU_TI, 0.01, size=0.2, order=order, cell_size=2.0)
    assert r.e_ratio == pytest.approx(exact, rel=within)
    assert r.relative_density == pytest.approx(exact, rel=within)
    assert r.reaction == pytest.approx(E_TI * 0.01 * 4 * r.e_ratio, rel=1e-9)
    # uniaxial stress: von Mises = E strain everywhere (P2 reproduces it to rounding)
    if order == 2:
        assert r.von_mises_p99 == pytest.approx(E_TI * 0.01, rel=1e-3)


def test_plates_let_the_body_expand_sideways(prism):
    """Held only in z (plus three rigid-body dofs), a prism's stiffness does not depend on nu;
    clamping the bottom face sideways would stiffen it with nu."""
    path, exact = prism
    ratios = [compress_step(path, E_TI, nu, 0.01, size=0.25, order=2, cell_size=2.0).e_ratio for nu in (0.0, 0.45)]
    assert ratios[0] == pytest.approx(ratios[1], rel=1e-6)


@pytest.fixture(scope="module")
def gyroid_mesh(tmp_path_factory, step_file):
    from tpms_cad.analysis.fea import read_tets
    from tpms_cad.mesh.tets import tet_mesh

    folder = tmp_path_factory.mktemp("gyroid")
    tet_mesh(step_file("gyroid", 0.7)[2], folder / "g.msh", size=0.15, order=2, cell_size=1.0)
    return read_tets(folder / "g.msh", ("tetra10",))


@pytest.fixture(scope="module")
def gyroid_direct(gyroid_mesh, tmp_path_factory):
    points, tets = gyroid_mesh
    vtu = tmp_path_factory.mktemp("vtu") / "r.vtu"
    return compress(points, tets, E_TI, NU_TI, solver="direct", vtu=vtu), vtu


def test_direct_and_amg_solvers_agree(gyroid_mesh, gyroid_direct):
    points, tets = gyroid_mesh
    amg = compress(points, tets, E_TI, NU_TI, solver="amg")
    assert amg.iterations and amg.solver == "AMG + CG"
    assert amg.e_eff == pytest.approx(gyroid_direct[0].e_eff, rel=1e-6)


def test_gyroid_cell_is_below_the_hashin_shtrikman_bound(gyroid_direct):
    r = gyroid_direct[0]
    rho = r.relative_density
    assert rho == pytest.approx(0.3, abs=0.003)
    K, G = E_TI / (3 * (1 - 2 * NU_TI)), E_TI / (2 * (1 + NU_TI))
    Ku = K + (1 - rho) / (-1 / K + 3 * rho / (3 * K + 4 * G))
    Gu = G + (1 - rho) / (-1 / G + 6 * rho * (K + 2 * G) / (5 * G * (3 * K + 4 * G)))
    upper = 9 * Ku * Gu / (3 * Ku + Gu) / E_TI
    assert 0.02 < r.e_ratio < upper  # a bending-dominated sheet sits well below the bound
    assert r.von_mises_max > r.von_mises_p99 > E_TI * 0.01 * r.e_ratio


def test_vtu_holds_displacement_and_von_mises(gyroid_direct):
    import meshio

    r, path = gyroid_direct
    m = meshio.read(path)
    uz = m.point_data["displacement"][:, 2]
    z = m.points[:, 2]
    assert uz[z > z.max() - 1e-9] == pytest.approx(-0.01 * r.height)
    assert np.abs(uz[z < z.min() + 1e-9]).max() < 1e-15
    assert m.cell_data["von_mises"][0].max() <= r.von_mises_max


@pytest.mark.parametrize("args,message", [(["--strain", "0.5"], "strain must be in"),
                                          (["--material", "steel"], "unknown material 'steel'"),
                                          (["--youngs", "1000", "--poisson", "0.7"], "Poisson's ratio must be in"),
                                          (["--material", "316l", "--youngs", "1"], "not both")])
def test_cli_refuses_bad_input_in_one_line(prism, args, message):
    out = run_cli("fea", prism[0], *args)
    assert out.returncode == 2 and message in out.stderr and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1


def test_cli_json(prism):
    out = subprocess.run([sys.executable, "-m", "tpms_cad.cli", "fea", str(prism[0]), "--size", "0.25",
                          "--material", "316l", "--json"], capture_output=True, text=True, check=True)
    r = json.loads(out.stdout)
    assert r["youngs"] == 193e3 and r["design"] == {"body": "prism"}
    assert r["e_ratio"] == pytest.approx(prism[1], rel=1e-3)


@pytest.mark.slow
def test_gyroid_2x2x2_matches_calculix():
    """A reference run outside the project: CalculiX 2.20 on the C3D10 mesh of the gyroid 0.7
    2x2x2 lattice (gmsh size 0.1 mm, Ti-6Al-4V, 1 % strain) gave E_eff / E_s = 0.100."""
    import tempfile
    from pathlib import Path

    from tpms_cad import build_brep, make_spec

    with tempfile.TemporaryDirectory() as tmp:
        spec = make_spec("gyroid", porosity=0.7, cells=2)
        export_step(build_brep(spec).occ, Path(tmp) / "g.step", spec.describe())
        r = compress_step(Path(tmp) / "g.step", E_TI, NU_TI, 0.01, size=0.1, order=2, cell_size=1.0)
    assert r.e_ratio == pytest.approx(0.100, rel=0.02)


def test_solid_box_gives_the_material_and_its_poisson_contraction(tmp_path):
    """A plain 1 x 1 x 1 mm block between the plates: E_eff = E_s, and the sides move out by
    nu * strain * x (uniaxial stress), measured on the written displacement field."""
    import meshio
    from build123d import Align, Box

    export_step(Box(1, 1, 1, align=(Align.MIN, Align.MIN, Align.MIN)), tmp_path / "box.step", {"body": "box"})
    nu = 0.25
    r = compress_step(tmp_path / "box.step", E_TI, nu, 0.01, size=0.34, order=2, cell_size=1.0, vtu=tmp_path / "b.vtu")
    assert r.e_ratio == pytest.approx(1.0, rel=1e-6)
    m = meshio.read(tmp_path / "b.vtu")
    x, ux = m.points[:, 0], m.point_data["displacement"][:, 0]
    slope = np.polyfit(x, ux, 1)[0]
    assert slope == pytest.approx(nu * 0.01, rel=1e-6)
