"""STEP output in millimetres, with the design parameters in the file header.

build123d's export_step does the writer set-up (units, product name from the label,
pcurves, timestamp); the header's FILE_DESCRIPTION is then replaced by the design
parameters so any CAD user can see what the file is (type, network, porosity, c, ...).

Pcurves are written by default: without them a reader re-projects the edges and the
re-read volume moves by up to 1e-5 (diamond cell); with them it agrees to 1e-12.
"""

from __future__ import annotations

import io
import os
import re

from build123d import Shape, Unit, export_step as _bd_export_step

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
    _bd_export_step(shape, buf, unit=Unit.MM, write_pcurves=write_pcurves,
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
