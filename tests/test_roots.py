"""The batched bracketed root solver (roots.py) against roots known in closed form."""

import numpy as np
import pytest

from tpms_cad.field.roots import bracketed_roots


def _cos_minus(level):
    def fun(t, index):
        return np.cos(t) - level[index], -np.sin(t)
    return fun


def test_roots_of_cosine_levels_to_rounding():
    level = np.linspace(-0.99, 0.99, 41)
    lo, hi = np.zeros_like(level), np.full_like(level, np.pi)
    t = bracketed_roots(_cos_minus(level), lo, hi, 1 - level, -1 - level, xtol=1e-15)
    assert np.max(np.abs(t - np.arccos(level))) < 1e-14


def test_newton_leaving_the_bracket_falls_back_to_bisection():
    # f = t^3 - 2t + 2 has its root near -1.769; from the secant point of [-3, 0] Newton's
    # first steps jump out of the bracket (the classic 0 <-> 1 cycle of this function)
    def fun(t, index):
        return t ** 3 - 2 * t + 2, 3 * t ** 2 - 2
    t = bracketed_roots(fun, np.array([-3.0]), np.array([0.0]), np.array([-19.0]), np.array([2.0]), xtol=1e-15)
    assert t[0] ** 3 - 2 * t[0] + 2 == pytest.approx(0.0, abs=1e-13)
    assert -3.0 <= t[0] <= 0.0


def test_root_at_a_bracket_end_and_a_triple_root():
    def fun(t, index):
        return np.array([np.sin(x) if i == 0 else (x - 1.0) ** 3 for x, i in zip(t, index)]), \
            np.array([np.cos(x) if i == 0 else 3 * (x - 1.0) ** 2 for x, i in zip(t, index)])
    t = bracketed_roots(fun, np.array([0.0, 0.0]), np.array([1.0, 3.0]), np.array([0.0, -1.0]),
                        np.array([np.sin(1.0), 8.0]), xtol=1e-14)
    assert t[0] == 0.0
    assert t[1] == pytest.approx(1.0, abs=1e-6)  # a triple root: Newton only linear, still inside


def test_brackets_without_a_sign_change_are_refused():
    with pytest.raises(ValueError, match="sign change"):
        bracketed_roots(_cos_minus(np.array([0.0])), np.array([0.0]), np.array([1.0]),
                        np.array([1.0]), np.array([0.5]), xtol=1e-12)
