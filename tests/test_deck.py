"""Abaqus/CalculiX decks (deck.py): the common keyword subset, no paths, and CalculiX itself.

CI installs CalculiX (.ci/run: apt-get install calculix-ccx, and stops if ccx is then missing),
so there the solver tests always run; elsewhere they are skipped when ccx is missing.
"""

import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from tpms_cad import export_step
from tpms_cad.io.deck import KEYWORDS, Compression, keyword_lines
from tpms_cad.analysis.fea import calculix, compress, read_inp_tets
from tpms_cad.mesh.tets import tet_mesh

HAVE_CCX = shutil.which("ccx") is not None
needs_ccx = pytest.mark.skipif(not HAVE_CCX, reason="CalculiX not installed (apt-get install calculix-ccx)")
TI = Compression(110e3, 0.3, 0.01, "TI6AL4V")


@pytest.fixture(scope="module")
def prism_deck(tmp_path_factory):
    from build123d import Align, Box, Cylinder, Pos

    folder = tmp_path_factory.mktemp("deck")
    body = Box(2, 2, 1, align=(Align.MIN, Align.MIN, Align.MIN)) - Pos(1, 1, 0.5) * Cylinder(0.4, 1.0)
    export_step(body, folder / "prism.step", {"body": "prism"})
    tet_mesh(folder / "prism.step", folder / "prism.inp", size=0.25, order=2, cell_size=2.0, load=TI)
    return folder / "prism.inp", (4 - np.pi * 0.4 ** 2) / 4


@pytest.fixture(scope="module")
def gyroid_deck(tmp_path_factory, step_file):
    folder = tmp_path_factory.mktemp("gyroid")
    tet_mesh(step_file("gyroid", 0.7)[2], folder / "g.inp", size=0.15, order=2, cell_size=1.0, load=TI)
    return folder / "g.inp"


def test_deck_uses_only_the_common_keywords_and_no_path(prism_deck):
    path, _ = prism_deck
    text = path.read_text()
    used = keyword_lines(text)
    for keyword, params in used:
        assert keyword in KEYWORDS, keyword
        assert set(params) <= KEYWORDS[keyword], (keyword, params)
    names = [k for k, _ in used]
    for needed in ("HEADING", "MATERIAL", "ELASTIC", "SOLID SECTION", "STEP", "STATIC", "BOUNDARY", "NODE PRINT",
                   "END STEP"):
        assert needed in names
    assert names.index("STEP") < names.index("BOUNDARY") < names.index("END STEP")
    assert str(path.parent) not in text and "/" not in text.split("*NODE")[0]
    assert "units mm, N, MPa" in text and "body=prism" in text


def test_plain_inp_gets_the_design_heading_not_a_path(tmp_path, step_file):
    tet_mesh(step_file("primitive", 0.7)[2], tmp_path / "p.inp", size=0.2, cell_size=1.0)
    head = (tmp_path / "p.inp").read_text().split("*NODE")[0]
    assert head.startswith("*HEADING\ntpms-cad") and "surface=primitive" in head
    assert "/" not in head and "*STEP" not in (tmp_path / "p.inp").read_text()


def test_the_deck_fixes_exactly_the_rigid_body_modes(prism_deck):
    text = prism_deck[0].read_text()
    boundary = text.split("*BOUNDARY\n")[1].split("*")[0].split("\n")
    assert [b for b in boundary if b] == ["bottom, 3, 3, 0.", "HOLDXY, 1, 2, 0.", "HOLDY, 2, 2, 0.",
                                          "top, 3, 3, -0.01"]


@needs_ccx
def test_calculix_and_the_built_in_solver_give_the_prism_its_area_fraction(prism_deck):
    path, exact = prism_deck
    ccx = calculix(path, TI.youngs, TI.strain)
    ours = compress(*read_inp_tets(path), TI.youngs, TI.poisson, TI.strain)
    assert ccx.e_ratio == pytest.approx(exact, rel=0.01)
    assert ours.e_ratio == pytest.approx(exact, rel=0.01)


@needs_ccx
def test_calculix_and_the_built_in_solver_agree_on_a_gyroid_cell(gyroid_deck):
    ccx = calculix(gyroid_deck, TI.youngs, TI.strain)
    ours = compress(*read_inp_tets(gyroid_deck), TI.youngs, TI.poisson, TI.strain)
    assert ccx.reaction > 0
    assert ccx.e_eff == pytest.approx(ours.e_eff, rel=0.02)


def test_missing_calculix_is_one_line_that_says_how_to_get_it(prism_deck, tmp_path):
    step = prism_deck[0].with_suffix(".step")
    env = {**os.environ, "PATH": str(tmp_path)}  # no ccx on it
    out = subprocess.run([sys.executable, "-m", "tpms_cad.cli", "fea", str(step), "--solver", "calculix"],
                         capture_output=True, text=True, env=env)
    assert out.returncode == 2 and "apt-get install calculix-ccx" in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1


def test_a_deck_must_be_an_inp(prism_deck, tmp_path):
    step = prism_deck[0].with_suffix(".step")
    out = subprocess.run([sys.executable, "-m", "tpms_cad.cli", "mesh", str(step), "-o", str(tmp_path / "x.msh"),
                          "--deck", "compression"], capture_output=True, text=True)
    assert out.returncode == 2 and "Abaqus .inp" in out.stderr and not (tmp_path / "x.msh").exists()


def test_a_body_without_plates_gets_no_deck():
    from tpms_cad.io.deck import rewrite
    from tpms_cad.errors import ValidationError

    mesh = "*NODE\n1, 0, 0, 0\n*ELEMENT, type=C3D4, ELSET=Volume1\n1, 1, 1, 1, 1\n"
    with pytest.raises(ValidationError, match="no planar faces on its bottom and top"):
        rewrite(mesh, {}, TI)
    assert rewrite(mesh, {"surface": "x"}, None).startswith("*HEADING\ntpms-cad")  # a plain .inp is fine
