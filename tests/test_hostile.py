"""Issue 14: hostile input gets a one-line error naming the valid range, up front, within
seconds; nothing hangs, nothing prints a traceback; the Python API has its own words.

Most run the command line in-process (cli.main); a subprocess only where stdout/stderr of
the whole process or the exit path is what is tested."""

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

import tpms_cad
import tpms_cad.mesh.tets  # noqa: F401  loaded once here, not in every forked child
import tpms_cad.mesh.capped  # noqa: F401
import tpms_cad.analysis.stepcheck  # noqa: F401
import tpms_cad.field.expression  # noqa: F401  sympy loaded here, not in every forked child (1 s bounds)
from tpms_cad import cli
from tpms_cad.errors import InputError, ValidationError
from tpms_cad.spec import make_spec
from tpms_cad.field.surfaces import custom_surface

from bounded import within
from helpers import EXE, user_environment

SAMPLE = Path(__file__).resolve().parents[1] / "samples" / "gyroid_p70_cell.step"


def one_line(capsys, rc_expected, argv, seconds=5.0):
    """Run argv in a forked child within a time bound; assert the exit status and one stderr line."""
    rc = within(seconds, cli.main, argv)
    err = capsys.readouterr().err.strip()
    assert rc == rc_expected, err
    assert err.count("\n") == 0 and "Traceback" not in err, err
    return err


# --- item 3: equations that made sympy compute for hours ------------------------------------
@pytest.mark.parametrize("text,message", [
    ("9**9**9+cos(X)", "exponent 387420489 is too large"),
    ("cos(X)+2**(-99999999)", "too large"),
    ("cos(X)**1000000", "exponent 1000000 is too large"),  # item 9: was called "constant"
    ("((100**100)**100)**100*cos(X)", "too large a number"),
    ("-" * 1990 + "cos(X)", "nested too deeply"),  # item 4: RecursionError
    ("cos(X)/0", "divides by zero"),  # item 4: KeyError ComplexInfinity
    ("(-1)**0.5*cos(X)+cos(Y)", "not real"),
])
def test_hostile_equations_are_refused_quickly(text, message):
    with pytest.raises(InputError, match=message):
        within(1.0, custom_surface, text)


def test_a_step_header_equation_cannot_hang_check(tmp_path, capsys):
    text = SAMPLE.read_text().replace("'surface=gyroid'", "'surface=custom'").replace(
        "'equation=sin(X)*cos(Y) + sin(Z)*cos(X) + sin(Y)*cos(Z)'", "'equation=9**9**9+cos(X)'")
    bad = tmp_path / "hang.step"
    bad.write_text(text)
    err = one_line(capsys, 2, ["check", str(bad), "-q"], seconds=3)
    assert "header of" in err and "exponent" in err


# --- item 4: tracebacks where a one-line error is promised ----------------------------------
def test_abs_is_a_documented_function_and_has_a_hessian():
    s = custom_surface("abs(cos(X))+cos(Y)+cos(Z)")  # NameError DiracDelta on 922faf6
    pts = np.random.default_rng(1).uniform(0, 6, (10, 3))
    assert np.all(np.isfinite(s.hessian(*pts.T)))


@pytest.mark.parametrize("old,new,message", [
    ("'level=0.4639147142'", "'level=abc'", "bad level='abc'"),
    ("'cells=[1, 1, 1]'", "'cells=[x]'", "bad cells="),
    ("'surface=gyroid'", "'surface=evil'", "unknown surface type 'evil'"),  # item 9: not "--type 'evil'"
    ("'cell_size=1'", "'cell_size=1e99'", "header of"),
])
def test_a_tampered_header_is_one_line_naming_the_file(old, new, message, tmp_path, capsys):
    bad = tmp_path / "tampered.step"
    bad.write_text(SAMPLE.read_text().replace(old, new))
    err = one_line(capsys, 2, ["check", str(bad), "-q"])
    assert message in err and str(bad) in err and "--type 'evil'" not in err


@pytest.mark.parametrize("value", ["-1", "0", "nan", "inf"])
def test_mesh_cell_size_is_checked(value, tmp_path, capsys):
    """-1: a gmsh exception; nan: ran with 'size nan mm'; 0: silently ignored (922faf6)."""
    err = one_line(capsys, 2, ["mesh", str(SAMPLE), "--cell-size", value, "-o", str(tmp_path / "m.msh"), "-q"])
    assert "--cell-size must be" in err and list(tmp_path.iterdir()) == []


def test_a_truncated_case_record_is_redone_not_fatal(tmp_path):
    from tpms_cad.study import Case, _done

    case = Case("gyroid", 0.7, 1, 1.0, "sheet", False)
    for stem_ext in (".step", ".png"):
        (tmp_path / f"{case.stem}{stem_ext}").write_text("x")
    (tmp_path / f"{case.stem}.json").write_text('{"type": "gyroid", "status": "o')  # killed mid-write
    assert _done(case, tmp_path) is None  # JSONDecodeError aborted the study on 922faf6
    (tmp_path / f"{case.stem}.json").write_text(json.dumps({"status": "ok"}))
    assert _done(case, tmp_path) == {"status": "ok"}


# --- items 2 and 8: ranges refused up front, not after the work ------------------------------
@pytest.mark.parametrize("cell_size", ["1e-9", "1e9", "1e-4"])
def test_cell_sizes_outside_the_supported_range_are_refused_up_front(cell_size, tmp_path, capsys):
    err = one_line(capsys, 2, ["unitcell", "-t", "G", "--porosity", "0.7", "--cell-size", cell_size,
                               "-o", str(tmp_path / "x.step"), "-q"], seconds=3)
    assert "--cell-size must be from 0.001 to 10000 mm" in err


@pytest.mark.parametrize("tolerance", ["1e-7", "1e-6"])
def test_tolerances_no_build_can_meet_are_refused_up_front(tolerance, tmp_path, capsys):
    """Inside the documented range on 922faf6, they failed after 22 s of work."""
    err = one_line(capsys, 2, ["unitcell", "-t", "G", "--porosity", "0.7", "--tolerance", tolerance,
                               "-o", str(tmp_path / "x.step"), "-q"], seconds=3)
    assert "--tolerance must be from 1e-05 to 0.05 mm" in err


def test_help_documents_the_ranges(capsys):
    with pytest.raises(SystemExit):
        cli.main(["unitcell", "-h"])
    out = " ".join(capsys.readouterr().out.split())
    assert "1e-5 to 0.05 x cell size" in out and "0.001 to 10000" in out


# --- item 5: memory estimated before the work ----------------------------------------------
@pytest.mark.parametrize("argv", [
    ["stl", "-t", "G", "--porosity", "0.7", "--cells", "50", "-o", "{}/x.stl"],  # MemoryError, 103 GiB
    ["stl", "-t", "G", "--porosity", "0.7", "--cells", "20", "-o", "{}/x.stl"],
    ["lattice", "-t", "G", "--porosity", "0.7", "--cells", "50", "-o", "{}/x.step"],
    ["mesh", str(SAMPLE), "--size", "1e-4", "-o", "{}/x.msh"],
])
def test_runs_that_cannot_fit_in_memory_are_refused_with_the_estimate(argv, tmp_path, capsys):
    err = one_line(capsys, 2, [a.format(tmp_path) for a in argv] + ["-q"], seconds=8)
    assert "needs about" in err and "GiB available" in err and "--force" in err
    assert list(tmp_path.iterdir()) == []


def test_force_runs_past_the_memory_limit(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("TPMS_CAD_MEMORY_LIMIT", "1e6")
    argv = ["stl", "-t", "P", "--porosity", "0.7", "--resolution", "12", "-o", str(tmp_path / "x.stl"), "-q"]
    assert "needs about" in one_line(capsys, 2, argv)
    assert cli.main([*argv, "--force"]) == 0 and (tmp_path / "x.stl").stat().st_size > 1000


def test_study_refuses_a_range_of_a_billion_cases_before_making_it(tmp_path, capsys):
    err = one_line(capsys, 2, ["study", "--porosity", "0.1:0.9:1e-9", "--out", str(tmp_path / "s")], seconds=2)
    assert "gives 8e+08 values" in err and "at most 1000" in err


# --- item 9: messages ----------------------------------------------------------------------
@pytest.mark.parametrize("equation,message", [
    ("cos(X)+cos(Y)", "does not depend on Z"),
    ("sqrt(2+cos(X))", "does not depend on Y, Z"),
])
def test_an_equation_without_a_usable_network_says_why(equation, message):
    with pytest.raises(InputError, match=f"no usable sheet network: it {message}"):
        make_spec(equation=equation, porosity=0.5)


@pytest.mark.parametrize("argv,message", [
    (["check", "{}"], "is a folder; give a STEP file"),
    (["study", "--porosity", "0.5:0.9:0.1:3", "--out", "{}/s"], "start:stop or start:stop:step"),
    (["study", "--cell-size", "inf", "--out", "{}/s"], "--cell-size must be a finite number"),
    (["study", "--cell-size", "0", "--out", "{}/s"], "--cell-size must be from"),
])
def test_messages(argv, message, tmp_path, capsys):
    assert message in one_line(capsys, 2, [a.format(tmp_path) for a in argv])


@pytest.mark.parametrize("command", ["calibrate", "report"])
def test_help_has_no_literal_double_percent(command, capsys):
    with pytest.raises(SystemExit):
        cli.main([command, "-h"])
    out = capsys.readouterr().out
    assert "%%" not in out and " %" in out


def test_no_arguments_prints_help_on_stderr_exit_2():
    r = subprocess.run(EXE, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stdout == "" and "usage: tpms-cad" in r.stderr


def test_no_runtime_warning_before_the_error(tmp_path):
    r = subprocess.run([*EXE, "stl", "--equation", "sqrt(cos(X))+cos(Y)+cos(Z)", "--porosity", "0.5",
                        "-o", str(tmp_path / "x.stl")], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "RuntimeWarning" not in r.stderr
    assert r.stderr.strip().count("\n") == 0 and "not finite" in r.stderr


# --- item 11: the Python API --------------------------------------------------------------
def test_the_errors_are_exported_and_listed():
    assert tpms_cad.InputError is InputError and tpms_cad.ValidationError is ValidationError
    assert {"InputError", "ValidationError", "OutputError", "unit_cell", "lattice", "make_spec"} <= set(dir(tpms_cad))
    assert set(tpms_cad.__all__) <= set(dir(tpms_cad))
    import pydoc

    assert "unit_cell" in pydoc.render_doc(tpms_cad) and "InputError" in pydoc.render_doc(tpms_cad)


@pytest.mark.parametrize("kwargs,message", [
    (dict(porosity=1.5), r"^porosity 1.5 is outside"),
    (dict(porosity=0.7, cell_size=0), r"^cell_size must be from"),
    (dict(porosity=0.7, tolerance=1.0), r"^tolerance must be from"),
    (dict(porosity=0.7, cells=True), r"^cells must be a number, got True"),
    (dict(porosity=0.7, cell_size="1"), r"^cell_size must be a number, got '1'"),
    (dict(porosity="0.7"), r"^porosity must be a number"),
    (dict(porosity=0.7, cells="2"), r"^cells must be whole numbers"),
])
def test_api_messages_name_parameters_not_flags(kwargs, message):
    with pytest.raises(InputError, match=message) as info:
        make_spec("gyroid", **kwargs)
    assert "--" not in str(info.value)


def test_api_equation_must_be_a_string():
    with pytest.raises(InputError, match="equation must be a string"):  # AttributeError on 922faf6
        tpms_cad.unit_cell(None, equation=123, porosity=0.5)
    with pytest.raises(InputError, match="^unknown type 123"):
        make_spec(123, porosity=0.5)


MEASURED = [  # other cases than the ones in docs/memory.md; the estimate must stay within 2x
    (["stl", "-t", "D", "--porosity", "0.6", "--cells", "2", "--resolution", "48", "-o", "{}/x.stl"],
     "stl_memory", dict(type="diamond", porosity=0.6, cells=2), (48,)),
    (["lattice", "-t", "P", "--porosity", "0.6", "--cells", "2", "-o", "{}/x.step"],
     "brep_memory", dict(type="primitive", porosity=0.6, cells=2), ()),
]


@pytest.mark.slow
@pytest.mark.parametrize("argv,model,spec,extra", MEASURED)
def test_the_memory_estimate_is_within_2x_of_the_measured_peak(argv, model, spec, extra, tmp_path):
    from tpms_cad import budget

    estimate = getattr(budget, model)(make_spec(**spec), *extra)
    r, peak = budget.run_measured([*EXE, *[a.format(tmp_path) for a in argv], "-q"], timeout=600,
                                  env=user_environment())
    assert r.returncode == 0, r.stderr
    assert 0.5 < estimate / peak < 2.0, (estimate, peak)


# --- issue 40: the newer commands held to the same standard ----------------------------------
@pytest.mark.parametrize("old,new,message", [
    ("'porosity=0.7'", "'porosity=0.6'", "porosity=0.6 but its level=0.4639147142 gives porosity 0.7"),
    ("'porosity=0.7'", "'porosity=nan'", "bad porosity='nan'"),
    ("'porosity=0.7'", "'porosity=abc'", "bad porosity='abc'"),
    ("'volume_fraction=0.3'", "'volume_fraction=0.35'", "volume_fraction=0.35 but its level"),
    ("'equation=sin(X)*cos(Y) + sin(Z)*cos(X) + sin(Y)*cos(Z)'", "'equation=cos(X)+cos(Y)+cos(Z)'",
     "equation=cos(X)+cos(Y)+cos(Z) is not the gyroid's"),
])
def test_check_refuses_a_header_that_contradicts_itself(old, new, message, tmp_path, capsys):
    """Item 3: only the level was read; the rest of the header could say anything."""
    bad = tmp_path / "contradicts.step"
    text = SAMPLE.read_text()
    assert old in text
    bad.write_text(text.replace(old, new))
    err = one_line(capsys, 2, ["check", str(bad), "-q"])
    assert message in err and str(bad) in err


def test_check_accepts_the_header_it_wrote_with_spacing_changed(tmp_path, capsys):
    """The equation beside a built-in surface is compared as an expression, not byte for byte."""
    ok = tmp_path / "spaced.step"
    ok.write_text(SAMPLE.read_text().replace("sin(X)*cos(Y) + sin(Z)*cos(X)", "sin(X)*cos(Y)+sin(Z)*cos(X)"))
    assert cli.main(["check", str(ok), "-q"]) == 0, capsys.readouterr()


@pytest.mark.parametrize("limit", ["-5", "0", "nan", "inf", "lots"])
def test_a_memory_limit_outside_its_range_is_one_line(limit, tmp_path, capsys, monkeypatch):
    """Item 12: -5 was taken as a limit (every run refused as needing more than -4.66e-09 GiB)."""
    monkeypatch.setenv("TPMS_CAD_MEMORY_LIMIT", limit)
    err = one_line(capsys, 2, ["unitcell", "-t", "G", "--porosity", "0.7", "-o", str(tmp_path / "x.step"), "-q"])
    assert "TPMS_CAD_MEMORY_LIMIT must be a number of bytes above 0" in err and repr(limit) in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("output", ["plug.step", "plug.stl"])
def test_fill_past_the_memory_limit_is_refused_with_the_estimate(output, tmp_path, capsys, monkeypatch):
    """Item 6: unitcell and fea refused, fill wrote its file."""
    monkeypatch.setenv("TPMS_CAD_MEMORY_LIMIT", "1")
    err = one_line(capsys, 2, ["fill", "--cylinder", "4", "3", "--cell-size", "2", "-o", str(tmp_path / output), "-q"])
    assert "needs about" in err and "GiB available" in err and "--force" in err and "fill" in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("size", ["0", "nan", "-1", "inf"])
def test_fea_element_size_is_checked_up_front(size, capsys):
    """Item 8: 0 was a ZeroDivisionError, nan a ValueError traceback."""
    err = one_line(capsys, 2, ["fea", str(SAMPLE), "--size", size, "-q"])
    assert "--size must be a positive length in mm" in err


def test_study_refuses_a_scheduler_that_is_not_an_address(tmp_path, capsys):
    """Item 9: a ValueError traceback from Dask."""
    err = one_line(capsys, 2, ["study", "--types", "G", "--porosity", "0.7", "--scheduler", "nonsense",
                               "--out", str(tmp_path / "s")], seconds=3)
    assert "--scheduler must be" in err and "tcp://host:port" in err and "'nonsense'" in err
    assert not (tmp_path / "s").exists()


def test_study_gives_up_on_a_scheduler_nobody_answers_within_seconds(tmp_path, capsys):
    """Item 9: 31 s, then an OSError traceback and an empty output folder."""
    import socket

    with socket.socket() as s:  # a port on this machine that nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    err = one_line(capsys, 2, ["study", "--types", "G", "--porosity", "0.7", "--scheduler", f"tcp://127.0.0.1:{port}",
                               "--out", str(tmp_path / "s")], seconds=15)
    assert f"tcp://127.0.0.1:{port}" in err and "no Dask scheduler answered" in err
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize("argv,message", [
    (["fill", "--cylinder", "4", "3", "--resolution", "20", "-o", "{}/a.step"], "--resolution is for STL output"),
    (["mesh", str(SAMPLE), "--material", "316l", "-o", "{}/m.inp"], "--material is for the compression deck"),
    (["mesh", str(SAMPLE), "--youngs", "1000", "--poisson", "0.3", "-o", "{}/m.inp"], "--youngs is for the compression"),
    (["fea", str(SAMPLE), "--youngs", "1000"], "--poisson is missing"),
    (["fea", str(SAMPLE), "--poisson", "0.3"], "--youngs is missing"),
    (["fill", "--cylinder", "4", "3", "-o", "{}/x.txt"], "must end in .step, .stp or .stl"),
])
def test_options_that_would_be_ignored_or_are_missing_are_named(argv, message, tmp_path, capsys):
    """Items 11 and 12: options accepted and ignored, and messages that did not say what was wrong."""
    err = one_line(capsys, 2, [a.format(tmp_path) for a in argv] + ["-q"])
    assert message in err and "None" not in err
    assert list(tmp_path.iterdir()) == []


def test_fill_help_does_not_offer_cells(capsys):
    """Item 11: fill sizes the lattice to the body and refuses --cells; its help listed it."""
    with pytest.raises(SystemExit):
        cli.main(["fill", "-h"])
    out = capsys.readouterr().out
    assert "--cells" not in out and "--cell-size" in out


def test_fill_does_not_overwrite_its_own_body(tmp_path, capsys):
    """Item 12: fill --body a.stl -o a.stl replaced the body with the fill."""
    import trimesh

    body = tmp_path / "a.stl"
    trimesh.creation.box((4, 4, 4)).export(body)
    before = body.read_bytes()
    err = one_line(capsys, 2, ["fill", "--body", str(body), "--cell-size", "2", "-o", str(body), "-q"])
    assert "is the body" in err and str(body) in err
    assert body.read_bytes() == before


@pytest.mark.parametrize("content", ["", "these are notes\n"])
def test_check_of_a_file_that_is_not_step_says_so(content, tmp_path, capsys):
    """Item 12: an empty or text .step was said to have "no tpms-cad header"."""
    bad = tmp_path / "notes.step"
    bad.write_text(content)
    err = one_line(capsys, 2, ["check", str(bad), "-q"])
    assert "is not a readable STEP file" in err and "header" not in err
