"""The documentation's Python runs as written: docs/api.md as doctests (each printed line compared),
the README's Python API snippets as scripts, all in one empty folder and in order (later blocks
read files earlier ones wrote)."""

from __future__ import annotations

import doctest
import functools
import os
import re
from pathlib import Path

import pytest

from tpms_cad import api

ROOT = Path(__file__).resolve().parents[1]
# The two documents build the same cells (the diamond 0.6 cell, the 2x2x2 gyroid 0.7): each set of
# inputs is built once for both, as tests/helpers.built does for the rest of the suite.
# A fill's lattice comes with its plan's cell skeleton, which is not hashable: those calls are
# built as asked (no fill is built twice here).
_BUILD_BREP = api.build_brep
_BUILT = functools.lru_cache(maxsize=None)(_BUILD_BREP)


def _build_once(spec, *args, skeleton=None, **kw):
    return _BUILT(spec, *args, **kw) if skeleton is None else _BUILD_BREP(spec, *args, skeleton=skeleton, **kw)


@pytest.fixture(autouse=True)
def _shared_builds(monkeypatch):
    monkeypatch.setattr(api, "build_brep", _build_once)


def _blocks(path: Path, language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", path.read_text(encoding="utf-8"), flags=re.S)


def test_every_example_in_docs_api_prints_what_it_shows(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    blocks = _blocks(ROOT / "docs" / "api.md", "pycon")
    assert len(blocks) >= 4
    parser, runner = doctest.DocTestParser(), doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
    globs: dict = {}
    report: list[str] = []
    for k, text in enumerate(blocks):
        test = parser.get_doctest(text, globs, f"docs/api.md block {k + 1}", "docs/api.md", 0)
        assert test.examples, f"block {k + 1} has no examples"
        runner.run(test, out=report.append)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples in docs/api.md print otherwise:\n" + "".join(report)
    assert (tmp_path / "p70.step").stat().st_size > 0 and (tmp_path / "d60.stl").exists()


def test_the_readme_python_snippets_run(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    blocks = _blocks(ROOT / "README.md", "python")
    assert len(blocks) >= 2
    for k, code in enumerate(blocks):
        exec(compile(code, f"README.md python block {k + 1}", "exec"), {"__name__": "readme"})
    assert (tmp_path / "lattice.step").stat().st_size > 0 and os.path.exists(tmp_path / "lattice.stl")
