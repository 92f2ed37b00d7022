"""The surface library: Table 3.1 forms, exact gradients, aliases and the safe parser."""

import numpy as np
import pytest

from tpms_cad.errors import InputError
from tpms_cad.field.surfaces import SURFACE_NAMES, TWO_PI, get_surface

rng = np.random.default_rng(1)
PTS = rng.uniform(0, TWO_PI, size=(200, 3))


@pytest.mark.parametrize("name", SURFACE_NAMES)
def test_gradient_matches_central_differences(name):
    s = get_surface(name)
    g = s.gradient(*PTS.T)
    h = 1e-6
    for axis in range(3):
        d = np.zeros(3)
        d[axis] = h
        fd = (s.value(*(PTS + d).T) - s.value(*(PTS - d).T)) / (2 * h)
        assert np.max(np.abs(fd - g[:, axis])) < 1e-7


@pytest.mark.parametrize("name", SURFACE_NAMES)
def test_gradient_z_is_the_gradients_z_component(name):
    s = get_surface(name)
    assert np.allclose(s.gradient_z(*PTS.T), s.gradient(*PTS.T)[:, 2], rtol=0, atol=1e-13)


@pytest.mark.parametrize("name", SURFACE_NAMES)
def test_hessian_matches_gradient_differences(name):
    s = get_surface(name)
    hess = s.hessian(*PTS.T)
    h = 1e-6
    for axis in range(3):
        d = np.zeros(3)
        d[axis] = h
        fd = (s.gradient(*(PTS + d).T) - s.gradient(*(PTS - d).T)) / (2 * h)
        assert np.max(np.abs(fd - hess[:, :, axis])) < 1e-6


def _table_3_1(X, Y, Z):
    """The chapter's Table 3.1, typed out in numpy (not through our expressions or parser)."""
    c, s = np.cos, np.sin
    return {
        "primitive": c(X) + c(Y) + c(Z),
        "gyroid": s(X) * c(Y) + s(Z) * c(X) + s(Y) * c(Z),
        "diamond": c(X) * c(Y) * c(Z) - s(X) * s(Y) * s(Z),
        "iwp": 2 * (c(X) * c(Y) + c(Y) * c(Z) + c(Z) * c(X)) - (c(2 * X) + c(2 * Y) + c(2 * Z)),
        "frd": 4 * c(X) * c(Y) * c(Z) - (c(2 * X) * c(2 * Y) + c(2 * X) * c(2 * Z) + c(2 * Y) * c(2 * Z)),
        "lidinoid": 0.5 * (s(2 * X) * c(Y) * s(Z) + s(2 * Y) * c(Z) * s(X) + s(2 * Z) * c(X) * s(Y))
        - 0.5 * (c(2 * X) * c(2 * Y) + c(2 * Y) * c(2 * Z) + c(2 * Z) * c(2 * X)) + 0.15,
    }


@pytest.mark.parametrize("name", SURFACE_NAMES)
def test_table_3_1_values_at_random_points(name):
    """Every type against the table at 200 random points (a swapped sin/cos or a wrong
    coefficient fails; at the origin alone the gyroid is 0 for any arrangement)."""
    want = _table_3_1(*PTS.T)[name]
    assert np.allclose(get_surface(name).value(*PTS.T), want, rtol=0, atol=1e-12)
    assert np.allclose(get_surface(name).field(PTS / TWO_PI * 2.0, 2.0), want, rtol=0, atol=1e-12)


def test_table_3_1_values_at_known_points():
    origin = (np.zeros(1),) * 3
    assert get_surface("P").value(*origin)[0] == pytest.approx(3.0)
    assert get_surface("D").value(*origin)[0] == pytest.approx(1.0)
    # Table 3.1 I-WP: 2*3 - 3 = 3 at the origin; Eq. 3.5's cos^2 form would give 0 there
    assert get_surface("I-WP").value(*origin)[0] == pytest.approx(3.0)
    quarter = (np.full(1, np.pi / 2),) * 3
    assert get_surface("G").value(*quarter)[0] == pytest.approx(0.0, abs=1e-15)  # sin * cos(pi/2)
    assert get_surface("G").value(np.full(1, np.pi / 2), np.zeros(1), np.zeros(1))[0] == pytest.approx(1.0)


def test_world_coordinates_scale_with_cell_size():
    s = get_surface("gyroid")
    p = np.array([[0.3, 0.1, 0.7]])
    assert s.field(p * 2.5, 2.5)[0] == pytest.approx(s.field(p, 1.0)[0])
    # chain rule: d/dx at cell size L is (2 pi / L) d/dX
    assert np.allclose(s.field_gradient(p * 2.5, 2.5), s.field_gradient(p, 1.0) / 2.5)


@pytest.mark.parametrize("alias,name", [("p", "primitive"), ("G", "gyroid"), ("d", "diamond"),
                                        ("I-WP", "iwp"), ("iwp", "iwp"), ("F-RD", "frd"), ("l", "lidinoid"),
                                        ("Gyroid", "gyroid")])
def test_aliases_case_insensitive(alias, name):
    assert get_surface(alias).name == name


def test_unknown_type_message_lists_valid_types():
    with pytest.raises(InputError, match="valid types: primitive"):
        get_surface("schwarz-q")


def test_custom_equation_equals_builtin():
    """A typed equation goes through sympy; the built-ins through the generated surface_code:
    both are checked against numpy written by hand."""
    s = get_surface(equation="cos(X)+cos(Y)+cos(Z)")
    X, Y, Z = PTS.T
    assert np.allclose(s.value(X, Y, Z), np.cos(X) + np.cos(Y) + np.cos(Z), rtol=0, atol=1e-13)
    assert np.allclose(s.gradient(X, Y, Z), -np.sin(PTS), rtol=0, atol=1e-13)
    g = get_surface(equation="sin(X)*cos(Y) + sin(Z)*cos(X) + sin(Y)*cos(Z)")
    assert np.allclose(g.value(X, Y, Z), _table_3_1(X, Y, Z)["gyroid"], rtol=0, atol=1e-13)
    caret = get_surface(equation="cos(X)^2 + sin(y)")  # ^ as power, lower case as phases
    assert np.allclose(caret.value(*PTS.T), np.cos(PTS[:, 0]) ** 2 + np.sin(PTS[:, 1]))


@pytest.mark.parametrize("text,message", [
    ("__import__('os').system('true')", "not allowed"),
    ("__import__('os')", "unknown function '__import__'"),
    ("cos(X).real", "not allowed"),
    ("(lambda: 1)()", "not allowed"),
    ("cos(X", "not a valid expression"),
    ("cos(X) + q", "unknown name 'q'"),
    ("X + Y", "periodic"),
    ("cos(X/2)", "periodic"),
    ("sin(X)**2 + cos(X)**2", "constant"),
    ("", "empty"),
    ("3", "at least one of X, Y, Z"),
])
def test_malformed_equations_are_refused(text, message):
    with pytest.raises(InputError, match=message):
        get_surface(equation=text)


@pytest.mark.parametrize("name", SURFACE_NAMES)
def test_generated_code_matches_sympy(name):
    """surface_code.py (what built-in types run on) against sympy's own derivatives."""
    from tpms_cad.field.surface_code import FUNCTIONS
    from tpms_cad.field.surfaces import lambdified

    expression = get_surface(name).expression
    for kind in ("value", "gradient", "value_gradient", "dz", "hessian"):
        assert (expression, kind) in FUNCTIONS, "run scripts/make_surface_code.py"
        fast = _as_array(FUNCTIONS[(expression, kind)](*PTS.T))
        exact = _as_array(lambdified(expression, kind, generated=False)(*PTS.T))
        assert fast.shape == exact.shape
        assert np.max(np.abs(fast - exact)) < 1e-12


def _as_array(out) -> np.ndarray:
    """A lambdified result (nested lists that may hold scalar zeros) as one float array."""
    if isinstance(out, list):
        return np.stack([_as_array(o) for o in out])
    return np.broadcast_to(np.asarray(out, dtype=float), PTS[:, 0].shape)


def test_builtin_types_run_without_sympy():
    """sympy costs ~0.35 s of start-up; a built-in spec must not import it."""
    import subprocess
    import sys

    code = ("import sys, tpms_cad.cli, tpms_cad.api; from tpms_cad.spec import make_spec; "
            "make_spec('diamond', porosity=0.7); print('sympy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
