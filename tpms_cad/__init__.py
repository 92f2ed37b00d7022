"""tpms-cad: triply periodic minimal surface lattices as CAD solids and printable meshes."""

__version__ = "0.1.0"
