"""Issue 14 item 2: nothing depends on absolute lengths that should scale with the cell size.

A cell of L = 0.1 mm was refused on 922faf6 (its caps, measured on OCC's bounding box with an
absolute 1e-7 mm padding, were taken for curved faces): the build and `check` both failed
with "deviation 0.00435 mm > tolerance 0.0001 mm". The same cell is built, written and
checked at every scale here, with a coarse tolerance (0.01 L) to keep the default run fast."""

import pytest

from tpms_cad.api import build_brep
from tpms_cad.io.step import export_step
from tpms_cad.spec import make_spec
from tpms_cad.analysis.stepcheck import check_step

TYPES = ["gyroid", "diamond", "primitive", "iwp"]
SCALES = [0.01, 0.1, 1.0, 10.0, 100.0]
POROSITY = {"gyroid": 0.7, "diamond": 0.7, "primitive": 0.6, "iwp": 0.7}


def _built_and_checked(kind: str, cell_size: float, path) -> None:
    spec = make_spec(kind, porosity=POROSITY[kind], cell_size=cell_size, tolerance=0.01 * cell_size)
    result = build_brep(spec)
    assert result.failures() == []
    assert result.check.deviation_max / cell_size < 0.01
    export_step(result.occ, path, spec.describe())
    checked = check_step(path, spec)
    assert checked.failures == []
    # the caps are recognised at every scale: as many planar faces as at 1 mm
    assert checked.check.faces_by_kind.get("plane", 0) == result.check.faces_by_kind.get("plane", 0) > 0


@pytest.mark.parametrize("cell_size", [0.01, 100.0])
def test_gyroid_at_the_ends_of_the_scale(cell_size, tmp_path):
    _built_and_checked("gyroid", cell_size, tmp_path / "g.step")


@pytest.mark.slow
@pytest.mark.parametrize("kind", TYPES)
@pytest.mark.parametrize("cell_size", SCALES)
def test_every_type_at_every_scale(kind, cell_size, tmp_path):
    _built_and_checked(kind, cell_size, tmp_path / "c.step")


@pytest.mark.slow
def test_the_finest_documented_tolerance_builds(tmp_path):
    """1e-5 x L, the bottom of the documented range (1e-7 and 1e-6 x L are refused up front)."""
    spec = make_spec("gyroid", porosity=0.7, tolerance=1e-5)
    result = build_brep(spec)
    assert result.failures() == [] and result.check.deviation_max <= 1e-5
