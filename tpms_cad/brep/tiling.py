"""Which template each cell of a lattice uses, and where its copy goes (a translation today;
a rotation or mirror would go here too).

The assembly asks the tiling, not the cell counts, where a cell's copy of its template goes
and which cells the checks must look at. A uniform lattice is one template translated by
its cell index times the cell size: the copies differ only by where they sit, so the checks
sample the first, the middle and the last cell. A tiling whose cells use templates of their
own (graded or hybrid lattices) has every cell checked.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

Cell = tuple[int, int, int]


@dataclass(frozen=True)
class Tiling:
    """cells: counts per axis; templates: per cell (in np.ndindex order), the index of the
    template it copies (None: template 0 everywhere); cell_size: the translation step, mm."""

    cells: Cell
    cell_size: float
    templates: tuple[int, ...] | None = None

    @classmethod
    def translated(cls, cells: Cell, cell_size: float) -> Tiling:
        """One template, translated to every cell: today's uniform lattice."""
        return cls(tuple(int(n) for n in cells), float(cell_size))  # type: ignore[arg-type]

    def __post_init__(self) -> None:
        if self.templates is not None and len(self.templates) != int(np.prod(self.cells)):
            raise ValueError(f"a tiling of {self.cells} cells needs {int(np.prod(self.cells))} template indices, "
                             f"got {len(self.templates)}")

    def __iter__(self):
        """The cells in the assembly's order (np.ndindex: z fastest)."""
        return iter(np.ndindex(*self.cells))

    def __len__(self) -> int:
        return int(np.prod(self.cells))

    @property
    def uniform(self) -> bool:
        """Every cell a translate of one template."""
        return self.templates is None or len(set(self.templates)) <= 1

    def template_of(self, cell: Cell) -> int:
        """The index of the template the cell copies."""
        if self.templates is None:
            return 0
        return self.templates[int(np.ravel_multi_index(cell, self.cells))]

    def translation(self, cell: Cell) -> np.ndarray:
        """Where the cell's copy of its template sits: its corner, in mm."""
        return np.asarray(cell, dtype=float) * self.cell_size

    def checked_cells(self) -> set[Cell]:
        """The cells whose faces the deviation and face-area checks measure: the first, the
        middle and the last of a uniform tiling (the rest are the same faces moved), every
        cell of one whose cells differ."""
        if not self.uniform:
            return set(self)
        return {(0, 0, 0), tuple(n // 2 for n in self.cells), tuple(n - 1 for n in self.cells)}  # type: ignore[misc]
