"""Faces into solids: one closed shell per connected group of faces sharing edges, and
one solid per shell (several shells in one solid would make cavities); small shells other
than the main one are dropped and reported.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from OCP.BRep import BRep_Builder
from OCP.TopoDS import TopoDS_Face, TopoDS_Shell, TopoDS_Solid

from ..errors import ValidationError
from ..occtools import volume
from .tiling import Cell, Tiling


@dataclass
class FaceRecord:
    face: TopoDS_Face
    edges: list[tuple]  # global edge keys (for connectivity)
    cell: Cell | None = None  # the cell of a chart face; None for a cap


@dataclass
class Assembly:
    tiling: Tiling
    faces: list[FaceRecord] = field(default_factory=list)
    solids: list[TopoDS_Solid] = field(default_factory=list)
    dropped: list[float] = field(default_factory=list)  # volumes of dropped fragments
    kept: set[int] = field(default_factory=set)  # indices into faces of the solids kept


def make_solids(asm: Assembly, keep: bool, smallest: float) -> None:
    """One solid per connected shell (several shells in one solid would make cavities); shells
    other than the one with the most faces are dropped below `smallest` (mm^3) and reported."""
    parent = list(range(len(asm.faces)))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    owner: dict[tuple, int] = {}
    for i, rec in enumerate(asm.faces):
        for key in rec.edges:
            j = owner.setdefault(key, i)
            if j != i:
                parent[find(i)] = find(j)
    groups: dict[int, list[int]] = {}
    for i in range(len(asm.faces)):
        groups.setdefault(find(i), []).append(i)
    builder = BRep_Builder()
    ordered = sorted(groups.values(), key=lambda g: g[0])
    main = max(range(len(ordered)), key=lambda k: len(ordered[k]))
    for k, members in enumerate(ordered):
        shell = TopoDS_Shell()
        builder.MakeShell(shell)
        for i in members:
            builder.Add(shell, asm.faces[i].face)
        shell.Closed(True)
        solid = TopoDS_Solid()
        builder.MakeSolid(solid)
        builder.Add(solid, shell)
        # faces are oriented outward by construction (the checks verify the volume's sign)
        if keep or k == main:
            asm.solids.append(solid)
            asm.kept.update(members)
            continue
        vol = volume(solid)
        if vol < 0:
            raise ValidationError("a shell of the B-rep came out inside-out (negative volume)")
        if vol >= smallest:
            asm.solids.append(solid)
            asm.kept.update(members)
        else:
            asm.dropped.append(vol)
