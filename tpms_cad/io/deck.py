"""Abaqus input decks that run as they are, in Abaqus and in CalculiX (`--deck compression`).

gmsh writes the mesh part of an .inp (nodes, C3D4/C3D10 elements, ELSET lattice, NSETs top,
bottom, lattice). This module gives every .inp a *HEADING with the design parameters and the
units, never a path (gmsh puts its temporary file's full path there), and for a compression
deck appends the chapter's 3.9 test: an isotropic *MATERIAL, a *SOLID SECTION on the lattice,
and a *STEP/*STATIC with the bottom held in z, the top moved by -strain x height, one bottom
node held in x and y and a second one in y (rigid-body motion, no over-constraint), and the
total reaction on `top` printed to the .dat file.

Only keywords and parameters that both Abaqus/Standard and CalculiX 2.20 read are used:
KEYWORDS lists them, and the tests check every keyword line of a deck against it.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from .. import __version__
from ..errors import ValidationError

# keyword -> parameters it may carry, all in the common Abaqus / CalculiX subset
KEYWORDS: dict[str, set[str]] = {
    "HEADING": set(),
    "NODE": {"NSET"},
    "ELEMENT": {"TYPE", "ELSET"},
    "ELSET": {"ELSET", "GENERATE"},
    "NSET": {"NSET", "GENERATE"},
    "MATERIAL": {"NAME"},
    "ELASTIC": {"TYPE"},
    "SOLID SECTION": {"ELSET", "MATERIAL"},
    "STEP": set(),
    "STATIC": set(),
    "BOUNDARY": set(),
    "NODE PRINT": {"NSET", "TOTALS"},
    "END STEP": set(),
}


@dataclass(frozen=True)
class Compression:
    """The load case: E (MPa), nu, strain, and the material's name in the deck."""

    youngs: float
    poisson: float
    strain: float = 0.01
    name: str = "SOLID"


def heading(parameters: dict[str, str] | None) -> list[str]:
    """Lines of the *HEADING: the program, the design parameters, the units."""
    items = [f"{k}={v}" for k, v in (parameters or {}).items() if not k.startswith("tpms-cad")]
    lines = [f"tpms-cad {__version__} mesh; units mm, N, MPa"]
    line = ""
    for item in items:
        if len(line) + len(item) + 2 > 78:
            lines.append(line)
            line = ""
        line = f"{line}, {item}" if line else item
    if line:
        lines.append(line)
    return lines


def rewrite(text: str, parameters: dict[str, str] | None, load: Compression | None = None) -> str:
    """gmsh's .inp text with our *HEADING and, given a load, the compression test appended."""
    body = _without_heading(text)
    out = ["*HEADING", *heading(parameters), body.rstrip("\n")]
    if load is not None:
        out.append(_compression_lines(body, load))
    return "\n".join(out) + "\n"


def _without_heading(text: str) -> str:
    lines = text.splitlines()
    if lines and lines[0].strip().upper().startswith("*HEADING"):
        k = 1
        while k < len(lines) and not lines[k].startswith("*"):
            k += 1
        lines = lines[k:]
    return "\n".join(lines)


def _block(text: str, header: str) -> str:
    """The data lines after the keyword line matching `header` (a regex), up to the next keyword."""
    m = re.search(rf"^{header}[^\n]*\n(.*?)(?=^\*|\Z)", text, flags=re.M | re.S | re.I)
    if m is None:
        raise ValueError(f"the mesh has no {header}")
    return m.group(1)


def node_table(text: str) -> tuple[np.ndarray, np.ndarray]:
    """(node ids, coordinates (n, 3)) of an .inp's *NODE block."""
    rows = np.array([[float(v) for v in line.split(",")[:4]] for line in _block(text, r"\*NODE").splitlines()
                     if line.strip()])
    return rows[:, 0].astype(int), rows[:, 1:]


def _compression_lines(body: str, load: Compression) -> str:
    if not re.search(r"^\*NSET,\s*NSET=bottom", body, flags=re.M | re.I) or \
            not re.search(r"^\*NSET,\s*NSET=top", body, flags=re.M | re.I):
        raise ValidationError("the body has no planar faces on its bottom and top planes (z = min, max) "
                              "to press between; a compression deck needs them")
    node_ids, xyz = node_table(body)
    ids = {int(i): k for k, i in enumerate(node_ids)}
    bottom = [int(v) for v in re.split(r"[,\s]+", _block(body, r"\*NSET,\s*NSET=bottom").strip()) if v]
    height = float(xyz[:, 2].max() - xyz[:, 2].min())
    bx = np.array([xyz[ids[i], 0] for i in bottom])
    first, last = bottom[int(np.argmin(bx))], bottom[int(np.argmax(bx))]
    return "\n".join([
        "*NSET, NSET=HOLDXY", f"{first}",
        "*NSET, NSET=HOLDY", f"{last}",
        f"*MATERIAL, NAME={load.name}",
        "*ELASTIC", f"{load.youngs:.6g}, {load.poisson:.6g}",
        f"*SOLID SECTION, ELSET=lattice, MATERIAL={load.name}",
        "*STEP", "*STATIC",
        "*BOUNDARY",
        "bottom, 3, 3, 0.",
        "HOLDXY, 1, 2, 0.",
        "HOLDY, 2, 2, 0.",
        f"top, 3, 3, {-load.strain * height:.9g}",
        "*NODE PRINT, NSET=top, TOTALS=ONLY", "RF",
        "*END STEP",
    ])


def keyword_lines(deck: str) -> list[tuple[str, dict[str, str]]]:
    """(keyword, parameters) of every keyword line (comments, '**', skipped)."""
    out = []
    for line in deck.splitlines():
        if not line.startswith("*") or line.startswith("**"):
            continue
        parts = [p.strip() for p in line[1:].split(",")]
        params = {}
        for p in parts[1:]:
            if p:
                key, _, value = p.partition("=")
                params[key.strip().upper()] = value.strip()
        out.append((parts[0].upper(), params))
    return out
