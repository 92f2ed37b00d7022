"""brep/tiling.py: where each cell's copy of its template goes, and which cells the checks see."""

from __future__ import annotations

import numpy as np
import pytest

from tpms_cad import make_spec
from tpms_cad.brep.tiling import Tiling


def test_a_translated_tiling_places_every_cell_at_its_corner():
    tiling = Tiling.translated((3, 2, 1), 1.5)
    cells = list(tiling)
    assert cells == list(np.ndindex(3, 2, 1)) and len(tiling) == 6 and tiling.uniform
    assert all(tiling.template_of(c) == 0 for c in cells)
    assert np.array_equal(tiling.translation((2, 1, 0)), [3.0, 1.5, 0.0])


def test_a_uniform_tiling_checks_first_middle_and_last_and_a_mixed_one_every_cell():
    assert Tiling.translated((4, 4, 4), 1.0).checked_cells() == {(0, 0, 0), (2, 2, 2), (3, 3, 3)}
    assert Tiling.translated((1, 1, 1), 1.0).checked_cells() == {(0, 0, 0)}
    mixed = Tiling((2, 1, 1), 1.0, templates=(0, 1))
    assert not mixed.uniform and mixed.checked_cells() == {(0, 0, 0), (1, 0, 0)}
    assert mixed.template_of((1, 0, 0)) == 1


def test_a_tiling_needs_one_template_index_per_cell():
    with pytest.raises(ValueError, match=r"needs 4 template indices, got 3"):
        Tiling((2, 2, 1), 1.0, templates=(0, 0, 1))


@pytest.fixture(scope="module")
def primitive_fit():
    from tpms_cad.brep.cells import build_skeleton
    from tpms_cad.brep.template import fit_template

    spec = make_spec("primitive", porosity=0.7, cells=2)
    sk = build_skeleton(spec)
    return sk, fit_template(sk, 0.2 * spec.tolerance, 0.4 * spec.tolerance)


def test_the_assembly_places_each_cell_where_the_tiling_says(primitive_fit):
    """The charts of cell (1, 1, 1) are those of cell (0, 0, 0) moved by the tiling's
    translation (one cell size on each axis), box for box; the faces the checks sample are
    the tiling's checked cells' charts and every cap."""
    from tpms_cad.brep.assemble import assemble_lattice, sample_faces
    from tpms_cad.occtools import as_compound, faces, tight_box

    sk, fit = primitive_fit
    asm = assemble_lattice(sk, fit, Tiling.translated((2, 2, 2), 1.0))
    assert len(asm.solids) == 1

    def box(cell):
        lo, hi = tight_box(as_compound([rec.face for rec in asm.faces if rec.cell == cell]))
        return np.concatenate([lo, hi])

    shift = np.concatenate([asm.tiling.translation((1, 1, 1))] * 2)
    assert np.allclose(box((1, 1, 1)), box((0, 0, 0)) + shift, atol=1e-9)
    assert not np.allclose(box((1, 1, 1)), box((0, 0, 0)), atol=1e-3)
    caps = sum(1 for rec in asm.faces if rec.cell is None)
    sampled = len(list(faces(sample_faces(asm))))
    assert sampled == caps + 2 * len(sk.charts)  # cells (0,0,0) and (1,1,1): the middle is the last


def test_the_assembly_refuses_a_tiling_it_cannot_place(primitive_fit):
    from tpms_cad.brep.assemble import assemble_lattice

    sk, fit = primitive_fit
    with pytest.raises(ValueError, match="one template, translated by the cell size"):
        assemble_lattice(sk, fit, Tiling((2, 1, 1), 1.0, templates=(0, 1)))
    with pytest.raises(ValueError, match="one template, translated by the cell size"):
        assemble_lattice(sk, fit, Tiling.translated((2, 2, 2), 2.0))
