"""tpms-cad: triply periodic minimal surface lattices as CAD solids and printable meshes.

    import tpms_cad
    cell = tpms_cad.unit_cell("diamond", porosity=0.6)        # build123d Solid
    tpms_cad.export_step(cell, "cell.step")

Bad input raises tpms_cad.InputError (a ValueError; its message names the parameter and its
valid range); a result that fails its own checks raises tpms_cad.ValidationError, and an
output that could not be written whole tpms_cad.OutputError (both RuntimeErrors).
"""

from .errors import InputError, OutputError, ValidationError

__version__ = "0.1.0"

_LAZY = {
    "unit_cell": "api", "lattice": "api", "build_brep": "api", "build_stl": "api", "write_outputs": "api",
    "fill": "api",
    "export_step": "io.step", "make_spec": "spec", "check_step": "analysis.stepcheck",
    "tet_mesh": "mesh.tets", "morphology": "analysis.morphology",
}
__all__ = ["__version__", "InputError", "ValidationError", "OutputError", *_LAZY]


def __getattr__(name: str):
    """Import OCC-heavy modules on first use, so `tpms-cad stl` starts fast."""
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'tpms_cad' has no attribute '{name}'")


def __dir__() -> list[str]:
    """The lazily loaded API too, so dir() and help() show it."""
    return sorted(set(globals()) | set(__all__))
