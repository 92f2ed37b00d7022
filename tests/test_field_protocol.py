"""A field that is not a built-in surface goes through the whole pipeline by the field seam
(field/protocol.py): a gyroid rotated 90 degrees about z, written as a Python object with its
own gradient and Hessian in mm, becomes a B-rep, an STL and a STEP file that check passes,
each measured against numbers found another way (the built-in gyroid's level, the same
surface typed as an equation)."""

from __future__ import annotations

import numpy as np
import pytest

from tpms_cad import InputError, make_spec
from tpms_cad.field.protocol import Field, FieldSurface, SurfaceField, first_order_distance

# the same surface as a user would type it: G(y, -x, z), G the gyroid of Table 3.1
ROTATED_EQUATION = "sin(Y)*cos(X) + sin(Z)*cos(Y) - sin(X)*cos(Z)"


class RotatedGyroid:
    """G(R^-1 p), R the rotation by 90 degrees about z: F = sin Y cos X + sin Z cos Y - sin X cos Z."""

    def __init__(self, cell_size: float = 1.0, symmetries=None) -> None:
        self.k = 2 * np.pi / cell_size
        self.period = (cell_size,) * 3
        self.length = cell_size
        if symmetries is not None:
            self.symmetries = symmetries

    def _trig(self, p):
        q = np.asarray(p, dtype=float) * self.k
        return np.sin(q[..., 0]), np.cos(q[..., 0]), np.sin(q[..., 1]), np.cos(q[..., 1]), np.sin(q[..., 2]), np.cos(q[..., 2])

    def value(self, p):
        sx, cx, sy, cy, sz, cz = self._trig(p)
        return sy * cx + sz * cy - sx * cz

    def gradient(self, p):
        sx, cx, sy, cy, sz, cz = self._trig(p)
        return self.k * np.stack([-sy * sx - cx * cz, cy * cx - sz * sy, cz * cy + sx * sz], axis=-1)

    def value_and_gradient(self, p):
        return self.value(p), self.gradient(p)

    def hessian(self, p):
        sx, cx, sy, cy, sz, cz = self._trig(p)
        xx = -sy * cx + sx * cz
        yy = -sy * cx - sz * cy
        zz = -sz * cy + sx * cz
        xy = -cy * sx
        xz = cx * sz
        yz = -cz * sy
        rows = [[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]
        return self.k ** 2 * np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def test_the_rotated_gyroid_has_the_derivatives_it_claims():
    """Its gradient and Hessian against central differences, and its values against the
    equation parser's: the test field is right before the pipeline is judged by it."""
    field = RotatedGyroid(2.0)
    assert isinstance(field, Field)
    rng = np.random.default_rng(7)
    p = rng.uniform(0, 2.0, size=(50, 3))
    h = 1e-6
    eye = np.eye(3) * h
    fd_grad = np.stack([(field.value(p + e) - field.value(p - e)) / (2 * h) for e in eye], axis=-1)
    fd_hess = np.stack([(field.gradient(p + e) - field.gradient(p - e)) / (2 * h) for e in eye], axis=-1)
    assert np.allclose(field.gradient(p), fd_grad, atol=1e-6)
    assert np.allclose(field.hessian(p), fd_hess, atol=1e-5)
    typed = SurfaceField(make_spec(equation=ROTATED_EQUATION, porosity=0.7).surface, 2.0)
    assert np.allclose(field.value(p), typed.value(p), atol=1e-14)
    assert np.allclose(field.hessian(p), typed.hessian(p), atol=1e-12)


def test_a_field_spec_solves_the_level_the_gyroid_has():
    """A rotation keeps the volume fraction, so the field's level at porosity 0.7 is the
    built-in gyroid's (solved from its own expression)."""
    spec = make_spec(field=RotatedGyroid(), porosity=0.7)
    assert isinstance(spec.surface, FieldSurface) and spec.cell_size == 1.0
    assert spec.level == pytest.approx(make_spec("gyroid", porosity=0.7).level, abs=1e-9)
    assert [b.level for b in spec.boundaries] == [-spec.level, spec.level]
    assert [b.side for b in spec.boundaries] == [-1.0, 1.0]


def test_the_sheet_distance_is_the_level_bands_first_order_distance():
    """first_order_distance over a sheet's two boundaries is (|F| - c) / |grad F|, bit for bit."""
    spec = make_spec("diamond", porosity=0.6)
    p = np.random.default_rng(1).uniform(0, 1, size=(200, 3))
    f, g = spec.field.value(p), np.linalg.norm(spec.field.gradient(p), axis=1)
    assert np.array_equal(first_order_distance(spec.boundaries, p), (np.abs(f) - spec.level) / g)


@pytest.fixture(scope="module")
def rotated_cell():
    from tpms_cad.api import build_brep

    spec = make_spec(field=RotatedGyroid(), porosity=0.7)
    return spec, build_brep(spec)


def test_a_field_object_becomes_a_valid_b_rep_within_tolerance(rotated_cell):
    spec, result = rotated_cell
    c = result.check
    assert result.failures() == []
    assert c.valid and c.solids == 1 and c.free_edges == 0 and c.volume > 0
    assert c.deviation_points > 1000 and c.deviation_max <= 0.5 * spec.tolerance
    assert result.volume_fraction == pytest.approx(0.3, abs=1e-3)
    assert c.faces_by_kind.get("bsplinesurface", 0) > 50


def test_its_step_file_passes_check_against_the_same_surface_typed_as_an_equation(rotated_cell, tmp_path):
    """The file, re-read, measured by check against the equation form (another path to F:
    sympy, not the object), and against the field spec itself."""
    from tpms_cad import check_step
    from tpms_cad.api import write_outputs

    spec, result = rotated_cell
    out = tmp_path / "rotated.step"
    write_outputs(result, step=out)
    typed = make_spec(equation=ROTATED_EQUATION, level=spec.level)
    for against in (typed, spec):
        found = check_step(out, against)
        assert found.failures == [], found.failures
        assert found.check.deviation_max <= 0.5 * spec.tolerance


def test_check_of_a_field_file_without_its_field_says_how(rotated_cell, tmp_path):
    from tpms_cad.analysis.stepcheck import spec_for_file
    from tpms_cad.api import write_outputs

    out = tmp_path / "rotated.step"
    write_outputs(rotated_cell[1], step=out)
    with pytest.raises(InputError, match=r"made from the Python field RotatedGyroid.*check_step\(path, make_spec\("
                       r"field=\.\.\., level=0\.4639\d*, network='sheet', cells=\[1, 1, 1\], tolerance=0\.001\)\)"):
        spec_for_file(out)


def test_a_field_object_becomes_a_watertight_stl():
    from tpms_cad.api import build_stl

    spec = make_spec(field=RotatedGyroid(2.0), porosity=0.7)
    result = build_stl(spec, resolution=32)
    assert result.failures() == []
    assert result.mesh.volume == pytest.approx(0.3 * 8.0, rel=0.01)


def test_a_field_declares_its_symmetries_or_has_them_found():
    from tpms_cad.brep.chart_symmetry import axis_symmetries

    found = axis_symmetries(make_spec(field=RotatedGyroid(), porosity=0.7).surface)
    assert len(found) == 5  # as the gyroid's sheet: the cyclic permutations and three inversions
    assert axis_symmetries(make_spec(field=RotatedGyroid(symmetries=()), porosity=0.7).surface) == ()


def _with_period(period):
    field = RotatedGyroid()
    field.period = period
    return field


@pytest.mark.parametrize("field,match", [
    (object(), r"field must have the methods value, gradient, value_and_gradient and hessian"),
    (_with_period((1.0, 1.0, None)), r"one period L > 0 mm on x, y and z"),
    (_with_period((1.0, 1.0, 2.0)), r"one period L > 0 mm"),
    (_with_period((0.7, 0.7, 0.7)), r"does not repeat with its period 0.7 mm along x"),
])
def test_a_bad_field_is_refused_in_one_line(field, match):
    with pytest.raises(InputError, match=match) as raised:
        make_spec(field=field, porosity=0.7)
    assert "\n" not in str(raised.value)


def test_a_field_and_a_type_are_not_both_given():
    with pytest.raises(InputError, match="one of type, equation and field"):
        make_spec("gyroid", field=RotatedGyroid(), porosity=0.7)
    with pytest.raises(InputError, match="cell_size is the field's period, 1 mm"):
        make_spec(field=RotatedGyroid(), porosity=0.7, cell_size=2.0)


def test_boundaries_point_outward():
    """Material is where every boundary's signed value is < 0, the network's own membership,
    and a short step along a boundary's normal from a point on it leaves the material."""
    spec = make_spec(field=RotatedGyroid(), porosity=0.7)
    rng = np.random.default_rng(3)
    p = rng.uniform(0, 1, size=(4000, 3))
    f = spec.field.value(p)
    inside = np.max([b.signed(f) for b in spec.boundaries], axis=0) < 0
    assert np.array_equal(inside, spec.network.inside(f, spec.level) & (np.abs(np.abs(f) - spec.level) > 0))
    for b in spec.boundaries:
        near = np.abs(f - b.level) < 0.02
        q = p[near]
        on = q - ((f[near] - b.level) / np.sum(spec.field.gradient(q) ** 2, axis=1))[:, None] * spec.field.gradient(q)
        n = b.normal(on)
        assert near.sum() > 20
        assert np.all(spec.network.inside(spec.field.value(on - 2e-3 * n), spec.level))
        assert not np.any(spec.network.inside(spec.field.value(on + 2e-3 * n), spec.level))


def test_a_field_surface_scales_phases_and_cell_sizes_like_the_equation():
    """At L = 2 mm the phase view of the object (FieldSurface) and the typed equation (sympy's
    derivatives, Surface) agree in phases and in mm at cell sizes L, 1 and 2 pi, on points
    in the shapes the stages sample in (grids, not only rows)."""
    from tpms_cad.field.protocol import field_surface
    from tpms_cad.field.surfaces import custom_surface

    view, typed = field_surface(RotatedGyroid(2.0)), custom_surface(ROTATED_EQUATION)
    rng = np.random.default_rng(5)
    X, Y, Z = rng.uniform(0, 2 * np.pi, size=(3, 4, 5))
    assert np.allclose(view.value(X, Y, Z), typed.value(X, Y, Z), atol=1e-13)
    assert np.allclose(view.gradient(X, Y, Z), typed.gradient(X, Y, Z), atol=1e-13)
    assert np.allclose(view.gradient_z(X, Y, Z), typed.gradient_z(X, Y, Z), atol=1e-13)
    assert np.allclose(view.hessian(X, Y, Z), typed.hessian(X, Y, Z), atol=1e-12)
    f, g = view.value_and_gradient(X, Y, Z)
    assert np.allclose(g, typed.gradient(X, Y, Z), atol=1e-13) and f.shape == (4, 5)
    points = rng.uniform(0, 3, size=(2, 3, 3))
    for L in (2.0, 1.0, 2 * np.pi):
        assert np.allclose(view.field(points, L), typed.field(points, L), atol=1e-13)
        assert np.allclose(view.field_gradient(points, L), typed.field_gradient(points, L), atol=1e-12)
        f, g = view.field_and_gradient(points, L)
        assert np.allclose(g, typed.field_gradient(points, L), atol=1e-12) and f.shape == (2, 3)


def test_a_field_that_indexes_rows_works_on_grids():
    """A field written for rows (p[:, 0]) is called with rows whatever the stage samples."""

    class Rows(RotatedGyroid):
        def value(self, p):
            return super().value(np.stack([p[:, 0], p[:, 1], p[:, 2]], axis=1))

    spec = make_spec(field=Rows(), porosity=0.7)
    assert spec.level == pytest.approx(make_spec("gyroid", porosity=0.7).level, abs=1e-9)
    assert spec.field.value(np.zeros((2, 2, 3))).shape == (2, 2)


def test_the_field_periods_are_the_cell_sizes_a_spec_takes():
    from tpms_cad import spec as spec_module
    from tpms_cad.field import protocol

    assert (protocol.MIN_PERIOD, protocol.MAX_PERIOD) == (spec_module.MIN_CELL_SIZE, spec_module.MAX_CELL_SIZE)


def test_a_field_whose_gradient_or_symmetry_is_wrong_is_refused():
    class PerPhase(RotatedGyroid):
        def gradient(self, p):
            return super().gradient(p) / self.k  # per phase, not per mm

    with pytest.raises(InputError, match="gradient is not the derivative of its value per mm"):
        make_spec(field=PerPhase(2.0), porosity=0.7)
    swap_xy = [[0, 1, 0], [1, 0, 0], [0, 0, 1]]
    with pytest.raises(InputError, match=r"declares a symmetry F\(R p\) = \+1 F\(p\) that does not hold"):
        make_spec(field=RotatedGyroid(symmetries=[(swap_xy, 1)]), porosity=0.7)


def test_a_field_spec_describes_itself_without_copying_the_field():
    import threading

    field = RotatedGyroid()
    field.lock = threading.Lock()  # not copyable: describe() must not deep-copy the field
    d = make_spec(field=field, porosity=0.7).describe()
    assert d["surface"] == "field" and d["equation"] == "field:RotatedGyroid" and d["network"] == "sheet"
