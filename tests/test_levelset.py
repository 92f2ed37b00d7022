"""Volume fraction, the porosity -> level solve and the connected ranges."""

import numpy as np
import pytest

from tpms_cad.connectivity import critical_values, valid_level_range
from tpms_cad.errors import InputError
from tpms_cad.levelset import volume_fraction
from tpms_cad.spec import make_spec
from tpms_cad.surfaces import TWO_PI, get_surface

# The seed's Table 3.2: level constant per volume fraction (sheet network, -c <= F <= c).
TABLE_3_2 = {
    "iwp": [1.85, 1.5, 1.15, 0.8, 0.45],
    "diamond": [0.43, 0.35, 0.27, 0.19, 0.1],
    "primitive": [0.873, 0.7, 0.527, 0.4, 0.19],
    "gyroid": [0.7664, 0.6172, 0.468, 0.3188, 0.1696],
}
TABLE_FRACTIONS = [0.5, 0.4, 0.3, 0.2, 0.1]
# Two entries of the seed's table are further off than 0.02: P at 20 % (c = 0.4 gives 0.2285;
# the P column's spacing suggests 0.35) and D at 20 % (0.2203). Everything else is inside 0.02.
SEED_OUTLIERS = {("primitive", 0.2): 0.03, ("diamond", 0.2): 0.021}


@pytest.mark.parametrize("name", list(TABLE_3_2))
def test_table_3_2_reproduced(name):
    s = get_surface(name)
    for c, vf in zip(TABLE_3_2[name], TABLE_FRACTIONS):
        allowed = SEED_OUTLIERS.get((name, vf), 0.02)
        assert abs(volume_fraction(s, c, "sheet") - vf) <= allowed, (name, c, vf)


def independent_fraction_below(surface, level, n=320, m=320):
    """Exact line integral along X on a shifted grid, roots by plain bisection.

    Shares no code with tpms_cad.levelset: other direction, other grid, other root finder.
    """
    ys = (np.arange(n) + 0.37) * TWO_PI / n
    zs = (np.arange(n) + 0.81) * TWO_PI / n
    xs = np.arange(m + 1) * TWO_PI / m  # closed: last sample = first + period
    Yg, Zg = np.meshgrid(ys, zs, indexing="ij")
    total = 0.0
    for a in range(n):  # slice by slice to keep memory small
        Y = Yg[a][:, None]
        Z = Zg[a][:, None]
        f = surface.value(xs[None, :], Y, Z) - level
        below = f <= 0
        total += np.count_nonzero(below[:, 0]) * TWO_PI
        for sign, mask in ((1.0, below[:, :-1] & ~below[:, 1:]), (-1.0, ~below[:, :-1] & below[:, 1:])):
            j, k = np.nonzero(mask)
            lo, hi = xs[k].copy(), xs[k + 1].copy()
            yy, zz = Yg[a][j], Zg[a][j]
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
    (dict(porosity=0.5, cell_size=0), "> 0"),
    (dict(porosity=0.5, cell_size=-2), "> 0"),
    (dict(porosity=0.5, cells=0), "1 to 50"),
    (dict(porosity=0.5, cells=(2, 2)), "one number or three"),
    (dict(porosity=0.5, network="foam"), "valid: sheet, solid"),
    (dict(), "exactly one of"),
    (dict(porosity=0.5, level=0.3), "exactly one of"),
])
def test_bad_specs_name_the_valid_range(kwargs, message):
    with pytest.raises(InputError, match=message):
        make_spec("primitive", **kwargs)
