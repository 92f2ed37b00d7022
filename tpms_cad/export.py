"""STEP output in millimetres, with the design parameters in the file header.

build123d's export_step does the writer set-up (units, product name from the label,
pcurves, timestamp); the header's FILE_DESCRIPTION is then replaced by the design
parameters so any CAD user can see what the file is (type, network, porosity, c, ...).

Pcurves are written by default: without them a reader re-projects the edges and the
re-read volume moves by up to 4e-4 (diamond cell); with them it agrees to 1e-11.

The file's uncertainty (GLOBAL_UNCERTAINTY_ASSIGNED_CONTEXT) is the shape's largest edge
tolerance, rounded up to one digit: STEP carries no per-edge tolerances, and OCCT's reader
re-runs SameParameter on every edge against that value. The writer's default (an average,
written to one digit) was below the gaps of some edges, so the reader replaced their pcurves
(4-pole B-splines by lines) and the diamond 0.9 cell's re-read volume moved by 5e-4.
"""

from __future__ import annotations

import io
import math
import os
import re

from build123d import PrecisionMode, Shape, Unit, export_step as _bd_export_step
from OCP.BRep import BRep_Tool
from OCP.Interface import Interface_Static
from OCP.STEPControl import STEPControl_Controller
from OCP.TopAbs import TopAbs_EDGE
from OCP.TopExp import TopExp_Explorer
from OCP.TopoDS import TopoDS

from . import __version__
from .fileio import atomic_output

FIXED_TIMESTAMP = "2000-01-01T00:00:00"


def _step_string(text: str) -> str:
    """A STEP string literal: ASCII, apostrophes doubled."""
    clean = text.encode("ascii", "replace").decode("ascii").replace("'", "''")
    return f"'{clean}'"


def describe_parameters(parameters: dict) -> list[str]:
    items = [f"tpms-cad {__version__}"]
    for key, value in parameters.items():
        if isinstance(value, float):
            value = f"{value:.10g}"
        items.append(f"{key}={value}")
    return items


def export_step(shape: Shape, path: str | os.PathLike, parameters: dict | None = None,
                name: str | None = None, write_pcurves: bool = True, reproducible: bool = True) -> int:
    """Write shape as STEP (mm); returns the file size in bytes. Written atomically."""
    if name:
        shape.label = name
    buf = io.BytesIO()
    STEPControl_Controller.Init_s()  # before setting a value: a first Init resets the statics
    Interface_Static.SetRVal_s("write.precision.val", model_uncertainty(shape.wrapped))
    _bd_export_step(shape, buf, unit=Unit.MM, write_pcurves=write_pcurves, precision_mode=PrecisionMode.SESSION,
                    timestamp=FIXED_TIMESTAMP if reproducible else None)
    text = buf.getvalue().decode("latin-1")
    if parameters:
        desc = ",".join(_step_string(s) for s in describe_parameters(parameters))
        text, count = re.subn(r"FILE_DESCRIPTION\s*\(\s*\(.*?\)\s*,", f"FILE_DESCRIPTION(({desc}),", text,
                              count=1, flags=re.S)
        if count != 1:
            raise RuntimeError("STEP header has no FILE_DESCRIPTION to record the parameters in")
    data = text.encode("latin-1")
    with atomic_output(path, "wb") as fh:
        fh.write(data)
    return len(data)


def model_uncertainty(shape) -> float:
    """The largest edge tolerance, rounded up to one significant digit (as the file holds it)."""
    worst = 1e-7
    exp = TopExp_Explorer(shape, TopAbs_EDGE)
    while exp.More():
        worst = max(worst, BRep_Tool.Tolerance_s(TopoDS.Edge(exp.Current())))
        exp.Next()
    unit = 10.0 ** math.floor(math.log10(worst))
    return math.ceil(worst / unit * (1 - 1e-12)) * unit


def read_step_parameters(path: str | os.PathLike) -> dict[str, str]:
    """The key=value design parameters from a STEP file written by export_step."""
    with open(path, "rb") as fh:
        head = fh.read(20000).decode("latin-1")
    m = re.search(r"FILE_DESCRIPTION\s*\(\s*\((.*?)\)\s*,", head, flags=re.S)
    out: dict[str, str] = {}
    if m:
        for item in re.findall(r"'((?:[^']|'')*)'", m.group(1)):
            if "=" in item:
                k, v = item.split("=", 1)
                out[k] = v.replace("''", "'")
    return out
