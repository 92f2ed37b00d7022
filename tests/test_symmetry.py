"""Line symmetries: only true symmetries are used, and the reduced line integral is the full one."""

import numpy as np
import pytest

import tpms_cad.field.levelset as levelset
from tpms_cad.field.surfaces import SURFACE_NAMES, TWO_PI, get_surface
from tpms_cad.field.symmetry import line_orbits, line_symmetries

QUARTER = np.pi / 2


def apply(sym, X, Y, Z):
    sw, sx, sy, sz, ax, ay, az = sym
    A, B = (Y, X) if sw else (X, Y)
    return sx * A + ax * QUARTER, sy * B + ay * QUARTER, sz * Z + az * QUARTER


@pytest.mark.parametrize("name", SURFACE_NAMES)
def test_every_map_found_is_a_symmetry(name):
    s = get_surface(name)
    X, Y, Z = np.random.default_rng(7).uniform(0, TWO_PI, size=(3, 500))  # not the detection's points
    base = s.value(X, Y, Z)
    for sym in line_symmetries(s):
        assert np.max(np.abs(s.value(*apply(sym, X, Y, Z)) - base)) < 1e-12, sym


def test_group_sizes_of_the_builtin_types():
    sizes = {name: len(line_symmetries(get_surface(name))) for name in SURFACE_NAMES}
    assert sizes == {"primitive": 16, "gyroid": 16, "diamond": 64, "iwp": 32, "frd": 64, "lidinoid": 32}


@pytest.mark.parametrize("name", SURFACE_NAMES)
def test_orbits_cover_the_grid_once(name):
    lines, weights = line_orbits(get_surface(name), 64, 64)
    assert np.all(np.diff(lines) > 0) and weights.sum() == 64 * 64
    assert lines.size < 64 * 64 / 4  # every built-in type has at least 8 maps


def test_no_reduction_without_symmetry_or_for_odd_grids():
    skew = get_surface(equation="cos(X + 0.3) + cos(Y + 0.7) + sin(Z)")  # Z -> pi - Z maps no line
    assert line_orbits(skew, 32, 32)[0].size == 32 * 32
    assert line_orbits(get_surface("D"), 30, 32)[0].size == 30 * 30


@pytest.mark.parametrize("name", SURFACE_NAMES)
def test_reduced_line_integral_equals_the_full_grid(name, monkeypatch):
    s = get_surface(name)
    levels = np.linspace(-1.2, 1.2, 7)
    reduced = [levelset._below(s, float(c), 128, 128) for c in levels]

    def every_line(surface, n, m):
        return np.arange(n * n), np.ones(n * n, dtype=np.int64)

    levelset._samples.cache_clear()
    levelset._below.cache_clear()
    monkeypatch.setattr(levelset, "line_orbits", every_line)
    try:
        full = [levelset._below(s, float(c), 128, 128) for c in levels]
    finally:
        levelset._samples.cache_clear()
        levelset._below.cache_clear()
    np.testing.assert_allclose([r[0] for r in reduced], [f[0] for f in full], rtol=0, atol=1e-14)
    np.testing.assert_allclose([r[1] for r in reduced], [f[1] for f in full], rtol=1e-12)
