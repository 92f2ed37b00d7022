"""STEP output in millimetres, with the design parameters in the file header.

Written with OCCT's STEPControl_Writer directly (no build123d import on the command line's
path: its import is slow): units mm, pcurves on, a fixed timestamp so the same inputs
give the same bytes, the product named after the lattice, and FILE_DESCRIPTION holding the
design parameters (type, network, porosity, c, ...) so any CAD user can see what the file is.

Pcurves are written by default: without them a reader re-projects the edges and the
re-read volume moves; with them it agrees to rounding (docs/brep.md, step 11).

The file's uncertainty (GLOBAL_UNCERTAINTY_ASSIGNED_CONTEXT) is the shape's largest edge
tolerance, rounded up to two digits: STEP carries no per-edge tolerances, and OCCT's reader
re-runs SameParameter on every edge against that value. The writer's default (an average,
written to one digit) was below the gaps of some edges, so the reader replaced their pcurves
(4-pole B-splines by lines) and the re-read volume moved (docs/brep.md, step 11).
"""

from __future__ import annotations

import io
import math
import os
import re

from OCP.APIHeaderSection import APIHeaderSection_MakeHeader
from OCP.collections import HArray1_TCollection_HAsciiString
from OCP.IFSelect import IFSelect_ReturnStatus
from OCP.Interface import Interface_Static
from OCP.Message import Message, Message_Gravity
from OCP.STEPControl import STEPControl_AsIs, STEPControl_Controller, STEPControl_Writer
from OCP.StepData import StepData_StepWriter
from OCP.TCollection import TCollection_HAsciiString
from OCP.TopAbs import TopAbs_EDGE
from OCP.TopoDS import TopoDS_Shape

from .. import __version__
from ..errors import ValidationError
from ..occtools import max_tolerance
from .files import atomic_output
from .step_compact import share_identical_leaves

FIXED_TIMESTAMP = "2000-01-01T00:00:00"
# Reals are written to 10 significant digits (OCCT writes 13): a rounding of 5e-11 of the
# model's size is far below the smallest tolerance (1e-5 L) and the edge gaps, and the files
# are smaller (docs/brep.md, step 11, has the sizes and the re-read volumes).
SIGNIFICANT_DIGITS = 10


def describe_parameters(parameters: dict) -> list[str]:
    items = [f"tpms-cad {__version__}"]
    for key, value in parameters.items():
        if isinstance(value, float):
            value = f"{value:.10g}"
        items.append(f"{key}={value}")
    return items


def export_step(shape, path: str | os.PathLike, parameters: dict | None = None,
                name: str | None = None, write_pcurves: bool = True, reproducible: bool = True) -> int:
    """Write a shape (TopoDS_Shape or build123d Shape) as STEP AP214 in mm, atomically.

    Args:
        parameters: key=value design parameters for the header's FILE_DESCRIPTION (what
            `tpms-cad check` and `mesh` read back); name: the product name.
        write_pcurves: write the faces' 2-D curves; reproducible: a fixed time stamp, so the
            same shape gives the same bytes.
    Returns:
        The file size in bytes.
    Raises:
        ValidationError: OCCT could not translate the shape. OutputError: the file could not
        be written whole (nothing is left behind).
    """
    data = step_bytes(shape, parameters, name, write_pcurves, reproducible)
    write_step_bytes(data, path)
    return len(data)


def write_step_bytes(data: bytes, path: str | os.PathLike) -> None:
    """Bytes made by step_bytes, written atomically."""
    with atomic_output(path, "wb") as fh:
        fh.write(data)


def step_bytes(shape, parameters: dict | None = None, name: str | None = None, write_pcurves: bool = True,
               reproducible: bool = True) -> bytes:
    """The STEP file export_step writes, as bytes (the arguments are export_step's)."""
    occ = shape if isinstance(shape, TopoDS_Shape) else shape.wrapped
    for printer in Message.DefaultMessenger_s().Printers():
        printer.SetTraceLevel(Message_Gravity.Message_Fail)
    STEPControl_Controller.Init_s()  # before setting values: a first Init resets the statics
    Interface_Static.SetCVal_s("write.step.unit", "MM")
    Interface_Static.SetIVal_s("write.surfacecurve.mode", int(write_pcurves))
    Interface_Static.SetIVal_s("write.precision.mode", 2)  # the value below
    Interface_Static.SetRVal_s("write.precision.val", model_uncertainty(occ))
    writer = STEPControl_Writer()
    if writer.Transfer(occ, STEPControl_AsIs) != IFSelect_ReturnStatus.IFSelect_RetDone:
        raise ValidationError("the shape could not be translated to STEP")
    model = writer.Model()
    title = _ascii(name or "tpms-cad lattice")
    for i in range(1, model.NbEntities() + 1):  # the writer numbers products per session ("name 2")
        entity = model.Value(i)
        if type(entity).__name__ == "StepBasic_Product":
            entity.SetName(TCollection_HAsciiString(title))
            entity.SetId(TCollection_HAsciiString(title))
    header = APIHeaderSection_MakeHeader(model)
    header.SetName(TCollection_HAsciiString(title))
    header.SetOriginatingSystem(TCollection_HAsciiString(f"tpms-cad {__version__}"))
    if reproducible:
        header.SetTimeStamp(TCollection_HAsciiString(FIXED_TIMESTAMP))
    if parameters:
        items = describe_parameters(parameters)
        desc = HArray1_TCollection_HAsciiString(1, len(items))
        for k, item in enumerate(items):
            desc.SetValue(k + 1, TCollection_HAsciiString(_ascii(item)))
        header.SetDescription(desc)
    return _step_text(writer)


def _step_text(writer: STEPControl_Writer) -> bytes:
    """The file's bytes, as STEPControl_Writer.WriteStream makes them (StepData_StepWriter:
    send the model, print it) but with SIGNIFICANT_DIGITS per real instead of OCCT's 13, and
    each distinct point, direction and 2-D context written once (io.step_compact)."""
    sw = StepData_StepWriter(writer.Model())
    floats = sw.FloatWriter()
    floats.SetFormat(f"%.{SIGNIFICANT_DIGITS - 1}E")
    floats.SetFormatForRange(f"%.{SIGNIFICANT_DIGITS}f", 0.1, 1000.0)
    floats.SetZeroSuppress(True)
    sw.SendModel(writer.WS().Protocol())
    buf = io.BytesIO()
    if not sw.Print(buf):
        raise ValidationError("writing the STEP file failed")
    return share_identical_leaves(buf.getvalue())


def _ascii(text: str) -> str:
    return text.encode("ascii", "replace").decode("ascii")


def model_uncertainty(shape) -> float:
    """The largest edge tolerance, rounded up to two significant digits (a short number in
    the file that still covers every edge)."""
    worst = max(1e-7, max_tolerance(shape, TopAbs_EDGE))
    unit = 10.0 ** (math.floor(math.log10(worst)) - 1)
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
