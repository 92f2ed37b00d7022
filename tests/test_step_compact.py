"""STEP files share identical points, directions and 2-D contexts (io.step_compact): smaller
files that read back as the same shape."""

import re

import pytest
from helpers import occ_count, occ_free_edges, occ_read_step, occ_valid, occ_volume

from tpms_cad.io import step as step_io
from tpms_cad.io import step_compact
from tpms_cad.io.step_compact import share_identical_leaves

TINY = b"""ISO-10303-21;
HEADER;
FILE_NAME('a#4','',(''),(''),'','','');
ENDSEC;
DATA;
#1 = VERTEX_POINT('',#2);
#2 = CARTESIAN_POINT('',(0.,1.,2.));
#3 = B_SPLINE_CURVE_WITH_KNOTS('',1,(#4,#5),.UNSPECIFIED.,.F.,.F.,(2,2),
  (0.,1.),.PIECEWISE_BEZIER_KNOTS.);
#4 = CARTESIAN_POINT('',(0.,1.,
  2.));
#5 = CARTESIAN_POINT('',(0.,1.,3.));
#6 = CARTESIAN_POINT('named',(0.,1.,2.));
#7 = PRODUCT('p #4','see #5','',(#8));
#8 = CARTESIAN_POINT('',(0.,1.,2.));
#9 = ( GEOMETRIC_REPRESENTATION_CONTEXT(2)
PARAMETRIC_REPRESENTATION_CONTEXT() REPRESENTATION_CONTEXT('2D SPACE',''
  ) );
#10 = DEFINITIONAL_REPRESENTATION('',(#3),#11);
#11 = ( GEOMETRIC_REPRESENTATION_CONTEXT(2) PARAMETRIC_REPRESENTATION_CONTEXT()
REPRESENTATION_CONTEXT('2D SPACE','') );
ENDSEC;
END-ISO-10303-21;
"""


def records(text: bytes) -> dict[str, str]:
    data = text.decode().split("DATA;")[1].split("ENDSEC;")[0]
    return {m[0]: re.sub(r"\s+", "", m[1]) for m in re.findall(r"#(\d+)\s*=\s*(.*?);\s*\n", data, re.S)}


def test_repeats_are_dropped_and_their_references_point_at_the_first():
    out = records(share_identical_leaves(TINY))
    assert sorted(out, key=int) == ["1", "2", "3", "5", "6", "7", "9", "10"]
    assert out["3"].startswith("B_SPLINE_CURVE_WITH_KNOTS('',1,(#2,#5),")  # wrapped #4 = #2
    assert out["7"].endswith("(#2))")  # a reference after strings that hold '#'
    assert out["10"] == "DEFINITIONAL_REPRESENTATION('',(#3),#9)"
    assert out["6"].startswith("CARTESIAN_POINT('named'")  # a named leaf is never shared


def test_strings_header_and_layout_are_kept():
    out = share_identical_leaves(TINY)
    assert b"FILE_NAME('a#4'" in out and b"PRODUCT('p #4','see #5','',(#2));" in out
    assert out.endswith(b"ENDSEC;\nEND-ISO-10303-21;\n")
    assert share_identical_leaves(out) == out  # nothing left to share
    assert share_identical_leaves(b"not a step file") == b"not a step file"


@pytest.mark.parametrize("chunk", [1, 7, 50, 4096])
def test_the_result_does_not_depend_on_the_chunk_size(chunk, monkeypatch):
    whole = share_identical_leaves(TINY)
    monkeypatch.setattr(step_compact, "CHUNK_BYTES", chunk)
    assert share_identical_leaves(TINY) == whole


@pytest.mark.parametrize("name", ["diamond", "iwp"])
def test_a_shared_file_reads_back_as_the_same_shape(name, step_file, tmp_path, monkeypatch):
    spec, result, shared_path = step_file(name, 0.7)
    monkeypatch.setattr(step_io, "share_identical_leaves", lambda text: text)
    plain_path = tmp_path / "plain.step"
    step_io.export_step(result.shape, plain_path, spec.describe())
    plain, shared = plain_path.read_bytes(), shared_path.read_bytes()
    assert len(shared) < 0.85 * len(plain)
    points = re.findall(rb"CARTESIAN_POINT\('',\(([^)]*)\)\)", shared.replace(b"\n", b""))
    assert len(points) == len(set(re.sub(rb"\s", b"", p) for p in points))
    assert shared.count(b"GEOMETRIC_REPRESENTATION_CONTEXT(2)") == 1
    a, b = occ_read_step(plain_path), occ_read_step(shared_path)
    assert occ_valid(b) and occ_free_edges(b) == 0
    for kind in ("solid", "face", "edge", "vertex"):
        assert occ_count(a, kind) == occ_count(b, kind), kind
    assert occ_volume(b) == pytest.approx(occ_volume(a), rel=1e-12)
