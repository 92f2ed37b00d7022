"""Issue 14's property tests: any mix of inputs gives a valid result or a one-line InputError /
ValidationError, never another exception, never a hang, never a file when it failed; any
equation text parses to a surface or an InputError within a second.

Kept fast: few examples, coarse tolerances, at most 2 cells per axis; each example runs in a
forked child with a wall-clock bound (bounded.within), so a hang fails instead of blocking."""

import io
import tempfile
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

import tpms_cad.api  # noqa: F401  loaded once here, not in every forked child
import tpms_cad.field.expression  # noqa: F401  sympy loaded here, not in every forked child (1 s bounds)
from tpms_cad import cli
from tpms_cad.errors import InputError
from tpms_cad.field.surfaces import SURFACE_NAMES, custom_surface

from bounded import within

# valid values repeated so that a few examples still reach real builds
CELL_SIZES = [0.01, 1.0, 100.0] * 3 + [1e-9, 1e9, 0.0, -1.0, float("nan"), float("inf")]
TOLERANCE_SHARES = [0.01, 0.03, 0.05] * 2 + [1e-7, 0.2, -1.0]  # x cell size


def _run(argv: list[str]) -> tuple[int, str, list[str]]:
    """cli.main in a temp folder: exit status, stderr, the files left there."""
    with tempfile.TemporaryDirectory() as folder:
        err = io.StringIO()
        with redirect_stdout(io.StringIO()), redirect_stderr(err):
            try:
                rc = cli.main([a.replace("{out}", folder) for a in argv])
            except SystemExit as exc:  # argparse's own usage errors
                rc = exc.code
        return rc, err.getvalue(), sorted(p.name for p in Path(folder).iterdir())


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(kind=st.sampled_from(SURFACE_NAMES[:4] + ("evil",)), network=st.sampled_from(["sheet", "solid"]),
       porosity=st.floats(0.0, 1.0), cell_size=st.sampled_from(CELL_SIZES),
       cells=st.sampled_from([1, 1, 2, 0, 51]), share=st.sampled_from(TOLERANCE_SHARES))
@example(kind="diamond", network="sheet", porosity=0.7, cell_size=0.01, cells=2, share=0.05)
@example(kind="primitive", network="solid", porosity=0.6, cell_size=100.0, cells=1, share=0.01)
@example(kind="primitive", network="sheet", porosity=0.0, cell_size=1e-9, cells=1, share=-1.0)  # --tolerance -1e-09
def test_any_lattice_input_is_a_valid_result_or_a_one_line_refusal(kind, network, porosity, cell_size,
                                                                   cells, share):
    command = "unitcell" if cells == 1 else "lattice"
    argv = [command, "-t", kind, "--network", network, "--porosity", repr(porosity), "--cell-size",
            repr(cell_size), "--cells", str(cells), "--tolerance", repr(share * abs(cell_size)),
            "-o", "{out}/x.step", "-q"]
    rc, err, files = within(120, _run, argv)
    assert rc in (0, 1, 2), err
    if rc == 0:
        assert files == ["x.step"]
    else:
        assert files == [], f"{files} left after {err}"
        lines = err.strip().splitlines()
        assert len(lines) == 1 and ("error:" in lines[0] or "failed:" in lines[0]), err


TOKENS = ["X", "Y", "Z", "x", "pi", "0", "1", "2", "9", "0.5", "1e6", "1e300", "+", "-", "*", "/", "**",
          "^", "(", ")", "cos(", "sin(", "tan(", "exp(", "sqrt(", "abs(", "sinh(", "cosh(", "tanh(", "9**9**9",
          "__import__", "os", "lambda", ".", ",", "[", "]", "'", "#", " ", "=", ";", "X.real", "1j"]


def _surface_or_input_error(text: str) -> str:
    try:
        custom_surface(text)
        return "surface"
    except InputError as exc:
        assert str(exc) and "\n" not in str(exc)
        return "input error"


@settings(max_examples=120, deadline=None)
@given(st.one_of(st.lists(st.sampled_from(TOKENS), max_size=14).map("".join), st.text(max_size=30)))
def test_equation_fuzz_surface_or_input_error_within_a_second(text):
    assert within(1.0, _surface_or_input_error, text) in ("surface", "input error")


@settings(max_examples=60, deadline=None)
@given(st.recursive(st.sampled_from(["X", "Y", "Z", "1", "2", "0.5", "pi"]),
                    lambda inner: st.one_of(
                        st.tuples(inner, st.sampled_from(["+", "-", "*", "/", "**"]), inner).map(
                            lambda t: f"({t[0]}{t[1]}{t[2]})"),
                        st.tuples(st.sampled_from(["cos", "sin", "exp", "sqrt", "abs", "tanh"]), inner).map(
                            lambda t: f"{t[0]}({t[1]})")),
                    max_leaves=12))
def test_grammatical_equations_surface_or_input_error_within_a_second(text):
    assert within(1.0, _surface_or_input_error, text) in ("surface", "input error")
