"""`python -m tpms_cad.cli`: the same as the tpms-cad command."""

from . import run

run()
