"""Roots of many bracketed 1-D functions at once: Newton, safeguarded by bisection.

The skeleton needs every crossing of F = s along every box edge (hundreds to thousands, each
bracketed by two samples of opposite sign). One vectorised iteration over all of them costs
what one scalar solve did: each step evaluates F and its slope for every unfinished root in
one call. Each iterate narrows its bracket by the sign of f; a Newton step that would leave the
bracket, a zero slope, or a step not half the last one is replaced by the bracket's midpoint,
so every root converges to `xtol` (quadratically once Newton takes over), even where f jumps.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

SlopeFunction = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


def bracketed_roots(fun: SlopeFunction, lo: np.ndarray, hi: np.ndarray, f_lo: np.ndarray,
                    f_hi: np.ndarray, xtol: float, start: np.ndarray | None = None,
                    iterations: int = 100) -> np.ndarray:
    """t in [lo, hi] with fun(t) = 0 for each bracket (f_lo and f_hi of opposite signs, or
    zero). fun(t, index) returns (f, df/dt) at t for the brackets `index`. Starts at `start`
    (clipped into the bracket) or the secant point."""
    lo, hi = np.array(lo, dtype=float), np.array(hi, dtype=float)
    f_lo, f_hi = np.asarray(f_lo, dtype=float), np.asarray(f_hi, dtype=float)
    if np.any(f_lo * f_hi > 0):
        raise ValueError("every bracket needs a sign change")
    if start is None:
        span = np.where(f_lo != f_hi, f_lo - f_hi, 1.0)
        start = lo + (hi - lo) * f_lo / span  # the secant point
    t = np.clip(np.array(start, dtype=float), lo, hi)
    low_sign = np.sign(f_lo)
    last_step = np.full(t.size, np.inf)
    active = np.arange(t.size)
    for _ in range(iterations):
        if active.size == 0:
            break
        ta = t[active]
        f, slope = fun(ta, active)
        below = np.sign(f) == low_sign[active]
        lo[active] = np.where(below, ta, lo[active])
        hi[active] = np.where(below, hi[active], ta)
        newton = ta - np.divide(f, slope, out=np.full_like(f, np.inf), where=slope != 0)
        # bisect where Newton leaves the bracket, or stops converging (a step not half the
        # last: a jump in f with no root between its sides, or a multiple root)
        trusted = (newton >= lo[active]) & (newton <= hi[active]) & (np.abs(newton - ta) <= 0.5 * last_step[active])
        nxt = np.where(trusted, newton, 0.5 * (lo[active] + hi[active]))
        nxt = np.where(f == 0, ta, nxt)
        last_step[active] = np.abs(nxt - ta)
        t[active] = nxt
        done = (np.abs(nxt - ta) <= xtol) | (f == 0) | (hi[active] - lo[active] <= xtol)
        active = active[~done]
    return t
