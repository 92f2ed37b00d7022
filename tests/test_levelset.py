"""Volume fraction, the porosity -> level solve and the connected ranges."""

from functools import lru_cache

import numpy as np
import pytest
from scipy.optimize import brentq

from tpms_cad.field.connectivity import critical_values, shipped_level_ranges, valid_level_range
from tpms_cad.errors import InputError
from tpms_cad.field.levelset import NETWORKS, solve_level, volume_fraction, volume_fraction_slope
from tpms_cad.spec import level_range, make_spec, porosity_range
from tpms_cad.field.surfaces import BUILTIN_SURFACES, TWO_PI, get_surface

# The chapter's Table 3.2: level constant per volume fraction (sheet network, -c <= F <= c).
TABLE_3_2 = {
    "iwp": [1.85, 1.5, 1.15, 0.8, 0.45],
    "diamond": [0.43, 0.35, 0.27, 0.19, 0.1],
    "primitive": [0.873, 0.7, 0.527, 0.4, 0.19],
    "gyroid": [0.7664, 0.6172, 0.468, 0.3188, 0.1696],
}
TABLE_FRACTIONS = [0.5, 0.4, 0.3, 0.2, 0.1]
# Two entries of the chapter's table are further off than 0.02: P at 20 % (c = 0.4 gives 0.2285;
# the P column's spacing suggests 0.35) and D at 20 % (0.2203). Everything else is inside 0.02.
SEED_OUTLIERS = {("primitive", 0.2): 0.03, ("diamond", 0.2): 0.021}


@pytest.mark.parametrize("name", list(TABLE_3_2))
def test_table_3_2_reproduced(name):
    s = get_surface(name)
    for c, vf in zip(TABLE_3_2[name], TABLE_FRACTIONS):
        allowed = SEED_OUTLIERS.get((name, vf), 0.02)
        assert abs(volume_fraction(s, c, "sheet") - vf) <= allowed, (name, c, vf)


@lru_cache(maxsize=1)
def _x_lines(surface, n=200, m=200):
    """F sampled along X-lines of a shifted (Y, Z) grid (once per surface: 10 levels use it)."""
    ys = (np.arange(n) + 0.37) * TWO_PI / n
    zs = (np.arange(n) + 0.81) * TWO_PI / n
    xs = np.arange(m + 1) * TWO_PI / m  # closed: last sample = first + period
    Yg, Zg = np.meshgrid(ys, zs, indexing="ij")
    Y, Z = Yg.reshape(-1, 1), Zg.reshape(-1, 1)
    return xs, Y, Z, np.concatenate([surface.value(xs[None, :], Y[a:a + 12800], Z[a:a + 12800])
                                     for a in range(0, n * n, 12800)])


def independent_fraction_below(surface, level, n=200):
    """Exact line integral along X on a shifted grid, roots by plain bisection.

    Shares no code with tpms_cad.field.levelset: other direction, other grid, other root finder.
    """
    xs, Y, Z, F = _x_lines(surface, n)
    below = F <= level
    total = np.count_nonzero(below[:, 0]) * TWO_PI
    for sign, mask in ((1.0, below[:, :-1] & ~below[:, 1:]), (-1.0, ~below[:, :-1] & below[:, 1:])):
        j, k = np.nonzero(mask)
        lo, hi = xs[k].copy(), xs[k + 1].copy()
        yy, zz = Y[j, 0], Z[j, 0]
        f_lo = surface.value(lo, yy, zz) - level
        for _ in range(45):
            mid = 0.5 * (lo + hi)
            fm = surface.value(mid, yy, zz) - level
            same = np.sign(fm) == np.sign(f_lo)
            lo = np.where(same, mid, lo)
            f_lo = np.where(same, fm, f_lo)
            hi = np.where(same, hi, mid)
        total += sign * float(np.sum(0.5 * (lo + hi)))
    return total / (TWO_PI * n * n)


@pytest.mark.parametrize("name", ["primitive", "gyroid", "diamond", "iwp"])
def test_solved_level_gives_target_fraction_independently(name):
    s = get_surface(name)
    for porosity in (0.5, 0.6, 0.7, 0.8, 0.9):
        spec = make_spec(name, porosity=porosity)
        vf = independent_fraction_below(s, spec.level) - independent_fraction_below(s, -spec.level)
        assert abs(vf - (1 - porosity)) < 1e-4, (name, porosity, spec.level, vf)


@pytest.mark.parametrize("name", ["primitive", "gyroid", "diamond"])
def test_solid_network_at_zero_is_half_by_symmetry(name):
    # F(X + pi, Y + pi, Z + pi) = -F for P, G and D, so {F <= 0} is exactly half the cell
    assert volume_fraction(get_surface(name), 0.0, "solid") == pytest.approx(0.5, abs=1e-9)


def test_sheet_fraction_grows_with_level():
    s = get_surface("gyroid")
    vfs = [volume_fraction(s, c) for c in np.linspace(0.05, 1.4, 12)]
    assert np.all(np.diff(vfs) > 0)


@pytest.mark.parametrize("name,high", [("primitive", 1.0), ("gyroid", np.sqrt(2)), ("diamond", np.sqrt(0.5))])
def test_connected_sheet_range_ends_at_the_saddle_value(name, high):
    # the pore channels pinch off at the saddle values: P +-1, G +-sqrt(2), D +-1/sqrt(2)
    rng = valid_level_range(get_surface(name), "sheet")
    assert rng.low == 0.0
    assert rng.high == pytest.approx(high, abs=1e-9)


def test_primitive_critical_values_are_exact():
    assert np.allclose(critical_values(get_surface("P")), [-3, -1, 1, 3], atol=1e-9)


@pytest.mark.parametrize("kwargs,message", [
    (dict(porosity=0.0), "0.4265 < porosity < 1"),
    (dict(porosity=1.0), "0.4265 < porosity < 1"),
    (dict(porosity=1.5), "0.4265 < porosity < 1"),
    (dict(porosity=float("nan")), "finite"),
    (dict(porosity=0.3), "one piece with open pores"),
    (dict(level=1.2), "0.0000 < level < 1.0000"),
    (dict(porosity=0.5, cell_size=0), "from 0.001 to 10000 mm"),
    (dict(porosity=0.5, cell_size=-2), "from 0.001 to 10000 mm"),
    (dict(porosity=0.5, cells=0), "1 to 50"),
    (dict(porosity=0.5, cells=(2, 2)), "one number or three"),
    (dict(porosity=0.5, network="foam"), "valid: sheet, solid"),
    (dict(), "exactly one of"),
    (dict(porosity=0.5, level=0.3), "exactly one of"),
])
def test_bad_specs_name_the_valid_range(kwargs, message):
    with pytest.raises(InputError, match=message):
        make_spec("primitive", **kwargs)


NEWTON_CASES = [(name, net) for name in ("primitive", "gyroid", "diamond", "iwp", "frd", "lidinoid")
                for net in ("sheet", "solid")]


@pytest.mark.parametrize("name,network", NEWTON_CASES)
def test_newton_solve_agrees_with_brentq(name, network):
    # solve_level takes Newton steps with the slope from the roots; brentq on the same VF is the referee
    s = get_surface(name)
    rng = level_range(s, network)
    lo, hi = porosity_range(s, network)
    for porosity in [lo + 1e-4, *np.linspace(lo, hi, 5)[1:-1], hi - 1e-4]:
        target = 1.0 - porosity
        c = solve_level(s, target, network, (rng.low, rng.high))
        reference = brentq(lambda v: volume_fraction(s, v, network) - target, rng.low, rng.high, xtol=1e-14)
        assert abs(c - reference) < 1e-9, (porosity, c, reference)
        assert abs(volume_fraction(s, c, network) - target) < 1e-12, porosity


@pytest.mark.parametrize("name,network", NEWTON_CASES)
def test_newton_solve_needs_a_handful_of_fine_evaluations(name, network, monkeypatch):
    # brentq on the n = 256 function took ~20 evaluations (40 line integrals for a sheet)
    import tpms_cad.field.levelset as levelset

    s = get_surface(name)
    rng = level_range(s, network)
    lo, hi = porosity_range(s, network)
    real, fine = levelset._below, []
    monkeypatch.setattr(levelset, "_below", lambda *a: fine.append(a[2] == 256) or real(*a))
    real.cache_clear()
    solve_level(s, 1.0 - 0.5 * (lo + hi), network, (rng.low, rng.high))
    assert sum(fine) <= 16


@pytest.mark.parametrize("name,network,level", [("gyroid", "sheet", 0.6), ("diamond", "solid", -0.2),
                                                ("lidinoid", "solid", -0.3), ("frd", "sheet", 0.5)])
def test_slope_is_the_derivative_of_the_volume_fraction(name, network, level):
    s = get_surface(name)
    h = 1e-6
    central = (volume_fraction(s, level + h, network) - volume_fraction(s, level - h, network)) / (2 * h)
    assert volume_fraction_slope(s, level, network)[1] == pytest.approx(central, rel=1e-2)


def test_solve_at_the_end_of_the_reach_falls_back_to_brentq():
    # the coarse start cannot bracket a target at the range end; brentq finds the bound itself
    s = get_surface("primitive")
    assert solve_level(s, volume_fraction(s, 1.0, "sheet"), "sheet", (0.0, 1.0)) == pytest.approx(1.0, abs=1e-12)


def test_solve_outside_the_reach_names_it():
    s = get_surface("primitive")
    with pytest.raises(InputError, match="outside the range this sheet primitive reaches"):
        solve_level(s, 0.9, "sheet", (0.0, 1.0))


@pytest.mark.parametrize("name", list(BUILTIN_SURFACES))
def test_shipped_level_ranges_equal_a_recomputation(name):
    # data/level_ranges.json is written by scripts/make_level_ranges.py from valid_level_range
    s = get_surface(name)
    shipped = shipped_level_ranges()[s.expression]
    assert set(shipped) == set(NETWORKS)
    for network in NETWORKS:
        computed = valid_level_range(s, network)
        assert shipped[network].low == pytest.approx(computed.low, abs=1e-12)
        assert shipped[network].high == pytest.approx(computed.high, abs=1e-12)


def test_builtin_ranges_are_read_custom_ones_computed(monkeypatch):
    import tpms_cad.field.connectivity as conn

    computed = conn.valid_level_range(get_surface("P"), "sheet")

    def refuse(surface, network):
        raise AssertionError("computed a built-in range")

    monkeypatch.setattr(conn, "valid_level_range", refuse)
    assert level_range(get_surface("P"), "sheet") == computed
    monkeypatch.undo()
    custom = get_surface(equation="cos(X)+cos(Y)+cos(Z)")  # the same function, another expression
    assert custom.expression not in shipped_level_ranges()
    assert level_range(custom, "sheet").high == pytest.approx(computed.high, abs=1e-9)
