"""What "sheet" and "solid" mean, in one place.

A sheet network is the wall -c <= F <= c around the minimal surface (two level surfaces, F = -c
and F = c, and two pore labyrinths); a solid network is one labyrinth filled, F <= c (one level
surface). Every module that needs the levels, the outward side of a level, membership or a
signed field asks the spec's Network instead of branching on a string; its boundaries()
(field/protocol.py) are what the checks, the skeleton and the fills read.
"""

from __future__ import annotations

from enum import StrEnum

import numpy as np

from ..errors import InputError
from .protocol import Boundary, Field


class Network(StrEnum):
    """A StrEnum, so it compares, prints and serialises as "sheet" / "solid" (headers, JSON, CLI)."""

    SHEET = "sheet"
    SOLID = "solid"

    @classmethod
    def parse(cls, value: str | Network) -> Network:
        """The network named by value (case-insensitive); InputError naming the valid ones."""
        try:
            return cls(str(value).lower())
        except ValueError:
            raise InputError(f"unknown network {str(value).lower()!r}; valid: {', '.join(n.value for n in cls)}",
                             param="network") from None

    def levels(self, c: float) -> list[float]:
        """The level surfaces that bound the network, lowest first."""
        return [-c, c] if self is Network.SHEET else [c]

    def boundaries(self, field: Field, c: float) -> list[Boundary]:
        """The network's bounding surfaces as boundaries of field: what downstream code reads."""
        return [Boundary(field, level, side) for level, side in zip(self.levels(c), self.signs())]

    def signs(self) -> list[float]:
        """Per level of levels(): the outward normal is sign * grad F there."""
        return [-1.0, 1.0] if self is Network.SHEET else [1.0]

    def inside(self, f: np.ndarray, c: float, margin: np.ndarray | float = 0.0) -> np.ndarray:
        """Where F = f belongs to the network (grown by margin, in units of F)."""
        return np.abs(f) <= c + margin if self is Network.SHEET else f <= c + margin

    def signed(self, f: np.ndarray, c: float) -> np.ndarray:
        """A field < 0 inside with the network's boundary as its zero set. For the sheet,
        (F^2 - c^2) / (2c) has no kink at F = 0 (|F| - c does), so marching cubes interpolates it
        accurately even where the sheet is a voxel thick."""
        return (f * f - c * c) / (2.0 * c) if self is Network.SHEET else f - c

    def nearest_level(self, f: np.ndarray, c: float) -> np.ndarray | float:
        """The level of the boundary surface on f's side: +-c for the sheet, c for the solid."""
        return c * np.sign(f) if self is Network.SHEET else c
