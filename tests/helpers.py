"""What many test files share: the command line run in this process, and B-rep bodies built
once per session.

Most command tests run `cli.main` in-process: imports, sympy-free surface code and the level
tables are already warm, which saves 1-3 s per call. A subprocess (`run_process`) is kept
where the process itself is what is tested: exit paths, signals, OCCT writing to fd 1, one
end-to-end call per command."""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
from functools import lru_cache

from tpms_cad import build_brep, make_spec

EXE = [sys.executable, "-m", "tpms_cad.cli"]
# what tests/conftest.py sets in a test process to keep it to one core; a command run as its
# own process gets the environment a user's shell would give it (the fit pool on every core)
ONE_CORE_SETTINGS = ("TPMS_CAD_WORKERS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")


def user_environment() -> dict[str, str]:
    """os.environ without the test process's one-core settings."""
    return {k: v for k, v in os.environ.items() if k not in ONE_CORE_SETTINGS}


def run_cli(*args, cwd=None) -> subprocess.CompletedProcess:
    """`tpms-cad *args` through cli.main in this process: exit status, stdout and stderr."""
    from tpms_cad import cli

    out, err = io.StringIO(), io.StringIO()
    here = os.getcwd()
    try:
        if cwd is not None:
            os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                rc = cli.main([str(a) for a in args])
            except SystemExit as exc:  # argparse's own errors and --help
                rc = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    finally:
        os.chdir(here)
    return subprocess.CompletedProcess(["tpms-cad", *map(str, args)], rc, out.getvalue(), err.getvalue())


def run_process(*args, cwd=None, timeout=900) -> subprocess.CompletedProcess:
    """`python -m tpms_cad.cli *args` as its own process."""
    return subprocess.run([*EXE, *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=timeout,
                          env=user_environment())


@lru_cache(maxsize=None)
def _built(name: str, porosity: float, cells, options: tuple):
    spec = make_spec(name, porosity=porosity, cells=cells, **dict(options))
    return spec, build_brep(spec)


def built(name: str, porosity: float, cells=1, **options):
    """(spec, BrepResult) of one build, shared by every test that asks for the same inputs.
    Treat the result as read-only; options left at None are the defaults."""
    return _built(name, porosity, cells, tuple(sorted((k, v) for k, v in options.items() if v is not None)))


# --- OCCT measured directly: checks of written files that do not go through tpms_cad.analysis.verify ---
def occ_read_step(path):
    """The shape of a STEP file, read by OCCT's STEPControl_Reader."""
    from OCP.IFSelect import IFSelect_RetDone
    from OCP.STEPControl import STEPControl_Reader

    reader = STEPControl_Reader()
    assert reader.ReadFile(str(path)) == IFSelect_RetDone, path
    reader.TransferRoots()
    return reader.OneShape()


def occ_valid(shape) -> bool:
    from OCP.BRepCheck import BRepCheck_Analyzer

    return bool(BRepCheck_Analyzer(shape).IsValid())


def occ_volume(shape) -> float:
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps

    props = GProp_GProps()
    BRepGProp.VolumeProperties_s(shape, props)
    return props.Mass()


def occ_count(shape, kind: str) -> int:
    """Distinct sub-shapes of a kind ("solid", "face", "edge", ...)."""
    from OCP import TopAbs
    from OCP.TopExp import TopExp
    from OCP.collections import IndexedMap_TopoDS_Shape_TopTools_ShapeMapHasher as ShapeMap

    found = ShapeMap()
    TopExp.MapShapes_s(shape, getattr(TopAbs, f"TopAbs_{kind.upper()}"), found)
    return found.Size()


def occ_free_edges(shape) -> int:
    """Edges of the shells that belong to one face only."""
    from OCP.TopAbs import TopAbs_EDGE, TopAbs_FACE
    from OCP.TopExp import TopExp
    from OCP.collections import IndexedDataMap_TopoDS_Shape_List_TopoDS_Shape_TopTools_ShapeMapHasher as Map

    faces_of = Map()
    TopExp.MapShapesAndAncestors_s(shape, TopAbs_EDGE, TopAbs_FACE, faces_of)
    return sum(1 for i in range(1, faces_of.Size() + 1) if faces_of.FindFromIndex(i).Size() == 1)


def occ_edge_lengths(shape) -> list[float]:
    """Length of every distinct edge, by OCCT's curve length (GCPnts_AbscissaPoint)."""
    from OCP.BRepAdaptor import BRepAdaptor_Curve
    from OCP.collections import IndexedMap_TopoDS_Shape_TopTools_ShapeMapHasher as ShapeMap
    from OCP.GCPnts import GCPnts_AbscissaPoint
    from OCP.TopAbs import TopAbs_EDGE
    from OCP.TopExp import TopExp
    from OCP.TopoDS import TopoDS

    edges = ShapeMap()
    TopExp.MapShapes_s(shape, TopAbs_EDGE, edges)
    return [GCPnts_AbscissaPoint.Length_s(BRepAdaptor_Curve(TopoDS.Edge(edges.FindKey(i))))
            for i in range(1, edges.Size() + 1)]
